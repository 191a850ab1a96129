"""What a planning attempt came to: a status a program branches on, and the outcome.

Every outcome and response carries a :class:`PlanStatus`; its message is for
people (and worded for them), so no caller has to read the message to know what
happened.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING

from terrain_jump.plan import Plan

if TYPE_CHECKING:  # only for annotations: keeps this module light, and free of cycles
    from terrain_jump.planning.nlp import NLPSolution
    from terrain_jump.simulation.simulator import SimulationResult


class PlanStatus(StrEnum):
    """How a planning request ended (the values are stable strings, for JSON and logs)."""

    #: A plan that converged and hits its target in simulation.
    PLANNED = "planned"
    #: Refused before any solve: a request field is malformed or out of its range.
    BAD_REQUEST = "bad_request"
    #: Refused before any solve: the terrain names no profile of the params directory.
    UNKNOWN_TERRAIN = "unknown_terrain"
    #: Refused before any solve: the target is outside the terrain's reachable range.
    OUT_OF_RANGE = "out_of_range"
    #: Refused by a node already solving another request (the service never says this).
    BUSY = "busy"
    #: IPOPT's wall-clock limit, or the request's, ran out before a verified plan.
    TIME_LIMIT = "time_limit"
    #: IPOPT did not converge (iteration limit, infeasibility, restoration failure...).
    SOLVER_FAILED = "solver_failed"
    #: Converged, but the simulated hop misses its target (or a limit) after the corrections.
    VERIFICATION_FAILED = "verification_failed"
    #: The service failed on a valid request: a broken parameter file, or a bug.
    INTERNAL_ERROR = "internal_error"

    @property
    def refused(self) -> bool:
        """True when the request was turned down before any solve ran."""
        return self in _REFUSALS


_REFUSALS = frozenset(
    {PlanStatus.BAD_REQUEST, PlanStatus.UNKNOWN_TERRAIN, PlanStatus.OUT_OF_RANGE,
     PlanStatus.BUSY}
)


@dataclass
class PlanOutcome:
    """What a planning attempt produced (a plan only when its status is PLANNED)."""

    status: PlanStatus
    message: str
    plan: Plan | None = None
    solution: NLPSolution | None = None  # the last solve's, also when it failed
    simulation: SimulationResult | None = None  # the last verification's
    total_time_s: float = 0.0
    solve_time_s: float = 0.0  # IPOPT time of all solves of this request
    iterations: int = 0
    corrections: int = 0
    target_offset_m: float = 0.0  # NLP target minus the requested one (collocation error)
    timings: dict[str, float] = field(default_factory=dict)
    # The landing candidate the plan took (planner.LANDING_CANDIDATES; -1: none), for a
    # neighbouring request to try first.
    landing_candidate: int = -1
    # The (force, stroke) factors (<= 1) and per-phase contact widenings (>= 1) its last
    # solve had (planner.Aim): a neighbour's solve starts from them, since its trajectory
    # overshoots between nodes where this one did.
    limit_scale: tuple[float, float] = (1.0, 1.0)
    contact_scale: tuple[float, ...] = ()

    @property
    def success(self) -> bool:
        """True when there is a verified plan."""
        return self.status is PlanStatus.PLANNED


# A neighbour's factors are hints to the next solve (PlanOutcome.limit_scale and
# contact_scale, kept in the solution cache): used only inside these ranges, otherwise
# dropped, never refused. A limit factor in (0.5, 1] (a correction that tightened a limit
# by half or more is no starting point), a contact widening in [1, 100].
LIMIT_SCALE_LOW, LIMIT_SCALE_HIGH = 0.5, 1.0
CONTACT_SCALE_LOW, CONTACT_SCALE_HIGH = 1.0, 100.0


def usable_limit_scale(factors: tuple[float, ...]) -> bool:
    """True for two finite (force, stroke) factors in (0.5, 1]."""
    return len(factors) == 2 and all(LIMIT_SCALE_LOW < f <= LIMIT_SCALE_HIGH for f in factors)


def usable_contact_scale(factors: tuple[float, ...]) -> bool:
    """True for per-phase contact widenings, each in [1, 100] (none is fine)."""
    return all(CONTACT_SCALE_LOW <= f <= CONTACT_SCALE_HIGH for f in factors)
