"""The layering of the core, checked on its import statements (ast, nothing imported).

* rclpy, terrain_msgs and every other ROS Python package are imported only in
  ``terrain_jump/ros/`` (and in the node packages, which are not the core);
* nothing in the core imports a node package (planner_node, executor_node,
  observer_node, terrain_bringup), not even by name through importlib;
* imports run downhill: the shared vocabulary at the top of the package imports
  no subpackage, and each subpackage only the layers below it.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[2] / "terrain_jump" / "terrain_jump"
ROS_PACKAGES = {
    "rclpy", "terrain_msgs", "rcl_interfaces", "builtin_interfaces", "std_msgs", "action_msgs",
    "sensor_msgs", "trajectory_msgs", "control_msgs", "rosidl_runtime_py", "rosidl_parser",
    "ament_index_python", "launch", "launch_ros", "rosbag2_py", "unique_identifier_msgs",
}
NODE_PACKAGES = {"planner_node", "executor_node", "observer_node", "terrain_bringup"}
VOCABULARY = {"errors", "resources", "files", "params", "parameter_spec", "model", "commands",
              "plan", "topics"}
# Which parts of the core each part may import (besides itself and the vocabulary).
ALLOWED: dict[str, set[str]] = {
    "vocabulary": set(),
    "simulation": set(),
    "planning": {"simulation"},
    "plots": {"simulation"},
    "suite": set(),
    "hardware": {"simulation"},
    "execution": {"hardware", "simulation"},
    "observation": set(),
    "bags": {"observation"},
    "analysis": {"planning", "simulation", "observation", "bags", "plots"},
    "ros": {"planning", "simulation", "suite", "hardware", "execution", "observation", "bags",
            "analysis"},
    "cli": {"planning", "simulation", "plots", "suite", "ros", "hardware", "execution",
            "observation", "bags", "analysis"},
}


def _part(module_path: Path) -> str:
    rel = module_path.relative_to(CORE)
    if len(rel.parts) == 1:
        return "vocabulary"
    return rel.parts[0]


def _imported(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, dotted module) of every import, and of importlib.import_module("...")."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
            if node.module == "terrain_jump":  # from terrain_jump import planning, ...
                found.extend((node.lineno, f"terrain_jump.{a.name}") for a in node.names)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr == "import_module" and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            found.append((node.lineno, node.args[0].value))
    return found


def _core_modules() -> list[Path]:
    return sorted(p for p in CORE.rglob("*.py") if "__pycache__" not in p.parts)


def test_the_core_has_the_subpackages_a_newcomer_expects() -> None:
    for name in ALLOWED:
        if name != "vocabulary":
            init = CORE / name / "__init__.py"
            assert init.is_file(), f"missing {init}"
            assert ast.get_docstring(ast.parse(init.read_text())), f"{init} says nothing"
    assert {p.stem for p in CORE.glob("*.py")} - {"__init__"} == VOCABULARY


@pytest.mark.parametrize("path", _core_modules(), ids=lambda p: str(p.relative_to(CORE)))
def test_imports_run_downhill(path: Path) -> None:
    part = _part(path)
    problems = []
    for line, module in _imported(ast.parse(path.read_text(), filename=str(path))):
        top = module.split(".")[0]
        where = f"{path.relative_to(CORE)}:{line} imports {module}"
        if top in ROS_PACKAGES and part != "ros":
            problems.append(f"{where}: ROS packages belong in terrain_jump/ros/ only")
        if top in NODE_PACKAGES:
            problems.append(f"{where}: the core never imports a node package")
        if top == "terrain_jump" and module != "terrain_jump":
            target = module.split(".")[1]
            target_part = "vocabulary" if target in VOCABULARY else target
            if target_part not in ({"vocabulary", part} | ALLOWED.get(part, set())):
                problems.append(f"{where}: {part} may not import {target_part}")
    assert not problems, "\n".join(problems)


def test_the_scan_sees_a_violation(tmp_path: Path) -> None:
    """The checker itself: a ROS import and an importlib import of a node are found."""
    tree = ast.parse("import rclpy\nimport importlib\nimportlib.import_module('planner_node.x')\n")
    modules = [m for _, m in _imported(tree)]
    assert "rclpy" in modules and "planner_node.x" in modules


def test_every_module_outside_ros_imports_without_ros() -> None:
    """In a fresh interpreter where rclpy and terrain_msgs cannot be imported at all."""
    names = []
    for path in _core_modules():
        rel = path.relative_to(CORE.parent).with_suffix("")
        if _part(path) == "ros" or rel.name == "__main__":
            continue
        names.append(".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts))
    code = (
        "import sys\n"
        f"for blocked in {sorted(ROS_PACKAGES)!r}: sys.modules[blocked] = None\n"
        "import importlib\n"
        f"for name in {names!r}: importlib.import_module(name)\n"
        "print('ok', len(sys.modules))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.startswith("ok")
