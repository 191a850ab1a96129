"""Property-based tests of the CLI contract: every offline subcommand's flags, and the
plan file's fields, driven with hostile values (NaN, inf, huge, negative, empty, wrong
types, non-UTF-8 bytes). Whatever comes in, the exit code is 0, 1 or 2, no traceback
or "internal error" reaches stderr, and a refusal (2) is one line on stderr.

Cheap by design: in process, few examples, and values that would reach the solver are
rare (most are refused at parse or validation level) or get a tiny time limit.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from terrain_jump.cli.main import main
from terrain_jump.commands import HermiteCommand
from terrain_jump.params import load_model_params
from terrain_jump.plan import Plan
from terrain_jump.planning.nlp import get_nlp
from terrain_jump.planning.solution_cache import SolutionCache

SETTINGS = settings(max_examples=50, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow, HealthCheck.filter_too_much])

# Non-UTF-8 bytes on a command line reach Python as lone surrogates (surrogateescape).
NOT_UTF8 = os.fsdecode(b"\xff\xfe")
HOSTILE_TEXT = st.one_of(
    st.sampled_from(["nan", "NaN", "inf", "-inf", "1e309", "-1e309", "1e9", "-1", "0", "-0",
                     "", " ", "abc", "0x10", "1_0", "1e-320", "9" * 400, "\x00", "é",
                     NOT_UTF8, "--", "=", ",", ":", "::", "1,,2", "0.03:0.1:0", "[1]",
                     "None", "True"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.text(max_size=12),
)


def run(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's refusals (and --help)
        code = exc.code if isinstance(exc.code, int) else 2
    out, err = capsys.readouterr()
    return code, out, err


def assert_contract(code: int, err: str) -> None:
    assert code in (0, 1, 2), (code, err)
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("terrain-jump"), err


def _is_accepted(parse: Any, text: str) -> bool:
    try:
        parse(text)
    except Exception:
        return False
    return True


def _is_dir(text: str) -> bool:
    try:
        return Path(text).is_dir()
    except OSError:  # too long for the system
        return False


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory) -> Path:
    """A cache whose rigid range is known for 5 nodes: `reach` answers without solving."""
    root = tmp_path_factory.mktemp("hostile-cache")
    params = load_model_params("rigid")
    SolutionCache(root, params, 5, structure=get_nlp(params, 5).structure).store_reachable(
        0.01, 0.1)
    return root


@pytest.fixture(autouse=True)
def _private_cache(cache_dir, monkeypatch) -> None:
    monkeypatch.setenv("TERRAIN_JUMP_CACHE", str(cache_dir))


# --- simulate -------------------------------------------------------------------------

SINE_KEYS = ("amplitude", "frequency", "cycles", "rate")


@SETTINGS
@given(key=st.sampled_from(SINE_KEYS), value=HOSTILE_TEXT)
def test_simulate_command_spec(capsys, key, value) -> None:
    parts = {"amplitude": "20mm", "frequency": "10", "cycles": "1", "rate": "2000"}
    parts[key] = value
    spec = "sine:" + ",".join(f"{k}={v}" for k, v in parts.items())
    assert_contract(*run(capsys, "simulate", "--command", spec, "--terrain", "rigid")[::2])


@SETTINGS
@given(flag=st.sampled_from(["--rtol", "--scale", "--terrain", "--plot", "--params-dir",
                             "PLAN", "--command"]), value=HOSTILE_TEXT)
def test_simulate_flags(capsys, flag, value) -> None:
    argv = ["simulate", "--command", "sine:amplitude=20mm,frequency=10", "--terrain", "rigid"]
    if flag == "PLAN":
        argv = ["simulate", value]
    elif flag == "--scale":
        argv += ["--scale", f"robot.spring_stiffness_n_per_m={value}"]
    elif flag == "--plot":
        assume(not value.lower().endswith((".png", ".pdf", ".svg")))  # no plots drawn
        argv += [flag, value]
    elif flag == "--command":
        argv = ["simulate", "--command", value, "--terrain", "rigid"]
    else:
        argv += [flag, value]
    assert_contract(*run(capsys, *argv)[::2])


# --- plan, sweep, reach, bench --------------------------------------------------------


@SETTINGS
@given(flag=st.sampled_from(["--height", "--nodes", "--time-limit", "--terrain", "--out",
                             "--plot", "--params-dir"]), value=HOSTILE_TEXT)
def test_plan_flags(capsys, flag, value) -> None:
    from terrain_jump.cli.args import height_m, int_in_range

    base = {"--terrain": "rigid", "--height": "5", "--nodes": "5", "--time-limit": "0.05"}
    if flag in base:
        base[flag] = value
    if flag == "--height" and _is_accepted(height_m, value):
        assume(math.isclose(float(value), 5.0))  # reachable heights would solve: keep rare
    if flag == "--nodes":
        assume(not _is_accepted(int_in_range(5, 201), value) or value.strip() in ("5", "6"))
    argv = ["plan", *[x for kv in base.items() for x in kv]]
    if flag in ("--out", "--plot", "--params-dir"):
        argv += [flag, value]
    assert_contract(*run(capsys, *argv)[::2])


@SETTINGS
@given(flag=st.sampled_from(["--heights", "--nodes", "--terrain", "--out-dir", "--plot"]),
       value=HOSTILE_TEXT)
def test_sweep_flags(capsys, flag, value) -> None:
    from terrain_jump.cli.args import int_in_range, parse_heights

    argv = ["sweep", "--terrain", "rigid", "--heights", "0.05", "--nodes", "5"]
    if flag == "--heights":
        assume(not _is_accepted(parse_heights, value))  # a valid list would be solved
        argv[4] = value
    elif flag == "--nodes":
        assume(not _is_accepted(int_in_range(5, 201), value))
        argv[6] = value
    elif flag == "--terrain":
        assume(value != "rigid" and value != "poppy_seeds")
        argv[2] = value
    else:  # an output that is bad: refused before any solve
        assume(value.strip() == "" or not value.lower().endswith((".png", ".pdf", ".svg"))
               or flag == "--out-dir")
        assume(not (flag == "--out-dir" and _is_dir(value) and value.strip()))
        argv += [flag, value]
    code, _, err = run(capsys, *argv)
    assert_contract(code, err)
    assert code == 2, err


@SETTINGS
@given(flag=st.sampled_from(["--nodes", "--terrain", "--params-dir"]), value=HOSTILE_TEXT)
def test_reach_flags(capsys, flag, value) -> None:
    from terrain_jump.cli.args import int_in_range

    argv = ["reach", "--terrain", "rigid", "--nodes", "5"]
    if flag == "--nodes":
        assume(not _is_accepted(int_in_range(5, 201), value) or value.strip() == "5")
        argv[4] = value
    elif flag == "--terrain":
        assume(value != "poppy_seeds")  # its range is not cached: it would be searched
        argv[2] = value
    else:
        argv += [flag, value]
    assert_contract(*run(capsys, *argv)[::2])


@SETTINGS
@given(flag=st.sampled_from(["--repeats", "--nodes", "--terrain", "--params-dir"]),
       value=HOSTILE_TEXT)
def test_bench_flags(capsys, flag, value) -> None:
    from terrain_jump.cli.args import int_in_range

    if flag == "--repeats":
        assume(not _is_accepted(int_in_range(1, 1000), value))
    if flag == "--nodes":
        assume(not _is_accepted(int_in_range(5, 201), value))
    if flag == "--terrain":
        assume(value not in ("rigid", "poppy_seeds"))
    if flag == "--params-dir":
        assume(not _is_dir(os.path.join(value, "terrains")))  # a real one would benchmark
    code, _, err = run(capsys, "bench", "plan", flag, value)
    assert_contract(code, err)
    assert code == 2, err


# --- the plan file ----------------------------------------------------------------------


def _plan_dict() -> dict[str, Any]:
    command = HermiteCommand.sine(amplitude_m=0.02, frequency_hz=10.0, cycles=1.0)
    n = len(command.time_s)
    return Plan(
        id="hostile", terrain="rigid", target_apex_height_m=0.04,
        predicted_apex_height_m=0.04, time=list(command.time_s), z_d=list(command.position_m),
        zdot_d=list(command.velocity_m_per_s), phase_names=["stance", "flight"],
        phase_start_index=[0, n // 2], liftoff_time_s=0.04, apex_time_s=0.1,
    ).to_dict()


HOSTILE_JSON = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, -1, 0, "", "x" * 300,
                     [], {}, None, True, False, [None], [math.nan], ["a", "b"], [[1.0]],
                     {"a": 1}, 2**64, [1e308] * 3]),
    st.floats(), st.integers(), st.text(max_size=8),
    st.lists(st.floats(), max_size=5),
)
PLAN_FIELDS = sorted(_plan_dict())


@SETTINGS
@given(field=st.sampled_from(PLAN_FIELDS), value=HOSTILE_JSON, drop=st.booleans())
def test_plan_file_fields(capsys, tmp_path_factory, field, value, drop) -> None:
    data = _plan_dict()
    if drop:
        data.pop(field)
    else:
        data[field] = value
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    path.write_text(json.dumps(data))
    assert_contract(*run(capsys, "simulate", str(path), "--json")[::2])


@SETTINGS
@given(prefix=st.binary(max_size=40), tail=st.binary(min_size=1, max_size=40))
def test_plan_file_bytes(capsys, tmp_path_factory, prefix, tail) -> None:
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    path.write_bytes(prefix + b"\xff" + tail)  # never UTF-8
    code, _, err = run(capsys, "simulate", str(path))
    assert_contract(code, err)
    assert code == 2 and "not a UTF-8 text file" in err
