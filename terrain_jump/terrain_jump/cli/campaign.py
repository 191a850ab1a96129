"""``terrain-jump campaign``: the paper's experiment, every combination of plan terrain,
exec terrain, height and repeat, resumable, summarised in a CSV, a JSON and figures.

``--fast`` runs it offline (planner and simulator in-process, no ROS) over local
processes (``--workers``, default: one per core) or a Dask cluster (``--scheduler``).
Without ``--fast`` every jump goes through the real pipeline: the command starts a
sim suite of its own (planner, executor with the sim rig on the exec terrain, observer
writing one bag per jump into OUT/bags) per exec terrain, on $ROS_DOMAIN_ID or a free
run-specific domain (:class:`terrain_jump.ros.campaign_runner.RosRunner`); the jumps
run one at a time, and a jump whose bag has gone is run again on resume.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from terrain_jump.cli.args import int_in_range, output_path, parse_heights
from terrain_jump.cli.exits import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, report_error
from terrain_jump.errors import TerrainJumpError
from terrain_jump.params import load_model_params, terrain_names
from terrain_jump.planning.request import DEFAULT_NODES_PER_PHASE, NODES_PER_PHASE_RANGE
from terrain_jump.resources import default_params_dir

PROG = "terrain-jump campaign"
DEFAULT_TERRAINS = "rigid,poppy_seeds"
DEFAULT_HEIGHTS = "0.03:0.10:0.01"
DEFAULT_OUT = Path("out/campaign")
MAX_WORKERS = 256


def _terrain_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if not text.strip() or any(not n for n in names):
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of terrain names, "
                                         f"got {text!r}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"a terrain is listed twice in {text!r}")
    return names


def _input_path(text: str) -> Path:
    """A file to read (read and validated before any work)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("the path is empty")
    return Path(text)


def _scheduler(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("the scheduler address is empty")
    return text.strip()


def add_parser(subparsers: Any) -> None:
    """Register ``campaign``."""
    p = subparsers.add_parser(
        "campaign",
        help="run the paper's experiment: plans for some terrains executed on others",
        description="Plan every target height on every plan terrain, execute each plan on "
        "every exec terrain (--repeats times, with the model mismatch of --mismatch), and "
        "write OUT/summary.json (a 'jumps' list and per-group statistics), OUT/summary.csv, "
        "OUT/error_table.md and the figures (achieved vs target by group as the paper's "
        "Fig. 5, motor trajectories as its Fig. 6). Finished jumps are kept in "
        "OUT/jumps.jsonl: re-running the same command after an interruption runs only the "
        "missing ones.",
    )
    p.add_argument("--plan-terrains", type=_terrain_list, default=_terrain_list(
        DEFAULT_TERRAINS), metavar="A,B", help=f"terrains to plan for (default "
        f"{DEFAULT_TERRAINS})")
    p.add_argument("--exec-terrains", type=_terrain_list, default=_terrain_list(
        DEFAULT_TERRAINS), metavar="A,B", help=f"terrains to execute on (default "
        f"{DEFAULT_TERRAINS})")
    p.add_argument("--heights", type=parse_heights, default=parse_heights(DEFAULT_HEIGHTS),
                   metavar="SPEC", help=f"target apex heights in metres, START:STOP:STEP "
                   f"(STOP included) or a comma-separated list (default {DEFAULT_HEIGHTS})")
    p.add_argument("--repeats", type=int_in_range(1, 1000), default=1, metavar="K",
                   help="jumps per combination (they differ by their mismatch draws)")
    p.add_argument("--mismatch", type=_input_path, metavar="FILE",
                   help="YAML of parameter scale factors and their distributions, and "
                        "camera_noise_m (see terrain_jump.simulation.mismatch)")
    p.add_argument("--out", type=output_path, default=DEFAULT_OUT, metavar="DIR",
                   help=f"output directory (default {DEFAULT_OUT}); created if missing")
    p.add_argument("--fast", action="store_true",
                   help="offline: planner and simulator in-process, no ROS, no bags")
    p.add_argument("--workers", type=int_in_range(1, MAX_WORKERS), default=None, metavar="N",
                   help="local worker processes (default: one per core; 1: serial)")
    p.add_argument("--scheduler", type=_scheduler, metavar="ADDR",
                   help="run the jumps on this Dask scheduler (tcp://host:8786) instead")
    low, high = NODES_PER_PHASE_RANGE
    p.add_argument("--nodes", type=int_in_range(low, high), default=DEFAULT_NODES_PER_PHASE,
                   metavar="N", help=f"collocation nodes per phase (default "
                   f"{DEFAULT_NODES_PER_PHASE})")
    p.add_argument("--params-dir", type=Path, default=None, metavar="DIR",
                   help="directory with robot.yaml and terrains/ (default: the repo's params/)")
    p.add_argument("--no-figures", action="store_true", help="write the summary only")
    p.add_argument("--json", action="store_true",
                   help="print the summary as one JSON object on stdout")
    p.set_defaults(func=run_campaign_command)


def _out_problem(out: Path) -> str | None:
    """What keeps --out DIR from being used (a file, an unwritable place), or None."""
    target = out.expanduser()
    try:
        if target.exists():
            if not target.is_dir():
                return f"--out: {str(out)!r} exists and is not a directory"
            if not os.access(target, os.W_OK | os.X_OK):
                return f"--out: {out} is not writable (permission denied)"
            return None
        parent = target.parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            return f"--out: {str(parent)!r} is not a directory"
        if not os.access(parent, os.W_OK | os.X_OK):
            return f"--out: cannot create {out} ({parent} is not writable)"
    except (OSError, ValueError) as exc:
        return f"--out {str(out)!r}: not a usable path ({exc})"
    return None


def _problem(args: argparse.Namespace) -> str | None:
    params_dir = args.params_dir or default_params_dir()
    known = terrain_names(params_dir)
    if not known:
        return f"no terrain profiles in {params_dir}/terrains/"
    for flag, names in (("--plan-terrains", args.plan_terrains),
                        ("--exec-terrains", args.exec_terrains)):
        for name in names:
            if name not in known:
                return f"{flag}: unknown terrain {name!r}; known terrains: {', '.join(known)}"
    for name in sorted(set(args.plan_terrains) | set(args.exec_terrains)):
        try:
            load_model_params(name, args.params_dir)
        except TerrainJumpError as exc:
            return str(exc)
    return _out_problem(args.out)


def _progress_line(done: int, total: int, record: Any) -> str:
    width = len(str(total))
    head = (f"[{done:{width}d}/{total}] {record.group} "
            f"{record.target_apex_height_m * 1e3:5.1f} mm r{record.repeat}: ")
    if record.status == "ok":
        body = (f"achieved {record.achieved_apex_height_m * 1e3:6.2f} mm "
                f"(error {record.error_m * 1e3:+6.2f} mm)")
    else:
        body = f"{record.status.upper()}: {' '.join(record.message.split())}"
    return f"{head}{body} {record.wall_time_s:.1f} s"


def run_campaign_command(args: argparse.Namespace) -> int:
    """Validate everything, then run (or resume) the campaign and write its outputs."""
    problem = _problem(args)
    if problem:
        return report_error(PROG, problem)
    from terrain_jump.analysis.campaign import (
        CampaignError,
        CampaignSpec,
        error_table,
        run_campaign,
        write_outputs,
    )
    from terrain_jump.simulation.mismatch import MismatchSpec, load_mismatch

    try:
        mismatch = load_mismatch(args.mismatch) if args.mismatch else MismatchSpec()
        spec = CampaignSpec(tuple(args.plan_terrains), tuple(args.exec_terrains),
                            tuple(args.heights), args.repeats, mismatch, args.nodes,
                            None if args.params_dir is None else str(args.params_dir))
    except TerrainJumpError as exc:
        return report_error(PROG, str(exc))
    if not args.fast:
        if args.scheduler is not None or (args.workers or 1) > 1:
            return report_error(PROG, "--workers and --scheduler are for --fast: the ROS "
                                "mode runs its jumps one at a time on its suite's one rig")
        return _run_ros(args, spec, run_campaign, write_outputs, error_table, CampaignError)
    workers = args.workers or os.cpu_count() or 1

    def progress(done: int, total: int, record: Any) -> None:
        print(_progress_line(done, total, record), file=sys.stderr, flush=True)

    try:
        result = run_campaign(spec, args.out, workers=workers, scheduler=args.scheduler,
                              progress=progress)
    except CampaignError as exc:
        return report_error(PROG, str(exc))
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; the finished jumps are in {args.out}/jumps.jsonl, "
              f"the same command runs the rest", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    return _report(args, result, write_outputs, error_table)


def _progress(done: int, total: int, record: Any) -> None:
    print(_progress_line(done, total, record), file=sys.stderr, flush=True)


def _run_ros(args: argparse.Namespace, spec: Any, run_campaign: Any, write_outputs: Any,
             error_table: Any, campaign_error: type[Exception]) -> int:
    """The campaign through the real pipeline (a sim suite of its own)."""
    from terrain_jump.cli.exits import ros_domain_problem
    from terrain_jump.suite import workspace

    problem = ros_domain_problem()
    if problem:
        return report_error(PROG, problem)
    try:
        workspace.ensure_ros_environment()  # re-executes this process when needed
    except workspace.WorkspaceNotBuiltError as exc:
        return report_error(PROG, str(exc))
    from terrain_jump.ros.campaign_runner import RosRunner
    from terrain_jump.ros.harness import free_domain_id

    domain, note = free_domain_id(None)
    if domain is None:
        return report_error(PROG, note)
    if note:
        print(f"{PROG}: {note}", file=sys.stderr, flush=True)
    try:
        runner = RosRunner(args.out, domain, spec.mismatch, args.nodes, spec.params_dir)
    except campaign_error as exc:
        return report_error(PROG, str(exc))
    try:
        result = run_campaign(spec, args.out, runner=runner, progress=_progress)
    except campaign_error as exc:
        return report_error(PROG, str(exc))
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; the finished jumps are in {args.out}/jumps.jsonl, "
              f"the same command runs the rest", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    finally:
        runner.close()
    return _report(args, result, write_outputs, error_table)


def _report(args: argparse.Namespace, result: Any, write_outputs: Any,
            error_table: Any) -> int:
    summary = write_outputs(result, args.out, figures=not args.no_figures)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"{len(result.records)} jumps ({result.ran} run now, {result.reused} from the "
              f"journal), {len(result.failed)} not measured")
        rows = error_table(summary["groups"])
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        for row in rows:
            print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
        for path in summary["files"]:
            print(f"wrote {path}")
    return EXIT_OK if not result.failed else EXIT_FAILED
