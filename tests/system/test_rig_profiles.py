"""The lab drivers' launch profiles as real processes: `terrain-jump launch sim-copley-serial`
(`sim-copley-can`, `sim-ros2-control`) + `terrain-jump jump`, and `launch lab --params`.

Each sim-* profile runs the planner, the executor with the driver, and the driver's
simulated counterpart (a Copley drive on a pty or on udp_multicast CAN, a
joint_trajectory_controller) as its own process; the counterpart moves the plant and
is the rig's camera on /rod_track. A jump streams its ~5 s of command in real time,
so there is one jump per profile. The expected hop height is the jump's target: the
plan is verified against the same model the counterparts integrate, so the camera's
rise differs from it only by the drive's interpolation and the controller's sampling.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.action")

from copley_support import unique_multicast_group  # noqa: E402
from suite_support import TERRAIN_JUMP, bare_env, start_suite, stop_suite  # noqa: E402
from terrain_jump.suite import launcher, workspace  # noqa: E402
from terrain_jump.suite.profiles import get_profile  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
LAB_FILES = sorted((REPO / "params" / "lab").glob("*.yaml"))
#: Generous: DDS discovery, a cold solve and a real-time jump on a loaded machine.
WAIT_S = 180.0
HEIGHT_M = 0.06
#: [m] The camera's rise against the target: the drive's 10 ms PVT segments (and the
#: controller's 4 ms updates) against the plan's own collocation.
HOP_TOLERANCE_M = 0.004


def _overrides(profile: str) -> dict[str, dict[str, object]]:
    """A CAN run gets a multicast group of its own: other tests' buses never meet it."""
    if profile != "sim-copley-can":
        return {}
    group = unique_multicast_group()
    return {"executor_node": {"copley": {"can_channel": group}},
            "copley_drive_sim": {"can_channel": group}}


@pytest.mark.timing  # real-time jumps through the drivers: run alone
@pytest.mark.parametrize("profile", ["sim-copley-serial", "sim-copley-can", "sim-ros2-control"])
def test_a_jump_through_each_driver_reports_the_rigs_hop_height(
    tmp_path: Path, profile: str
) -> None:
    others = _overrides(profile)
    executor = others.pop("executor_node", None)
    suite = start_suite(tmp_path, {"cache_dir": str(tmp_path / "cache"),
                                   "prefill_cache": False},
                        profile=profile, executor_params=executor, other_params=others)
    try:
        suite.wait_ready("executor_node")
        result = subprocess.run(
            [str(TERRAIN_JUMP), "jump", "--height", str(HEIGHT_M), "--terrain",
             "poppy_seeds", "--json"],
            capture_output=True, text=True, env=bare_env(), timeout=WAIT_S)
        log = suite.node_log("executor_node")
        assert result.returncode == 0, result.stdout + result.stderr + log
        s = json.loads(result.stdout)
        assert s["success"] is True and s["status"] == "succeeded", s
        plugin = "ros2_control" if profile == "sim-ros2-control" else "copley"
        assert f"with plugin '{plugin}'" in log
        # The counterpart's camera saw the rise (the executor's plugin has no camera).
        assert s["camera_samples"] > 100, s
        assert s["hop_height_m"] == pytest.approx(HEIGHT_M, abs=HOP_TOLERANCE_M), s
        assert s["missed_segments"] == 0, s
    finally:
        stop_suite(suite)
    assert suite.proc.returncode == 0, suite.out.read_text()
    if profile == "sim-copley-serial":  # the drive-sim removes its pty link on the way out
        assert not list((tmp_path / "logs").glob("*/copley_drive.pty"))


def _launch(*args: str, tmp: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(TERRAIN_JUMP), "launch", *args, "--log-dir", str(tmp / "logs")],
                          capture_output=True, text=True, env=bare_env(), timeout=120)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"executor_node": {"ros__parameters": {"plugin": "copley",
                                                "copley": {"prot": "/dev/ttyUSB0"}}}},
         "unknown parameter 'copley.prot' for node 'executor_node'"),
        ({"executor_node": {"ros__parameters": {"plugin": "copley",
                                                "copley": {"baud": "fast"}}}},
         "executor_node.ros__parameters.copley.baud: "),
        ({"executor_node": {"ros__parameters": {"copley": {"port": "/dev/ttyUSB0"}}}},
         "sets no executor_node.ros__parameters.plugin"),
    ],
)
def test_launch_lab_refuses_a_bad_parameter_file_and_starts_nothing(
    tmp_path: Path, body: dict[str, object], message: str
) -> None:
    bad = tmp_path / "lab.yaml"
    bad.write_text(yaml.safe_dump(body), encoding="utf-8")
    result = _launch("lab", "--params", str(bad), tmp=tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "terrain-jump launch: error: params file" in result.stderr
    assert message in result.stderr
    assert not (tmp_path / "logs").exists(), "a run directory was made: something started"


def test_launch_lab_without_a_parameter_file_says_which_one_it_needs(tmp_path: Path) -> None:
    result = _launch("lab", tmp=tmp_path)
    assert result.returncode == 2
    assert "profile 'lab' needs --params FILE setting executor_node.plugin" in result.stderr
    assert "params/lab/copley_serial.yaml" in result.stderr


def test_every_lab_file_passes_the_launchers_check_and_names_its_driver() -> None:
    from terrain_jump.ros.parameters import NODE_PARAMETERS

    assert {f.name for f in LAB_FILES} == {"copley_serial.yaml", "copley_canopen.yaml",
                                           "ros2_control.yaml"}
    env = workspace.ros_environment(base=bare_env())
    lab = get_profile("lab")
    for path in LAB_FILES:
        nodes = launcher.resolve_nodes(lab, env=env, params_dir=REPO / "params",
                                       params_override=path, parameter_tables=NODE_PARAMETERS)
        assert [n.name for n in nodes] == ["planner_node", "executor_node", "observer_node"]
        values = yaml.safe_load(path.read_text())["executor_node"]["ros__parameters"]
        if path.name.startswith("copley"):
            assert values["plugin"] == "copley"
            keys = set(values["copley"])
            transport = "serial" if "serial" in path.name else "canopen"
            assert values["copley"]["transport"] == transport
            # the names, as a lab's file reads for every rig
            assert {"transport", "counts_per_m", "segment_ms"} <= keys
            assert ({"port", "baud"} if transport == "serial"
                    else {"can_interface", "can_channel", "node_id"}) <= keys
        else:
            assert values["plugin"] == "ros2_control"
            assert {"controller_name", "joint_name"} <= set(values["ros2_control"])


def test_every_sim_profile_resolves_with_its_files_checked() -> None:
    from terrain_jump.ros.parameters import NODE_PARAMETERS

    env = workspace.ros_environment(base=bare_env())
    for name in ("sim-copley-serial", "sim-copley-can", "sim-ros2-control"):
        profile = get_profile(name)
        nodes = launcher.resolve_nodes(profile, env=env, params_dir=REPO / "params",
                                       parameter_tables=NODE_PARAMETERS)
        # the counterpart first (waited for), then the executor; both get the driver file
        assert [n.name for n in nodes][0] == "planner_node"
        counterpart, executor = nodes[1], nodes[2]
        assert counterpart.spec.ready_file and executor.name == "executor_node"
        assert counterpart.params_files[1] == executor.params_files[1]


@pytest.mark.timing  # a real-time jump through the drive-sim: run alone
def test_launch_lab_with_the_serial_lab_file_jumps_through_the_drive_it_names(
    tmp_path: Path,
) -> None:
    """The lab's path: params/lab/copley_serial.yaml with copley.port at a drive (here the
    standalone drive-sim's pty, which has no camera: success, no hop height)."""
    drive = subprocess.Popen(
        [str(TERRAIN_JUMP), "drive-sim", "--transport", "serial", "--terrain", "poppy_seeds"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=bare_env())
    suite = None
    try:
        assert drive.stdout is not None
        port = drive.stdout.readline().strip()
        assert port.startswith("/dev/"), port
        lab = yaml.safe_load((REPO / "params/lab/copley_serial.yaml").read_text())
        values = lab["executor_node"]["ros__parameters"]
        values["copley"]["port"] = port
        suite = start_suite(tmp_path, {"cache_dir": str(tmp_path / "cache"),
                                       "prefill_cache": False},
                            profile="lab", executor_params=values)
        suite.wait_ready("executor_node")
        assert "with plugin 'copley'" in suite.node_log("executor_node")
        result = subprocess.run(
            [str(TERRAIN_JUMP), "jump", "--height", str(HEIGHT_M), "--terrain",
             "poppy_seeds", "--json"],
            capture_output=True, text=True, env=bare_env(), timeout=WAIT_S)
        assert result.returncode == 0, result.stdout + result.stderr
        s = json.loads(result.stdout)
        assert s["success"] is True and s["missed_segments"] == 0, s
        assert s["segments_sent"] > 100 and s["hop_height_m"] is None, s
    finally:
        if suite is not None:
            stop_suite(suite)
        drive.terminate()
        drive.wait(timeout=30)
