"""terrain_jump.simulation.simulator: simulated jumps checked against physics derived in the test.

Expected values come from closed forms (ballistic CoM, the drive's ramp
following error, the body-on-spring frequency), from a work-energy balance
computed here from the result's time series, or from the direction physics
dictates (more drag, lower hop). None is a number captured from a previous
run of the simulator.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import CommandError
from terrain_jump.params import ModelParams, load_model_params
from terrain_jump.simulation.simulator import SimulationResult, simulate

M_M, M_R, M_F = 0.948, 0.165, 0.044
M = M_M + M_R + M_F
K_S = 2730.0
G = 9.81
TERRAINS = ["rigid", "poppy_seeds"]


@pytest.fixture(scope="module", params=TERRAINS)
def terrain(request: pytest.FixtureRequest) -> str:
    return request.param


def params_for(terrain: str) -> ModelParams:
    return load_model_params(terrain)


def jump_command(cycles: float = 1.0) -> HermiteCommand:
    """A one-cycle 10 Hz, 20 mm sine: jumps a few centimetres on both terrains."""
    return HermiteCommand.sine(amplitude_m=0.020, frequency_hz=10.0, cycles=cycles)


def com(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CoM height and velocity from the three bodies, computed here from the masses."""
    height = (M_M * states[0] + M_R * states[2] + M_F * states[4]) / M
    velocity = (M_M * states[1] + M_R * states[3] + M_F * states[5]) / M
    return height, velocity


def sample_at(result: SimulationResult, t: float) -> int:
    """Index of the sample at time t (events are samples of the result)."""
    i = int(np.argmin(np.abs(result.time_s - t)))
    assert abs(result.time_s[i] - t) < 1e-12
    return i


# --- a jump --------------------------------------------------------------------


@pytest.fixture(scope="module")
def jump(terrain: str) -> SimulationResult:
    return simulate(params_for(terrain), jump_command())


def test_jump_leaves_the_ground(jump: SimulationResult) -> None:
    assert jump.left_ground
    assert jump.liftoff_time_s is not None and jump.apex_time_s is not None
    assert 0.0 < jump.liftoff_time_s < jump.apex_time_s
    assert jump.hop_height_m is not None and jump.hop_height_m > 0.01
    names = [e.name for e in jump.events]
    assert "liftoff" in names and names.count("apex") == 1


def test_apex_is_ballistic_from_liftoff_velocity(jump: SimulationResult) -> None:
    """In flight only gravity acts on the whole robot: rise v0^2 / (2 g), reached at v0 / g."""
    i0 = sample_at(jump, jump.liftoff_time_s)
    ia = sample_at(jump, jump.apex_time_s)
    z, v = com(jump.states)
    v0 = v[i0]
    assert v0 > 0.1
    assert z[ia] - z[i0] == pytest.approx(v0**2 / (2 * G), abs=1e-7)
    assert jump.apex_time_s - jump.liftoff_time_s == pytest.approx(v0 / G, abs=1e-7)
    assert abs(v[ia]) < 1e-7  # the apex is where the CoM velocity crosses zero
    # ballistic at every flight sample, not only at the ends
    flight = (jump.time_s >= jump.liftoff_time_s) & (jump.time_s <= jump.apex_time_s)
    tau = jump.time_s[flight] - jump.liftoff_time_s
    assert z[flight] == pytest.approx(z[i0] + v0 * tau - 0.5 * G * tau**2, abs=1e-7)


def test_hop_height_is_rod_rise_at_com_apex(jump: SimulationResult) -> None:
    """hop height = z_r(apex) - z_r(rest); the rod's own peak is at least that high."""
    ia = sample_at(jump, jump.apex_time_s)
    assert jump.hop_height_m == pytest.approx(jump.states[2, ia] - jump.rest_state[2], abs=1e-15)
    assert jump.rod_peak_height_m is not None
    assert jump.rod_peak_height_m >= jump.hop_height_m - 1e-12
    assert jump.summary()["hop_height_m"] == jump.hop_height_m


def test_rigid_liftoff_when_ground_load_vanishes() -> None:
    """Rigid stance: foot at 0 until liftoff, where F_s + m_f g reaches 0 (eq 4 by hand)."""
    p = params_for("rigid")
    result = simulate(p, jump_command())
    i0 = sample_at(result, result.liftoff_time_s)
    before = result.time_s <= result.liftoff_time_s
    assert np.all(result.states[4, before] == 0.0) and np.all(result.states[5, before] == 0.0)
    z_r, zd_r, z_f, zd_f = result.states[[2, 3, 4, 5], i0]
    f_s = K_S * (z_f - z_r + p.robot.spring_rest_length_m) - p.robot.spring_damping_n_s_per_m * (
        zd_r - zd_f)
    assert f_s + M_F * G == pytest.approx(0.0, abs=1e-5)
    load = result.spring_force_n[before] + M_F * G
    assert np.all(load[:-1] > 0.0)


def test_granular_one_way_and_liftoff_at_rest() -> None:
    """Grains: the foot only goes down while in contact; it takes off standing still, unloaded."""
    p = params_for("poppy_seeds")
    result = simulate(p, jump_command())
    i0 = sample_at(result, result.liftoff_time_s)
    z_f = result.states[4, : i0 + 1]
    assert np.all(np.diff(z_f) <= 1e-12)  # no restoring motion
    assert z_f[-1] < result.rest_state[4] - 1e-3  # the thrust ploughed it deeper
    assert result.states[5, i0] == 0.0
    z_r, zd_r, zf, zd_f = result.states[[2, 3, 4, 5], i0]
    f_s = K_S * (zf - z_r + p.robot.spring_rest_length_m) - p.robot.spring_damping_n_s_per_m * (
        zd_r - zd_f)
    assert f_s + M_F * G == pytest.approx(0.0, abs=1e-5)
    names = [e.name for e in result.events]
    assert names.index("foot_stopped") < names.index("liftoff")


# --- energy in flight ------------------------------------------------------------


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


@pytest.mark.parametrize("terrain_name", TERRAINS)
def test_flight_energy_balance_without_damping(terrain_name: str) -> None:
    """c_s = 0: mechanical energy changes in flight only by the actuator's work.

    E = sum m v^2 / 2 + sum m g z + k_s (z_f - z_r + l0)^2 / 2 (computed here);
    the motor force is internal, its work is int F_m (zdot_m - zdot_r) dt,
    integrated from the result's samples. The trapezoid's own error on this
    grid (~0.3 ms) is estimated by Richardson (the same rule on every other
    sample); the extrapolated work must match the energy change to a small
    fraction of that estimate, i.e. to integrator accuracy, not grid accuracy.
    The current limit is off so that F_m is smooth (the clamp's kinks would
    spoil the extrapolation); the command runs past the apex so the drive
    works throughout the flight.
    """
    p = params_for(terrain_name).scaled({"robot.spring_damping_n_s_per_m": 0.0})
    result = simulate(p, jump_command(cycles=1.5), saturate_current=False, post_apex_s=0.0)
    assert result.left_ground
    t = result.time_s
    idx = np.where((t >= result.liftoff_time_s) & (t <= result.apex_time_s))[0]
    idx = idx[: len(idx) - (len(idx) + 1) % 2]  # odd count: every other sample ends at the end
    tt, y = t[idx], result.states[:, idx]
    assert t[idx[-1]] > result.apex_time_s - 1e-3
    l0 = p.robot.spring_rest_length_m
    energy = (0.5 * (M_M * y[1] ** 2 + M_R * y[3] ** 2 + M_F * y[5] ** 2)
              + G * (M_M * y[0] + M_R * y[2] + M_F * y[4])
              + 0.5 * K_S * (y[4] - y[2] + l0) ** 2)
    power = result.motor_force_n[idx] * (y[1] - y[3])
    w_h = _trapezoid(power, tt)
    w_2h = _trapezoid(power[::2], tt[::2])
    grid_error = (w_h - w_2h) / 3.0
    change = float(energy[-1] - energy[0])
    assert abs(w_h) > 5e-3  # the drive does real work in flight (J)
    assert abs(change - w_h) <= 1.5 * abs(grid_error) + 1e-9  # trapezoid within its estimate
    assert change == pytest.approx(w_h + grid_error, abs=0.2 * abs(grid_error) + 2e-7)


def test_flight_energy_is_dissipated_with_damping() -> None:
    """The balance above can fail: with the shipped c_s the spring eats energy in flight."""
    p = params_for("rigid")
    result = simulate(p, jump_command(cycles=1.5), saturate_current=False, post_apex_s=0.0)
    t = result.time_s
    idx = np.where((t >= result.liftoff_time_s) & (t <= result.apex_time_s))[0]
    y = result.states[:, idx]
    l0 = p.robot.spring_rest_length_m
    energy = (0.5 * (M_M * y[1] ** 2 + M_R * y[3] ** 2 + M_F * y[5] ** 2)
              + G * (M_M * y[0] + M_R * y[2] + M_F * y[4])
              + 0.5 * K_S * (y[4] - y[2] + l0) ** 2)
    work = _trapezoid(result.motor_force_n[idx] * (y[1] - y[3]), t[idx])
    dissipated = _trapezoid(p.robot.spring_damping_n_s_per_m * (y[3] - y[5]) ** 2, t[idx])
    assert dissipated > 1e-3
    assert energy[-1] - energy[0] == pytest.approx(work - dissipated, rel=2e-2, abs=2e-4)


# --- the drive loop --------------------------------------------------------------

RAMP_SPEED = 0.005  # m/s: 5 mm over a second, far from liftoff
RAMP_BLEND_S = 0.2


def ramp_command(duration_s: float = 1.2) -> HermiteCommand:
    """z_d ramps at RAMP_SPEED, its speed rising smoothly over RAMP_BLEND_S (no jolt)."""
    a, tb = RAMP_SPEED, RAMP_BLEND_S

    def position(t: np.ndarray) -> np.ndarray:
        return np.where(t < tb, a * (t / 2 - tb / (2 * np.pi) * np.sin(np.pi * t / tb)),
                        a * (t - tb / 2))

    def velocity(t: np.ndarray) -> np.ndarray:
        return np.where(t < tb, a * (1 - np.cos(np.pi * t / tb)) / 2, a)

    return HermiteCommand.from_function(position, velocity, duration_s=duration_s,
                                        sample_rate_hz=500.0)


@pytest.mark.parametrize(
    ("v_ff", "gain_multiplier", "integrator"),
    [(0.0, 1.0, True), (0.5, 1.0, True), (0.0, 2.0, True), (0.0, 1.0, False), (0.5, 1.0, False)],
)
def test_drive_ramp_following_error(v_ff: float, gain_multiplier: float, integrator: bool) -> None:
    """Steady ramp of speed a, robot standing on rigid ground.

    In steady state the extension moves at a with no acceleration, so F_m is
    constant. With the velocity integrator it absorbs that force and
    v_err = G (P_P e + V_ff a) - a = 0, so e = (1 - V_ff) a / (G P_P) (for
    G = 1, or V_ff = 0, where the two ways of placing G agree). Without the
    integrator (V_I = 0) a standing v_err = m_m g / (K_m V_P) carries the
    motor's weight, so e = ((1 - V_ff) a + m_m g / (K_m V_P)) / (G P_P).
    """
    base = params_for("rigid")
    drive = replace(base.drive, velocity_feedforward=v_ff, gain_multiplier=gain_multiplier,
                    velocity_integral_gain_a_per_m=(
                        base.drive.velocity_integral_gain_a_per_m if integrator else 0.0))
    p = replace(base, drive=drive)
    result = simulate(p, ramp_command(), settle_time_s=0.0)
    assert not result.left_ground and result.liftoff_time_s is None
    p_p, v_p, k_m = drive.position_gain_per_s, drive.velocity_gain_a_s_per_m, \
        drive.force_constant_n_per_a
    standing = 0.0 if integrator else M_M * G / (k_m * v_p)
    expected = ((1.0 - v_ff) * RAMP_SPEED + standing) / (gain_multiplier * p_p)
    error = result.z_d - (result.state("z_m") - result.state("z_r"))
    steady = (result.time_s > 0.5) & (result.time_s < 1.2)
    assert np.mean(error[steady]) == pytest.approx(expected, rel=5e-3)
    assert np.max(np.abs(error[steady] - expected)) < 0.03 * expected


# --- the body-on-spring mode with a stiff drive -----------------------------------


def test_stiff_drive_body_oscillates_at_locked_frequency() -> None:
    """A stiff drive locks the actuator: motor + rod bounce on the spring at sqrt(k_s/(m_m+m_r)).

    The lock is approached by scaling every drive gain by 20 (the drive's
    poles move to ~ -1e4 1/s, far from the ~50 rad/s body mode, so the loop
    holds z_m - z_r nearly rigid). c_s = 0 (undamped frequency). A smooth
    1 mm step of z_d excites the body; the period is read off the rod's
    zero crossings about its mean, interpolated linearly between samples.
    """
    p = params_for("rigid").scaled({
        "robot.spring_damping_n_s_per_m": 0.0,
        "drive.position_gain_per_s": 20.0,
        "drive.velocity_gain_a_s_per_m": 20.0,
        "drive.velocity_integral_gain_a_per_m": 20.0,
    })
    step_s, height = 0.02, 0.001
    command = HermiteCommand.from_function(
        lambda t: height * (t / step_s - np.sin(2 * np.pi * t / step_s) / (2 * np.pi)),
        lambda t: height * (1 - np.cos(2 * np.pi * t / step_s)) / step_s,
        duration_s=step_s,
    )
    result = simulate(p, command, settle_time_s=1.0)
    assert not result.left_ground
    late = result.time_s > step_s + 0.05
    t, z = result.time_s[late], result.state("z_r")[late]
    y = z - np.mean(z)
    assert np.ptp(y) > 1e-4  # it really oscillates
    k = np.where(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]
    crossings = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])
    assert len(crossings) > 10
    period = 2.0 * float(np.mean(np.diff(crossings)))
    expected_hz = math.sqrt(K_S / (M_M + M_R)) / (2 * math.pi)  # 7.882 Hz
    assert 1.0 / period == pytest.approx(expected_hz, rel=2e-3)


# --- behaviours -------------------------------------------------------------------


def test_zero_command_never_leaves_the_ground(terrain: str) -> None:
    """Holding still at rest: no liftoff, no apex, a clean stop after the settle time."""
    command = HermiteCommand.from_samples([0.0, 0.2], [0.0, 0.0], [0.0, 0.0])
    result = simulate(params_for(terrain), command, settle_time_s=0.3)
    assert result.left_ground is False
    assert result.liftoff_time_s is None and result.apex_time_s is None
    assert result.hop_height_m is None and result.rod_peak_height_m is None
    assert "never left the ground" in result.message
    assert result.time_s[-1] == pytest.approx(0.5, abs=1e-9)
    assert not any(e.name in ("liftoff", "apex") for e in result.events)
    drift = np.max(np.abs(result.states - np.array(result.rest_state)[:, None]), axis=1)
    assert np.all(drift < 1e-9), drift  # the rest state is an equilibrium
    summary = result.summary()
    assert summary["left_ground"] is False and summary["hop_height_m"] is None


def aggressive_command() -> HermiteCommand:
    return HermiteCommand.sine(amplitude_m=0.025, frequency_hz=20.0, cycles=1.0)


def test_current_limit_caps_motor_force(terrain: str) -> None:
    p = params_for(terrain)
    limit = 3.81 * 12.07  # K_m I_peak, the 46 N of footnote 3
    capped = simulate(p, aggressive_command(), saturate_current=True)
    free = simulate(p, aggressive_command(), saturate_current=False)
    assert np.max(np.abs(capped.motor_force_n)) <= limit + 1e-9
    assert np.max(np.abs(capped.motor_force_n)) == pytest.approx(limit, rel=1e-9)  # it saturates
    assert capped.peak_motor_force_n <= 46.0
    assert free.peak_motor_force_n > 46.0 * 1.2


def test_current_limit_costs_tracking(terrain: str) -> None:
    """Clamped at 46 N the drive falls behind an aggressive command; unclamped it keeps closer.

    (Hop height is deliberately not compared: for a command that is not a
    planned jump it is not monotonic in the available force.)
    """
    p = params_for(terrain)
    errors = []
    for saturate in (True, False):
        result = simulate(p, aggressive_command(), saturate_current=saturate)
        stroke = result.state("z_m") - result.state("z_r")
        during = result.time_s <= 0.05
        errors.append(np.max(np.abs(result.z_d[during] - stroke[during])))
    assert errors[0] > 1.2 * errors[1]


def _depth_at_liftoff(result: SimulationResult) -> float:
    return -float(result.states[4, sample_at(result, result.liftoff_time_s)])


@pytest.mark.parametrize("parameter", ["terrain.drag_factor", "terrain.resistive_stress_n_per_m3"])
def test_more_grain_resistance_means_less_sinking_and_a_higher_hop(parameter: str) -> None:
    """Model mismatch on the grains, in the direction physics fixes.

    Scaling up the grains' resistance (inertial drag b, or the depth stress
    sigma_rft) makes the bed more like rigid ground: the thrust ploughs the
    foot less deep, and less of the stroke is lost into a hole that never
    springs back (the terrain is one-way), so the same command jumps higher,
    though never higher than on rigid ground, the infinitely resistive limit.
    (So "more drag -> lower hop" is not what this model predicts: drag
    resists the foot, not the robot.)
    """
    p = params_for("poppy_seeds")
    command = jump_command()
    results = [simulate(p.scaled({parameter: f}), command) for f in (0.25, 1.0, 4.0)]
    assert all(r.left_ground for r in results)
    sinking = [_depth_at_liftoff(r) - r.extra["rest_depth_m"] for r in results]
    heights = [r.hop_height_m for r in results]
    assert sinking[0] > sinking[1] > sinking[2] > 0.0
    assert heights[0] < heights[1] < heights[2]
    assert heights[2] < simulate(params_for("rigid"), command).hop_height_m


def test_command_held_after_its_end() -> None:
    """After the last sample the command holds its final value (z_d series shows it)."""
    command = HermiteCommand.from_samples([0.0, 0.1], [0.0, 0.002], [0.0, 0.0])
    result = simulate(params_for("rigid"), command, settle_time_s=0.2)
    after = result.time_s > 0.1
    assert np.all(result.z_d[after] == 0.002) and np.all(result.zdot_d[after] == 0.0)


@pytest.mark.parametrize(("rtol", "atol"), [(0.0, 1e-12), (1.0, 1e-12), (1e-8, -1.0)])
def test_bad_tolerances_are_refused(rtol: float, atol: float) -> None:
    with pytest.raises(CommandError, match="tolerances"):
        simulate(params_for("rigid"), jump_command(), rtol=rtol, atol=atol)


def test_nan_command_is_refused_before_simulating() -> None:
    with pytest.raises(CommandError, match=r"command z_d\[1\] is nan: values must be finite"):
        HermiteCommand.from_samples([0.0, 0.01, 0.02], [0.0, float("nan"), 0.0], [0.0] * 3)


def test_result_series_are_consistent(jump: SimulationResult) -> None:
    n = len(jump.time_s)
    assert jump.states.shape == (7, n)
    for series in (jump.z_d, jump.zdot_d, jump.motor_force_n, jump.spring_force_n,
                   jump.ground_force_n):
        assert series.shape == (n,) and np.all(np.isfinite(series))
    assert len(jump.phase) == n
    assert np.all(np.diff(jump.time_s) >= 0.0)
    for event in jump.events:
        assert jump.time_s[0] <= event.time_s <= jump.time_s[-1]


@pytest.mark.parametrize(
    ("amplitude", "frequency", "cycles"),
    [(0.020, 10.0, 1.0), (0.025, 20.0, 1.0), (0.025, 10.0, 1.5), (0.015, 15.0, 2.0),
     (0.027, 25.0, 1.0)],
)
def test_ground_never_pulls_the_foot(terrain: str, amplitude: float, frequency: float,
                                     cycles: float) -> None:
    """While the foot stands (rigid stance, or held by the grains), F_s + m_f g >= 0.

    The paper's contact condition (section II-A) and DESIGN.md's takeoff rule:
    neither the floor nor the grains can hold the foot down against a spring
    in tension, so a foot-fixed sample with a negative load is a missed
    liftoff. Computed here from the sampled states with eq 4.
    """
    p = params_for(terrain)
    command = HermiteCommand.sine(amplitude_m=amplitude, frequency_hz=frequency, cycles=cycles)
    result = simulate(p, command)
    fixed = np.array([ph in ("stance", "hold") for ph in result.phase])
    z_r, zd_r, z_f = result.states[2], result.states[3], result.states[4]
    load = K_S * (z_f - z_r + p.robot.spring_rest_length_m) - \
        p.robot.spring_damping_n_s_per_m * zd_r + M_F * G
    assert np.min(load[fixed]) >= -1e-4, (
        f"foot held down with load {np.min(load[fixed]):.3f} N at "
        f"t = {result.time_s[fixed][np.argmin(load[fixed])]:.4f} s")


# --- a run to rest (until="rest") ----------------------------------------------------

K_M, V_I = 3.81, 1500.0  # drive: force constant [N/A], velocity-loop integral gain [A/m]
L0 = 0.060  # spring rest length [m]


@pytest.fixture(scope="module")
def rested() -> dict[str, SimulationResult]:
    return {name: simulate(params_for(name), jump_command(), until="rest") for name in TERRAINS}


def test_a_run_to_rest_lands_and_settles(rested: dict[str, SimulationResult]) -> None:
    for name, result in rested.items():
        assert result.until == "rest" and result.settled, (name, result.message)
        assert result.landing_time_s is not None
        assert result.apex_time_s < result.landing_time_s < result.rest_time_s
        names = [e.name for e in result.events]
        assert names.index("apex") < names.index("landing")
        # At rest: every body still (the bound of the run), the foot on the ground.
        assert np.max(np.abs(result.states[[1, 3, 5], -1])) < 1e-3
        assert result.phase[-1] in ("stance", "hold")
        # The apex-mode figures are those of the same run stopped at the apex.
        apex_only = simulate(params_for(name), jump_command())
        assert result.hop_height_m == pytest.approx(apex_only.hop_height_m, abs=1e-9)


def test_settled_state_on_rigid_ground_is_the_static_balance(
    rested: dict[str, SimulationResult],
) -> None:
    """Derived by hand: at rest the spring carries motor and rod, k_s (l0 - (z_r - z_f))
    = (m_m + m_r) g; the drive's integrator carries the motor's weight, K_m V_I e_int =
    m_m g, with no velocity error, so the extension equals the held command (the sine
    ends at z_d = 0)."""
    result = rested["rigid"]
    z_m, _, z_r, _, z_f, _, e_int = result.states[:, -1]
    spring = K_S * (L0 - (z_r - z_f))
    # "At rest" allows speeds below 1 mm/s: a residual ringing of the body on the spring
    # (omega = sqrt(k_s / (m_m + m_r))) of amplitude v / omega moves the spring force by
    # k_s v / omega and the motor's force by m_m v omega.
    omega = math.sqrt(K_S / (M_M + M_R))
    assert spring == pytest.approx((M_M + M_R) * G, abs=K_S * 1e-3 / omega)
    assert K_M * V_I * e_int == pytest.approx(M_M * G, abs=M_M * 1e-3 * omega + 1e-3)
    assert z_m - z_r == pytest.approx(0.0, abs=5e-5)
    # the foot stands on the board (its landing is located to 1e-10 s at about 1 m/s)
    assert z_f == pytest.approx(0.0, abs=1e-8)
    settled = result.settled_state()
    assert settled is not None and settled["stroke_m"] == pytest.approx(z_m - z_r, abs=1e-15)


def test_settled_on_grains_the_foot_is_deeper_and_held(
    rested: dict[str, SimulationResult],
) -> None:
    """One-way terrain: the landing ploughs the foot deeper than its rest depth, and at
    rest the grains carry the whole weight at that depth (F_static(d) >= M g)."""
    from terrain_jump import model

    params = params_for("poppy_seeds")
    result = rested["poppy_seeds"]
    z_r, z_f = result.states[2, -1], result.states[4, -1]
    assert z_f < result.rest_state[4] - 1e-4
    omega = math.sqrt(K_S / (M_M + M_R))  # the residual ringing allowed at rest, as above
    assert K_S * (L0 - (z_r - z_f)) == pytest.approx((M_M + M_R) * G, abs=K_S * 1e-3 / omega)
    am = params.terrain.added_mass
    assert float(model.granular_static_force(params.robot, am, -z_f)) >= M * G


def test_until_must_be_known() -> None:
    with pytest.raises(CommandError, match="until must be one of apex, rest"):
        simulate(params_for("rigid"), jump_command(), until="landing")


def _landings_after_apex(result: SimulationResult) -> list[float]:
    return [e.time_s for e in result.events
            if e.name == "landing" and e.time_s > result.apex_time_s]


def test_a_run_to_rest_can_stop_at_its_first_bounce(rested: dict[str, SimulationResult]) -> None:
    """stop_after_landings=1 (what a landing screen asks): the run stops at the end of the
    rest-watching step (50 ms) that holds the second landing after the apex, and until
    then it is the whole run."""
    whole = rested["rigid"]
    landings = _landings_after_apex(whole)
    assert len(landings) >= 3  # this command bounces on rigid ground
    cut = simulate(params_for("rigid"), jump_command(), until="rest", stop_after_landings=1)
    assert not cut.settled and cut.rest_time_s is None
    assert "stopped" in cut.message and "1 landing(s) after the apex" in cut.message
    assert _landings_after_apex(cut) == landings[:2]
    assert landings[1] < cut.time_s[-1] <= landings[1] + 0.05 + 1e-9
    n = len(cut.time_s)
    np.testing.assert_array_equal(cut.time_s, whole.time_s[:n])
    np.testing.assert_allclose(cut.states, whole.states[:, :n], rtol=0.0, atol=1e-12)
    # A bound the run never passes changes nothing.
    uncut = simulate(params_for("rigid"), jump_command(), until="rest",
                     stop_after_landings=len(landings))
    assert uncut.settled and len(uncut.time_s) == len(whole.time_s)


def test_a_bounce_is_seen_also_when_the_apex_is_in_the_prefix() -> None:
    """A prefix that already holds the apex: the stopping run goes on in steps from the
    prefix's end (not in one advance through all the landings), and finds the landings
    of the whole run to the integrator's tolerance."""
    from terrain_jump.simulation.simulator import run_prefix

    sine = jump_command()
    # The sine, then its end held in two more samples, past the apex and to rest.
    end = float(sine.position_m[-1])
    command = HermiteCommand.from_samples(np.append(sine.time_s, [0.15, 0.3]),
                                          np.append(sine.position_m, [end, end]),
                                          np.append(sine.velocity_m_per_s, [0.0, 0.0]))
    params = params_for("rigid")
    whole = simulate(params, command, until="rest")
    assert whole.apex_time_s < 0.15 and len(_landings_after_apex(whole)) >= 3
    n = len(sine.time_s) + 1  # the prefix ends at 0.15 s, after the apex
    prefix = run_prefix(params, HermiteCommand.from_samples(
        command.time_s[:n], command.position_m[:n], command.velocity_m_per_s[:n]))
    assert prefix.plant.apex_time_s is not None
    cut = simulate(params, command, until="rest", prefix=prefix, stop_after_landings=1)
    assert not cut.settled and "stopped" in cut.message
    assert _landings_after_apex(cut) == pytest.approx(_landings_after_apex(whole)[:2],
                                                      abs=1e-7)


@pytest.mark.parametrize("until, stop, match", [
    ("rest", -1, "stop_after_landings must be >= 0"),
    ("apex", 1, 'stop_after_landings applies to until="rest" runs only'),
])
def test_bad_landing_stops_are_refused(until: str, stop: int, match: str) -> None:
    with pytest.raises(CommandError, match=match):
        simulate(params_for("rigid"), jump_command(), until=until, stop_after_landings=stop)
