"""The nodes' CPU per jump (``terrain-jump bench nodes``): what each process of a profile costs.

A real-time jump shares the machine's cores among the suite's node processes; a node
that spins idle loops takes them from the ones that keep time (the drive's replies,
the streamer). This benchmark starts a launch profile as ``terrain-jump launch``
does, runs ``terrain-jump jump`` a few times, and reads each node's CPU time
(user + system, all threads, from ``/proc/PID/stat``) just before and after every
jump. With ``--compare TREE`` another checkout (its own ``.venv`` and workspace, e.g.
a worktree of an older commit, set up with ``make setup``) runs the same jumps in
alternating rounds, so both see the same machine at the same time; the table gives
medians per jump and the ratio. Linux only (``/proc``); nothing here imports rclpy.
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from terrain_jump.errors import TerrainJumpError

__all__ = ["NodeCpuError", "TreeRun", "default_domain", "format_node_cpu", "run_node_cpu"]

#: [s] How long a profile may take to start all its nodes.
READY_TIMEOUT_S = 90.0
#: [s] After the launcher says every node runs: DDS discovery among them.
SETTLE_S = 3.0
#: [s] One ``terrain-jump jump`` at most (plan, ~5 s of streaming, the observer).
JUMP_TIMEOUT_S = 120.0
_TICKS_PER_S = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


class NodeCpuError(TerrainJumpError):
    """The benchmark cannot run: a tree without a set-up workspace, a profile that does
    not start."""


@dataclass
class TreeRun:
    """One tree's jumps: CPU seconds per node and jump, and how each jump went."""

    tree: Path
    cpu_s: dict[str, list[float]] = field(default_factory=dict)
    wall_s: list[float] = field(default_factory=list)
    succeeded: int = 0
    failed: list[str] = field(default_factory=list)


def default_domain() -> int:
    """$ROS_DOMAIN_ID, else one of this process's own (1 + pid % 100, as the tests')."""
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    return int(text) if text.isdigit() else 1 + os.getpid() % 100


def _terrain_jump(tree: Path) -> Path:
    exe = tree / ".venv" / "bin" / "terrain-jump"
    if not exe.is_file() or not (tree / "ros2_ws" / "install").is_dir():
        raise NodeCpuError(f"{tree} has no set-up workspace ({exe} and ros2_ws/install): run "
                           f"`make setup` there first")
    return exe


def _env(domain: int) -> dict[str, str]:
    """A fresh shell's environment on ``domain``, discovery on this machine only."""
    keep = ("HOME", "LANG", "LC_ALL", "TERM", "USER", "TMPDIR")
    env = {k: os.environ[k] for k in keep if k in os.environ}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain)
    return env


def _children(parent: int) -> dict[str, int]:
    """Node name (its ``__node:=`` remapping) -> pid, of ``parent``'s child processes."""
    nodes: dict[str, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            argv = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat[stat.rfind(")") + 2:].split()[1]) != parent:
            continue
        for arg in argv:
            if arg.startswith(b"__node:="):
                nodes[arg.split(b"=", 1)[1].decode()] = int(entry)
    return nodes


def _cpu_s(pid: int) -> float:
    """User + system CPU time of a process, all its threads [s]; NaN once it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return float("nan")
    fields = stat[stat.rfind(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS_PER_S


def _why_failed(jump: subprocess.CompletedProcess[str]) -> str:
    """The failed jump's message (its --json summary), else its last line of output."""
    try:
        message = str(json.loads(jump.stdout)["message"])
    except (ValueError, KeyError, TypeError):
        lines = (jump.stdout + jump.stderr).strip().splitlines()
        message = lines[-1] if lines else f"exit code {jump.returncode}, no output"
    return message[:300]


def _run_tree(tree: Path, profile: str, jumps: int, jump_args: Sequence[str], domain: int,
              into: TreeRun, progress: Callable[[str], None]) -> None:
    """Start ``profile`` from ``tree``, run its jumps, stop it; results go into ``into``."""
    exe = _terrain_jump(tree)
    with tempfile.TemporaryDirectory(prefix="node-cpu-") as tmp:
        run_dir = Path(tmp)
        override = run_dir / "override.yaml"
        # A cache of its own, not prefilled: both trees start from the same empty cache.
        override.write_text(json.dumps({"planner_node": {"ros__parameters": {
            "cache_dir": str(run_dir / "cache"), "prefill_cache": False}}}), encoding="utf-8")
        out_path = run_dir / "launch.out"
        with out_path.open("w") as out:
            launcher = subprocess.Popen(
                [str(exe), "launch", profile, "--params", str(override), "--log-dir",
                 str(run_dir / "logs")], cwd=run_dir, stdout=out, stderr=subprocess.STDOUT,
                env=_env(domain), text=True)
        try:
            deadline = time.monotonic() + READY_TIMEOUT_S
            while "nodes running" not in out_path.read_text():
                if launcher.poll() is not None or time.monotonic() > deadline:
                    raise NodeCpuError(f"{tree}: profile {profile!r} did not start:\n"
                                       f"{out_path.read_text()[-2000:]}")
                time.sleep(0.2)
            time.sleep(SETTLE_S)
            nodes = _children(launcher.pid)
            for k in range(jumps):
                before = {name: _cpu_s(pid) for name, pid in nodes.items()}
                start = time.monotonic()
                jump = subprocess.run([str(exe), "jump", *jump_args, "--json"], cwd=run_dir,
                                      capture_output=True, text=True, env=_env(domain),
                                      timeout=JUMP_TIMEOUT_S)
                wall = time.monotonic() - start
                for name, pid in nodes.items():
                    into.cpu_s.setdefault(name, []).append(_cpu_s(pid) - before[name])
                into.wall_s.append(wall)
                ok = jump.returncode == 0
                if ok:
                    into.succeeded += 1
                else:
                    into.failed.append(_why_failed(jump))
                progress(f"  {tree}: jump {k + 1}/{jumps} {'ok' if ok else 'FAILED'} "
                         f"({wall:.1f} s)")
        finally:
            if launcher.poll() is None:
                launcher.send_signal(signal.SIGINT)
                try:
                    launcher.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    launcher.kill()
                    launcher.wait()


def run_node_cpu(
    *,
    tree: Path,
    compare: Path | None = None,
    profile: str = "sim-copley-serial",
    jumps: int = 3,
    rounds: int = 2,
    jump_args: Sequence[str] = ("--height", "0.06", "--terrain", "poppy_seeds"),
    domain: int = 0,
    progress: Callable[[str], None] = lambda line: None,
) -> list[TreeRun]:
    """``jumps`` jumps per round and tree, ``rounds`` rounds (the trees' order alternates
    each round); one :class:`TreeRun` per tree, this ``tree`` first."""
    trees = [tree] if compare is None else [tree, compare]
    for t in trees:
        _terrain_jump(t)  # refuse a tree without a workspace before starting anything
    runs = {t: TreeRun(t) for t in trees}
    for r in range(rounds):
        order = trees if r % 2 == 0 else trees[::-1]
        for t in order:
            progress(f"round {r + 1}/{rounds}: {profile} from {t}")
            _run_tree(t, profile, jumps, jump_args, domain, runs[t], progress)
    return [runs[t] for t in trees]


def _median(values: Sequence[float]) -> float:
    finite = [v for v in values if v == v]
    return statistics.median(finite) if finite else float("nan")


def format_node_cpu(runs: Sequence[TreeRun], profile: str) -> str:
    """The table: median CPU seconds per jump of each node, per tree, and their ratio."""
    names = sorted({name for run in runs for name in run.cpu_s})
    head = f"{'node':26s}" + "".join(f"{str(run.tree)[-28:]:>30s}" for run in runs)
    if len(runs) == 2:
        head += f"{'ratio':>8s}"
    lines = [f"CPU seconds per jump (median), profile {profile}", head]
    totals = [0.0 for _ in runs]
    for name in names:
        values = [_median(run.cpu_s.get(name, [])) for run in runs]
        totals = [t + v for t, v in zip(totals, values, strict=True)]
        row = f"{name:26s}" + "".join(f"{v:30.2f}" for v in values)
        if len(runs) == 2:
            row += f"{values[0] / values[1]:8.2f}" if values[1] > 0 else f"{'-':>8s}"
        lines.append(row)
    row = f"{'all nodes':26s}" + "".join(f"{t:30.2f}" for t in totals)
    if len(runs) == 2:
        row += f"{totals[0] / totals[1]:8.2f}" if totals[1] > 0 else f"{'-':>8s}"
    lines.append(row)
    lines.append(f"{'wall per jump [s]':26s}" + "".join(f"{_median(run.wall_s):30.1f}"
                                                      for run in runs))
    lines.append(f"{'jumps ok':26s}" + "".join(
        f"{f'{run.succeeded}/{run.succeeded + len(run.failed)}':>30s}" for run in runs))
    for run in runs:
        for failure in run.failed:
            lines.append(f"failed ({run.tree}): {failure}")
    return "\n".join(lines)
