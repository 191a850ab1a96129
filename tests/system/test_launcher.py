"""terrain-jump launch: profiles, input checks, and real node processes.

The supervision tests run real rclpy nodes (tests/system/helpers/idle_node.py) under
the launcher in a separate process, over localhost DDS on this run's domain,
and check what a person would see: start-up lines, a clean stop on SIGINT,
the report of a node that crashed or was killed, escalation to SIGTERM, and
that no node outlives a killed launcher. The CLI tests call the installed
`terrain-jump` with nothing sourced.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from suite_support import bare_env  # noqa: E402
from terrain_jump.suite import launcher, profiles
from terrain_jump.suite.profiles import NodeSpec, Profile, ProfileError, get_profile

REPO = Path(__file__).resolve().parents[2]
NODES = Path(__file__).resolve().parent / "helpers"
RUN_LAUNCHER = NODES / "run_launcher.py"
TERRAIN_JUMP = Path(sys.executable).parent / "terrain-jump"


def ros_env(**extra: str) -> dict[str, str]:
    """This test run's environment for node processes: localhost DDS, own domain."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    env.update(extra)
    return env


def write_params(path: Path, name: str, **params: object) -> Path:
    body = "".join(f"    {k}: {v!r}\n" for k, v in params.items()) or "    {}\n"
    if not params:
        path.write_text(f"{name}:\n  ros__parameters: {{}}\n", encoding="utf-8")
    else:
        path.write_text(f"{name}:\n  ros__parameters:\n{body}", encoding="utf-8")
    return path


# --- profiles and the launch file (no processes) -------------------------------


def test_sim_is_the_default_profile_and_lists_the_three_nodes() -> None:
    profile = get_profile(profiles.DEFAULT_PROFILE)
    assert profile.name == "sim"
    assert [n.name for n in profile.nodes] == ["planner_node", "executor_node", "observer_node"]
    for node in profile.nodes:
        assert (REPO / "params" / node.params_file).is_file()


def test_lab_profile_runs_the_suite_and_needs_a_plugin_from_params() -> None:
    profile = get_profile("lab")
    assert [n.name for n in profile.nodes] == ["planner_node", "executor_node", "observer_node"]
    assert profile.required_parameters == (("executor_node", "plugin"),)


def test_unknown_profile_names_the_known_ones() -> None:
    with pytest.raises(ProfileError,
                       match=r"unknown profile 'nosuch'; known profiles: lab, sim, "):
        get_profile("nosuch")


# The ros2 launch file (terrain_bringup/launch/suite.launch.py) reads these
# profiles itself: tests/system/test_bringup.py checks that it does and lists no node.


def test_every_node_params_file_is_installed_by_its_package() -> None:
    for node in get_profile("sim").nodes:
        link = REPO / node.package / "params" / node.params_file
        assert link.is_symlink(), f"{link} should link to params/{node.params_file}"
        assert link.resolve() == (REPO / "params" / node.params_file).resolve()


# --- input checks (no processes) ---------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[1, 2", "not valid YAML"),
        ("- a\n- b\n", "expected a ROS parameter file"),
        (
            "planner_node:\n  default_terrain: rigid\n",
            "must hold exactly one key, 'ros__parameters'",
        ),
        ("planner_node:\n  ros__parameters: 3\n", "must be a mapping of parameter names"),
        ("plannr_node:\n  ros__parameters: {x: 1}\n", "section 'plannr_node' matches no node"),
    ],
)
def test_bad_params_files_are_refused_with_the_reason(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(launcher.LaunchError, match=re.escape(message)) as err:
        launcher.check_params_file(path, ["planner_node"])
    assert str(path) in str(err.value)


def test_params_file_sections_follow_ros_wildcards(tmp_path: Path) -> None:
    path = tmp_path / "ok.yaml"
    path.write_text(
        "/**:\n  ros__parameters: {use_sim_time: false}\n"
        "/planner_node:\n  ros__parameters: {default_terrain: rigid}\n"
        "planner_*:\n  ros__parameters: {}\n",
        encoding="utf-8",
    )
    launcher.check_params_file(path, ["planner_node"])
    with pytest.raises(launcher.LaunchError, match="does not exist"):
        launcher.check_params_file(tmp_path / "missing.yaml", ["planner_node"])


def _fake_prefix(root: Path, package: str, executable: str | None) -> Path:
    (root / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (root / "share/ament_index/resource_index/packages" / package).touch()
    if executable:
        exe = root / "lib" / package / executable
        exe.parent.mkdir(parents=True)
        exe.write_text("#!/bin/sh\n")
        exe.chmod(0o755)
    return root


def test_executables_are_found_through_the_ament_index(tmp_path: Path) -> None:
    a = _fake_prefix(tmp_path / "a", "other", "x")
    b = _fake_prefix(tmp_path / "b", "planner_node", "planner_node")
    env = {"AMENT_PREFIX_PATH": f"{a}{os.pathsep}{b}"}
    assert launcher.find_executable("planner_node", "planner_node", env) == (
        b / "lib/planner_node/planner_node"
    )
    with pytest.raises(launcher.LaunchError, match="has no executable 'nope'"):
        launcher.find_executable("planner_node", "nope", env)
    with pytest.raises(launcher.LaunchError, match="'missing' is not in the ROS workspace"):
        launcher.find_executable("missing", "x", env)


def test_resolve_nodes_builds_the_ros_command_line(tmp_path: Path) -> None:
    prefix = _fake_prefix(tmp_path / "p", "pkg", "exe")
    params = tmp_path / "params"
    params.mkdir()
    write_params(params / "n.yaml", "n", x=1)
    override = write_params(tmp_path / "o.yaml", "n", x=2)
    profile = Profile("t", "t", (NodeSpec("n", "pkg", "exe", "n.yaml"),))
    [node] = launcher.resolve_nodes(
        profile,
        env={"AMENT_PREFIX_PATH": str(prefix)},
        params_dir=params,
        params_override=override,
    )
    assert node.command == [
        str(prefix / "lib/pkg/exe"),
        "--ros-args",
        "--params-file",
        str(params / "n.yaml"),
        "--params-file",
        str(override),
        "-r",
        "__node:=n",
    ]


def test_exit_descriptions() -> None:
    assert launcher.describe_exit(3) == "exited with code 3"
    assert launcher.describe_exit(-9) == "killed by signal SIGKILL (9)"
    assert launcher.describe_exit(-15) == "killed by signal SIGTERM (15)"


# --- real node processes under the launcher ------------------------------------


class LauncherProcess:
    """tests/system/helpers/run_launcher.py in its own process, its output collected."""

    def __init__(self, run_dir: Path, nodes: list[str], sigint_timeout_s: float = 10.0) -> None:
        self.run_dir = run_dir
        run_dir.mkdir(parents=True, exist_ok=True)
        self.out_path = run_dir.parent / f"{run_dir.name}.out"
        self._out = self.out_path.open("wb")
        self.proc = subprocess.Popen(
            [sys.executable, str(RUN_LAUNCHER), str(run_dir), str(sigint_timeout_s), *nodes],
            stdout=self._out,
            stderr=subprocess.STDOUT,
            env=ros_env(),
        )

    @property
    def output(self) -> str:
        return self.out_path.read_text(encoding="utf-8", errors="replace")

    def node_log(self, name: str) -> str:
        path = self.run_dir / f"{name}.log"
        return path.read_text(encoding="utf-8", errors="replace") if path.exists() else ""

    def pids(self) -> dict[str, int]:
        return {m[0]: int(m[1]) for m in re.findall(r"started (\S+) \(pid (\d+)\)", self.output)}

    def wait_for_log(self, name: str, text: str, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.node_log(name):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        raise AssertionError(
            f"{name} never logged {text!r}\nlauncher:\n{self.output}\n{name}.log:\n"
            f"{self.node_log(name)}"
        )

    def wait(self, timeout_s: float = 60.0) -> int:
        try:
            return self.proc.wait(timeout=timeout_s)
        finally:
            self._out.close()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._out.close()


@pytest.fixture
def launch(tmp_path: Path) -> Iterator:
    started: list[LauncherProcess] = []

    def start(nodes: list[str], sigint_timeout_s: float = 10.0) -> LauncherProcess:
        lp = LauncherProcess(tmp_path / f"run{len(started)}", nodes, sigint_timeout_s)
        started.append(lp)
        return lp

    yield start
    for lp in started:
        pids = list(lp.pids().values())
        lp.kill()
        for pid in pids:  # never leave a node behind, whatever failed
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


@pytest.fixture
def ros_node_names():
    """A function returning the node names visible on this run's DDS domain
    once ``expected`` are among them (or after 20 s)."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env()["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("launcher_test_observer", context=ctx)

    def names(expected: set[str], timeout_s: float = 20.0) -> set[str]:
        deadline = time.monotonic() + timeout_s
        seen: set[str] = set()
        while time.monotonic() < deadline:
            seen = set(node.get_node_names())
            if expected <= seen:
                break
            time.sleep(0.1)
        return seen

    yield names
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purpose
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_launcher_starts_real_nodes_and_stops_them_all_on_sigint(
    launch, tmp_path: Path, ros_node_names
) -> None:
    a = write_params(tmp_path / "a.yaml", "alpha", colour="red")
    b = write_params(tmp_path / "b.yaml", "beta", size=3)
    lp = launch([f"alpha:{a}", f"beta:{b}"])
    lp.wait_for_log("alpha", "ready: alpha parameters")
    lp.wait_for_log("beta", "ready: beta parameters")
    # The remap and the params file took effect, and the nodes are on DDS.
    assert "'colour': 'red'" in lp.node_log("alpha")
    assert "'size': 3" in lp.node_log("beta")
    assert {"alpha", "beta"} <= ros_node_names({"alpha", "beta"})
    out = lp.output
    for name in ("alpha", "beta"):
        assert f"log: {lp.run_dir / (name + '.log')}" in out
    assert "2 nodes running; Ctrl-C stops them all." in out

    pids = lp.pids()
    lp.proc.send_signal(signal.SIGINT)
    assert lp.wait() == 0, lp.output
    out = lp.output
    assert "SIGINT received: stopping all nodes" in out
    assert "  alpha: stopped\n" in out and "  beta: stopped\n" in out
    assert "all nodes stopped; logs in" in out
    for name, pid in pids.items():
        assert not _alive(pid), f"{name} (pid {pid}) still running"
        assert "exiting with code 0" in lp.node_log(name)


def test_launcher_reports_a_node_that_crashed_and_stops_the_others(
    launch, tmp_path: Path
) -> None:
    a = write_params(tmp_path / "a.yaml", "steady")
    b = write_params(tmp_path / "b.yaml", "fragile")
    lp = launch([f"steady:{a}", f"fragile:{b}:exit_after_s:=3.0 exit_code:=3"])
    assert lp.wait() == 1, lp.output
    out = lp.output
    assert "node fragile died: exited with code 3" in out
    assert f"last lines of {lp.run_dir / 'fragile.log'}:" in out
    assert "  | " in out and "exiting with code 3" in out  # its log tail is shown
    assert "stopping the other nodes: steady" in out
    assert "  steady: stopped\n" in out
    assert "launch failed: fragile died" in out
    assert not _alive(lp.pids()["steady"])


def test_launcher_reports_a_node_killed_with_sigkill(launch, tmp_path: Path) -> None:
    a = write_params(tmp_path / "a.yaml", "one")
    b = write_params(tmp_path / "b.yaml", "two")
    lp = launch([f"one:{a}", f"two:{b}"])
    lp.wait_for_log("one", "ready:")
    lp.wait_for_log("two", "ready:")
    os.kill(lp.pids()["two"], signal.SIGKILL)
    assert lp.wait() == 1, lp.output
    out = lp.output
    assert "node two died: killed by signal SIGKILL (9)" in out
    assert "  one: stopped\n" in out
    assert not _alive(lp.pids()["one"])


def test_launcher_escalates_to_sigterm_for_a_node_that_ignores_sigint(
    launch, tmp_path: Path
) -> None:
    a = write_params(tmp_path / "a.yaml", "polite")
    b = write_params(tmp_path / "b.yaml", "stubborn")
    lp = launch([f"polite:{a}", f"stubborn:{b}:ignore_sigint:=true"], sigint_timeout_s=2.0)
    lp.wait_for_log("polite", "ready:")
    lp.wait_for_log("stubborn", "ready:")
    t0 = time.monotonic()
    lp.proc.send_signal(signal.SIGINT)
    assert lp.wait() == 1, lp.output
    assert time.monotonic() - t0 < 15.0
    out = lp.output
    assert "still running: stubborn; sending SIGTERM" in out
    assert "  polite: stopped\n" in out
    assert "stubborn: stopped uncleanly" in out
    assert "all nodes stopped, not all cleanly" in out


def test_launcher_stops_all_nodes_on_sigterm_too(launch, tmp_path: Path) -> None:
    a = write_params(tmp_path / "a.yaml", "first")
    b = write_params(tmp_path / "b.yaml", "second")
    lp = launch([f"first:{a}", f"second:{b}"])
    lp.wait_for_log("first", "ready:")
    lp.wait_for_log("second", "ready:")
    lp.proc.send_signal(signal.SIGTERM)
    assert lp.wait() == 0, lp.output
    assert "SIGTERM received: stopping all nodes" in lp.output
    assert "  first: stopped\n" in lp.output and "  second: stopped\n" in lp.output


def test_a_second_ctrl_c_skips_the_wait_for_a_stubborn_node(launch, tmp_path: Path) -> None:
    a = write_params(tmp_path / "a.yaml", "stubborn")
    lp = launch([f"stubborn:{a}:ignore_sigint:=true"], sigint_timeout_s=60.0)
    lp.wait_for_log("stubborn", "ready:")
    t0 = time.monotonic()
    lp.proc.send_signal(signal.SIGINT)
    time.sleep(1.0)
    lp.proc.send_signal(signal.SIGINT)
    assert lp.wait() == 1, lp.output
    assert time.monotonic() - t0 < 20.0, "the second Ctrl-C did not hurry the stop"
    assert "still running: stubborn; sending SIGTERM" in lp.output


def test_nodes_do_not_outlive_a_killed_launcher(launch, tmp_path: Path) -> None:
    a = write_params(tmp_path / "a.yaml", "orphan")
    lp = launch([f"orphan:{a}"])
    lp.wait_for_log("orphan", "ready:")
    pid = lp.pids()["orphan"]
    lp.proc.kill()
    lp.wait()
    deadline = time.monotonic() + 15.0
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(pid), "the node outlived its launcher"


# --- the CLI ------------------------------------------------------------------


def run_cli(*args: str, env: dict[str, str] | None = None, timeout: float = 120.0):
    assert TERRAIN_JUMP.exists(), f"{TERRAIN_JUMP} missing: is terrain_jump installed in the venv?"
    return subprocess.run(
        [str(TERRAIN_JUMP), "launch", *args],
        capture_output=True,
        text=True,
        env=env if env is not None else bare_env(),
        timeout=timeout,
    )


def test_launch_help_explains_profiles_and_options() -> None:
    result = subprocess.run(
        [str(TERRAIN_JUMP), "launch", "--help"], capture_output=True, text=True, env=bare_env()
    )
    assert result.returncode == 0
    for text in ("--params FILE", "--log-dir DIR", "sim (default)", "lab", "suite.launch.py"):
        assert text in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["nosuch"], "unknown profile 'nosuch'; known profiles: lab, sim, sim-copley-can, "
         "sim-copley-serial, sim-ros2-control"),
        (["lab"], "profile 'lab' needs --params FILE setting executor_node.plugin"),
        (
            ["--params", "/nonexistent/over.yaml"],
            "params file /nonexistent/over.yaml does not exist",
        ),
    ],
)
def test_launch_refuses_bad_input_and_starts_nothing(
    tmp_path: Path, args: list[str], message: str
) -> None:
    logs = tmp_path / "logs"
    result = run_cli(*args, "--log-dir", str(logs))
    assert result.returncode == 2, result.stdout + result.stderr
    assert f"terrain-jump launch: error: {message}" in result.stderr
    assert not logs.exists(), "a run directory was made, so something may have started"


def test_launch_refuses_an_override_for_a_node_it_does_not_start(tmp_path: Path) -> None:
    override = write_params(tmp_path / "o.yaml", "plannr_node", default_terrain="rigid")
    result = run_cli("--params", str(override), "--log-dir", str(tmp_path / "logs"))
    assert result.returncode == 2
    assert "section 'plannr_node' matches no node of this profile (nodes: planner_node" in (
        result.stderr
    )
    assert not (tmp_path / "logs").exists()


def test_launch_with_nothing_sourced_reports_the_planner_refusing_a_bad_parameter(
    tmp_path: Path,
) -> None:
    """The real planner node, started by `.venv/bin/terrain-jump launch` from a
    bare environment, refuses an out-of-range parameter; the launcher says
    which node died, how, and shows the node's own explanation. (An out-of-range
    value such as default_nodes_per_phase: 1000 is refused by the launcher itself
    now, test_launch_checks_overrides_as_the_node_does; an unknown terrain only the
    node can tell.)"""
    override = write_params(tmp_path / "o.yaml", "planner_node", default_terrain="moon_dust")
    logs = tmp_path / "logs"
    result = run_cli("--params", str(override), "--log-dir", str(logs))
    out = result.stdout + result.stderr
    assert result.returncode == 1, out
    assert "started planner_node (pid" in out
    assert "node planner_node died: exited with code 1" in out
    assert "'moon_dust' is not in" in out  # from the node's log tail
    run_dirs = [p for p in logs.iterdir() if p.is_dir() and not p.is_symlink()]
    assert len(run_dirs) == 1
    assert (run_dirs[0] / "planner_node.log").is_file()
    assert (logs / "latest").resolve() == run_dirs[0].resolve()


def test_launch_without_a_built_workspace_says_to_run_make_setup(tmp_path: Path) -> None:
    env = bare_env() | {"TERRAIN_JUMP_WS": str(tmp_path / "no_ws")}
    result = run_cli("--log-dir", str(tmp_path / "logs"), env=env)
    assert result.returncode == 2
    assert "terrain-jump launch: error:" in result.stderr and "make setup" in result.stderr
    assert not (tmp_path / "logs").exists()


@pytest.mark.parametrize(
    ("params", "expected"),
    [
        ('default_nodes_per_phase: "11"',
         "default_nodes_per_phase must be of type integer (as the node declares it), got "
         "'11' (string)"),
        ("default_nodes_per_phase: 1000", "default_nodes_per_phase must be in [5, 201], got 1000"),
        ("default_time_limit_s: 2", "default_time_limit_s must be of type double"),
        ("max_time_limit_s: 100000.0", "max_time_limit_s must be in [0.01, 3600]"),
        ("prefill_cache: 1", "prefill_cache must be of type bool"),
        ("default_terain: rigid", "unknown parameter 'default_terain' for node 'planner_node'"),
    ],
)
def test_launch_checks_overrides_as_the_node_does(
    tmp_path: Path, params: str, expected: str
) -> None:
    """A wrongly typed or out-of-range override of --params is refused before any node
    starts (it was silently ignored: the node planned with 31 nodes for "11"), with the
    reason rclpy would give; the same file given to the node alone is refused too."""
    override = tmp_path / "o.yaml"
    override.write_text(f"planner_node:\n  ros__parameters:\n    {params}\n", encoding="utf-8")
    result = run_cli("--params", str(override), "--log-dir", str(tmp_path / "logs"))
    assert result.returncode == 2, result.stdout + result.stderr
    assert expected in result.stderr, result.stderr
    assert "started planner_node" not in result.stdout + result.stderr


def test_check_params_file_refuses_a_file_that_is_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "o.yaml"
    path.write_bytes(b"planner_node:\n  ros__parameters:\n    default_terrain: r\xe9\n")
    with pytest.raises(launcher.LaunchError, match=r"not UTF-8 text \(byte 0xe9"):
        launcher.check_params_file(path, ["planner_node"])


def test_the_planner_table_in_the_core_is_the_one_the_node_declares() -> None:
    from planner_node import planner_node
    from terrain_jump.ros.parameters import NODE_PARAMETERS

    assert planner_node.PlannerNode.PARAMETERS is NODE_PARAMETERS["planner_node"]
    # every node of every profile has its table there (the launcher checks its files)
    from terrain_jump.suite.profiles import PROFILES

    executables = {n.executable for p in PROFILES.values() for n in p.nodes}
    assert executables == set(NODE_PARAMETERS)


# --- ready files (the sim-* profiles' simulated drive before the executor) ------------


#: A shell node's idle end: it exits 0 on SIGINT, as a node stopped cleanly does.
IDLE = "trap 'exit 0' INT TERM; while :; do sleep 0.1; done"


def _shell_node(name: str, script: str, ready_file: str = "") -> launcher.ResolvedNode:
    spec = NodeSpec(name, "tests", "sh", f"{name}.yaml", ready_file=ready_file)
    return launcher.ResolvedNode(spec, ["sh", "-c", script], [])


def _run_launcher(tmp_path: Path, nodes: list[launcher.ResolvedNode], *,
                  stop_when: Path | None = None, ready_timeout_s: float = 30.0) -> tuple[int, str]:
    """Run a Launcher in this process; SIGINT it once ``stop_when`` exists."""
    import io
    import threading

    out = io.StringIO()
    run = launcher.Launcher(nodes, env=dict(os.environ), run_dir=tmp_path, out=out,
                            sigint_timeout_s=5.0, ready_timeout_s=ready_timeout_s)
    if stop_when is not None:
        def stop() -> None:
            deadline = time.monotonic() + 60.0
            while not stop_when.exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            os.kill(os.getpid(), signal.SIGINT)

        threading.Thread(target=stop, daemon=True).start()
    return run.run(), out.getvalue()


def test_nodes_after_a_ready_file_start_only_once_it_is_written(tmp_path: Path) -> None:
    # "drive" writes its ready file after a while; "executor" records whether it was there
    drive = _shell_node("drive", f"sleep 0.5; echo up > drive.ready; {IDLE}",
                        ready_file="drive.ready")
    executor = _shell_node("executor", f"cat drive.ready > seen.txt; {IDLE}")
    code, out = _run_launcher(tmp_path, [drive, executor], stop_when=tmp_path / "seen.txt")
    assert (tmp_path / "seen.txt").read_text() == "up\n", out
    assert "drive is ready (drive.ready)" in out
    assert out.index("drive is ready") < out.index("started executor")
    assert code == 0, out


def test_a_node_that_never_gets_ready_fails_the_launch_and_starts_nothing_after_it(
    tmp_path: Path,
) -> None:
    drive = _shell_node("drive", IDLE, ready_file="drive.ready")
    executor = _shell_node("executor", f"touch started; {IDLE}")
    code, out = _run_launcher(tmp_path, [drive, executor], ready_timeout_s=1.0)
    assert code == 1, out
    assert f"node drive wrote no {tmp_path / 'drive.ready'} within 1 s" in out
    assert "launch failed: drive never got ready" in out
    assert "started executor" not in out and not (tmp_path / "started").exists()


def test_a_node_that_dies_before_it_is_ready_is_reported_and_nothing_after_it_starts(
    tmp_path: Path,
) -> None:
    drive = _shell_node("drive", "echo no pty here; exit 3", ready_file="drive.ready")
    executor = _shell_node("executor", f"touch started; {IDLE}")
    code, out = _run_launcher(tmp_path, [drive, executor])
    assert code == 1, out
    assert "node drive died: exited with code 3" in out and "no pty here" in out
    assert not (tmp_path / "started").exists()
