"""``terrain-jump bag``: look into, mend and replay rosbag2 bags (info and repair need no ROS).

    terrain-jump bag info BAG [--json]    topics, types, counts, duration (as ``ros2 bag
                                          info``), and the jump's plan, target and apex
    terrain-jump bag repair BAG           a bag whose recorder was killed made readable up
                                          to its last complete chunk (metadata rebuilt; the
                                          damaged file kept as <name>.mcap.damaged)
    terrain-jump bag play BAG [--rate R] [--topics T ...] [--loop] [--start-offset S]
                          [--delay S] [--clock [HZ]]
                                          republished with the recorded timing and QoS
                                          on this shell's ROS_DOMAIN_ID (as ros2 bag play);
                                          --clock also publishes the bag's time as played
                                          on /clock at HZ (default 40, as ros2 bag play)

A bag that cannot be read (missing, corrupt, cut short, of another robot) is bad
input: one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from terrain_jump.bags.errors import BagError
from terrain_jump.bags.playback import DEFAULT_DISCOVERY_WAIT_S
from terrain_jump.bags.reader import bag_info, format_info
from terrain_jump.bags.repair import repair_bag
from terrain_jump.cli.args import positive_float, positive_float_at_most
from terrain_jump.cli.exits import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, report_error

PROG = "terrain-jump bag"
#: ``--clock`` without a value: ros2 bag play's default in Jazzy.
DEFAULT_CLOCK_RATE_HZ = 40.0
#: Beyond this a /clock stream only loads the graph (ros2_control runs at 1 kHz).
MAX_CLOCK_RATE_HZ = 10_000.0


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
    play = sub.add_parser(
        "play", help="republish a bag with its recorded timing and QoS (as ros2 bag play)",
        description="Republish every message (or those of --topics) with the recorded "
        "timing scaled by --rate and the QoS the recorded publishers offered, on this "
        "shell's ROS_DOMAIN_ID, so the observer and any other node can be driven from a bag. "
        "Ctrl-C stops.")
    play.add_argument("bag", metavar="BAG", help="the bag directory")
    play.add_argument("--rate", type=positive_float, default=1.0, metavar="R",
                      help="playback speed factor (default 1)")
    play.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    play.add_argument("--loop", action="store_true", help="play again and again")
    play.add_argument("--start-offset", type=non_negative_float, default=0.0, metavar="S",
                      help="skip the bag's first S seconds")
    play.add_argument("--delay", type=non_negative_float, default=DEFAULT_DISCOVERY_WAIT_S,
                      metavar="S",
                      help="wait S seconds after advertising the topics before the first "
                      "message (as ros2 bag play --delay), so that subscribers match: "
                      "volatile topics lose what is published before (default "
                      f"{DEFAULT_DISCOVERY_WAIT_S:g})")
    play.add_argument("--clock", type=positive_float_at_most(MAX_CLOCK_RATE_HZ, "Hz"),
                      nargs="?", const=DEFAULT_CLOCK_RATE_HZ, default=0.0, metavar="HZ",
                      help="also publish rosgraph_msgs/Clock on /clock at HZ (default "
                      f"{DEFAULT_CLOCK_RATE_HZ:g}, as ros2 bag play): the bag's time as "
                      "played, for nodes with use_sim_time")
    play.add_argument("--json", action="store_true", help="one JSON object on stdout at the end")
    play.set_defaults(func=run_play)
    bag.set_defaults(func=lambda args: report_error(
        PROG, "give an ACTION: info, repair or play (`terrain-jump bag --help`)"))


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


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value >= 0.0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def run_play(args: argparse.Namespace) -> int:
    """Republish a bag on the running ROS graph."""
    from terrain_jump.suite import workspace

    try:
        bag_info(args.bag)  # bad input first, before any ROS set-up
        workspace.ensure_ros_environment()  # re-executes this process when needed
    except BagError as exc:
        return report_error(f"{PROG} play", str(exc), EXIT_USAGE)
    except workspace.WorkspaceNotBuiltError as exc:
        return report_error(f"{PROG} play", str(exc), EXIT_USAGE)
    from terrain_jump.ros.player import play_bag

    try:
        result = play_bag(args.bag, rate=args.rate, topic_names=args.topics,
                          start_offset_s=args.start_offset, loop=args.loop,
                          clock_rate_hz=args.clock, discovery_wait_s=args.delay)
    except BagError as exc:
        return report_error(f"{PROG} play", str(exc), EXIT_USAGE)
    except KeyboardInterrupt:
        print(f"{PROG} play: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    if args.json:
        print(json.dumps({"bag": args.bag, "published": result.published,
                          "skipped": result.skipped, "loops": result.loops,
                          "clock_published": result.clock_published}, indent=2))
    else:
        total = sum(result.published.values())
        print(f"{args.bag}: published {total} messages on {len(result.published)} topics")
        for topic, why in result.skipped.items():
            print(f"  skipped {topic}: {why}")
        if args.clock:
            print(f"  /clock: {result.clock_published} messages at {args.clock:g} Hz")
    return EXIT_OK
