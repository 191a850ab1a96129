"""The hopper + drive loop + terrain model, written once for planner and simulator.

Every function takes CasADi symbols (SX/MX) or plain floats and returns
expressions of the same kind, so the collocation NLP gets exact derivatives
and the simulator integrates the very same right-hand side. Equation numbers
are the paper's; DESIGN.md section 3 fixes its typos (foot in flight driven by
F_s / m_f; granular foot equation with m_f + m_g on the left).

Coordinates: z up, SI units. ``z_f`` is the foot height above the undisturbed
ground surface (negative when sunk into grains), ``z_r - z_f`` is the spring
length, ``z_m - z_r`` the actuator extension the drive tracks to z_d.

State vector (same for every phase): ``x = [z_m, zdot_m, z_r, zdot_r, z_f,
zdot_f, e_int]``. Phases: ``stance`` (rigid ground, foot fixed), ``hold``
(foot held still by the grains: load between 0 and the static granular force),
``penetration`` (foot ploughing down, added-mass dynamics), ``flight``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
from scipy.optimize import brentq

from terrain_jump.params import AddedMassParams, DriveParams, ModelParams, RobotParams

STATE_NAMES: tuple[str, ...] = ("z_m", "zdot_m", "z_r", "zdot_r", "z_f", "zdot_f", "e_int")
N_STATES = len(STATE_NAMES)
PHASES: tuple[str, ...] = ("stance", "hold", "penetration", "flight")
FOOT_FIXED_PHASES = ("stance", "hold")

Expr = Any  # a CasADi SX/MX/DM expression or a float


# --- hopper and drive (eqs 1-6) ---------------------------------------------


def spring_force(robot: RobotParams, z_r: Expr, zdot_r: Expr, z_f: Expr, zdot_f: Expr) -> Expr:
    """F_s on the rod (the foot feels -F_s), eq 4: k_s (z_f - z_r + l0) - c_s (zdot_r - zdot_f)."""
    return robot.spring_stiffness_n_per_m * (
        z_f - z_r + robot.spring_rest_length_m
    ) - robot.spring_damping_n_s_per_m * (zdot_r - zdot_f)


def velocity_error(
    drive: DriveParams,
    extension: Expr,
    extension_rate: Expr,
    z_d: Expr,
    zdot_d: Expr,
) -> Expr:
    """v_err of eq 5, with the drive's position-loop gain multiplier G.

    v_err = G (P_P (z_d - (z_m - z_r)) + V_ff zdot_d) - (zdot_m - zdot_r).
    """
    commanded_velocity = drive.gain_multiplier * (
        drive.position_gain_per_s * (z_d - extension) + drive.velocity_feedforward * zdot_d
    )
    return commanded_velocity - extension_rate


def motor_force_demand(drive: DriveParams, v_err: Expr, e_int: Expr, zddot_d: Expr) -> Expr:
    """F_m before the current limit, eq 6 plus acceleration feed-forward.

    F_m = K_m (V_P v_err + V_I e_int + A_ff zddot_d).
    """
    return drive.force_constant_n_per_a * (
        drive.velocity_gain_a_s_per_m * v_err
        + drive.velocity_integral_gain_a_per_m * e_int
        + drive.acceleration_feedforward_a_s2_per_m * zddot_d
    )


def saturate_force(drive: DriveParams, force: Expr) -> Expr:
    """The drive's current limit: |F_m| <= K_m * I_peak."""
    limit = drive.peak_force_n
    return ca.fmin(ca.fmax(force, -limit), limit)


# --- granular terrain (eqs 7-11), closed form over depth d = z_f0 - z_f ------


def cone_slope(am: AddedMassParams) -> float:
    """mu / tan(theta): how fast the flat area's radius shrinks with depth (eq 7)."""
    return am.recruitment_rate / math.tan(math.radians(am.shear_band_angle_deg))


def full_cone_depth(robot: RobotParams, am: AddedMassParams) -> float:
    """d_c = R tan(theta) / mu: below it the cone is complete and A_flat = 0."""
    return robot.foot_radius_m / cone_slope(am)


def _flat_radius(robot: RobotParams, am: AddedMassParams, depth: Expr) -> Expr:
    """Radius of the still-flat part of the foot's footprint, clamped at 0 (eq 7)."""
    return ca.fmax(robot.foot_radius_m - cone_slope(am) * ca.fmax(depth, 0.0), 0.0)


def flat_area(robot: RobotParams, am: AddedMassParams, depth: Expr) -> Expr:
    """A_flat(d) = pi max(R - mu d / tan(theta), 0)^2, eq 7 with the cone clamp."""
    return math.pi * _flat_radius(robot, am, depth) ** 2


def cone_area(robot: RobotParams, am: AddedMassParams, depth: Expr) -> Expr:
    """A_cone(d) = (pi R^2 - A_flat(d)) / cos(theta), eq 8."""
    foot_area = math.pi * robot.foot_radius_m**2
    return (foot_area - flat_area(robot, am, depth)) / math.cos(
        math.radians(am.shear_band_angle_deg)
    )


def flat_volume(robot: RobotParams, am: AddedMassParams, depth: Expr) -> Expr:
    """V_flat(d) = int_0^d A_flat: pi (R^3 - r(d)^3) / (3 a), a = mu / tan(theta).

    Constant past the full-cone depth, where the flat radius r(d) is 0.
    """
    a = cone_slope(am)
    r = _flat_radius(robot, am, depth)
    return math.pi * (robot.foot_radius_m**3 - r**3) / (3.0 * a)


def cone_volume(robot: RobotParams, am: AddedMassParams, depth: Expr) -> Expr:
    """V_cone(d) = int_0^d A_cone = (pi R^2 d - V_flat(d)) / cos(theta)."""
    foot_area = math.pi * robot.foot_radius_m**2
    d = ca.fmax(depth, 0.0)
    return (foot_area * d - flat_volume(robot, am, depth)) / math.cos(
        math.radians(am.shear_band_angle_deg)
    )


def added_mass(robot: RobotParams, am: AddedMassParams, depth: Expr) -> Expr:
    """m_g(d) = c_g phi rho mu V_flat(d), eq 9 (no state needed)."""
    return (
        am.surrounding_mass_factor
        * am.volume_fraction
        * am.grain_density_kg_per_m3
        * am.recruitment_rate
        * flat_volume(robot, am, depth)
    )


def added_mass_rate(
    robot: RobotParams, am: AddedMassParams, depth: Expr, depth_rate: Expr
) -> Expr:
    """mdot_g = c_g phi rho mu A_flat(d) ddot, eq 10."""
    return (
        am.surrounding_mass_factor
        * am.volume_fraction
        * am.grain_density_kg_per_m3
        * am.recruitment_rate
        * flat_area(robot, am, depth)
        * depth_rate
    )


def granular_static_force(robot: RobotParams, am: AddedMassParams, depth: Expr) -> Expr:
    """Hydrostatic part of eq 11: k_sh V_flat / (pi R^2) + sigma_rft V_cone (upward)."""
    foot_area = math.pi * robot.foot_radius_m**2
    return am.penetration_stiffness_n_per_m * flat_volume(
        robot, am, depth
    ) / foot_area + am.resistive_stress_n_per_m3 * cone_volume(robot, am, depth)


def granular_drag_force(
    robot: RobotParams, am: AddedMassParams, depth: Expr, depth_rate: Expr
) -> Expr:
    """Inertial drag of eq 11: b mdot_g ddot (upward while penetrating, ddot >= 0).

    Written b mdot_g |ddot|: equal to eq 11 wherever the model is valid
    (ddot >= 0), and opposing the motion if an integrator step overshoots the
    foot-stop event, instead of accelerating an upward-moving foot.
    """
    return am.drag_factor * added_mass_rate(robot, am, depth, depth_rate) * ca.fabs(depth_rate)


def static_sink_depth(params: ModelParams) -> float:
    """Rest depth on granular terrain: the root of F_static(d) = (m_m + m_r + m_f) g.

    0 on rigid terrain. The static force grows without bound with depth, so
    the root exists and is unique (F_static is increasing).
    """
    terrain = params.terrain
    if not terrain.is_granular:
        return 0.0
    assert terrain.added_mass is not None
    robot, am = params.robot, terrain.added_mass
    weight = robot.total_mass_kg * robot.gravity_m_per_s2

    def residual(d: float) -> float:
        return float(granular_static_force(robot, am, d)) - weight

    upper = 1e-3
    while residual(upper) < 0.0:
        upper *= 2.0
        if upper > 10.0:
            raise ValueError("the grains cannot carry the robot's weight above 10 m depth")
    return float(brentq(residual, 0.0, upper, xtol=1e-15, rtol=1e-14))


# --- phase dynamics ---------------------------------------------------------


@dataclass
class Forces:
    """Force terms of one evaluation (all upward-positive, SI)."""

    motor: Expr  # F_m acting up on the motor block (down on the rod)
    spring: Expr  # F_s on the rod
    ground: Expr  # force of the terrain on the foot
    v_err: Expr  # velocity error of the drive loop


def phase_dynamics(
    params: ModelParams,
    phase: str,
    x: Expr,
    z_d: Expr,
    zdot_d: Expr,
    zddot_d: Expr = 0.0,
    *,
    motor_force: Expr | None = None,
    saturate: bool = True,
) -> tuple[Expr, Forces]:
    """xdot = f(x, command) in one phase, and the force terms.

    ``motor_force`` overrides F_m (the NLP may carry it as a variable, tied to
    eq 6 by a constraint); otherwise F_m follows eq 6, saturated at the
    current limit when ``saturate``.
    """
    if phase not in PHASES:
        raise ValueError(f"unknown phase {phase!r}; phases are {PHASES}")
    robot, drive, terrain = params.robot, params.drive, params.terrain
    g = robot.gravity_m_per_s2
    z_m, zdot_m, z_r, zdot_r, z_f, zdot_f, e_int = (x[i] for i in range(N_STATES))
    if phase in FOOT_FIXED_PHASES:
        zdot_f = 0.0 * zdot_f  # the foot does not move (keeps the expression type)

    v_err = velocity_error(drive, z_m - z_r, zdot_m - zdot_r, z_d, zdot_d)
    if motor_force is None:
        motor_force = motor_force_demand(drive, v_err, e_int, zddot_d)
        if saturate:
            motor_force = saturate_force(drive, motor_force)
    f_s = spring_force(robot, z_r, zdot_r, z_f, zdot_f)

    zddot_m = motor_force / robot.motor_mass_kg - g  # eq 1
    zddot_r = (-motor_force + f_s) / robot.rod_mass_kg - g  # eq 2
    if phase in FOOT_FIXED_PHASES:
        zddot_f = 0.0 * zddot_m  # eq 3 (rigid stance) and the grains' hold
        ground = f_s + robot.foot_mass_kg * g
    elif phase == "flight":
        zddot_f = -f_s / robot.foot_mass_kg - g  # DESIGN.md: F_s / m_f, not m_r
        ground = 0.0 * zddot_m
    else:  # penetration
        am = terrain.added_mass
        if am is None:
            raise ValueError(f"terrain {terrain.name!r} has no granular model for penetration")
        depth, depth_rate = -z_f, -zdot_f
        m_g = added_mass(robot, am, depth)
        static = granular_static_force(robot, am, depth)
        drag = granular_drag_force(robot, am, depth, depth_rate)
        # (m_f + m_g) zddot_f = F_static + F_drag - F_s - m_f g (DESIGN.md section 3)
        zddot_f = (static + drag - f_s - robot.foot_mass_kg * g) / (robot.foot_mass_kg + m_g)
        ground = static + drag - m_g * zddot_f  # F_g of eq 11
    xdot = [zdot_m, zddot_m, zdot_r, zddot_r, zdot_f, zddot_f, v_err]
    return xdot, Forces(motor=motor_force, spring=f_s, ground=ground, v_err=v_err)


def ground_load(params: ModelParams, x: Expr) -> Expr:
    """Load the foot puts on the ground while it stands still: F_s + m_f g (>= 0 in contact)."""
    robot = params.robot
    f_s = spring_force(robot, x[2], x[3], x[4], 0.0)
    return f_s + robot.foot_mass_kg * robot.gravity_m_per_s2


def com_velocity(robot: RobotParams, x: Expr) -> Expr:
    """Total momentum / total mass; the CoM apex is where it crosses zero in flight."""
    return (
        robot.motor_mass_kg * x[1] + robot.rod_mass_kg * x[3] + robot.foot_mass_kg * x[5]
    ) / robot.total_mass_kg


def com_height(robot: RobotParams, x: Expr) -> Expr:
    """Mass-weighted height of the three bodies' reference points."""
    return (
        robot.motor_mass_kg * x[0] + robot.rod_mass_kg * x[2] + robot.foot_mass_kg * x[4]
    ) / robot.total_mass_kg


def rest_state(params: ModelParams, *, z_d0: float = 0.0) -> list[float]:
    """Static equilibrium on the terrain with the drive settled at z_d0.

    Foot sunk to the static depth (0 on rigid ground); spring carrying the
    motor and rod; the integrator holding the motor's weight (v_err = 0).
    """
    robot, drive = params.robot, params.drive
    g = robot.gravity_m_per_s2
    z_f = -static_sink_depth(params)
    spring_length = robot.spring_rest_length_m - (
        (robot.motor_mass_kg + robot.rod_mass_kg) * g / robot.spring_stiffness_n_per_m
    )
    z_r = z_f + spring_length
    weight_force = robot.motor_mass_kg * g  # what F_m must supply at rest
    if drive.velocity_integral_gain_a_per_m > 0.0:
        # The integrator carries the weight; v_err = 0, so the extension equals z_d0.
        e_int = weight_force / (
            drive.force_constant_n_per_a * drive.velocity_integral_gain_a_per_m
        )
        extension = z_d0
    else:
        # No integrator: a standing velocity error carries it, so the extension lags z_d0.
        e_int = 0.0
        v_err = weight_force / (drive.force_constant_n_per_a * drive.velocity_gain_a_s_per_m)
        extension = z_d0 - v_err / (drive.gain_multiplier * drive.position_gain_per_s)
    z_m = z_r + extension
    return [z_m, 0.0, z_r, 0.0, z_f, 0.0, e_int]


def initial_phase(params: ModelParams) -> str:
    """The phase the robot rests in: rigid stance, or held by the grains."""
    return "hold" if params.terrain.is_granular else "stance"
