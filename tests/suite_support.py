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
#: The planner's discovery_wait_s in the tests' suites and planner processes (shipped:
#: 3 s): each runs alone on its domain, where DDS discovery takes a fraction of this. The
#: tests of the refusal of a second planner give the second one the shipped value.
TEST_DISCOVERY_WAIT_S = 0.5
#: Environment of a node process a test kills with SIGKILL: its DDS participant's lease
#: is 2 s (Fast DDS's default: 20 s), so the others' graph drops it 2 s after the kill
#: instead of 20 (tests/system/helpers/fastdds_short_lease.xml).
SHORT_LEASE_ENV = {"FASTRTPS_DEFAULT_PROFILES_FILE": str(
    Path(__file__).resolve().parent / "system" / "helpers" / "fastdds_short_lease.xml")}


#: Domains of one process of a test run (the controller, or one xdist worker): its
#: ROS_DOMAIN_ID and the spare ones after it (spare_domain), which no other process of
#: the run uses. Tests that need a domain apart from the run's (a suite that may still
#: linger, a domain with nothing on it) take a spare one each.
DOMAIN_BLOCK = 10
#: The highest ROS_DOMAIN_ID (Fast DDS's ports); ids wrap round to 1 past it.
MAX_DOMAIN = 232


def _wrap(domain: int) -> int:
    return 1 + (domain - 1) % MAX_DOMAIN


def domain_of_worker(base: int, worker: str) -> int:
    """The ROS_DOMAIN_ID of a process of the run whose first domain is ``base``: a run
    without xdist (worker "") has block 0 (from ``base``), xdist worker gwN block N + 1,
    so that the parallel run and the run alone after it (tools/run_pytest.sh, one
    ``base`` for both) never share a domain where a node of the other may linger."""
    index = int(worker[2:]) + 1 if worker.startswith("gw") and worker[2:].isdigit() else 0
    return _wrap(base + DOMAIN_BLOCK * index)


#: [s] The executor's watchdog in tests that run the executor node, the sim rig's servo
#: thread, an rclpy executor and a client in one process: they share its GIL, and a plugin
#: call waits for it behind rclpy's spin loop for up to ~0.7 s (py-spy: the servo thread
#: held the rig's lock with 1-7 ms of CPU in 0.3-0.7 s), which a node in a process of its
#: own does not see. The 0.5 s of params/executor_node.yaml then stops healthy jumps; those
#: tests are not about the watchdog (the stalled plugin's test sets its own).
IN_PROCESS_WATCHDOG_S = 5.0


def spare_domain(k: int) -> int:
    """Spare domain ``k`` (1 .. DOMAIN_BLOCK - 1) of this process of the run."""
    if not 1 <= k < DOMAIN_BLOCK:
        raise ValueError(f"spare domain {k}: there are {DOMAIN_BLOCK - 1}")
    return _wrap(int(os.environ["ROS_DOMAIN_ID"]) + k)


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
        return self.node_log("planner_node")

    def node_log(self, node: str) -> str:
        p = self.logs / "latest" / f"{node}.log"
        return p.read_text(errors="replace") if p.exists() else ""

    def wait_ready(self, node: str, timeout_s: float = 60.0) -> None:
        """Wait for a node's "ready:" line (AssertionError if the launcher ends first)."""
        deadline = time.monotonic() + timeout_s
        while "ready:" not in self.node_log(node):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"{node} never ready:\n{self.out.read_text()}\n"
                                     f"{self.node_log(node)}")
            time.sleep(0.2)

    def planner_pid(self) -> int | None:
        for line in self.out.read_text(errors="replace").splitlines():
            if line.startswith("started planner_node (pid "):
                return int(line.split("(pid ")[1].split(")")[0])
        return None


def start_suite(tmp: Path, planner_params: dict[str, object], *,
                ready_timeout_s: float = 60.0, env: dict[str, str] | None = None,
                executor_params: dict[str, object] | None = None, profile: str = "sim",
                other_params: dict[str, dict[str, object]] | None = None) -> Suite:
    """Launch a suite profile (default sim) with a planner_node override file
    (discovery_wait_s TEST_DISCOVERY_WAIT_S unless given); wait until the planner is
    ready. ``env``: variables added to the fresh shell's environment (the nodes inherit
    them); ``executor_params``: the executor_node's overrides (nested maps for a
    plugin's); ``other_params``: other nodes' overrides by node name."""
    import yaml

    override = tmp / "override.yaml"
    planner = {"discovery_wait_s": TEST_DISCOVERY_WAIT_S, **planner_params}
    sections: dict[str, object] = {"planner_node": {"ros__parameters": planner}}
    # The observer's bags stay in the test's directory, never in the user's home.
    sections["observer_node"] = {"ros__parameters": {"bag_dir": str(tmp / "bags")}}
    if executor_params:
        sections["executor_node"] = {"ros__parameters": dict(executor_params)}
    for node, values in (other_params or {}).items():
        sections[node] = {"ros__parameters": dict(values)}
    override.write_text(yaml.safe_dump(sections), encoding="utf-8")
    out_path = tmp / "launch.out"
    with out_path.open("w") as out:
        proc = subprocess.Popen(
            [str(TERRAIN_JUMP), "launch", profile, "--params", str(override),
             "--log-dir", str(tmp / "logs")],
            stdout=out, stderr=subprocess.STDOUT, env=bare_env() | (env or {}), text=True,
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


#: Test-only variable of the planner node: while the file it names exists, a request
#: that got past the busy check waits before solving (planner_node.TEST_HOLD_ENV).
HOLD_ENV = "TERRAIN_JUMP_TEST_HOLD_FILE"


class PlannerProcess:
    """The real planner node as a process of its own (no launcher), logging to a file.

    ``params``: its parameter overrides (cache_dir defaults to ``tmp/cache``, the
    prefill is off, discovery_wait_s is TEST_DISCOVERY_WAIT_S); ``env``: variables added
    to a fresh shell's environment.
    """

    def __init__(self, tmp: Path, params: dict[str, object] | None = None, *,
                 env: dict[str, str] | None = None, name: str = "planner") -> None:
        from terrain_jump.suite import launcher, workspace

        values: dict[str, object] = {"cache_dir": str(tmp / "cache"), "prefill_cache": False,
                                     "discovery_wait_s": TEST_DISCOVERY_WAIT_S}
        values.update(params or {})
        self.params_file = tmp / f"{name}.yaml"
        body = "".join(f"    {k}: {v!r}\n" for k, v in values.items())
        self.params_file.write_text(f"planner_node:\n  ros__parameters:\n{body}",
                                    encoding="utf-8")
        ros_env = workspace.ros_environment(base=bare_env() | (env or {}))
        exe = launcher.find_executable("planner_node", "planner_node", ros_env)
        self.log = tmp / f"{name}.log"
        with self.log.open("w") as out:
            self.proc = subprocess.Popen(
                [str(exe), "--ros-args", "--params-file", str(self.params_file)],
                stdout=out, stderr=subprocess.STDOUT, env=ros_env, text=True,
            )

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def wait_for(self, text: str, timeout_s: float = 60.0, count: int = 1) -> None:
        """Wait until ``text`` appears ``count`` times in the log (AssertionError if the
        process ends first, or after ``timeout_s``: a guard against a hang)."""
        deadline = time.monotonic() + timeout_s
        while self.output().count(text) < count:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"no {text!r} from the planner:\n{self.output()}")
            time.sleep(0.05)

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        self.wait_for("ready:", timeout_s)

    def close(self) -> None:
        """Stop it if it still runs (SIGINT, then SIGKILL)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=15)


class ExecutorProcess(PlannerProcess):
    """The real executor node as a process of its own (no launcher), logging to a file.

    ``params``: its parameter overrides (a plugin's as a nested map, ``{"sim":
    {"realtime": False}}``); ``env``: variables added to a fresh shell's environment.
    """

    def __init__(self, tmp: Path, params: dict[str, object] | None = None, *,  # noqa: D107
                 env: dict[str, str] | None = None, name: str = "executor") -> None:
        import yaml

        from terrain_jump.suite import launcher, workspace

        self.params_file = tmp / f"{name}.yaml"
        self.params_file.write_text(
            yaml.safe_dump({"executor_node": {"ros__parameters": dict(params or {})}}),
            encoding="utf-8")
        ros_env = workspace.ros_environment(base=bare_env() | (env or {}))
        exe = launcher.find_executable("executor_node", "executor_node", ros_env)
        self.log = tmp / f"{name}.log"
        with self.log.open("w") as out:
            self.proc = subprocess.Popen(
                [str(exe), "--ros-args", "--params-file", str(self.params_file)],
                stdout=out, stderr=subprocess.STDOUT, env=ros_env, text=True,
            )


class ObserverProcess(PlannerProcess):
    """The real observer node as a process of its own (no launcher), logging to a file.

    ``params``: its parameter overrides (``bag_dir`` defaults to ``tmp/bags``).
    """

    def __init__(self, tmp: Path, params: dict[str, object] | None = None, *,  # noqa: D107
                 env: dict[str, str] | None = None, name: str = "observer") -> None:
        import yaml

        from terrain_jump.suite import launcher, workspace

        values: dict[str, object] = {"bag_dir": str(tmp / "bags")}
        values.update(params or {})
        self.params_file = tmp / f"{name}.yaml"
        self.params_file.write_text(
            yaml.safe_dump({"observer_node": {"ros__parameters": values}}), encoding="utf-8")
        ros_env = workspace.ros_environment(base=bare_env() | (env or {}))
        exe = launcher.find_executable("observer_node", "observer_node", ros_env)
        self.log = tmp / f"{name}.log"
        with self.log.open("w") as out:
            self.proc = subprocess.Popen(
                [str(exe), "--ros-args", "--params-file", str(self.params_file)],
                stdout=out, stderr=subprocess.STDOUT, env=ros_env, text=True,
            )
