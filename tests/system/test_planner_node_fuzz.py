"""Property-based test of the RUNNING planner node: random requests over DDS.

The sim suite is started with `.venv/bin/terrain-jump launch` (nothing
sourced, a separate process, a tmp cache, no prefill) and hypothesis throws
PlanJump requests at /plan_jump from this process over localhost DDS on this
run's ROS_DOMAIN_ID: heights that are NaN, infinite, negative, zero, huge,
tiny or normal; known, unknown, empty, padded and unicode terrain names;
node counts of 0, in range, out of range and uint32 max; cold or warm; time
limits of 0, tiny, NaN, negative, infinite and large.

Properties: every request is answered within a bound; ``success: false``
always comes with a message (and an empty plan), and a request that is
invalid never succeeds and says which field is wrong; a success carries an
executable plan (times strictly increasing) for the terrain asked, close to
its target. At the end the node process is still alive and serves a normal
request.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.srv")
hypothesis = pytest.importorskip("hypothesis")

from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from suite_support import Suite, start_suite, stop_suite  # noqa: E402
from terrain_jump.planning.request import MAX_NODES, MAX_TARGET_M, MIN_NODES  # noqa: E402
from terrain_jump.ros.clients import PlanJumpClient  # noqa: E402

KNOWN_TERRAINS = ("poppy_seeds", "rigid")
DEFAULT_TERRAIN = "poppy_seeds"  # params/planner_node.yaml
UINT32_MAX = 2**32 - 1
# A request must be answered within this. The worst cases seen: a first
# request with a node count not built yet (201 nodes: about 6 s of NLP
# construction, which the IPOPT time limit does not cover) and an unreachable
# target with a large time limit (IPOPT runs to Infeasible_Problem_Detected,
# about 5 s, then once more from zeros).
RESPONSE_BOUND_S = 60.0

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Suite]:
    tmp = tmp_path_factory.mktemp("fuzz_suite")
    s = start_suite(tmp, {"cache_dir": str(tmp / "cache"), "prefill_cache": False})
    yield s
    stop_suite(s)  # SIGINT: the launcher stops the node cleanly


@pytest.fixture(scope="module")
def client(suite: Suite) -> Iterator[PlanJumpClient]:
    c = PlanJumpClient(node_name="planner_fuzz_client")
    c.wait_for_service(20.0)
    yield c
    c.close()


# --- strategies -------------------------------------------------------------------
# A request is either plausible in every field, plausible but for one field
# drawn from the odd values, or odd in every field: so that about a third of
# the examples reach the solver and every kind of bad field shows up.

NAN, INF = math.nan, math.inf
good_heights = st.floats(min_value=0.03, max_value=0.1)
odd_heights = st.one_of(
    st.sampled_from([NAN, INF, -INF, 0.0, -0.0, -0.01, -1e308, 1e308, 10.0, 1.0,
                     5e-324, 1e-300, 1e-6, 0.2]),
    st.floats(allow_nan=True, allow_infinity=True),
)
good_terrains = st.sampled_from(["", "rigid", "poppy_seeds", " rigid ", "poppy_seeds\n"])
odd_terrains = st.one_of(
    st.sampled_from(["RIGID", "moon_dust", "../robot", "terrains/rigid", "rigid.yaml",
                     "ポピー", "💥", "\t", "rigid\u200b"]),
    # any text ROS strings can carry (UTF-8, so no lone surrogates; no NUL)
    st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
            max_size=40),
)
# In-range counts are few on purpose: each new count builds its NLP (seconds).
good_nodes = st.sampled_from([0, 0, 31, 5, MAX_NODES])
odd_nodes = st.one_of(
    st.integers(min_value=1, max_value=MIN_NODES - 1),
    st.integers(min_value=MAX_NODES + 1, max_value=UINT32_MAX),
    st.just(UINT32_MAX),
)
# Valid limits include ones too short for any solve (IPOPT's own limit hit).
good_limits = st.one_of(
    st.sampled_from([0.0, -0.0, 1e-9, 1e-3, 0.05, 1e308]),
    st.floats(min_value=0.01, max_value=0.5),
)
odd_limits = st.sampled_from([NAN, INF, -INF, -1.0, -1e-9, -1e308])

FIELDS = ("target", "terrain", "n", "limit")
GOOD = {"target": good_heights, "terrain": good_terrains, "n": good_nodes,
        "limit": good_limits}
ODD = {"target": odd_heights, "terrain": odd_terrains, "n": odd_nodes, "limit": odd_limits}


def _request(odd_fields: tuple[str, ...]) -> st.SearchStrategy[dict[str, object]]:
    return st.fixed_dictionaries(
        {f: (ODD if f in odd_fields else GOOD)[f] for f in FIELDS} | {"cold": st.booleans()}
    )


requests = st.one_of(
    _request(()),
    _request(()),
    *(_request((f,)) for f in FIELDS),
    _request(FIELDS),
)


def expected_problem(target: float, terrain: str, n: int, limit: float) -> str | None:
    """The word the refusal must contain when the request is invalid (the node
    checks target, terrain, nodes, time limit, in that order); None if valid."""
    if not (math.isfinite(target) and 0.0 < target <= MAX_TARGET_M):
        return "target_apex_height"
    name = terrain.strip() or DEFAULT_TERRAIN
    if name not in KNOWN_TERRAINS:
        return "unknown terrain"
    if n != 0 and not MIN_NODES <= n <= MAX_NODES:
        return "nodes_per_phase"
    if limit != 0.0 and not (math.isfinite(limit) and limit > 0.0):
        return "time_limit"
    return None


@pytest.mark.timeout(900)
@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
@given(fields=requests)
def test_random_requests_are_all_answered_and_never_crash_the_node(
    client: PlanJumpClient, suite: Suite, fields: dict[str, object]
) -> None:
    from terrain_jump.ros import conversions

    target, terrain = float(fields["target"]), str(fields["terrain"])  # type: ignore[arg-type]
    n, limit = int(fields["n"]), float(fields["limit"])  # type: ignore[call-overload,arg-type]
    cold = bool(fields["cold"])

    assert suite.proc.poll() is None, suite.out.read_text()
    req = client.request(target, terrain, nodes_per_phase=n, cold_start=cold, time_limit=limit)
    result = client.call(req, RESPONSE_BOUND_S)  # NoServiceError (a failure) past the bound
    r = result.response
    problem = expected_problem(target, terrain, n, limit)
    event(f"{'planned' if r.success else 'refused'}: {problem or 'valid request'}")
    if not r.success:
        assert r.message.strip(), "success false without a message"
        assert len(r.plan.time) == 0 and r.plan.id == ""
        assert not r.message.startswith("busy:"), "busy with one client calling in turn"
        assert "internal error" not in r.message, r.message
        if problem is not None:
            assert problem in r.message, (problem, r.message)
        return
    assert problem is None, f"an invalid request ({problem}) succeeded: {r.message}"
    assert r.message.strip()
    plan = conversions.msg_to_plan(r.plan)  # validates lengths, NaN, time order
    times = list(plan.time)
    assert len(times) >= 2 and all(b > a for a, b in zip(times, times[1:]))
    assert plan.terrain == (terrain.strip() or DEFAULT_TERRAIN)
    assert math.isclose(plan.target_apex_height_m, target)
    assert abs(plan.predicted_apex_height_m - target) <= 0.01 * target
    # (0 iterations is right for a warm start from the same target's solution)
    assert math.isfinite(plan.solve_time_s) and plan.iterations >= 0 and plan.solver_status


def test_the_node_is_still_up_and_serves_a_normal_request(
    client: PlanJumpClient, suite: Suite
) -> None:
    # Runs after the fuzzing (pytest keeps file order).
    assert suite.proc.poll() is None, suite.out.read_text()
    pid = suite.planner_pid()
    assert pid is not None, suite.out.read_text()
    assert Path(f"/proc/{pid}").exists(), "the planner node process is gone"
    assert "died" not in suite.out.read_text()
    result = client.call(client.request(0.06, "rigid", time_limit=10.0), RESPONSE_BOUND_S)
    assert result.success, result.message
    assert abs(result.response.plan.predicted_apex_height - 0.06) < 0.0006
    assert "Traceback" not in suite.planner_log()
