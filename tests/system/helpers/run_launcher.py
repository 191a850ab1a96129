"""Run terrain_jump.suite.launcher.Launcher on test nodes (tests/system/test_launcher.py).

usage: run_launcher.py RUN_DIR SIGINT_TIMEOUT_S NAME:PARAMS_FILE[:ros-arg...] ...
Each node is tests/system/helpers/idle_node.py run by this Python; extra ROS arguments
(``-p name:=value``) may follow its params file.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from terrain_jump.suite.launcher import Launcher, ResolvedNode, node_command, node_environment
from terrain_jump.suite.profiles import NodeSpec

HERE = Path(__file__).resolve().parent


def main() -> int:
    run_dir = Path(sys.argv[1])
    sigint_timeout = float(sys.argv[2])
    nodes = []
    for item in sys.argv[3:]:
        name, params, *extra = item.split(":", 2)
        spec = NodeSpec(name, "tests", "idle_node", Path(params).name)
        cmd = node_command(HERE / "idle_node.py", [Path(params)], name)
        for arg in extra[0].split() if extra else []:
            cmd += ["-p", arg]
        nodes.append(ResolvedNode(spec, [sys.executable, *cmd], [Path(params)]))
    env = node_environment(os.environ, run_dir)
    return Launcher(nodes, env=env, run_dir=run_dir, sigint_timeout_s=sigint_timeout).run()


if __name__ == "__main__":
    sys.exit(main())
