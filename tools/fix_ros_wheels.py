#!/usr/bin/env python3
"""Apply the fixes the ROS 2 Jazzy PyPI wheels need before colcon can build here.

Run it with the venv's interpreter (``.venv/bin/python tools/fix_ros_wheels.py``).
It is idempotent: a second run finds everything fixed and changes nothing.

What it does (DESIGN.md section 6):

1. Checks that every ROS package an ament_cmake + rosidl interface build needs
   is installed in the venv (the ``ros-*`` wheels do not declare their
   dependencies, so a missing ``ros-jazzy-ament-cmake-*`` sub-package only
   shows up as a CMake error deep inside a build).
2. Rewrites the include paths of the interpreter the wheels were built with
   (``/opt/python/cp311-cp311/...``), baked into ``share/*/cmake/*Export.cmake``,
   to this interpreter's include dir and numpy's include dir.
3. Rewrites the build prefix ``/opt/python/cp311-cp311`` recorded in
   ``share/ament_index/resource_index/parent_prefix_path/*`` to the venv.

It fails loudly (exit status 1, message naming the file and what was expected)
when the wheels stop matching what it expects: the pattern it rewrites is
neither found nor already rewritten, expected files are missing, an unknown
``/opt/python`` path is left, or a needed ROS package is absent.
"""

from __future__ import annotations

import argparse
import re
import sys
import sysconfig
import xml.etree.ElementTree as ET
from pathlib import Path

# The prefix of the interpreter the wheels were built with (manylinux image).
BUILD_PREFIX = "/opt/python/cp311-cp311"
OLD_PY_INCLUDE = f"{BUILD_PREFIX}/include/python3.11"
OLD_NUMPY_INCLUDE = f"{BUILD_PREFIX}/lib/python3.11/site-packages/numpy/_core/include"

# Interface packages whose rosidl_generator_py export is used when building
# terrain_msgs (its dependencies and theirs): these files must exist and carry
# either the old paths (to rewrite) or ours (already rewritten).
REQUIRED_PY_EXPORTS = (
    "builtin_interfaces",
    "action_msgs",
    "unique_identifier_msgs",
    "service_msgs",
    "type_description_interfaces",
)

# Roots of the package.xml dependency walk: what an ament_cmake + rosidl
# interface package and an ament_python package build against.
DEPENDENCY_ROOTS = (
    "ament_cmake",
    "ament_cmake_python",
    "ament_package",
    "rosidl_default_generators",
    "rosidl_default_runtime",
    "builtin_interfaces",
    "action_msgs",
    "rclpy",
)
# package.xml tags whose targets must be present for a build against the package.
BUILD_TAGS = (
    "depend",
    "build_depend",
    "buildtool_depend",
    "build_export_depend",
    "buildtool_export_depend",
    "exec_depend",
)
# Dependency keys that are not ROS packages of the venv (system tools or
# libraries the wheels bundle), or that only matter with BUILD_TESTING=ON
# (linters and gtest/gmock), or alternative middlewares: not required.
NOT_REQUIRED = re.compile(
    r"^(cmake|pkg-config|git|python3(-.*)?|lib.*|yaml|spdlog|lttng-tools|"
    r"fastcdr|fastrtps|pybind11_vendor|ament_cmake_vendor_package|gtest|google-mock|"
    r"gtest_vendor|gmock_vendor|"
    r"ament_cmake_(cppcheck|cpplint|flake8|pep257|uncrustify|lint_cmake|xmllint)|"
    r"ament_(cppcheck|cpplint|flake8|pep257|uncrustify|lint.*|xmllint)|"
    r"rmw_(connextdds|cyclonedds_cpp|fastrtps_dynamic_cpp))$"
)


class WheelMismatch(Exception):
    """The installed wheels do not look like what this script was written for."""


def _fail(msg: str) -> None:
    raise WheelMismatch(msg)


def python_include_dir() -> Path:
    inc = Path(sysconfig.get_paths()["include"])
    if not (inc / "Python.h").is_file():
        _fail(
            f"Python.h not found in {inc} (this interpreter's include dir): the Python "
            "headers are needed to build the generated Python type support "
            "(on Debian: apt-get install python3-dev for the system Python)."
        )
    return inc


def numpy_include_dir() -> Path:
    try:
        import numpy
    except ImportError as exc:  # pragma: no cover - depends on the venv
        _fail(f"numpy is not importable in {sys.prefix}: {exc}")
    inc = Path(numpy.get_include())
    if not (inc / "numpy" / "arrayobject.h").is_file():
        _fail(f"numpy's headers not found: {inc}/numpy/arrayobject.h is missing")
    return inc


def check_dependencies(share: Path) -> list[str]:
    """Walk package.xml dependencies from DEPENDENCY_ROOTS; return what is missing."""
    missing: dict[str, set[str]] = {}
    seen: set[str] = set()
    stack = list(DEPENDENCY_ROOTS)
    while stack:
        pkg = stack.pop()
        if pkg in seen:
            continue
        seen.add(pkg)
        manifest = share / pkg / "package.xml"
        if not manifest.is_file():
            missing.setdefault(pkg, set()).add("(root)")
            continue
        root = ET.parse(manifest).getroot()
        for tag in BUILD_TAGS:
            for elem in root.findall(tag):
                dep = (elem.text or "").strip()
                if not dep or NOT_REQUIRED.match(dep):
                    continue
                if (share / dep / "package.xml").is_file():
                    stack.append(dep)
                else:
                    missing.setdefault(dep, set()).add(f"{pkg} <{tag}>")
    return [
        f"  {dep}: wanted by {', '.join(sorted(why))} -> add "
        f"ros-jazzy-{dep.replace('_', '-')} to tools/requirements.in and run `make lock`"
        for dep, why in sorted(missing.items())
    ]


def fix_export_files(share: Path, py_inc: Path, np_inc: Path, dry_run: bool) -> tuple[int, int]:
    """Rewrite the baked include paths; return (files rewritten, files already fixed)."""
    files = sorted(share.glob("*/cmake/*Export.cmake"))
    if not files:
        _fail(f"no share/*/cmake/*Export.cmake files under {share}: are the ROS wheels installed?")
    for pkg in REQUIRED_PY_EXPORTS:
        f = share / pkg / "cmake" / f"export_{pkg}__rosidl_generator_pyExport.cmake"
        if not f.is_file():
            _fail(f"expected file missing: {f} (the {pkg} wheel's layout changed)")
    new_paths = f"{py_inc};{np_inc}"
    old_paths = f"{OLD_PY_INCLUDE};{OLD_NUMPY_INCLUDE}"
    rewritten = already = 0
    for f in files:
        text = f.read_text()
        is_py_export = f.name.endswith("__rosidl_generator_pyExport.cmake")
        if old_paths in text:
            text = text.replace(old_paths, new_paths)
            if not dry_run:
                f.write_text(text)
            rewritten += 1
        elif is_py_export and new_paths in text:
            already += 1
        elif is_py_export:
            _fail(
                f"{f}: neither the wheel's include paths\n    {old_paths}\n"
                f"nor this venv's\n    {new_paths}\nfound. The wheel changed (or numpy / the "
                "interpreter moved): look at its INTERFACE_INCLUDE_DIRECTORIES and update "
                "tools/fix_ros_wheels.py."
            )
        if "/opt/python" in text:
            left = sorted(set(re.findall(r"/opt/python[^;\"\s)]*", text)))
            _fail(f"{f}: unexpected build-machine path(s) left after the rewrite: {left}")
    return rewritten, already


def fix_parent_prefix_paths(prefix: Path, share: Path, dry_run: bool) -> int:
    index = share / "ament_index" / "resource_index" / "parent_prefix_path"
    if not index.is_dir():
        _fail(f"expected directory missing: {index}")
    changed = 0
    for f in sorted(index.iterdir()):
        text = f.read_text()
        if BUILD_PREFIX in text:
            parts = [str(prefix) if p == BUILD_PREFIX else p for p in text.strip().split(":")]
            if not dry_run:
                f.write_text(":".join(parts))
            changed += 1
        elif "/opt/python" in text:
            _fail(f"{f}: unexpected build-machine prefix: {text.strip()!r}")
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--prefix",
        type=Path,
        default=Path(sys.prefix),
        help="venv prefix holding the wheels' share/ (default: this interpreter's)",
    )
    parser.add_argument("--check", action="store_true", help="report only, change nothing")
    args = parser.parse_args(argv)
    prefix: Path = args.prefix.resolve()
    share = prefix / "share"
    try:
        if args.prefix == Path(sys.prefix) and sys.prefix == sys.base_prefix:
            _fail(f"not running in a venv ({sys.executable}): run it with .venv/bin/python")
        if not share.is_dir():
            _fail(f"{share} does not exist: the ROS wheels are not installed in {prefix}")
        missing = check_dependencies(share)
        if missing:
            _fail("ROS packages needed for the build are not installed:\n" + "\n".join(missing))
        py_inc = python_include_dir()
        np_inc = numpy_include_dir()
        rewritten, already = fix_export_files(share, py_inc, np_inc, args.check)
        prefixes = fix_parent_prefix_paths(prefix, share, args.check)
    except WheelMismatch as exc:
        print(f"fix_ros_wheels: ERROR: {exc}", file=sys.stderr)
        return 1
    verb = "would rewrite" if args.check else "rewrote"
    print(
        f"fix_ros_wheels: ok ({verb} {rewritten} Export.cmake file(s), {already} already "
        f"fixed; {verb} {prefixes} parent_prefix_path file(s)); python include {py_inc}, "
        f"numpy include {np_inc}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
