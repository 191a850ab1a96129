"""The simulated joint_trajectory_controller of the ros2_control bridge's tests, as a
script: ``python tests/ros2_control_sim.py --joints ...`` runs
:func:`terrain_jump.ros.sim_controller.main` (the controller lives in the package, since
the ``sim-ros2-control`` launch profile starts it too).
"""

from __future__ import annotations

import sys

from terrain_jump.ros.sim_controller import main

if __name__ == "__main__":
    sys.exit(main())
