"""A planning request and the defaults and ranges of its fields (one source for each).

The planner node declares its parameters with these ranges, the CLI checks its
flags against them, and the planning service refuses a request outside them.
"""

from __future__ import annotations

#: Collocation nodes per phase: the paper's 31 by default.
DEFAULT_NODES_PER_PHASE = 31
#: Accepted node counts per phase (fewer cannot hold the dynamics; more is slow).
NODES_PER_PHASE_RANGE = (5, 201)
#: IPOPT wall-clock limit of a request [s] when it names none.
DEFAULT_TIME_LIMIT_S = 2.0
#: IPOPT wall-clock limit of ``terrain-jump plan`` [s]: offline, nobody else waits on it.
OFFLINE_TIME_LIMIT_S = 5.0
#: Accepted time limits [s]: one client must not hold the one-solve planner for long.
TIME_LIMIT_RANGE_S = (0.01, 60.0)
