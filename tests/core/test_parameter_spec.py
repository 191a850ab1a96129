"""The nodes' parameter tables as ROS-free data, and the launcher's check of overrides
against them (the node declares the same table through rclpy: tests/nodes/)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from terrain_jump.parameter_spec import ParameterSpec, ParameterSpecError
from terrain_jump.planning.request import (
    MAX_TIME_LIMIT_S,
    PlanRequest,
    RequestError,
    check_time_limit,
)
from terrain_jump.ros.parameters import NODE_PARAMETERS, PLANNER_PARAMETERS
from terrain_jump.suite import launcher

SPECS = {s.name: s for s in PLANNER_PARAMETERS}


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("default_nodes_per_phase", "11", "must be of type integer (as the node declares it), "
                                          "got '11' (string)"),
        ("default_nodes_per_phase", 31.0, "must be of type integer"),
        ("default_nodes_per_phase", True, "must be of type integer"),
        ("default_nodes_per_phase", 4, "must be in [5, 201], got 4"),
        ("default_time_limit_s", 2, "must be of type double"),
        ("default_time_limit_s", math.inf, "must be in [0.01, 60], got inf"),
        ("default_time_limit_s", math.nan, "must be in [0.01, 60], got nan"),
        ("max_time_limit_s", 100000.0, "must be in [0.01, 3600], got 100000.0"),
        ("prefill_cache", "true", "must be of type bool"),
        ("default_terrain", 5, "must be of type string"),
        ("cache_dir", None, "must be of type string"),
    ],
)
def test_a_value_the_node_would_refuse_is_refused_with_the_reason(
    name: str, value: object, reason: str
) -> None:
    assert reason in SPECS[name].check_value(value)


@pytest.mark.parametrize(
    ("name", "value"),
    [("default_nodes_per_phase", 11), ("default_time_limit_s", 0.5),
     ("max_time_limit_s", 120.0), ("prefill_cache", False), ("default_terrain", "rigid")],
)
def test_a_value_of_the_declared_type_in_range_passes(name: str, value: object) -> None:
    assert SPECS[name].check_value(value) == ""


def test_every_default_passes_its_own_check() -> None:
    for spec in PLANNER_PARAMETERS:
        assert spec.check_value(spec.default) == "", spec.name


def test_the_repository_params_file_matches_the_table() -> None:
    import yaml

    repo = Path(__file__).resolve().parents[2]
    data = yaml.safe_load((repo / "params/planner_node.yaml").read_text(encoding="utf-8"))
    values = data["planner_node"]["ros__parameters"]
    assert set(values) == set(SPECS)
    for key, value in values.items():
        assert SPECS[key].check_value(value) == "", key


def test_check_params_file_with_the_tables_refuses_a_wrong_type(tmp_path: Path) -> None:
    path = tmp_path / "o.yaml"
    path.write_text('planner_node:\n  ros__parameters:\n    default_nodes_per_phase: "11"\n',
                    encoding="utf-8")
    launcher.check_params_file(path, ["planner_node"])  # shape only: fine
    with pytest.raises(launcher.LaunchError,
                       match=r"planner_node\.ros__parameters\.default_nodes_per_phase: "
                             r"default_nodes_per_phase must be of type integer"):
        launcher.check_params_file(path, ["planner_node"], NODE_PARAMETERS)


def test_a_wildcard_section_is_checked_for_every_node_but_rclpys_own_keys_pass(
    tmp_path: Path,
) -> None:
    path = tmp_path / "o.yaml"
    path.write_text("/**:\n  ros__parameters: {use_sim_time: false, prefill_cache: 0}\n",
                    encoding="utf-8")
    with pytest.raises(launcher.LaunchError, match="prefill_cache must be of type bool"):
        launcher.check_params_file(path, ["planner_node"], NODE_PARAMETERS)
    path.write_text("/**:\n  ros__parameters: {use_sim_time: 1}\n", encoding="utf-8")
    with pytest.raises(launcher.LaunchError, match="use_sim_time: must be of type bool"):
        launcher.check_params_file(path, ["planner_node"], NODE_PARAMETERS)


def test_an_inconsistent_spec_is_refused() -> None:
    with pytest.raises(ParameterSpecError, match="outside its range"):
        ParameterSpec("n", 1, "[-] a count", int_range=(2, 5))


# --- the request's time limit bound (max_time_limit_s) ---------------------------------


def test_a_time_limit_above_the_bound_is_refused_naming_the_bound() -> None:
    check_time_limit(MAX_TIME_LIMIT_S, max_s=MAX_TIME_LIMIT_S)
    with pytest.raises(RequestError, match=r"time limit must be at most 60 s \(from here\), "
                                           r"got 100000.0") as err:
        check_time_limit(100000.0, max_s=60.0, max_hint=" (from here)")
    assert err.value.field == "time limit"


def test_resolve_bounds_the_time_limit_only_when_asked() -> None:
    request = PlanRequest(0.05, "rigid", time_limit_s=100000.0)
    assert request.resolve(known_terrains=["rigid"], default_terrain="rigid").time_limit_s == (
        100000.0)  # the CLI's service: unbounded, as before
    with pytest.raises(RequestError, match="time_limit must be at most 60 s"):
        request.resolve(known_terrains=["rigid"], default_terrain="rigid", max_time_limit_s=60.0)


def test_resolve_quotes_the_default_it_was_given() -> None:
    request = PlanRequest(0.05, "rigid", nodes_per_phase=1000)
    with pytest.raises(RequestError, match=r"\(0: default 11\), got 1000"):
        request.resolve(known_terrains=["rigid"], default_terrain="rigid",
                        default_nodes_per_phase=11)


# --- the executor's table: its own parameters and each plugin's under '<plugin>.' ------


def test_the_executor_table_holds_every_installed_plugins_parameters_prefixed() -> None:
    from terrain_jump.hardware.sim import SimRig
    from terrain_jump.ros.parameters import EXECUTOR_PARAMETERS, executor_parameters

    table = {s.name: s for s in NODE_PARAMETERS["executor_node"]}
    assert {s.name for s in EXECUTOR_PARAMETERS} <= set(table)
    for spec in SimRig.PARAMETERS:
        mine = table[f"sim.{spec.name}"]
        assert (mine.default, mine.int_range, mine.float_range) == (
            spec.default, spec.int_range, spec.float_range)
        assert mine.read_only  # read once, at configure
    from terrain_jump.hardware.loopback import LoopbackDrive

    assert {f"loopback.{s.name}" for s in LoopbackDrive.PARAMETERS} <= set(table)
    only = executor_parameters({"x": SimRig.PARAMETERS[:1]})
    assert [s.name for s in only][-1] == f"x.{SimRig.PARAMETERS[0].name}"


def test_the_repository_executor_params_file_matches_the_table() -> None:
    import yaml

    repo = Path(__file__).resolve().parents[2]
    path = repo / "params/executor_node.yaml"
    launcher.check_params_file(path, ["executor_node"], NODE_PARAMETERS)
    values = yaml.safe_load(path.read_text(encoding="utf-8"))["executor_node"]["ros__parameters"]
    assert values["plugin"] == "sim" and values["sim"]["servo_rate_hz"] == 3000


def test_the_repository_observer_params_file_holds_every_parameter_at_its_default() -> None:
    import yaml

    from terrain_jump.ros.parameters import OBSERVER_PARAMETERS

    repo = Path(__file__).resolve().parents[2]
    path = repo / "params/observer_node.yaml"
    launcher.check_params_file(path, ["observer_node"], NODE_PARAMETERS)
    values = yaml.safe_load(path.read_text(encoding="utf-8"))["observer_node"]["ros__parameters"]
    assert values == {spec.name: spec.default for spec in OBSERVER_PARAMETERS}
    assert (repo / "observer_node/params/observer_node.yaml").resolve() == path.resolve()


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("sim: {servo_rate_hz: 50}", r"sim\.servo_rate_hz must be in \[100, 20000\], got 50"),
        ("sim: {realtime: 1}", r"sim\.realtime must be of type bool"),
        ("sim: {sevro_rate_hz: 3000}", r"unknown parameter 'sim\.sevro_rate_hz'"),
        ("watchdog_timeout_s: 0", r"watchdog_timeout_s must be of type double"),
    ],
)
def test_a_plugins_nested_section_is_checked_as_the_node_reads_it(
    tmp_path: Path, body: str, expected: str
) -> None:
    path = tmp_path / "o.yaml"
    path.write_text(f"executor_node:\n  ros__parameters:\n    {body}\n", encoding="utf-8")
    with pytest.raises(launcher.LaunchError, match=expected):
        launcher.check_params_file(path, ["executor_node"], NODE_PARAMETERS)
    path.write_text("executor_node:\n  ros__parameters:\n    sim: {servo_rate_hz: 6000}\n",
                    encoding="utf-8")
    launcher.check_params_file(path, ["executor_node"], NODE_PARAMETERS)  # fine
