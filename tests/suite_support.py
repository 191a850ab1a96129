"""Helpers the system tests share: a fresh shell's environment and a running suite.

Plain functions (not fixtures), imported by the test modules of this folder.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

TERRAIN_JUMP = Path(sys.executable).parent / "terrain-jump"


def bare_env(domain: int | str | None = None) -> dict[str, str]:
    """A fresh shell's environment: nothing ROS sourced, localhost DDS discovery, and
    this run's domain (tests/conftest.py sets ROS_DOMAIN_ID) unless one is given."""
    keep = ("HOME", "LANG", "LC_ALL", "TERM", "USER", "TMPDIR")
    env = {k: os.environ[k] for k in keep if k in os.environ}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain if domain is not None else os.environ["ROS_DOMAIN_ID"])
    return env


class Suite:
    """A `terrain-jump launch sim` process and where it writes."""

    def __init__(self, proc: subprocess.Popen[str], logs: Path, out: Path) -> None:
        self.proc, self.logs, self.out = proc, logs, out

    def planner_log(self) -> str:
        p = self.logs / "latest" / "planner_node.log"
        return p.read_text(errors="replace") if p.exists() else ""

    def planner_pid(self) -> int | None:
        for line in self.out.read_text(errors="replace").splitlines():
            if line.startswith("started planner_node (pid "):
                return int(line.split("(pid ")[1].split(")")[0])
        return None


def start_suite(tmp: Path, planner_params: dict[str, object], *,
                ready_timeout_s: float = 60.0) -> Suite:
    """Launch the sim suite with a planner_node override file; wait until it is ready."""
    override = tmp / "override.yaml"
    body = "".join(f"    {k}: {v!r}\n" for k, v in planner_params.items())
    override.write_text(f"planner_node:\n  ros__parameters:\n{body}", encoding="utf-8")
    out_path = tmp / "launch.out"
    with out_path.open("w") as out:
        proc = subprocess.Popen(
            [str(TERRAIN_JUMP), "launch", "sim", "--params", str(override),
             "--log-dir", str(tmp / "logs")],
            stdout=out, stderr=subprocess.STDOUT, env=bare_env(), text=True,
        )
    suite = Suite(proc, tmp / "logs", out_path)
    deadline = time.monotonic() + ready_timeout_s
    while "ready:" not in suite.planner_log():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"planner never ready:\n{out_path.read_text()}")
        time.sleep(0.2)
    return suite


def stop_suite(suite: Suite, *, graceful: bool = True) -> None:
    """Stop a suite still running: SIGINT (as Ctrl-C) and wait, or kill."""
    if suite.proc.poll() is not None:
        return
    if graceful:
        suite.proc.send_signal(signal.SIGINT)
        try:
            suite.proc.wait(timeout=30)
            return
        except subprocess.TimeoutExpired:
            pass
    suite.proc.kill()
    suite.proc.wait()
