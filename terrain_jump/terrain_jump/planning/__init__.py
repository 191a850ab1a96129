"""Planning: the collocation NLP of the paper's section III and what serves it.

Modules:

* :mod:`~terrain_jump.planning.nlp`: the multi-phase direct collocation NLP
  (CasADi + IPOPT), one compiled solver per parameter set and node count;
* :mod:`~terrain_jump.planning.request`: a request, the defaults and ranges of its
  fields, and its validation (a resolved request, or an error naming the field);
* :mod:`~terrain_jump.planning.planner`: one request's pipeline as named stages (initial
  guess, solve, verify in the simulator, correct, package a :class:`~terrain_jump.plan.Plan`);
* :mod:`~terrain_jump.planning.outcome`: what an attempt came to (a :class:`PlanStatus`
  to branch on, a message for people);
* :mod:`~terrain_jump.planning.continuation`: height sweeps and the reachable range;
* :mod:`~terrain_jump.planning.solution_cache`: solutions on disk, for warm starts;
* :mod:`~terrain_jump.planning.service`: what the ``/plan_jump`` node wraps (ROS-free);
* :mod:`~terrain_jump.planning.bench`: the planner benchmark.

Errors: :class:`~terrain_jump.errors.PlanningError`, and
:class:`~terrain_jump.planning.request.RequestError` for a refused request.
"""

from terrain_jump.errors import PlanningError
from terrain_jump.planning.continuation import find_reachable_range, sweep
from terrain_jump.planning.nlp import DEFAULT_NODES_PER_PHASE, JumpNLP, get_nlp
from terrain_jump.planning.outcome import PlanOutcome, PlanStatus
from terrain_jump.planning.planner import plan_jump
from terrain_jump.planning.request import PlanRequest, RequestError, ResolvedRequest
from terrain_jump.planning.service import PlanningService, PlanResponse

__all__ = [
    "DEFAULT_NODES_PER_PHASE",
    "JumpNLP",
    "PlanOutcome",
    "PlanRequest",
    "PlanResponse",
    "PlanStatus",
    "PlanningError",
    "PlanningService",
    "RequestError",
    "ResolvedRequest",
    "find_reachable_range",
    "get_nlp",
    "plan_jump",
    "sweep",
]
