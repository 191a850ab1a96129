#!/usr/bin/env python3
"""Helpers for requirements.lock, run with a venv's interpreter.

  lockutil.py freeze          print `name==version` of every distribution pip
                              installed in this environment (sorted; editable
                              installs excluded)
  lockutil.py check LOCK      exit 1 when the environment differs from LOCK
  lockutil.py extras LOCK     print the names pip installed that LOCK lacks
  lockutil.py validate LOCK   check LOCK's ROS pins: every plain ros-* name is
                              pinned, and to the version its ros-jazzy-* twin
                              requires (never a newer, non-Jazzy release)

Only distributions with an INSTALLER file written by pip count: the ROS wheels
also carry `*.egg-info` metadata of their Python packages (rclpy, std_msgs, ...),
which pip freeze lists but no index serves.
"""

from __future__ import annotations

import json
import re
import sys
from importlib import metadata
from pathlib import Path


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def installed() -> dict[str, tuple[str, metadata.Distribution]]:
    """Distributions installed by pip, not editable: canonical name -> (version, dist)."""
    found: dict[str, tuple[str, metadata.Distribution]] = {}
    for dist in metadata.distributions():
        installer = (dist.read_text("INSTALLER") or "").strip()
        if installer != "pip":
            continue
        direct = dist.read_text("direct_url.json")
        if direct and json.loads(direct).get("dir_info", {}).get("editable"):
            continue
        name = dist.metadata["Name"]
        found[canonical(name)] = (dist.version, dist)
    return found


def read_lock(path: str) -> dict[str, str]:
    pins: dict[str, str] = {}
    for lineno, raw in enumerate(Path(path).read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)", line)
        if not m:
            sys.exit(f"{path}:{lineno}: not an exact `name==version` pin: {raw!r}")
        pins[canonical(m.group(1))] = m.group(2)
    return pins


def cmd_freeze() -> int:
    for _name, (version, dist) in sorted(installed().items()):
        print(f"{dist.metadata['Name']}=={version}")
    return 0


def cmd_check(lock: str) -> int:
    pins = read_lock(lock)
    have = installed()
    problems = []
    for name, version in sorted(pins.items()):
        if name not in have:
            problems.append(f"  {name}=={version}: not installed")
        elif have[name][0] != version:
            problems.append(f"  {name}=={version}: {have[name][0]} installed")
    for name in sorted(set(have) - set(pins)):
        problems.append(f"  {name}=={have[name][0]}: installed but not in {lock}")
    if problems:
        print(f"the environment differs from {lock}:", *problems, sep="\n", file=sys.stderr)
        return 1
    return 0


def cmd_extras(lock: str) -> int:
    pins = read_lock(lock)
    for name in sorted(set(installed()) - set(pins)):
        print(name)
    return 0


def cmd_validate(lock: str) -> int:
    """Check the ROS pins of LOCK against the installed ros-jazzy-* metadata."""
    pins = read_lock(lock)
    have = installed()
    problems = []
    for name, (_, dist) in sorted(have.items()):
        if not name.startswith("ros-jazzy-"):
            continue
        for req in dist.requires or []:
            m = re.match(r"(ros-[a-z0-9-]+)\s*==\s*([^\s;,]+)", req)
            if m and not m.group(1).startswith("ros-jazzy-"):
                target, version = canonical(m.group(1)), m.group(2)
                if pins.get(target) != version:
                    problems.append(
                        f"  {name} requires {target}=={version}, lock has {pins.get(target)}"
                    )
    for name in pins:
        if name.startswith("ros-") and name not in have:
            problems.append(f"  {name}: pinned but not installed")
    if problems:
        print("ROS pins of the lock are inconsistent:", *problems, sep="\n", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str]) -> int:
    if argv[:1] == ["freeze"] and len(argv) == 1:
        return cmd_freeze()
    if len(argv) == 2 and argv[0] in ("check", "extras", "validate"):
        return {"check": cmd_check, "extras": cmd_extras, "validate": cmd_validate}[argv[0]](
            argv[1]
        )
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
