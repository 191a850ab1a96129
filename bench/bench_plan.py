"""Planner benchmark: `python bench/bench_plan.py [--json] [--repeats R]`.

The same as `terrain-jump bench plan`; see terrain_jump/bench_plan.py.
"""

import sys

from terrain_jump.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "plan", *sys.argv[1:]]))
