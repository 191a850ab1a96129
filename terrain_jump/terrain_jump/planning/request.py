"""A planning request and the defaults and ranges of its fields (one source for each).

The planner node declares its parameters with these ranges, the CLI checks its
flags against them, and a :class:`PlanRequest` checks itself against them when the
planning service resolves it (:meth:`PlanRequest.resolve`): a request is validated
once, where it enters, and what goes on down the pipeline is a
:class:`ResolvedRequest` with every default filled in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from terrain_jump.errors import PlanningError
from terrain_jump.planning.outcome import PlanStatus

#: Collocation nodes per phase: the paper's 31 by default.
DEFAULT_NODES_PER_PHASE = 31
#: Accepted node counts per phase (fewer cannot hold the dynamics; more is slow).
NODES_PER_PHASE_RANGE = (5, 201)
MIN_NODES, MAX_NODES = NODES_PER_PHASE_RANGE
#: IPOPT wall-clock limit of a request [s] when it names none.
DEFAULT_TIME_LIMIT_S = 2.0
#: IPOPT wall-clock limit of ``terrain-jump plan`` [s]: offline, nobody else waits on it.
OFFLINE_TIME_LIMIT_S = 5.0
#: Accepted values of the node's default time limit [s]: one client must not hold the
#: one-solve planner for long. (A request's own limit need only be > 0 and finite: a
#: client may ask for a tiny one, or wait long for a hard target.)
TIME_LIMIT_RANGE_S = (0.01, 60.0)
#: Highest time limit the planner node accepts in a request by default [s] (its
#: parameter ``max_time_limit_s``), and that parameter's accepted values.
MAX_TIME_LIMIT_S = 60.0
MAX_TIME_LIMIT_RANGE_S = (0.01, 3600.0)
#: How long a client waits for an answer, in multiples of the request's IPOPT time limit
#: (on top of the wait for the service): a plan can need a few solves (corrections, a
#: cold retry after a warm start that led nowhere) plus their verification.
SOLVES_PER_REQUEST = 4
#: Highest accepted target [m]: a sanity bound (a hop of this robot is centimetres).
MAX_TARGET_M = 10.0


class RequestError(PlanningError):
    """A request refused before any solve; ``field`` names the request field at fault
    (``target_apex_height``, ``terrain``, ``nodes_per_phase``, ``time_limit``, or how
    a caller of :func:`~terrain_jump.planning.planner.plan_jump` calls its argument)."""

    def __init__(self, message: str, *, field: str,
                 status: PlanStatus = PlanStatus.BAD_REQUEST) -> None:
        super().__init__(message)
        self.field = field
        self.status = status


def check_target(target_apex_height_m: float, *, name: str = "target apex height") -> None:
    """Refuse a target that is not a finite height in (0, MAX_TARGET_M] metres.

    ``name`` is how the message calls the value (a request field's name, say).
    """
    value = target_apex_height_m
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise RequestError(f"{name} must be a number, got {value!r}", field=name)
    if not math.isfinite(value):
        raise RequestError(f"{name} must be finite, got {value!r}", field=name)
    if value <= 0.0:
        raise RequestError(
            f"{name} must be > 0 m (the rise of the rod at apex), got {value!r}", field=name
        )
    if value > MAX_TARGET_M:
        raise RequestError(
            f"{name} must be at most {MAX_TARGET_M:g} m (a hop of this robot is "
            f"centimetres), got {value!r}",
            field=name,
        )


def check_nodes(nodes_per_phase: int, *, name: str = "nodes per phase", hint: str = "") -> None:
    """Refuse a node count outside [MIN_NODES, MAX_NODES]; ``name`` and ``hint`` word
    the message (a request field's name, what 0 stands for)."""
    if isinstance(nodes_per_phase, bool) or not isinstance(nodes_per_phase, (int, np.integer)):
        raise RequestError(f"{name} must be an integer, got {nodes_per_phase!r}", field=name)
    if not MIN_NODES <= nodes_per_phase <= MAX_NODES:
        raise RequestError(
            f"{name} must be in [{MIN_NODES}, {MAX_NODES}]{hint}, got {nodes_per_phase}",
            field=name,
        )


def check_time_limit(time_limit_s: float, *, name: str = "time limit", hint: str = "",
                     max_s: float = math.inf, max_hint: str = "") -> None:
    """Refuse a time limit that is not a finite number of seconds in (0, ``max_s``];
    ``max_hint`` says where the bound comes from (a node's parameter, say)."""
    if not math.isfinite(time_limit_s):  # inf is no limit, and "> 0" would read as true
        raise RequestError(f"{name} must be > 0 s and finite{hint}, got {time_limit_s!r}",
                           field=name)
    if time_limit_s <= 0.0:
        raise RequestError(f"{name} must be > 0 s{hint}, got {time_limit_s!r}", field=name)
    if time_limit_s > max_s:
        raise RequestError(
            f"{name} must be at most {max_s:g} s{max_hint}, got {time_limit_s!r}", field=name
        )


@dataclass(frozen=True)
class ResolvedRequest:
    """A checked request with every default filled in: what the pipeline plans."""

    target_apex_height_m: float
    terrain: str
    nodes_per_phase: int
    time_limit_s: float
    cold_start: bool = False


@dataclass(frozen=True)
class PlanRequest:
    """A planning request; 0 / empty fields take the service's defaults."""

    target_apex_height_m: float
    terrain: str = ""
    nodes_per_phase: int = 0
    cold_start: bool = False
    time_limit_s: float = 0.0

    def resolve(
        self,
        *,
        known_terrains: Sequence[str],
        default_terrain: str,
        default_nodes_per_phase: int = DEFAULT_NODES_PER_PHASE,
        default_time_limit_s: float = DEFAULT_TIME_LIMIT_S,
        max_time_limit_s: float = math.inf,
        max_time_limit_hint: str = "",
    ) -> ResolvedRequest:
        """This request checked (target, terrain, nodes, time limit, in that order) and
        with its defaults filled in; raises :class:`RequestError` naming the first field
        at fault. A time limit above ``max_time_limit_s`` is refused (the message adds
        ``max_time_limit_hint``, where that bound comes from)."""
        check_target(self.target_apex_height_m, name="target_apex_height")
        terrain = self.terrain or default_terrain
        if terrain not in known_terrains:
            raise RequestError(
                f"unknown terrain {terrain!r}; known terrains: {', '.join(known_terrains)}",
                field="terrain", status=PlanStatus.UNKNOWN_TERRAIN,
            )
        nodes = self.nodes_per_phase or default_nodes_per_phase
        check_nodes(nodes, name="nodes_per_phase", hint=f" (0: default {default_nodes_per_phase})")
        time_limit = self.time_limit_s or default_time_limit_s
        check_time_limit(time_limit, name="time_limit",
                         hint=" (0: default)",
                         max_s=max_time_limit_s, max_hint=max_time_limit_hint)
        return ResolvedRequest(
            target_apex_height_m=float(self.target_apex_height_m),
            terrain=terrain,
            nodes_per_phase=int(nodes),
            time_limit_s=float(time_limit),
            cold_start=bool(self.cold_start),
        )
