"""``terrain-jump drive-sim``: a simulated Copley drive to point a driver at.

    terrain-jump drive-sim --transport serial [--baud 9600] [--terrain rigid]
                           [--counts-per-m 1e6] [--buffer-depth 32] [--servo-rate-hz 1000]
                           [--inject fault:60] [--duration-s 0]

Opens a pseudo-terminal pair and prints the path to connect to (the line a
lab's parameter file names as ``copley.port``) on stdout, alone on the first
line; what the drive is goes to stderr. The drive speaks Copley's ASCII
protocol at its power-on ``--baud`` (switched by ``s r0x90``), keeps its PVT
buffer and moves the simulated rig on ``--terrain`` (see
:mod:`terrain_jump.hardware.copley.drive_sim`). It runs until Ctrl-C (exit
130) or for ``--duration-s``. ``--inject KIND:N`` arms a fault (fault after N
points taken; drop_reply, garble_reply, stall after N replies). ``--transport
can`` (CANopen) is not implemented yet and is refused. ``--status-file`` keeps
the drive's state in a JSON file (every 50 ms), ``--record-file`` writes every
executed point and the rig's hop height on exit (SIGINT or SIGTERM): what
tests running the drive as its own process (as a real drive is) compare with.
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
from terrain_jump.hardware.copley.drive_sim import FAULT_KINDS, SimulatedCopleyDrive
from terrain_jump.params import load_model_params

PROG = "terrain-jump drive-sim"
STATUS_PERIOD_S = 0.05


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``drive-sim`` subcommand to the ``terrain-jump`` parser."""
    parser = subparsers.add_parser(
        "drive-sim",
        help="run a simulated Copley drive on a pseudo-terminal",
        description="A simulated Copley Accelnet: ASCII protocol on a pty at the baud rate, "
        "a PVT buffer, the simulated rig. Prints the pty path to connect to.",
    )
    parser.add_argument("--transport", choices=("serial", "can"), default="serial",
                        help="serial: ASCII on a pty (can: not implemented yet)")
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


def _faults(specs: list[str]) -> list[tuple[str, int]]:
    faults = []
    for spec in specs:
        kind, _, count = spec.partition(":")
        if kind not in FAULT_KINDS:
            raise UsageError(f"--inject: unknown fault {kind!r}; faults are "
                             f"{', '.join(FAULT_KINDS)}")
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
    if args.transport == "can":
        raise UsageError("--transport can: the CANopen drive is not implemented yet; use "
                         "--transport serial")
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
    faults = _faults(args.inject)
    params = load_model_params(args.terrain, args.params_dir)
    drive = SimulatedCopleyDrive(
        params, counts_per_m=args.counts_per_m, baud=args.baud,
        buffer_depth=args.buffer_depth, servo_rate_hz=args.servo_rate_hz,
        origin_counts=args.origin_counts, start_position_m=args.start_position_m)
    # SIGTERM ends it as Ctrl-C does (the record is written on the way out).
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    port = drive.start()
    try:
        for kind, after in faults:
            drive.inject(kind, after)
        print(port, flush=True)
        print(f"{PROG}: Copley drive on {port} at {args.baud} baud, {args.buffer_depth}-slot "
              f"PVT buffer, terrain {args.terrain}; Ctrl-C to stop", file=sys.stderr,
              flush=True)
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
