"""The node scaffolding of terrain_jump.ros.node, on a tiny node built with it,
and the pure helpers of terrain_jump.ros.clients.

The tiny node runs in this process on an isolated rclpy Context (the
``ros_context`` fixture); ``run_node`` owns the default context for the length
of one call, as a node's ``main()`` does.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.srv")

from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.exceptions import ParameterException  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from terrain_jump.errors import TerrainJumpError  # noqa: E402
from terrain_jump.plan import Plan  # noqa: E402
from terrain_jump.planning.request import DEFAULT_TIME_LIMIT_S  # noqa: E402
from terrain_jump.ros import clients, conversions  # noqa: E402
from terrain_jump.ros.node import (  # noqa: E402
    SINGLE_THREADED,
    ParameterSpec,
    ParameterSpecError,
    StartupError,
    SuiteNode,
    run_node,
)

pytestmark = pytest.mark.ros

NAME = "tiny_node"
SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("label", "hopper", "Name of the rig in log lines."),
    ParameterSpec("count", 3, "[-] Jumps per run.", int_range=(1, 10)),
    ParameterSpec("rate_hz", 50.0, "[Hz] Loop rate.", float_range=(1.0, 100.0)),
    ParameterSpec("dry_run", False, "true: log instead of moving.", read_only=True),
)


class TinyNode(SuiteNode):
    """The smallest node on the scaffolding: its table and a stop() that counts."""

    PARAMETERS = SPECS

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NAME, **kwargs)
        self.stops = 0

    def stop(self) -> None:
        self.stops += 1


def params_file(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(f"{NAME}:\n  ros__parameters:\n    {body}\n", encoding="utf-8")
    return path


def ros_args(path: Path) -> list[str]:
    return ["--ros-args", "--params-file", str(path)]


# --- the parameter table --------------------------------------------------------


def test_every_parameter_is_declared_with_its_description_type_and_range(
    ros_context: Any,
) -> None:
    node = TinyNode(context=ros_context, argv=[])
    try:
        expected_types = {
            "label": ParameterType.PARAMETER_STRING,
            "count": ParameterType.PARAMETER_INTEGER,
            "rate_hz": ParameterType.PARAMETER_DOUBLE,
            "dry_run": ParameterType.PARAMETER_BOOL,
        }
        for spec in SPECS:
            assert node.has_parameter(spec.name)
            assert node.get_parameter(spec.name).value == spec.default
            d = node.describe_parameter(spec.name)
            assert d.description == spec.description
            assert d.type == expected_types[spec.name]
            assert d.read_only == (spec.name == "dry_run")
        count = node.describe_parameter("count")
        assert [(r.from_value, r.to_value) for r in count.integer_range] == [(1, 10)]
        assert not count.floating_point_range
        rate = node.describe_parameter("rate_hz")
        assert [(r.from_value, r.to_value) for r in rate.floating_point_range] == [(1.0, 100.0)]
        assert not rate.integer_range
    finally:
        node.destroy_node()


def test_a_params_file_sets_values_within_range(ros_context: Any, tmp_path: Path) -> None:
    path = params_file(tmp_path, "count: 7\n    rate_hz: 20.0")
    node = TinyNode(context=ros_context, argv=[], cli_args=ros_args(path))
    try:
        assert node.get_parameter("count").value == 7
        assert node.get_parameter("rate_hz").value == 20.0
        assert node.get_parameter("label").value == "hopper"  # not in the file: default
    finally:
        node.destroy_node()


@pytest.mark.parametrize("override", [("count", 11), ("count", 0), ("rate_hz", 100.5)])
def test_an_out_of_range_override_is_refused(ros_context: Any, override: tuple) -> None:
    name, value = override
    with pytest.raises(ParameterException, match=name):
        TinyNode(context=ros_context, argv=[], parameter_overrides=[Parameter(name, value=value)])


def test_an_out_of_range_or_read_only_set_is_refused_at_run_time(ros_context: Any) -> None:
    node = TinyNode(context=ros_context, argv=[])
    try:
        too_many, ok = node.set_parameters(
            [Parameter("count", value=1000), Parameter("rate_hz", value=99.0)]
        )
        assert not too_many.successful and ok.successful
        assert node.get_parameter("count").value == 3
        (read_only,) = node.set_parameters([Parameter("dry_run", value=True)])
        assert not read_only.successful
        assert node.get_parameter("dry_run").value is False
    finally:
        node.destroy_node()


def test_an_unknown_key_of_the_params_file_is_refused_naming_key_and_file(
    ros_context: Any, tmp_path: Path
) -> None:
    path = params_file(tmp_path, "cuont: 5\n    count: 4")
    args = ros_args(path)
    with pytest.raises(StartupError) as info:
        TinyNode(context=ros_context, argv=[], cli_args=args)
    text = str(info.value)
    assert f"unknown parameter(s) cuont in {path} for node '{NAME}'" in text
    assert "it knows: label, count, rate_hz, dry_run" in text
    assert isinstance(info.value, TerrainJumpError)


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"default": 11, "int_range": (1, 10)}, "outside its range"),
        ({"default": 3.0, "int_range": (1, 10)}, "needs a default of type int"),
        ({"default": True, "int_range": (0, 1)}, "needs a default of type int"),
        ({"default": 2, "float_range": (0.0, 5.0)}, "needs a default of type float"),
        ({"default": 2.0, "float_range": (5.0, 1.0)}, "empty range"),
        ({"default": [1, 2]}, "expected bool, int, float or str"),
        ({"default": 1, "int_range": (0, 2), "float_range": (0.0, 2.0)}, "not both"),
    ],
)
def test_an_inconsistent_spec_is_refused_when_the_table_is_built(
    kwargs: dict[str, Any], expected: str
) -> None:
    with pytest.raises(ParameterSpecError, match=expected):
        ParameterSpec("p", description="a parameter", **kwargs)


def test_a_name_twice_in_the_table_is_a_spec_error_not_a_parameter_error(
    ros_context: Any,
) -> None:
    class Twice(SuiteNode):
        PARAMETERS = (*SPECS, ParameterSpec("count", 2, "[-] again."))

    with pytest.raises(ParameterSpecError, match="'count' appears twice"):
        Twice("twice_node", context=ros_context, argv=[])


def test_log_info_falls_back_to_the_console_once_the_context_is_down(
    ros_context: Any, capfd: pytest.CaptureFixture[str]
) -> None:
    import rclpy

    node = TinyNode(context=ros_context, argv=[])
    try:
        rclpy.shutdown(context=ros_context)
        node.log_info("after the end")
    finally:
        node.destroy_node()
    err = capfd.readouterr().err
    assert "[INFO] [" in err and f"[{NAME}]: after the end" in err


# --- run_node -----------------------------------------------------------------------


def test_run_node_returns_1_and_logs_the_reason_of_a_startup_error(
    capfd: pytest.CaptureFixture[str],
) -> None:
    def factory(argv: list[str]) -> TinyNode:
        raise StartupError("no amplifier answers on /dev/ttyUSB9")

    code = run_node(factory, NAME, [NAME])
    err = capfd.readouterr().err
    assert code == 1
    assert "cannot start: no amplifier answers on /dev/ttyUSB9" in err
    assert "stopped" not in err  # only a clean run says it stopped


def built_or_stopped(built: list[TinyNode]) -> Any:
    """A factory of TinyNode that, should the node get built after all (a
    regression), shuts its context down at once, so run_node returns 0 instead
    of spinning until the test times out."""
    import rclpy

    def factory(argv: list[str]) -> TinyNode:
        node = TinyNode(argv=argv)  # on the default context, which run_node initialised
        built.append(node)
        rclpy.shutdown(context=node.context)
        return node

    return factory


def test_run_node_returns_1_for_an_unknown_key_naming_key_and_file(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    path = params_file(tmp_path, "cuont: 5")
    built: list[TinyNode] = []
    code = run_node(built_or_stopped(built), NAME, [NAME, *ros_args(path)])
    err = capfd.readouterr().err
    assert code == 1 and not built
    assert f"cannot start: unknown parameter(s) cuont in {path}" in err


def test_run_node_returns_1_for_a_value_rclpy_refuses_naming_the_file(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    path = params_file(tmp_path, "count: 1000")
    built: list[TinyNode] = []
    code = run_node(built_or_stopped(built), NAME, [NAME, *ros_args(path)])
    err = capfd.readouterr().err
    assert code == 1 and not built
    assert "cannot start: bad parameter:" in err and "count" in err
    assert f"(parameter files: {path})" in err


def test_run_node_stops_cleanly_on_an_external_shutdown(
    capfd: pytest.CaptureFixture[str],
) -> None:
    import rclpy

    built: list[TinyNode] = []
    fired = threading.Event()

    def factory(argv: list[str]) -> TinyNode:
        node = TinyNode(argv=argv)

        def shut_down() -> None:  # what SIGINT's handler does: the context goes first
            if not fired.is_set():
                fired.set()
                rclpy.shutdown(context=node.context)

        node.create_timer(0.01, shut_down)
        built.append(node)
        return node

    code = run_node(factory, NAME, [NAME])
    err = capfd.readouterr().err
    assert code == 0 and fired.is_set()
    assert built[0].stops == 1  # the stop() hook ran once, before destruction
    assert f"[{NAME}]: stopped" in err
    assert not rclpy.ok()  # the default context is down again for the next test


@pytest.mark.parametrize(("num_threads", "in_spinning_thread"),
                         [(SINGLE_THREADED, True), (4, False)])
def test_run_node_spins_single_threaded_only_when_asked(
    num_threads: int, in_spinning_thread: bool, capfd: pytest.CaptureFixture[str]
) -> None:
    """SINGLE_THREADED runs every callback in the thread that called run_node (a
    SingleThreadedExecutor); more threads hand them to a MultiThreadedExecutor's pool."""
    import rclpy

    callback_threads: list[threading.Thread] = []

    def factory(argv: list[str]) -> TinyNode:
        node = TinyNode(argv=argv)

        def record_and_stop() -> None:
            if not callback_threads:
                callback_threads.append(threading.current_thread())
                rclpy.shutdown(context=node.context)

        node.create_timer(0.01, record_and_stop)
        return node

    code = run_node(factory, NAME, [NAME], num_threads=num_threads)
    capfd.readouterr()
    assert code == 0 and len(callback_threads) == 1
    assert (callback_threads[0] is threading.current_thread()) is in_spinning_thread


def test_run_node_refuses_a_thread_count_below_1_before_touching_rclpy() -> None:
    import rclpy

    with pytest.raises(ValueError, match="num_threads must be >= 1, got 0"):
        run_node(lambda argv: TinyNode(argv=argv), NAME, [NAME], num_threads=0)
    assert not rclpy.ok()  # nothing was initialised


# --- clients.py helpers ----------------------------------------------------------


def test_answer_timeout_adds_the_solves_of_a_request_to_the_service_timeout() -> None:
    n = clients.SOLVES_PER_REQUEST
    assert n >= 1
    assert clients.answer_timeout_s(10.0, 3.0) == pytest.approx(10.0 + n * 3.0)
    # 0 (and anything not positive) means the node's default time limit.
    for limit in (0.0, -1.0):
        assert clients.answer_timeout_s(10.0, limit) == pytest.approx(
            10.0 + n * DEFAULT_TIME_LIMIT_S
        )
    assert clients.answer_timeout_s(0.0, 0.5) == pytest.approx(n * 0.5)


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({"ROS_DOMAIN_ID": "42"}, 42),
        ({"ROS_DOMAIN_ID": " 7 \n"}, 7),
        ({"ROS_DOMAIN_ID": ""}, 0),
        ({"ROS_DOMAIN_ID": "   "}, 0),
        ({"ROS_DOMAIN_ID": "seven"}, 0),
        ({}, 0),
    ],
)
def test_domain_id_reads_ros_domain_id_as_ros_does(env: dict[str, str], expected: int) -> None:
    assert clients.domain_id(env) == expected


def test_no_service_message_names_the_service_and_the_domain() -> None:
    text = clients.no_service_message(17)
    assert "/plan_jump" in text and "ROS_DOMAIN_ID=17" in text


def small_plan() -> Plan:
    n = 4
    return Plan(
        id="rigid-0.050-5-test", terrain="rigid", target_apex_height_m=0.05,
        predicted_apex_height_m=0.0502, time=[0.0, 0.01, 0.02, 0.03],
        z_d=[0.0, 0.001, 0.002, 0.003], zdot_d=[0.1] * n, phase_names=["stance", "flight"],
        phase_start_index=[0, 2], liftoff_time_s=0.02, apex_time_s=0.03, iterations=12,
        stamp_unix_s=1_700_000_000.5,
    )


def test_a_call_result_gives_the_plan_through_the_nodes_conversion() -> None:
    plan = small_plan()
    ok = clients.CallResult(conversions.plan_response(True, "planned", plan), 0.004)
    assert ok.success and ok.message == "planned"
    back = ok.plan()
    assert back is not None
    assert back.id == plan.id and back.z_d == plan.z_d and back.iterations == 12
    assert math.isclose(back.stamp_unix_s, plan.stamp_unix_s, abs_tol=1e-6)
    refused = clients.CallResult(conversions.plan_response(False, "busy: ...", None), 0.001)
    assert not refused.success and refused.plan() is None
