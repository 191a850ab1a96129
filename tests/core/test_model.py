"""terrain_jump.model: the physics, checked against answers derived in the test.

Every expected value here is computed from the paper's equations (with
DESIGN.md section 3's fixes) written out again in the test, by a different
route from the code where possible: eq 7 in its expanded form, the depth
integrals by numerical quadrature, the sink depth by the test's own
bisection, the locked-actuator frequency in closed form, the flight phase
integrated by scipy's DOP853 instead of CVODES.
"""

from __future__ import annotations

import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from terrain_jump import model
from terrain_jump.params import ModelParams, load_model_params

# The paper's numbers (sections II-B and IV-A), typed in again on purpose.
R = 0.038  # foot radius: 7.6 cm diameter disc
MU = 2.0
THETA = math.radians(60.0)
PHI, RHO, C_G = 0.57, 1000.0, 2.7
K_SH, B, SIGMA = 1600.0, 17.2, 0.12e6
M_M, M_R, M_F = 0.948, 0.165, 0.044
K_S = 2730.0
G = 9.81


@pytest.fixture(scope="module")
def rigid() -> ModelParams:
    return load_model_params("rigid")


@pytest.fixture(scope="module")
def grains() -> ModelParams:
    return load_model_params("poppy_seeds")


# --- the test's own granular formulas (eqs 7-11) -------------------------------


def a_flat_eq7(d: float) -> float:
    """Eq 7 as printed (expanded square), with the full-cone clamp of DESIGN.md."""
    if d <= 0.0:
        return math.pi * R**2
    s = MU * d / math.tan(THETA)
    if s >= R:  # the cone is complete: no flat area left
        return 0.0
    return math.pi * (R**2 + s**2 - 2.0 * R * s)


def a_cone_eq8(d: float) -> float:
    return (math.pi * R**2 - a_flat_eq7(d)) / math.cos(THETA)


def v_flat_quad(d: float) -> float:
    if d <= 0.0:
        return 0.0
    d_c = R * math.tan(THETA) / MU
    pts = [d_c] if d > d_c else None
    return quad(a_flat_eq7, 0.0, d, points=pts, epsabs=1e-16, epsrel=1e-12)[0]


def v_cone_quad(d: float) -> float:
    if d <= 0.0:
        return 0.0
    d_c = R * math.tan(THETA) / MU
    pts = [d_c] if d > d_c else None
    return quad(a_cone_eq8, 0.0, d, points=pts, epsabs=1e-16, epsrel=1e-12)[0]


def f_static_test(d: float) -> float:
    """Hydrostatic part of eq 11 from the quadratures."""
    return K_SH * v_flat_quad(d) / (math.pi * R**2) + SIGMA * v_cone_quad(d)


D_C = R * math.tan(THETA) / MU  # 32.9 mm
DEPTHS = [0.0, 0.002, 0.0076, 0.015, 0.025, 0.032, D_C, 0.034, 0.05, 0.1]


def test_paper_parameters_are_shipped(grains: ModelParams) -> None:
    """The test's constants are the shipped profile's values (else the comparisons are moot)."""
    am = grains.terrain.added_mass
    assert am is not None
    r = grains.robot
    assert (r.motor_mass_kg, r.rod_mass_kg, r.foot_mass_kg) == (M_M, M_R, M_F)
    assert (r.spring_stiffness_n_per_m, r.foot_radius_m, r.gravity_m_per_s2) == (K_S, R, G)
    assert (am.recruitment_rate, am.shear_band_angle_deg) == (MU, 60.0)
    assert (am.volume_fraction, am.grain_density_kg_per_m3, am.surrounding_mass_factor) == (
        PHI, RHO, C_G)
    assert (am.penetration_stiffness_n_per_m, am.drag_factor, am.resistive_stress_n_per_m3) == (
        K_SH, B, SIGMA)


def test_full_cone_depth_by_hand(grains: ModelParams) -> None:
    # R tan(60 deg) / mu = 0.038 * 1.7320508 / 2 = 0.032909 m
    assert model.full_cone_depth(grains.robot, grains.terrain.added_mass) == pytest.approx(
        0.0329089653438, rel=1e-11)


@pytest.mark.parametrize("d", DEPTHS)
def test_cone_areas(grains: ModelParams, d: float) -> None:
    robot, am = grains.robot, grains.terrain.added_mass
    assert float(model.flat_area(robot, am, d)) == pytest.approx(a_flat_eq7(d), rel=1e-12,
                                                                  abs=1e-15)
    assert float(model.cone_area(robot, am, d)) == pytest.approx(a_cone_eq8(d), rel=1e-12,
                                                                  abs=1e-15)


def test_cone_areas_literal_values(grains: ModelParams) -> None:
    """Worked by hand at d = 10 mm: radius 38 - 2*10/tan60 = 26.453 mm."""
    robot, am = grains.robot, grains.terrain.added_mass
    r_flat = 0.038 - 2 * 0.010 / 1.7320508075688772
    assert r_flat == pytest.approx(0.0264529946, rel=1e-9)
    a_flat = 3.141592653589793 * r_flat**2  # 2.19836e-3 m^2
    assert float(model.flat_area(robot, am, 0.010)) == pytest.approx(2.19836e-3, rel=1e-5)
    assert float(model.flat_area(robot, am, 0.010)) == pytest.approx(a_flat, rel=1e-12)
    # cos 60 = 1/2, so A_cone = 2 (pi R^2 - A_flat) = 2 (4.53646e-3 - 2.19836e-3)
    assert float(model.cone_area(robot, am, 0.010)) == pytest.approx(4.67620e-3, rel=1e-5)
    # past the full cone: no flat part, A_cone = 2 pi R^2 = 9.07292e-3 m^2
    assert float(model.flat_area(robot, am, 0.040)) == 0.0
    assert float(model.cone_area(robot, am, 0.040)) == pytest.approx(9.07292e-3, rel=1e-5)


@pytest.mark.parametrize("d", DEPTHS)
def test_depth_integrals_equal_quadrature(grains: ModelParams, d: float) -> None:
    robot, am = grains.robot, grains.terrain.added_mass
    assert float(model.flat_volume(robot, am, d)) == pytest.approx(v_flat_quad(d), rel=1e-9,
                                                                    abs=1e-18)
    assert float(model.cone_volume(robot, am, d)) == pytest.approx(v_cone_quad(d), rel=1e-9,
                                                                    abs=1e-18)


def test_flat_volume_is_constant_past_full_cone(grains: ModelParams) -> None:
    """Below d_c the flat area is 0, so V_flat stops at the cone's volume pi R^2 d_c / 3."""
    robot, am = grains.robot, grains.terrain.added_mass
    cone_volume = math.pi * R**2 * D_C / 3.0  # a cone of base R and height d_c
    for d in (D_C, 0.04, 0.08, 0.5):
        assert float(model.flat_volume(robot, am, d)) == pytest.approx(cone_volume, rel=1e-12)
        assert float(model.added_mass(robot, am, d)) == pytest.approx(
            C_G * PHI * RHO * MU * cone_volume, rel=1e-12)
        assert float(model.added_mass_rate(robot, am, d, 1.0)) == 0.0


@pytest.mark.parametrize("d", [-0.01, -1e-6])
def test_above_the_surface_no_grain_force(grains: ModelParams, d: float) -> None:
    robot, am = grains.robot, grains.terrain.added_mass
    assert float(model.flat_volume(robot, am, d)) == 0.0
    assert float(model.cone_volume(robot, am, d)) == 0.0
    assert float(model.added_mass(robot, am, d)) == 0.0
    assert float(model.granular_static_force(robot, am, d)) == 0.0


@pytest.mark.parametrize("d", DEPTHS)
@pytest.mark.parametrize("speed", [0.0, 0.05, 0.4, 1.5])
def test_added_mass_and_forces(grains: ModelParams, d: float, speed: float) -> None:
    """Eqs 9-11 with the test's quadratures: m_g, mdot_g, F_static, F_drag = b mdot_g ddot."""
    robot, am = grains.robot, grains.terrain.added_mass
    m_g = C_G * PHI * RHO * MU * v_flat_quad(d)
    mdot_g = C_G * PHI * RHO * MU * a_flat_eq7(d) * speed if d > 0 else C_G * PHI * RHO * MU * (
        math.pi * R**2) * speed
    assert float(model.added_mass(robot, am, d)) == pytest.approx(m_g, rel=1e-9, abs=1e-15)
    assert float(model.added_mass_rate(robot, am, d, speed)) == pytest.approx(mdot_g, rel=1e-12,
                                                                              abs=1e-15)
    assert float(model.granular_static_force(robot, am, d)) == pytest.approx(
        f_static_test(d), rel=1e-9, abs=1e-12)
    assert float(model.granular_drag_force(robot, am, d, speed)) == pytest.approx(
        B * mdot_g * speed, rel=1e-12, abs=1e-15)


def test_granular_functions_accept_casadi_symbols(grains: ModelParams) -> None:
    """The same functions build CasADi expressions (the planner's exact derivatives)."""
    robot, am = grains.robot, grains.terrain.added_mass
    d, v = ca.SX.sym("d"), ca.SX.sym("v")
    f = ca.Function("f", [d, v], [model.granular_static_force(robot, am, d)
                                  + model.granular_drag_force(robot, am, d, v)])
    df = ca.Function("df", [d, v], [ca.jacobian(model.granular_static_force(robot, am, d), d)])
    for depth in (0.004, 0.02, 0.05):
        assert float(f(depth, 0.3)) == pytest.approx(
            f_static_test(depth) + B * C_G * PHI * RHO * MU * a_flat_eq7(depth) * 0.09, rel=1e-9)
        # dF_static/dd = k_sh A_flat / (pi R^2) + sigma A_cone (fundamental theorem of calculus)
        assert float(df(depth, 0.0)) == pytest.approx(
            K_SH * a_flat_eq7(depth) / (math.pi * R**2) + SIGMA * a_cone_eq8(depth), rel=1e-9)


# --- static sink depth -----------------------------------------------------


def bisect(f, lo: float, hi: float, tol: float = 1e-13) -> float:
    """The test's own root finder (plain bisection on a sign change)."""
    f_lo = f(lo)
    assert f_lo * f(hi) < 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if (f(mid) < 0.0) == (f_lo < 0.0):
            lo, f_lo = mid, f(mid)
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_static_sink_depth_is_root_of_quadrature_static_force(grains: ModelParams) -> None:
    weight = (M_M + M_R + M_F) * G
    depth = bisect(lambda d: f_static_test(d) - weight, 0.0, 0.1)
    assert 0.005 < depth < D_C  # sanity: a few millimetres, before the cone is complete
    assert model.static_sink_depth(grains) == pytest.approx(depth, abs=1e-11)
    rest = model.rest_state(grains)
    assert rest[4] == pytest.approx(-depth, abs=1e-11)


@pytest.mark.parametrize("factor", [0.25, 4.0])
def test_static_sink_depth_follows_resistive_stress(grains: ModelParams, factor: float) -> None:
    """Softer grains sink the robot deeper; the root moves as the test's own root does."""
    sigma = SIGMA * factor
    weight = (M_M + M_R + M_F) * G

    def residual(d: float) -> float:
        return K_SH * v_flat_quad(d) / (math.pi * R**2) + sigma * v_cone_quad(d) - weight

    depth = bisect(residual, 0.0, 0.2)
    scaled = grains.scaled({"terrain.resistive_stress_n_per_m3": factor})
    assert model.static_sink_depth(scaled) == pytest.approx(depth, abs=1e-11)
    assert (depth > model.static_sink_depth(grains)) == (factor < 1.0)


def test_rigid_rest_state_by_hand(rigid: ModelParams) -> None:
    """Foot on the ground, spring compressed by (m_m + m_r) g / k_s, integrator holding m_m g."""
    x = model.rest_state(rigid)
    l0 = rigid.robot.spring_rest_length_m
    assert x[4] == 0.0
    assert x[2] == pytest.approx(l0 - (M_M + M_R) * G / K_S, rel=1e-12)
    assert x[0] == pytest.approx(x[2], abs=1e-15)  # extension = z_d0 = 0
    k_m = rigid.drive.force_constant_n_per_a
    v_i = rigid.drive.velocity_integral_gain_a_per_m
    assert k_m * v_i * x[6] == pytest.approx(M_M * G, rel=1e-12)  # F_m = m_m g
    assert x[1] == x[3] == x[5] == 0.0


# --- phase dynamics against eqs 1-6 by hand -----------------------------------

STATE = [0.071, 0.35, 0.062, -0.21, -0.004, -0.12, 0.0012]  # arbitrary, inside every guard
CMD = (0.006, 0.4, 3.0)  # z_d, zdot_d, zddot_d


def _hand_terms(p: ModelParams, x: list[float], foot_speed: float) -> tuple[float, float]:
    """F_m (eqs 5-6, unsaturated) and F_s (eq 4) typed in from the paper."""
    d, r = p.drive, p.robot
    z_m, zd_m, z_r, zd_r, z_f, _, e = x
    v_err = d.gain_multiplier * (
        d.position_gain_per_s * (CMD[0] - (z_m - z_r)) + d.velocity_feedforward * CMD[1]
    ) - (zd_m - zd_r)
    f_m = d.force_constant_n_per_a * (d.velocity_gain_a_s_per_m * v_err
                                      + d.velocity_integral_gain_a_per_m * e
                                      + d.acceleration_feedforward_a_s2_per_m * CMD[2])
    f_s = K_S * (z_f - z_r + r.spring_rest_length_m) - r.spring_damping_n_s_per_m * (
        zd_r - foot_speed)
    return f_m, f_s


@pytest.mark.parametrize("phase", ["stance", "hold", "penetration", "flight"])
def test_phase_dynamics_by_hand(grains: ModelParams, phase: str) -> None:
    p = replace(grains, drive=replace(grains.drive, velocity_feedforward=0.3,
                                      acceleration_feedforward_a_s2_per_m=0.01))
    foot_fixed = phase in ("stance", "hold")
    f_m, f_s = _hand_terms(p, STATE, 0.0 if foot_fixed else STATE[5])
    xdot, forces = model.phase_dynamics(p, phase, STATE, *CMD, saturate=False)
    xdot = [float(v) for v in xdot]
    assert float(forces.motor) == pytest.approx(f_m, rel=1e-12)
    assert float(forces.spring) == pytest.approx(f_s, rel=1e-12)
    assert xdot[1] == pytest.approx(f_m / M_M - G, rel=1e-12)  # eq 1
    assert xdot[3] == pytest.approx((-f_m + f_s) / M_R - G, rel=1e-12)  # eq 2
    assert xdot[0] == STATE[1] and xdot[2] == STATE[3]
    if foot_fixed:
        assert xdot[4] == 0.0 and xdot[5] == 0.0  # eq 3
    elif phase == "flight":
        assert xdot[5] == pytest.approx(-f_s / M_F - G, rel=1e-12)  # DESIGN: m_f, not m_r
    else:
        d, dd = -STATE[4], -STATE[5]
        m_g = C_G * PHI * RHO * MU * v_flat_quad(d)
        drag = B * C_G * PHI * RHO * MU * a_flat_eq7(d) * dd * dd
        expected = (f_static_test(d) + drag - f_s - M_F * G) / (M_F + m_g)
        assert xdot[5] == pytest.approx(expected, rel=1e-9)


def test_velocity_error_state_by_hand(rigid: ModelParams) -> None:
    """edot_int = v_err of eq 5 (the integrator of eq 6)."""
    xdot, forces = model.phase_dynamics(rigid, "stance", STATE, *CMD, saturate=False)
    d = rigid.drive
    v_err = d.position_gain_per_s * (CMD[0] - (STATE[0] - STATE[2])) + d.velocity_feedforward * \
        CMD[1] - (STATE[1] - STATE[3])
    assert float(xdot[6]) == pytest.approx(v_err, rel=1e-12)
    assert float(forces.v_err) == pytest.approx(v_err, rel=1e-12)


@pytest.mark.parametrize("demand_sign", [1.0, -1.0])
def test_current_limit_saturates_force(rigid: ModelParams, demand_sign: float) -> None:
    """A huge velocity error demands far more than 46 N; the drive delivers K_m I_peak."""
    x = [0.0, -demand_sign * 5.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    _, sat = model.phase_dynamics(rigid, "stance", x, 0.0, 0.0, saturate=True)
    _, raw = model.phase_dynamics(rigid, "stance", x, 0.0, 0.0, saturate=False)
    assert abs(float(raw.motor)) > 100.0
    assert float(sat.motor) == pytest.approx(demand_sign * 3.81 * 12.07, rel=1e-12)
    assert abs(float(sat.motor)) <= 46.0


# --- locked actuator: the body-on-spring frequency ------------------------------


def test_locked_actuator_linearisation_frequency(rigid: ModelParams) -> None:
    """Lock the actuator (z_m - z_r constant) by giving F_m the constraint force.

    zddot_m = zddot_r in eqs 1-2 needs F_m = F_s m_m / (m_m + m_r). With that
    force as the ``motor_force`` override, motor and rod move as one mass on
    the spring; the Jacobian of the model's stance dynamics in (z_r, zdot_r)
    must then have eigenvalues +-i sqrt(k_s / (m_m + m_r)) (c_s = 0, undamped),
    and with the shipped damping -c_s/2M +- i sqrt(k_s/M - (c_s/2M)^2).
    """
    for damping_factor in (0.0, 1.0):
        p = rigid.scaled({"robot.spring_damping_n_s_per_m": damping_factor})
        x = ca.SX.sym("x", model.N_STATES)
        f_s = model.spring_force(p.robot, x[2], x[3], x[4], 0.0)
        lock = f_s * M_M / (M_M + M_R)
        xdot, _ = model.phase_dynamics(p, "stance", x, 0.0, 0.0, motor_force=lock)
        xdot = ca.vertcat(*xdot)
        jac = ca.Function("j", [x], [ca.jacobian(xdot, x)])(model.rest_state(p)).full()
        # rod subsystem: the motor follows it rigidly (its rows equal the rod's)
        assert np.allclose(jac[1], jac[3], atol=1e-9)
        eig = np.linalg.eigvals(jac[np.ix_([2, 3], [2, 3])])
        m_total = M_M + M_R
        c = p.robot.spring_damping_n_s_per_m
        omega_d = math.sqrt(K_S / m_total - (c / (2 * m_total)) ** 2)
        assert np.sort(eig.imag) == pytest.approx([-omega_d, omega_d], rel=1e-12)
        assert eig.real == pytest.approx([-c / (2 * m_total)] * 2, abs=1e-12)
    # the undamped frequency in hertz, as the issue states it
    assert math.sqrt(K_S / (M_M + M_R)) / (2 * math.pi) == pytest.approx(7.8823, rel=1e-4)


# --- closed-loop stability of the shipped gains ---------------------------------


def _jacobian_at_rest(p: ModelParams, phase: str) -> np.ndarray:
    x = ca.SX.sym("x", model.N_STATES)
    xdot, _ = model.phase_dynamics(p, phase, x, 0.0, 0.0, 0.0)
    jac = ca.Function("j", [x], [ca.jacobian(ca.vertcat(*xdot), x)])
    return jac(model.rest_state(p)).full()


# Foot-fixed phases: drop z_f, zdot_f (their rows are identically 0).
_FOOT_FIXED = [0, 1, 2, 3, 6]
_ALL = list(range(model.N_STATES))


@pytest.mark.parametrize(
    ("terrain", "phase", "states"),
    [("rigid", "stance", _FOOT_FIXED), ("poppy_seeds", "hold", _FOOT_FIXED),
     ("poppy_seeds", "penetration", _ALL)],
)
def test_shipped_gains_give_stable_closed_loop(terrain: str, phase: str, states: list[int]
                                               ) -> None:
    p = load_model_params(terrain)
    x_rest = np.array(model.rest_state(p))
    xdot, _ = model.phase_dynamics(p, phase, list(x_rest), 0.0, 0.0, 0.0)
    assert np.allclose([float(v) for v in xdot], 0.0, atol=1e-9)  # rest is an equilibrium
    jac = _jacobian_at_rest(p, phase)
    if states is _FOOT_FIXED:
        assert not jac[[4, 5]].any()
    eig = np.linalg.eigvals(jac[np.ix_(states, states)])
    assert len(eig) == len(states)
    assert np.all(eig.real < 0.0), f"unstable or marginal modes: {eig[eig.real >= 0]}"


def test_eigenvalue_check_can_fail(rigid: ModelParams) -> None:
    """The stability check is not vacuous: a velocity loop too slow for its position loop.

    A cascade needs the inner (velocity) loop well faster than the outer one:
    the extension's velocity loop runs at K_m V_P (1/m_m + 1/m_r) ~ 1600 1/s
    for the shipped gains against P_P = 300 1/s. With V_P / 30 it is ~54 1/s,
    far below P_P, and the loop must be unstable. (Aside, not asserted: with
    c_s = 0 the shipped gains leave the body-on-spring mode at about +0.19 1/s;
    the loop's stability rests on the spring damping.)
    """
    p = rigid.scaled({"drive.velocity_gain_a_s_per_m": 1.0 / 30.0})
    eig = np.linalg.eigvals(_jacobian_at_rest(p, "stance")[np.ix_(_FOOT_FIXED, _FOOT_FIXED)])
    assert np.max(eig.real) > 1.0


# --- flight: ballistic CoM and energy --------------------------------------------

TAKEOFF = [0.095, 1.10, 0.088, 0.70, 0.030, 0.45, 0.0016]


def _flight_rhs(p: ModelParams):
    """A scipy RHS of the model's flight dynamics under a sine command, plus the motor work."""
    x = ca.SX.sym("x", model.N_STATES)
    t = ca.SX.sym("t")
    w = 2 * math.pi * 15.0
    z_d, zd_d, zdd_d = 0.01 * ca.sin(w * t), 0.01 * w * ca.cos(w * t), -0.01 * w * w * ca.sin(
        w * t)
    xdot, forces = model.phase_dynamics(p, "flight", x, z_d, zd_d, zdd_d, saturate=False)
    power = forces.motor * (x[1] - x[3])  # the actuator's work rate on motor and rod
    f = ca.Function("f", [t, x], [ca.vertcat(*xdot, power)])

    def rhs(time: float, y: np.ndarray) -> np.ndarray:
        return np.asarray(f(time, y[:-1])).ravel()

    return rhs


def _com(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = M_M + M_R + M_F
    return ((M_M * y[0] + M_R * y[2] + M_F * y[4]) / m, (M_M * y[1] + M_R * y[3] + M_F * y[5]) / m)


def test_flight_com_is_ballistic_to_closed_form_apex(rigid: ModelParams) -> None:
    """Internal forces cancel in flight: CoM(t) = z0 + v0 t - g t^2 / 2, apex v0^2 / 2g at v0/g."""
    _, v0 = _com(np.array(TAKEOFF))
    z0, _ = _com(np.array(TAKEOFF))
    t_apex = v0 / G
    t_eval = np.linspace(0.0, t_apex, 41)
    sol = solve_ivp(_flight_rhs(rigid), (0.0, t_apex), [*TAKEOFF, 0.0], method="DOP853",
                    rtol=1e-11, atol=1e-13, t_eval=t_eval)
    assert sol.success
    com, com_v = _com(sol.y)
    assert com == pytest.approx(z0 + v0 * t_eval - 0.5 * G * t_eval**2, abs=1e-9)
    assert com_v[-1] == pytest.approx(0.0, abs=1e-9)
    assert com[-1] - z0 == pytest.approx(v0**2 / (2 * G), rel=1e-8)
    # the bodies themselves are not ballistic (the drive and spring act between them)
    assert np.max(np.abs(sol.y[5] - (TAKEOFF[5] - G * t_eval))) > 1e-3


def test_flight_energy_balance_without_damping(rigid: ModelParams) -> None:
    """c_s = 0: kinetic + gravitational + spring energy changes only by the actuator's work."""
    p = rigid.scaled({"robot.spring_damping_n_s_per_m": 0.0})
    l0 = p.robot.spring_rest_length_m
    t_end = 0.08
    sol = solve_ivp(_flight_rhs(p), (0.0, t_end), [*TAKEOFF, 0.0], method="DOP853",
                    rtol=1e-11, atol=1e-13, dense_output=True)
    assert sol.success
    y = sol.sol(np.linspace(0.0, t_end, 81))

    def energy(s: np.ndarray) -> np.ndarray:
        kinetic = 0.5 * (M_M * s[1] ** 2 + M_R * s[3] ** 2 + M_F * s[5] ** 2)
        potential = G * (M_M * s[0] + M_R * s[2] + M_F * s[4])
        spring = 0.5 * K_S * (s[4] - s[2] + l0) ** 2
        return kinetic + potential + spring

    change = energy(y) - energy(y[:, :1])
    work = y[7]
    assert np.max(np.abs(work)) > 0.05  # the drive really works (J), so the balance is tested
    assert change == pytest.approx(work, abs=1e-8)
    # with the shipped damping the spring dissipates: the balance no longer holds
    sol_d = solve_ivp(_flight_rhs(rigid), (0.0, t_end), [*TAKEOFF, 0.0], method="DOP853",
                      rtol=1e-11, atol=1e-13)
    y_d = sol_d.y[:, -1:]
    assert (energy(y_d) - energy(np.array(TAKEOFF)[:, None]))[0] < y_d[7, 0] - 1e-4


def test_unknown_phase_is_an_error(rigid: ModelParams) -> None:
    with pytest.raises(ValueError, match="unknown phase 'swim'"):
        model.phase_dynamics(rigid, "swim", STATE, 0.0, 0.0)


def test_penetration_on_rigid_terrain_is_an_error(rigid: ModelParams) -> None:
    with pytest.raises(ValueError, match="no granular model"):
        model.phase_dynamics(rigid, "penetration", STATE, 0.0, 0.0)
