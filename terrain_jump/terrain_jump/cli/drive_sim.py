"""``terrain-jump drive-sim``: a simulated Copley drive to point a driver at.

    terrain-jump drive-sim --transport serial [--baud 9600] [--terrain rigid]
                           [--counts-per-m 1e6] [--buffer-depth 32] [--servo-rate-hz 1000]
                           [--inject fault:60] [--duration-s 0]
    terrain-jump drive-sim --transport can [--can-interface udp_multicast]
                           [--can-channel 239.74.163.2] [--node-id 1] [--bitrate 1000000] ...

Opens a pseudo-terminal pair and prints the path to connect to (the line a
lab's parameter file names as ``copley.port``) on stdout, alone on the first
line; what the drive is goes to stderr. The drive speaks Copley's ASCII
protocol at its power-on ``--baud`` (switched by ``s r0x90``), keeps its PVT
buffer and moves the simulated rig on ``--terrain`` (see
:mod:`terrain_jump.hardware.copley.drive_sim`). It runs until Ctrl-C (exit
130) or for ``--duration-s``. ``--inject KIND:N`` arms a fault (fault after N
points taken; drop_reply, garble_reply, stall after N replies). ``--status-file`` keeps
the drive's state in a JSON file (every 50 ms), ``--record-file`` writes every
executed point and the rig's hop height on exit (SIGINT or SIGTERM): what
tests running the drive as its own process (as a real drive is) compare with.

``--transport can`` runs the drive as CANopen node ``--node-id`` (see
:mod:`terrain_jump.hardware.copley.canopen_sim`) on a python-can bus and prints
the bus's channel on the first line instead: ``udp_multicast`` (default: the
drive and the driver in different processes on this machine, the channel a
multicast group) or ``socketcan`` on ``vcan0`` (``ip link add vcan0 type vcan``).
Its faults are fault, drop_sdo_reply, stop_heartbeat and stall.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path
from typing import Any

from terrain_jump.cli.args import check_terrain_arguments, output_file_problem, positive_float
from terrain_jump.cli.exits import EXIT_OK, UsageError
from terrain_jump.files import atomic_write_text
from terrain_jump.hardware.copley import protocol
from terrain_jump.hardware.copley.canopen_sim import CAN_FAULT_KINDS, CanopenSimulatedDrive
from terrain_jump.hardware.copley.drive_sim import FAULT_KINDS, PvtDriveCore, SimulatedCopleyDrive
from terrain_jump.params import load_model_params

PROG = "terrain-jump drive-sim"
STATUS_PERIOD_S = 0.05
DEFAULT_CAN_CHANNEL = "239.74.163.2"  # python-can's default IPv4 multicast group


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``drive-sim`` subcommand to the ``terrain-jump`` parser."""
    parser = subparsers.add_parser(
        "drive-sim",
        help="run a simulated Copley drive on a pseudo-terminal or a CAN bus",
        description="A simulated Copley Accelnet: ASCII protocol on a pty at the baud rate "
        "or CANopen (CiA 402) on a python-can bus, a PVT buffer, the simulated rig. Prints "
        "the pty path (or the CAN channel) to connect to.",
    )
    parser.add_argument("--transport", choices=("serial", "can"), default="serial",
                        help="serial: ASCII on a pty; can: a CANopen node on a CAN bus")
    parser.add_argument("--can-interface", default="udp_multicast",
                        help="python-can interface (can; default udp_multicast: across "
                        "processes on this machine; socketcan for vcan0)")
    parser.add_argument("--can-channel", default=None,
                        help=f"python-can channel (can; default {DEFAULT_CAN_CHANNEL} for "
                        "udp_multicast, vcan0 for socketcan)")
    parser.add_argument("--node-id", type=int, default=1, help="CANopen node id (can; 1)")
    parser.add_argument("--bitrate", type=int, default=1_000_000,
                        help="[bit/s] CAN bitrate (can; set on socketcan-like interfaces)")
    parser.add_argument("--baud", type=int, choices=protocol.SUPPORTED_BAUDS,
                        default=protocol.POWER_ON_BAUD,
                        help="the drive's rate at power-on (default 9600)")
    parser.add_argument("--terrain", default="rigid", metavar="NAME",
                        help="terrain profile of the simulated rig (default rigid)")
    parser.add_argument("--params-dir", type=Path, default=None, metavar="DIR",
                        help="directory with robot.yaml and terrains/ (default: the repo's "
                        "params/)")
    parser.add_argument("--counts-per-m", type=positive_float, default=1e6,
                        help="encoder counts per metre (default 1e6)")
    parser.add_argument("--buffer-depth", type=int, default=32, help="PVT slots (default 32)")
    parser.add_argument("--servo-rate-hz", type=positive_float, default=1000.0,
                        help="how often the rig is advanced to the drive's clock")
    parser.add_argument("--origin-counts", type=int, default=0,
                        help="the drive's position at power-on, in counts")
    parser.add_argument("--inject", action="append", default=[], metavar="KIND:N",
                        help=f"arm a fault, KIND one of {', '.join(FAULT_KINDS)}; repeatable")
    parser.add_argument("--start-position-m", type=float, default=0.0,
                        help="the z_d [m] the power-on position stands for (default 0)")
    parser.add_argument("--duration-s", type=float, default=0.0,
                        help="stop after this long (default 0: until Ctrl-C)")
    parser.add_argument("--status-file", type=Path, metavar="FILE.json",
                        help="keep the drive's state (moving, baud, points executed, "
                        "underruns) in this file, rewritten every 50 ms")
    parser.add_argument("--record-file", type=Path, metavar="FILE.json",
                        help="write every executed point and the rig's hop height here on "
                        "exit")
    parser.set_defaults(func=run)
    return parser


def _faults(specs: list[str], kinds: tuple[str, ...]) -> list[tuple[str, int]]:
    faults = []
    for spec in specs:
        kind, _, count = spec.partition(":")
        if kind not in kinds:
            raise UsageError(f"--inject: unknown fault {kind!r}; faults are "
                             f"{', '.join(kinds)}")
        try:
            after = int(count or "0")
        except ValueError:
            raise UsageError(f"--inject: N must be a whole number, got {count!r}") from None
        if after < 0:
            raise UsageError(f"--inject: N must be >= 0, got {after}")
        faults.append((kind, after))
    return faults


def run(args: argparse.Namespace) -> int:
    """Start the drive, print its port, serve until interrupted or --duration-s."""
    problem = check_terrain_arguments(args)
    if problem:
        raise UsageError(problem)
    if not 2 <= args.buffer_depth <= 1024:
        raise UsageError(f"--buffer-depth must be in [2, 1024], got {args.buffer_depth}")
    if args.duration_s < 0.0:
        raise UsageError(f"--duration-s must be >= 0, got {args.duration_s}")
    for flag, path in (("--status-file", args.status_file), ("--record-file",
                                                             args.record_file)):
        if path is not None:
            problem = output_file_problem(path, flag)
            if problem:
                raise UsageError(problem)
    can = args.transport == "can"
    faults = _faults(args.inject, CAN_FAULT_KINDS if can else FAULT_KINDS)
    if can and not 1 <= args.node_id <= 127:
        raise UsageError(f"--node-id must be in [1, 127], got {args.node_id}")
    if can and args.buffer_depth > 255:
        raise UsageError(f"--buffer-depth must be <= 255 over CAN (0x2012 has 8 bits of "
                         f"free slots), got {args.buffer_depth}")
    params = load_model_params(args.terrain, args.params_dir)
    common: dict[str, Any] = dict(
        counts_per_m=args.counts_per_m, buffer_depth=args.buffer_depth,
        servo_rate_hz=args.servo_rate_hz, origin_counts=args.origin_counts,
        start_position_m=args.start_position_m)
    drive: PvtDriveCore
    if can:
        channel = args.can_channel or ("vcan0" if args.can_interface == "socketcan"
                                       else DEFAULT_CAN_CHANNEL)
        can_drive = CanopenSimulatedDrive(params, node_id=args.node_id,
                                          can_interface=args.can_interface,
                                          can_channel=channel, bitrate=args.bitrate, **common)
        drive = can_drive
    else:
        serial_drive = SimulatedCopleyDrive(params, baud=args.baud, **common)
        drive = serial_drive
    # SIGTERM ends it as Ctrl-C does (the record is written on the way out).
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    if can:
        try:
            can_drive.start()
        except (OSError, ValueError, ImportError) as exc:  # python-can's CanError is an OSError
            raise UsageError(f"cannot open CAN interface {args.can_interface!r} channel "
                             f"{channel!r}: {exc}") from None
        where = channel
        what = (f"CANopen node {args.node_id} on {args.can_interface} channel {channel}, "
                f"{args.bitrate} bit/s")
    else:
        where = serial_drive.start()
        what = f"Copley drive on {where} at {args.baud} baud"
    try:
        for kind, after in faults:
            drive.inject(kind, after)
        print(where, flush=True)
        print(f"{PROG}: {what}, {args.buffer_depth}-slot PVT buffer, terrain "
              f"{args.terrain}; Ctrl-C to stop", file=sys.stderr, flush=True)
        deadline = time.monotonic() + args.duration_s if args.duration_s > 0 else None
        while deadline is None or time.monotonic() < deadline:
            if args.status_file is not None:
                atomic_write_text(args.status_file, json.dumps(drive.summary()))
            time.sleep(STATUS_PERIOD_S)
    finally:
        drive.close()
        if args.record_file is not None:
            atomic_write_text(args.record_file, json.dumps(drive.summary(full=True)))
    return EXIT_OK
