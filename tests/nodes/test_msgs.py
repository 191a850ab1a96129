"""terrain_msgs as built in ros2_ws: every type imports, round-trips through
CDR serialization with its fields preserved, and the installed share/ holds
the interface files (rosbag2 reads the .msg text from there). Also: a bare
venv interpreter finds the workspace by itself (terrain_jump.suite.workspace).
"""

from __future__ import annotations

import array
import importlib
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from suite_support import bare_env  # noqa: E402
from terrain_jump.suite import workspace

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "terrain_msgs"
KINDS = {"msg": ".msg", "srv": ".srv", "action": ".action"}

rclpy_serialization = pytest.importorskip("rclpy.serialization")
serialize_message = rclpy_serialization.serialize_message
deserialize_message = rclpy_serialization.deserialize_message


def interface_files() -> list[tuple[str, str]]:
    """(kind, name) of every interface definition in the source package."""
    return sorted(
        (kind, f.stem) for kind, ext in KINDS.items() for f in (SRC / kind).glob(f"*{ext}")
    )


def load(kind: str, name: str) -> Any:
    return getattr(importlib.import_module(f"terrain_msgs.{kind}"), name)


def concrete_types(kind: str, name: str) -> list[Any]:
    """The message classes a definition generates (a service: request and response...)."""
    t = load(kind, name)
    if kind == "msg":
        return [t]
    if kind == "srv":
        return [t.Request, t.Response]
    return [t.Goal, t.Result, t.Feedback]


# --- filling every field with a non-default value ---------------------------


def _scalar(type_name: str, seed: int) -> Any:
    if type_name in ("float", "double"):
        return 0.25 + seed * 1.5
    if type_name == "boolean":
        return True
    if type_name.startswith("uint") or type_name in ("octet", "byte"):
        return 3 + seed
    if type_name.startswith("int"):
        return -3 - seed
    if type_name in ("string", "wstring"):
        return f"text-{seed}-äµ"  # non-ASCII survives too
    raise KeyError(type_name)


def filled(msg_type: Any, seed: int = 1) -> Any:
    """An instance with every field set to something other than its default."""
    msg = msg_type()
    for i, (field, type_name) in enumerate(msg_type.get_fields_and_field_types().items()):
        s = seed + i
        if type_name.startswith("sequence<"):
            inner = type_name[len("sequence<") : -1].split(",")[0]
            if "/" in inner:
                value: Any = [filled(_resolve(inner), s), filled(_resolve(inner), s + 1)]
            else:
                value = [_scalar(inner, s), _scalar(inner, s + 1), _scalar(inner, s + 2)]
        elif "/" in type_name:
            value = filled(_resolve(type_name), s)
        else:
            value = _scalar(type_name, s)
        setattr(msg, field, value)
    return msg


def _resolve(type_name: str) -> Any:
    """'builtin_interfaces/Time' -> the class (msg types only)."""
    pkg, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def round_trip(msg: Any) -> Any:
    data = serialize_message(msg)
    assert isinstance(data, bytes) and len(data) > 0
    return deserialize_message(data, type(msg))


# --- tests --------------------------------------------------------------------


def test_the_source_package_defines_the_interfaces_of_the_design() -> None:
    names = set(interface_files())
    for expected in [
        ("msg", "JumpPlan"),
        ("msg", "ApexObservation"),
        ("msg", "ActuatorStateBatch"),
        ("msg", "RodTrackBatch"),
        ("srv", "PlanJump"),
        ("action", "ExecuteJump"),
    ]:
        assert expected in names


@pytest.mark.parametrize(("kind", "name"), interface_files())
def test_every_type_imports_and_round_trips_with_every_field(kind: str, name: str) -> None:
    for msg_type in concrete_types(kind, name):
        msg = filled(msg_type)
        back = round_trip(msg)
        assert back == msg, f"{msg_type.__name__} changed in a serialization round trip"
        for field in msg_type.get_fields_and_field_types():
            assert getattr(back, field) == getattr(msg, field), field
        # and the default instance round-trips too
        assert round_trip(msg_type()) == msg_type()


@pytest.mark.parametrize(("kind", "name"), interface_files())
def test_the_installed_share_holds_the_interface_files(kind: str, name: str) -> None:
    ws = workspace.find_workspace()
    share = ws.prefix("terrain_msgs") / "share" / "terrain_msgs"
    installed = share / kind / f"{name}{KINDS[kind]}"
    assert installed.is_file(), f"{installed} is missing (rosbag2 reads it)"
    assert installed.read_text() == (SRC / kind / f"{name}{KINDS[kind]}").read_text(), (
        f"{installed} differs from the source: rebuild the workspace (make setup)"
    )
    assert (share / kind / f"{name}.idl").is_file()


def test_the_package_is_in_the_ament_index_with_its_dependencies() -> None:
    ws = workspace.find_workspace()
    prefix = ws.prefix("terrain_msgs")
    index = prefix / "share" / "ament_index" / "resource_index"
    assert (index / "packages" / "terrain_msgs").is_file()
    interfaces = (index / "rosidl_interfaces" / "terrain_msgs").read_text().split()
    assert "msg/JumpPlan.msg" in interfaces and "action/ExecuteJump.action" in interfaces
    manifest = (prefix / "share" / "terrain_msgs" / "package.xml").read_text()
    assert 'format="3"' in manifest
    for dep in ("builtin_interfaces", "action_msgs", "rosidl_default_runtime"):
        assert dep in manifest


def test_jump_plan_round_trip_preserves_samples_and_statistics() -> None:
    from builtin_interfaces.msg import Time
    from terrain_msgs.msg import JumpPlan

    n = 62
    plan = JumpPlan(
        id="poppy_seeds-0.060-31-20261212T080000",
        stamp=Time(sec=1_765_526_400, nanosec=123_456_789),
        terrain="poppy_seeds",
        target_apex_height=0.06,
        predicted_apex_height=0.0599,
        time=[0.002 * k for k in range(n)],
        z_d=[0.01 * math.sin(k / 5) for k in range(n)],
        zdot_d=[0.05 * math.cos(k / 5) for k in range(n)],
        phase_names=["hold", "penetration", "flight"],
        phase_start_index=[0, 20, 41],
        liftoff_time=0.08,
        apex_time=0.122,
        solver_status="Solve_Succeeded",
        iterations=57,
        solve_time=0.8,
        constraint_violation=1e-9,
        objective=0.0123,
        parameters_yaml="robot:\n  m_m: 1.0\n",
    )
    back = round_trip(plan)
    assert back == plan
    assert isinstance(back.time, array.array) and back.time.typecode == "d"
    assert list(back.time) == list(plan.time)
    assert back.phase_names == ["hold", "penetration", "flight"]
    assert list(back.phase_start_index) == [0, 20, 41]
    assert back.stamp.sec == 1_765_526_400 and back.stamp.nanosec == 123_456_789
    assert back.parameters_yaml.endswith("m_m: 1.0\n")


def test_plan_jump_request_defaults_mean_use_the_default() -> None:
    from terrain_msgs.srv import PlanJump

    req = PlanJump.Request(target_apex_height=0.06, terrain="poppy_seeds")
    back = round_trip(req)
    assert back.target_apex_height == 0.06 and back.terrain == "poppy_seeds"
    assert back.nodes_per_phase == 0 and back.time_limit == 0.0 and back.cold_start is False
    resp = PlanJump.Response(success=False, message="highest reachable apex is 0.071 m")
    back_resp = round_trip(resp)
    assert back_resp.message == resp.message and len(back_resp.plan.z_d) == 0


def test_execute_jump_goal_result_feedback_round_trip() -> None:
    from terrain_msgs.action import ExecuteJump
    from terrain_msgs.msg import JumpPlan

    goal = ExecuteJump.Goal(plan=JumpPlan(id="p1", z_d=[0.0, 0.001]), plan_id="", dry_run=True)
    assert round_trip(goal) == goal and list(round_trip(goal).plan.z_d) == [0.0, 0.001]
    result = ExecuteJump.Result(
        success=True, message="ok", samples_sent=62, late_samples=1, max_lateness=0.0004,
        duration=0.13,
    )
    assert round_trip(result) == result
    feedback = ExecuteJump.Feedback(progress=0.5, elapsed=0.06, samples_sent=31)
    assert round_trip(feedback) == feedback


def test_batches_and_apex_observation_round_trip() -> None:
    from terrain_msgs.msg import ActuatorStateBatch, ApexObservation, RodTrackBatch

    batch = ActuatorStateBatch(
        plan_id="p1", time=[0.0, 0.0002], z_d=[0.0, 1e-5], actuator_position=[0.0, 9e-6],
        actuator_velocity=[0.0, 0.05], motor_current=[0.1, 0.2],
    )
    assert round_trip(batch) == batch
    track = RodTrackBatch(plan_id="p1", time=[0.0, 0.001], rod_height=[0.0, 0.0005])
    assert round_trip(track) == track
    apex = ApexObservation(
        plan_id="p1", apex_height=0.0598, apex_time=0.121, target_apex_height=0.06,
        fit_rms_residual=2e-5, samples_used=25,
    )
    assert round_trip(apex) == apex


@settings(max_examples=50, deadline=None)
@given(
    samples=st.lists(
        st.floats(allow_nan=False, allow_infinity=True, width=64), min_size=0, max_size=300
    ),
    # ROS strings are C strings: no NUL (and no lone surrogates, which UTF-8 cannot hold)
    text=st.text(
        st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=60
    ),
)
def test_float_arrays_and_strings_survive_any_values(samples: list[float], text: str) -> None:
    from terrain_msgs.msg import RodTrackBatch

    msg = RodTrackBatch(plan_id=text, time=samples, rod_height=samples[::-1])
    back = round_trip(msg)
    assert list(back.time) == samples and list(back.rod_height) == samples[::-1]
    assert back.plan_id == text


def test_a_value_out_of_range_is_refused_when_fields_are_checked() -> None:
    # Jazzy checks field values only with check_fields=True (or ROS_PYTHON_CHECK_FIELDS=1).
    from terrain_msgs.msg import ApexObservation

    with pytest.raises(AssertionError):
        ApexObservation(check_fields=True, samples_used=-1)
    with pytest.raises(AssertionError):
        ApexObservation(check_fields=True, apex_height="high")
    assert ApexObservation(check_fields=True, samples_used=3).samples_used == 3


# --- the workspace found with nothing sourced ---------------------------------


def venv_python() -> str:
    exe = REPO / ".venv" / "bin" / "python"
    return str(exe) if exe.exists() else sys.executable


def test_a_bare_venv_interpreter_finds_the_workspace_by_itself() -> None:
    code = (
        "from terrain_jump.suite.workspace import ensure_ros_environment\n"
        "ensure_ros_environment()\n"
        "import os, rclpy, terrain_msgs.msg\n"
        "from rclpy.serialization import serialize_message\n"
        "print('OK', len(serialize_message(terrain_msgs.msg.JumpPlan(id='x'))),"
        " os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'])\n"
    )
    out = subprocess.run(
        [venv_python(), "-c", code], env=bare_env(), capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "OK" and out.stdout.split()[2] == "LOCALHOST", out.stdout


def test_the_environment_for_child_processes_runs_a_node_executable() -> None:
    ws = workspace.find_workspace()
    env = workspace.ros_environment(base=bare_env(), ws=ws)
    assert env["AMENT_PREFIX_PATH"].split(os.pathsep)[-1] == str(ws.ros_prefix)
    assert str(ws.prefix("terrain_msgs")) in env["AMENT_PREFIX_PATH"].split(os.pathsep)
    assert workspace.environment_ready(env, ws=ws)
    assert not workspace.environment_ready(bare_env(), ws=ws)
    out = subprocess.run(
        [venv_python(), "-c", "import terrain_msgs.action; print('imported')"],
        env=env, capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 0 and "imported" in out.stdout, out.stderr
    # python -m terrain_jump.suite.workspace CMD runs CMD in that environment
    out = subprocess.run(
        [venv_python(), "-m", "terrain_jump.suite.workspace", "--", "python", "-c",
         "import terrain_msgs.srv; print('ran')"],
        env=bare_env(), capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 0 and "ran" in out.stdout, out.stderr


def test_the_cli_runs_with_nothing_sourced() -> None:
    exe = REPO / ".venv" / "bin" / "terrain-jump"
    if not exe.exists():
        pytest.skip("no .venv/bin/terrain-jump (run make setup)")
    out = subprocess.run(
        [str(exe), "--help"], env=bare_env(), capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert "usage: terrain-jump" in out.stdout


def test_an_unbuilt_workspace_says_to_run_make_setup(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(workspace.ENV_WS, str(tmp_path))
    with pytest.raises(workspace.WorkspaceNotBuiltError, match="make setup"):
        workspace.find_workspace()
    with pytest.raises(workspace.WorkspaceNotBuiltError, match="make setup"):
        workspace.ros_environment()
    with pytest.raises(workspace.WorkspaceNotBuiltError, match="make setup"):
        workspace.node_executable("planner_node", "planner_node")


# --- the wheel fixes that make terrain_msgs buildable --------------------------


def fake_wheel_prefix(tmp_path: Path) -> Path:
    """A copy of the venv's ROS share/ metadata, as the wheels ship it (unfixed)."""
    ws = workspace.find_workspace()
    src, dst = ws.ros_prefix / "share", tmp_path / "prefix" / "share"
    import sysconfig

    import numpy

    ours = f"{sysconfig.get_paths()['include']};{numpy.get_include()}"
    theirs = (
        "/opt/python/cp311-cp311/include/python3.11;"
        "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"
    )
    for pattern in ("*/package.xml", "*/cmake/*Export.cmake"):
        for f in src.glob(pattern):
            out = dst / f.relative_to(src)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(f.read_text().replace(ours, theirs))
    index = dst / "ament_index" / "resource_index" / "parent_prefix_path"
    index.mkdir(parents=True)
    (index / "rclpy").write_text("/opt/python/cp311-cp311")
    return dst.parent


def run_fix(prefix: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(REPO / "tools" / "fix_ros_wheels.py"), "--prefix", str(prefix)],
        capture_output=True, text=True, timeout=60,
    )


def test_the_wheel_fix_is_idempotent_and_fails_loudly(tmp_path: Path) -> None:
    prefix = fake_wheel_prefix(tmp_path)
    export = prefix / "share/std_msgs/cmake/export_std_msgs__rosidl_generator_pyExport.cmake"
    assert "/opt/python/cp311-cp311/include/python3.11" in export.read_text()
    first = run_fix(prefix)
    assert first.returncode == 0, first.stderr
    assert "rewrote 0 Export.cmake" not in first.stdout, first.stdout
    assert "/opt/python" not in export.read_text()
    assert (prefix / "share/ament_index/resource_index/parent_prefix_path/rclpy").read_text() == (
        str(prefix.resolve())
    )
    second = run_fix(prefix)
    assert second.returncode == 0 and "rewrote 0 Export.cmake" in second.stdout, second.stdout
    # a wheel built elsewhere: neither its known paths nor ours
    export.write_text(export.read_text().replace("numpy/_core/include", "numpy/core/include"))
    bad = run_fix(prefix)
    assert bad.returncode == 1 and "std_msgs" in bad.stderr and "neither" in bad.stderr
    export.write_text(export.read_text().replace("numpy/core/include", "numpy/_core/include"))
    assert run_fix(prefix).returncode == 0
    needed = "builtin_interfaces/cmake/export_builtin_interfaces__rosidl_generator_pyExport.cmake"
    (prefix / "share" / needed).unlink()
    missing = run_fix(prefix)
    assert missing.returncode == 1 and "expected file missing" in missing.stderr, missing.stderr


def test_the_wheel_fix_names_a_missing_ament_cmake_sub_package(tmp_path: Path) -> None:
    prefix = fake_wheel_prefix(tmp_path)
    (prefix / "share/ament_cmake_export_targets/package.xml").unlink()
    out = run_fix(prefix)
    assert out.returncode == 1
    assert "ros-jazzy-ament-cmake-export-targets" in out.stderr, out.stderr
