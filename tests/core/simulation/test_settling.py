"""The closed-form settling (simulation/settling.py) and runs that branch from a prefix.

The closed form must give what CVODES gives for the same equations: a run to rest with
it equals the run integrated all the way (same sample times, rest time, states and
forces to the integrator's tolerance); its equilibrium is the static balance derived
here by hand; it refuses (None) a state whose remaining motion could still fire an
event. A run branched from a prefix equals the whole run.
"""

from __future__ import annotations

import numpy as np
import pytest

from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import CommandError
from terrain_jump.params import load_model_params
from terrain_jump.simulation.plant import _GUARD_TOLS, Plant
from terrain_jump.simulation.settling import driven_motion, linear_settling
from terrain_jump.simulation.simulator import run_prefix, simulate

M_M, M_R, M_F = 0.948, 0.165, 0.044
K_S, L0, G = 2730.0, 0.060, 9.81
K_M, V_I = 3.81, 1500.0  # drive: force constant [N/A], velocity-loop integral gain [A/m]
TERRAINS = ["rigid", "poppy_seeds"]


def jump_then_hold() -> HermiteCommand:
    """A 10 Hz, 20 mm sine that jumps, then 0.3 s later a slow move to 5 mm, held."""
    sine = HermiteCommand.sine(amplitude_m=0.020, frequency_hz=10.0, cycles=1.0)
    t_end = float(sine.time_s[-1])
    return HermiteCommand.from_samples(
        np.concatenate([sine.time_s, [t_end + 0.3, t_end + 0.5]]),
        np.concatenate([sine.position_m, [0.0, 0.005]]),
        np.concatenate([sine.velocity_m_per_s, [0.0, 0.0]]))


@pytest.mark.parametrize("terrain", TERRAINS)
@pytest.mark.parametrize("saturate", [False, True])
def test_a_run_to_rest_in_closed_form_equals_the_integrated_one(terrain, saturate):
    params = load_model_params(terrain)
    command = jump_then_hold()
    closed = simulate(params, command, until="rest", saturate_current=saturate)
    integrated = simulate(params, command, until="rest", saturate_current=saturate,
                          closed_form_settling=False)
    assert closed.settled and integrated.settled
    # the closed form took over soon after the command's end, long before rest
    start = closed.extra["closed_form_from_s"]
    assert command.end_time_s <= start < closed.rest_time_s - 1.0
    assert "closed_form_from_s" not in integrated.extra
    # the same sample grid (events located within the integrator's error of the exact
    # closed form shift the grid after them by as much)
    assert closed.rest_time_s == pytest.approx(integrated.rest_time_s, abs=1e-6)
    np.testing.assert_allclose(closed.time_s, integrated.time_s, rtol=0.0, atol=1e-6)
    assert closed.phase == integrated.phase
    assert [e.name for e in closed.events] == [e.name for e in integrated.events]
    # both within the integrator's tolerance of the truth (rtol 1e-8 over ~5 s of ringing);
    # a velocity sampled 1e-7 s off near an impact (accelerations of ~50 m/s^2) differs more
    diff = np.abs(closed.states - integrated.states)
    assert np.max(diff[[0, 2, 4, 6]]) < 1e-6
    assert np.max(diff[[1, 3, 5]]) < 2e-5
    for name in ("motor_force_n", "spring_force_n", "ground_force_n"):
        assert np.max(np.abs(getattr(closed, name) - getattr(integrated, name))) < 1e-3
    # without the current limit the foot-fixed steps under the moving command after the
    # landing are in closed form too
    assert (closed.extra.get("closed_form_driven_steps", 0.0) > 0.0) is (not saturate)
    a, b = closed.settled_state(), integrated.settled_state()
    assert a is not None and b is not None
    for key in a:
        assert a[key] == pytest.approx(b[key], abs=1e-6)


@pytest.mark.parametrize("terrain", TERRAINS)
def test_the_closed_form_settles_into_the_static_balance(terrain):
    """Derived by hand: with z_d held at z_h and the foot held at z_f, the spring carries
    motor and rod, k_s (l0 - (z_r - z_f)) = (m_m + m_r) g; the integrator carries the
    motor's weight, K_m V_I e_int = m_m g; no velocity error, so z_m - z_r = z_h."""
    params = load_model_params(terrain)
    z_hold = 0.005
    result = simulate(params, jump_then_hold(), until="rest")
    start = result.extra["closed_form_from_s"]
    k = int(np.searchsorted(result.time_s, start))
    settling = linear_settling(params, result.phase[k], start, result.states[:, k], z_hold,
                               saturate=True)
    assert settling is not None
    z_m, zd_m, z_r, zd_r, z_f, zd_f, e_int = settling.equilibrium
    assert z_f == result.states[4, k] and zd_f == 0.0 and zd_m == 0.0 and zd_r == 0.0
    assert K_S * (L0 - (z_r - z_f)) == pytest.approx((M_M + M_R) * G, rel=1e-9)
    assert K_M * V_I * e_int == pytest.approx(M_M * G, rel=1e-9)
    assert z_m - z_r == pytest.approx(z_hold, abs=1e-12)
    # and the motion tends to it: far later, the closed form is there
    late = settling.states(np.array([start + 60.0]))[:, 0]
    np.testing.assert_allclose(late, settling.equilibrium, atol=1e-12)


def test_no_closed_form_while_the_ringing_could_lift_the_foot():
    """On rigid ground the foot leaves when the spring pulls harder than its weight: a rod
    5 cm above its balance (the spring 136 N short of carrying it) could lift it."""
    params = load_model_params("rigid")
    result = simulate(params, jump_then_hold(), until="rest")
    start = result.extra["closed_form_from_s"]
    k = int(np.searchsorted(result.time_s, start))
    x = result.states[:, k].copy()
    assert linear_settling(params, "stance", start, x, 0.005, saturate=False) is not None
    x[0] += 0.05
    x[2] += 0.05
    assert linear_settling(params, "stance", start, x, 0.005, saturate=False) is None
    assert linear_settling(params, "flight", start, x, 0.005, saturate=False) is None


@pytest.mark.parametrize("terrain", TERRAINS)
def test_a_run_branched_from_a_prefix_equals_the_whole_run(terrain):
    params = load_model_params(terrain)
    command = jump_then_hold()
    n = int(np.searchsorted(command.time_s, 0.08))  # a prefix ending before takeoff
    head = HermiteCommand.from_samples(command.time_s[:n], command.position_m[:n],
                                       command.velocity_m_per_s[:n])
    prefix = run_prefix(params, head, rtol=1e-8, atol=1e-12, saturate_current=True)
    t_prefix = prefix.plant.time_s
    whole = simulate(params, command, until="rest")
    branched = simulate(params, command, until="rest", prefix=prefix)
    again = simulate(params, command, until="rest", prefix=prefix)  # the prefix is unchanged
    assert prefix.plant.time_s == t_prefix
    for run in (branched, again):
        assert run.settled
        assert [e.name for e in run.events] == [e.name for e in whole.events]
        assert run.hop_height_m == pytest.approx(whole.hop_height_m, abs=1e-8)
        assert run.rest_time_s == pytest.approx(whole.rest_time_s, abs=1e-3)
        assert run.landing_time_s == pytest.approx(whole.landing_time_s, abs=1e-7)
    landing = prefix.first_landing_s(command, within_s=0.5)
    assert landing == pytest.approx(whole.landing_time_s, abs=1e-7)


@pytest.mark.parametrize("terrain", TERRAINS)
def test_a_run_to_the_apex_from_a_prefix_of_the_whole_command(terrain):
    """As the planner verifies a solution: the prefix is the whole command (its apex
    inside or just after it), the run holds the command after it and stops 30 ms after
    the apex, as the run from rest does."""
    params = load_model_params(terrain)
    sine = HermiteCommand.sine(amplitude_m=0.020, frequency_hz=10.0, cycles=1.0)
    plain = simulate(params, sine)
    ends = [float(sine.time_s[-1]), plain.apex_time_s - 0.005, plain.apex_time_s + 0.005]
    for end in ends:
        t = np.append(sine.time_s[sine.time_s < end], end)
        z, v, _ = sine.evaluate(t)
        command = HermiteCommand.from_samples(t, z, v)
        whole = simulate(params, command)
        branched = simulate(params, command, prefix=run_prefix(params, command))
        assert branched.hop_height_m == pytest.approx(whole.hop_height_m, abs=1e-8), end
        assert branched.apex_time_s == pytest.approx(whole.apex_time_s, abs=1e-7), end
        assert [e.name for e in branched.events] == [e.name for e in whole.events], end
        assert branched.time_s[-1] == pytest.approx(max(whole.time_s[-1], end), abs=1e-7)


def test_a_branch_must_begin_with_the_prefix():
    params = load_model_params("rigid")
    command = jump_then_hold()
    head = HermiteCommand.from_samples(command.time_s[:5], command.position_m[:5],
                                       command.velocity_m_per_s[:5])
    prefix = run_prefix(params, head)
    other = HermiteCommand.from_samples(command.time_s, command.position_m + 1e-3,
                                        command.velocity_m_per_s)
    with pytest.raises(CommandError, match="does not begin with the prefix"):
        simulate(params, other, until="rest", prefix=prefix)


def _from_rest_under_the_sine(terrain: str):
    params = load_model_params(terrain)
    sine = HermiteCommand.sine(amplitude_m=0.020, frequency_hz=10.0, cycles=1.0)
    plant = Plant(params, saturate_current=False, rtol=1e-10, atol=1e-13)
    plant.append(sine.time_s, sine.position_m, sine.velocity_m_per_s)
    plant.finish()
    return params, sine, plant


def test_the_driven_closed_form_follows_the_integration_until_an_event():
    """From rest on rigid ground under the jump's sine (the foot on the ground): the
    first 30 ms in closed form equal the plant's integration; over the whole sine the
    takeoff fires, so there is no closed form."""
    params, sine, plant = _from_rest_under_the_sine("rigid")
    x0, phase = plant.state, plant.phase
    step = plant.advance_to(0.03, samples=True)
    assert not step.events and phase == "stance"
    tols = np.array(_GUARD_TOLS[phase])
    mine = driven_motion(params, phase, 0.0, x0, step.time_s, sine.time_s,
                         sine.coefficients(), tols)
    assert mine is not None
    np.testing.assert_allclose(mine, step.states, atol=1e-9)
    whole = np.linspace(0.0, 0.1, 321)[1:]
    assert driven_motion(params, phase, 0.0, x0, whole, sine.time_s, sine.coefficients(),
                         tols) is None
    assert driven_motion(params, "flight", 0.0, x0, whole, sine.time_s,
                         sine.coefficients(), tols) is None


def test_on_grains_the_yield_at_once_leaves_no_closed_form():
    """The grains' rest state sits on the yield boundary: the sine makes the foot yield
    within a microsecond (as the plant finds), so not even 30 ms are in closed form."""
    params, sine, plant = _from_rest_under_the_sine("poppy_seeds")
    x0, phase = plant.state, plant.phase
    step = plant.advance_to(0.03, samples=True)
    assert [e.name for e in step.events][:1] == ["yield"] and step.events[0].time_s < 1e-5
    assert driven_motion(params, phase, 0.0, x0, np.linspace(0.0, 0.03, 97)[1:],
                         sine.time_s, sine.coefficients(),
                         np.array(_GUARD_TOLS[phase])) is None
