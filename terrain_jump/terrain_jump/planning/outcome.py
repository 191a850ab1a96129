"""What a planning attempt came to: a status a program branches on, and the outcome.

Every outcome and response carries a :class:`PlanStatus`; its message is for
people (and worded for them), so no caller has to read the message to know what
happened.
"""

from __future__ import annotations

import math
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


# A neighbour's factors are hints to the next solve (WarmHints, kept in the solution
# cache): used only inside these ranges, otherwise dropped, never refused. A limit factor
# in (0.5, 1] (a correction that tightened a limit by half or more is no starting point),
# a contact widening in [1, 100].
LIMIT_SCALE_LOW, LIMIT_SCALE_HIGH = 0.5, 1.0
CONTACT_SCALE_LOW, CONTACT_SCALE_HIGH = 1.0, 100.0


def usable_limit_scale(factors: tuple[float, ...]) -> bool:
    """True for two finite (force, stroke) factors in (0.5, 1]."""
    return len(factors) == 2 and all(LIMIT_SCALE_LOW < f <= LIMIT_SCALE_HIGH for f in factors)


def usable_contact_scale(factors: tuple[float, ...]) -> bool:
    """True for per-phase contact widenings, each in [1, 100] (none is fine)."""
    return all(CONTACT_SCALE_LOW <= f <= CONTACT_SCALE_HIGH for f in factors)


@dataclass(frozen=True)
class WarmHints:
    """What a planned target tells a neighbouring target's planning, beside its IPOPT
    point: each saves the neighbour a correcting re-solve or a landing screen, since
    neighbouring trajectories err alike.

    ``target_offset_m``: its NLP target minus the requested one (the collocation error);
    ``landing_candidate``: the index into planner.LANDING_CANDIDATES its plan took (-1:
    none); ``limit_scale``: its last solve's (force, stroke) factors (<= 1) tightening
    the limits; ``contact_scale``: its last solve's per-phase contact widenings (>= 1).
    """

    target_offset_m: float = 0.0
    landing_candidate: int = -1
    limit_scale: tuple[float, float] = (1.0, 1.0)
    contact_scale: tuple[float, ...] = ()

    def usable(self) -> WarmHints:
        """These hints with each value that is not usable replaced by its default (a
        non-finite offset, a negative candidate, factors out of their ranges): hints
        are never refused."""
        try:
            offset = float(self.target_offset_m)
            candidate = int(self.landing_candidate)
            limits = tuple(float(f) for f in self.limit_scale)
            contacts = tuple(float(f) for f in self.contact_scale)
        except (TypeError, ValueError):
            return WarmHints()
        return WarmHints(
            offset if math.isfinite(offset) else 0.0,
            candidate if candidate >= 0 else -1,
            (limits[0], limits[1]) if usable_limit_scale(limits) else (1.0, 1.0),
            contacts if usable_contact_scale(contacts) else (),
        )


#: No hints: a cold start's (and the default wherever hints are optional).
NO_HINTS = WarmHints()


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
    timings: dict[str, float] = field(default_factory=dict)
    # What this target's planning learnt for a neighbouring target's (kept with its
    # solution in the solution cache).
    hints: WarmHints = NO_HINTS

    @property
    def success(self) -> bool:
        """True when there is a verified plan."""
        return self.status is PlanStatus.PLANNED
