"""The settling after the last contact change, in closed form.

Once the command holds its final value and the foot stands still (rigid stance, or
held by the grains at the depth the landing left it), the model is linear and time
invariant in the moving states (z_m, zdot_m, z_r, zdot_r, e_int): eqs 1, 2, 4-6 are
affine in them, the foot's z_f is a constant, and without an active current limit
nothing else enters. The rest of the motion is then x(t) = x_eq + V exp(L (t - t0))
V^-1 (x(t0) - x_eq) (L, V the eigenvalues and eigenvectors of the system matrix),
the exact solution of the same equations CVODES integrates.

It is valid only while no event fires and (with the current limit) the drive does
not saturate: :func:`linear_settling` returns it only when, for every guard of the
phase and for |F_m|, the largest value the remaining motion can reach, bounded by the
sum of the modes' present amplitudes (each decays: Re L < 0), stays on the safe side.
That bound is rigorous for all later times, so a run can go on in closed form, on the
same sample grid, and reach the same rest time and settled state as the integration
would, in a fraction of the time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from terrain_jump import model
from terrain_jump.params import ModelParams

FloatArray = NDArray[np.float64]

__all__ = ["LinearSettling", "driven_motion", "linear_settling"]

# The moving states of a foot-fixed phase (z_f and zdot_f are constants there).
MOVING = (0, 1, 2, 3, 6)
# Modal decompositions worse conditioned than this are not trusted (a defective matrix).
_MAX_CONDITION = 1e8


@dataclass(frozen=True)
class LinearSettling:
    """The closed-form motion from (t0, x0) on, in one foot-fixed phase."""

    t0_s: float
    x0: FloatArray  # the full state at t0
    equilibrium: FloatArray  # the full static equilibrium under the held command
    eigenvalues: NDArray[np.complex128]
    modes: NDArray[np.complex128]  # columns: eigenvectors scaled by their amplitudes
    force0: FloatArray  # F_m, F_s, ground force at x0
    force_jacobian: FloatArray  # their derivatives by the state (affine here)

    def states(self, time_s: FloatArray) -> FloatArray:
        """The full states (rows as model.STATE_NAMES) at ``time_s`` (>= t0)."""
        tau = np.asarray(time_s, dtype=float) - self.t0_s
        exponent = np.outer(self.eigenvalues, tau)  # modes x samples
        # A fast mode long gone would underflow to subnormals (slow); e^-200 is 0 here.
        exponent.real = np.maximum(exponent.real, -200.0)
        growth = np.exp(exponent)
        out = np.repeat(self.x0[:, None], len(tau), axis=1)
        # einsum, not @: a 5 x 5 complex product by BLAS costs ten times more (threads)
        out[list(MOVING), :] = self.equilibrium[list(MOVING), None] + np.real(
            np.einsum("ij,jk->ik", self.modes, growth))
        return out

    def forces(self, states: FloatArray) -> FloatArray:
        """F_m, F_s and the ground force (rows) at closed-form ``states`` (affine in the
        state with the command held and no current limit active)."""
        return self.force0[:, None] + np.einsum("ij,jk->ik", self.force_jacobian,
                                                 states - self.x0[:, None])


@lru_cache(maxsize=32)
def _linear_parts(params: ModelParams, phase: str, saturate: bool) -> ca.Function:
    """(x, z_d) -> (xdot, d xdot/dx, guards, d guards/dx, F_m, dF_m/dx) with the command
    held at z_d (zdot_d = zddot_d = 0)."""
    from terrain_jump.simulation.plant import _guards  # the plant's own guard expressions

    x = ca.SX.sym("x", model.N_STATES)
    z_d = ca.SX.sym("z_d")
    # Without the limit: the bound below proves it inactive when the run applies it.
    xdot, forces = model.phase_dynamics(params, phase, x, z_d, 0.0, 0.0, saturate=False)
    xdot_v = ca.vertcat(*xdot)
    guards = ca.vertcat(*_guards(params, phase, x, ca.SX(0.0)))
    force_v = ca.vertcat(forces.motor, forces.spring, forces.ground)
    return ca.Function(
        f"settling_{phase}_{int(saturate)}", [x, z_d],
        [xdot_v, ca.jacobian(xdot_v, x), guards, ca.jacobian(guards, x), force_v,
         ca.jacobian(force_v, x)])


def linear_settling(params: ModelParams, phase: str, t0_s: float, x0: FloatArray,
                    z_d_m: float, *, saturate: bool) -> LinearSettling | None:
    """The closed-form motion from state ``x0`` at ``t0_s`` in the foot-fixed ``phase``
    with the command held at ``z_d_m``, or None when it is not certain to hold for all
    later times: a guard could reach 0 (an event fires below minus a small tolerance;
    this asks for more) or, when
    ``saturate``, the current limit could be reached, or the system is not stable."""
    if phase not in model.FOOT_FIXED_PHASES:
        return None
    x0 = np.asarray(x0, dtype=float)
    parts = _linear_parts(params, phase, saturate)
    xdot, jac, g, g_jac, f_m, f_jac = (np.array(v, dtype=float) for v in parts(x0, z_d_m))
    idx = list(MOVING)
    a = jac[np.ix_(idx, idx)]
    b = xdot.ravel()[idx] - a @ x0[idx]  # affine: xdot = A x + b (z_f enters b)
    eigenvalues, vectors = np.linalg.eig(a)
    if not np.all(eigenvalues.real < 0.0) or np.linalg.cond(vectors) > _MAX_CONDITION:
        return None
    eq_moving = np.linalg.solve(a, -b)
    deviation = x0[idx] - eq_moving
    amplitudes = np.linalg.solve(vectors, deviation.astype(complex))
    modes = vectors * amplitudes[None, :]
    equilibrium = x0.copy()
    equilibrium[idx] = eq_moving

    def bound(w: FloatArray) -> float:  # largest future |w . (x - x_eq)|
        return float(np.sum(np.abs(w[idx] @ modes)))

    g_eq = g.ravel() + g_jac @ (equilibrium - x0)
    for k in range(len(g_eq)):
        if g_eq[k] - bound(g_jac[k]) <= 0.0:
            return None
    if saturate:
        f_eq = float(f_m.ravel()[0] + f_jac[0] @ (equilibrium - x0))
        if abs(f_eq) + bound(f_jac[0]) >= params.drive.peak_force_n:
            return None
    return LinearSettling(float(t0_s), x0, equilibrium, eigenvalues, modes, f_m.ravel(),
                          f_jac)


# --- a foot-fixed phase under a moving command -------------------------------------------


@lru_cache(maxsize=32)
def _driven_parts(params: ModelParams, phase: str) -> ca.Function:
    """(x, [z_d, zdot_d, zddot_d]) -> (xdot, d xdot/dx, d xdot/du, guards, d guards/dx),
    without the current limit."""
    from terrain_jump.simulation.plant import _guards  # the plant's own guard expressions

    x = ca.SX.sym("x", model.N_STATES)
    u = ca.SX.sym("u", 3)
    xdot, _ = model.phase_dynamics(params, phase, x, u[0], u[1], u[2], saturate=False)
    xdot_v = ca.vertcat(*xdot)
    guards = ca.vertcat(*_guards(params, phase, x, ca.SX(0.0)))
    return ca.Function(f"driven_{phase}", [x, u],
                       [xdot_v, ca.jacobian(xdot_v, x), ca.jacobian(xdot_v, u), guards,
                        ca.jacobian(guards, x)])


def driven_motion(params: ModelParams, phase: str, t0_s: float, x0: FloatArray,
                  time_s: ArrayLike, breaks_s: FloatArray, coefficients: FloatArray,
                  guard_tolerances: FloatArray) -> FloatArray | None:
    """The states (columns) at ``time_s`` (increasing, after t0) from ``x0`` at t0 in the
    foot-fixed ``phase`` without a current limit, under the command's cubic pieces
    (``breaks_s``: its sample times, ``coefficients``: c0..c3 per piece as
    :meth:`HermiteCommand.coefficients`; held after the last sample). Exact: on each
    piece the motion is a cubic particular solution (x_p' = A x_p + B u(s) + b, solved
    coefficient by coefficient) plus the decaying modes. None when a guard falls below
    minus its tolerance at one of the samples (an event: the caller integrates that
    part, and locates it, instead; the plant too sees events on such a grid only) or
    the system matrix is not diagonalisable and stable."""
    if phase not in model.FOOT_FIXED_PHASES:
        return None
    times = np.asarray(time_s, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    idx = list(MOVING)
    k0 = int(np.clip(np.searchsorted(breaks_s, t0_s, side="right") - 1, 0, len(breaks_s) - 1))
    u0 = _piece_input(breaks_s, coefficients, k0, t0_s)
    xdot, jx, ju, g, gx = (np.array(v, dtype=float) for v in _driven_parts(params, phase)(
        x0, u0))
    a = jx[np.ix_(idx, idx)]
    b_u = ju[idx, :]
    b = xdot.ravel()[idx] - a @ x0[idx] - b_u @ u0
    eigenvalues, vectors = np.linalg.eig(a)
    if not np.all(eigenvalues.real < 0.0) or np.linalg.cond(vectors) > _MAX_CONDITION:
        return None
    v_inv = np.linalg.inv(vectors)
    a_inv = np.linalg.inv(a)
    out = np.repeat(x0[:, None], len(times), axis=1)
    x_start, t_start, k, i = x0[idx], float(t0_s), k0, 0
    while i < len(times):
        if k >= len(breaks_s) - 1:  # after the last sample: held, zero velocity
            t_k, c, t_end = float(breaks_s[-1]), np.array([coefficients[-1] @ _ends(
                float(breaks_s[-1] - breaks_s[-2])), 0.0, 0.0, 0.0]), math.inf
        else:
            t_k, c, t_end = float(breaks_s[k]), coefficients[k], float(breaks_s[k + 1])
        # u(s) = U @ [1, s, s^2, s^3] for z_d, zdot_d, zddot_d
        u_poly = np.array([[c[0], c[1], c[2], c[3]], [c[1], 2 * c[2], 3 * c[3], 0.0],
                           [2 * c[2], 6 * c[3], 0.0, 0.0]])
        f = b_u @ u_poly
        f[:, 0] += b
        p3 = -a_inv @ f[:, 3]
        p2 = a_inv @ (3.0 * p3 - f[:, 2])
        p1 = a_inv @ (2.0 * p2 - f[:, 1])
        p0 = a_inv @ (p1 - f[:, 0])
        poly = np.column_stack([p0, p1, p2, p3])

        def particular(s: FloatArray, poly: FloatArray = poly) -> FloatArray:
            return poly[:, [0]] + s * (poly[:, [1]] + s * (poly[:, [2]] + s * poly[:, [3]]))

        h0 = v_inv @ (x_start - particular(np.array([t_start - t_k]))[:, 0])
        j = int(np.searchsorted(times, t_end, side="right"))
        ts = times[i:j]
        if len(ts):
            exponent = np.outer(eigenvalues, ts - t_start)
            exponent.real = np.maximum(exponent.real, -200.0)
            out[idx, i:j] = particular(ts - t_k) + np.real(
                np.einsum("ij,jk->ik", vectors * h0[None, :], np.exp(exponent)))
        i = j
        if i < len(times):  # on to the next piece from its start
            growth = np.exp(np.maximum(eigenvalues.real * (t_end - t_start), -200.0)
                            + 1j * eigenvalues.imag * (t_end - t_start))
            x_start = particular(np.array([t_end - t_k]))[:, 0] + np.real(
                vectors @ (h0 * growth))
            t_start, k = t_end, k + 1
    guards = g.ravel()[:, None] + gx @ (np.hstack([x0[:, None], out]) - x0[:, None])
    guards += np.ravel(guard_tolerances)[:, None]
    if np.any((guards[:, :-1] >= 0.0) & (guards[:, 1:] < 0.0)) or np.any(guards[:, 0] < 0.0):
        return None
    return out


def _ends(h: float) -> FloatArray:
    """[1, h, h^2, h^3]: a cubic piece's coefficients dotted with it give its end value."""
    return np.array([1.0, h, h * h, h ** 3])


def _piece_input(breaks_s: FloatArray, coefficients: FloatArray, k: int, t_s: float
                 ) -> FloatArray:
    """[z_d, zdot_d, zddot_d] at t_s on piece k (held after the last sample)."""
    if k >= len(breaks_s) - 1:
        return np.array([float(coefficients[-1] @ _ends(float(breaks_s[-1] - breaks_s[-2]))),
                         0.0, 0.0])
    s = t_s - float(breaks_s[k])
    c0, c1, c2, c3 = (float(v) for v in coefficients[k])
    return np.array([c0 + s * (c1 + s * (c2 + s * c3)), c1 + s * (2 * c2 + 3 * s * c3),
                     2 * c2 + 6 * s * c3])
