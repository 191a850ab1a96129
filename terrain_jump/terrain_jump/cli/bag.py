"""``terrain-jump bag``: look into and mend rosbag2 bags (no ROS needed).

    terrain-jump bag info BAG [--json]    topics, types, counts, duration (as ``ros2 bag
                                          info``), and the jump's plan, target and apex
    terrain-jump bag repair BAG           a bag whose recorder was killed made readable up
                                          to its last complete chunk (metadata rebuilt; the
                                          damaged file kept as <name>.mcap.damaged)

A bag that cannot be read (missing, corrupt, cut short, of another robot) is bad
input: one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from terrain_jump.bags.errors import BagError
from terrain_jump.bags.reader import bag_info, format_info
from terrain_jump.bags.repair import repair_bag
from terrain_jump.cli.exits import EXIT_OK, EXIT_USAGE, report_error

PROG = "terrain-jump bag"


def add_parser(subparsers: Any) -> None:
    """Register ``bag info`` and ``bag repair``."""
    bag = subparsers.add_parser(
        "bag", help="bag info and repair (rosbag2 bags, MCAP or SQLite storage)",
        description="Inspect and repair rosbag2 bags; no ROS installation needed.")
    sub = bag.add_subparsers(dest="bag_command", metavar="ACTION")
    info = sub.add_parser(
        "info", help="topics, types, counts, duration, and the jump's plan and apex",
        description="Print what `ros2 bag info` prints (times in UTC), then the plan id, "
        "terrain, target, predicted and observed apex of a jump bag.")
    info.add_argument("bag", metavar="BAG", help="the bag directory")
    info.add_argument("--json", action="store_true", help="one JSON object on stdout")
    info.set_defaults(func=run_info)
    repair = sub.add_parser(
        "repair", help="make a bag cut short (recorder killed) readable again",
        description="Recover every complete chunk of a bag whose recorder died, rewrite it "
        "as a valid bag with a new metadata.yaml, and keep the damaged file beside it as "
        "<name>.mcap.damaged. A whole bag is left unchanged.")
    repair.add_argument("bag", metavar="BAG", help="the bag directory")
    repair.add_argument("--json", action="store_true", help="one JSON object on stdout")
    repair.set_defaults(func=run_repair)
    bag.set_defaults(func=lambda args: report_error(
        PROG, "give an ACTION: info or repair (`terrain-jump bag --help`)"))


def run_info(args: argparse.Namespace) -> int:
    """Print a bag's summary."""
    try:
        info = bag_info(args.bag)
    except BagError as exc:
        return report_error(f"{PROG} info", str(exc), EXIT_USAGE)
    print(json.dumps(info.as_dict(), indent=2) if args.json else format_info(info))
    return EXIT_OK


def run_repair(args: argparse.Namespace) -> int:
    """Repair a bag cut short."""
    try:
        result = repair_bag(args.bag)
    except BagError as exc:
        return report_error(f"{PROG} repair", str(exc), EXIT_USAGE)
    if args.json:
        print(json.dumps({
            "bag": str(result.path), "repaired": result.repaired,
            "messages_recovered": result.messages_recovered, "counts": result.counts,
            "damaged_file": None if result.damaged_file is None else str(result.damaged_file),
            "stopped_because": result.stopped_because}, indent=2))
    elif not result.repaired:
        print(f"{result.path}: the bag is whole, nothing to repair")
    else:
        per_topic = ", ".join(f"{t} {n}" for t, n in sorted(result.counts.items()))
        print(f"{result.path}: recovered {result.messages_recovered} messages ({per_topic}); "
              f"the damaged file is kept as {result.damaged_file}")
    return EXIT_OK
