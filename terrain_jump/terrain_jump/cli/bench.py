"""``terrain-jump bench``: benchmarks that print a table (or JSON)."""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from terrain_jump.cli.args import int_in_range, positive_float
from terrain_jump.cli.exits import EXIT_FAILED, report_error
from terrain_jump.planning import nlp
from terrain_jump.planning.request import NODES_PER_PHASE_RANGE


def add_parser(subparsers: Any) -> None:
    """Register ``bench plan``, ``bench observe``, ``bench stream`` and ``bench nodes``."""
    bench = subparsers.add_parser(
        "bench", help="benchmarks (planner speed and objectives)",
        description="Benchmarks. Times are medians over repeats on this machine; compare "
        "ratios within one run, not across machines.",
    )
    sub = bench.add_subparsers(dest="bench_command", metavar="BENCHMARK")
    plan = sub.add_parser(
        "plan", help="cold and warm solve times, iterations, objectives per terrain and target",
        description="For every target of the paper's ranges (rigid 30-100 mm, poppy seeds "
        "30-90 mm, 5 mm steps) or, with --range whole, of the whole reachable range (10 mm "
        "steps): IPOPT time from zeros (cold) and from the solution 5 mm lower (warm), a "
        "whole verified plan, a request through the planning service from a cache holding "
        "the range alone and with the target 5 mm lower (time and all its iterations), and "
        "the refusal time of an unreachable target.",
    )
    plan.add_argument("--range", choices=["paper", "whole"], default="paper", dest="range_mode",
                      help="targets: the paper's 30-100 mm (default) or the whole reachable "
                      "range as the service finds it")
    plan.add_argument("--terrain", action="append", dest="terrains", metavar="NAME",
                      help="terrain to benchmark (repeatable; default: rigid and poppy_seeds)")
    plan.add_argument("--repeats", type=int_in_range(1, 1000), default=3, metavar="R",
                      help="solves per target for the medians (default 3)")
    plan.add_argument("--nodes", type=int_in_range(*NODES_PER_PHASE_RANGE),
                      default=nlp.DEFAULT_NODES_PER_PHASE, metavar="N",
                      help="nodes per phase (default 31)")
    plan.add_argument("--no-plan", action="store_true",
                      help="skip the whole-plan column (verify + correct), faster")
    plan.add_argument("--params-dir", type=Path, default=None, metavar="DIR",
                      help="directory with robot.yaml and terrains/")
    plan.add_argument("--json", action="store_true", help="print one JSON object")
    plan.add_argument("--compare", type=Path, default=None, metavar="TREE",
                      help="instead: this tree's planner side by side with the one of "
                      "another checkout's source root TREE (e.g. a worktree of an older "
                      "commit), alternating rounds in one run: warm and cold requests, cold "
                      "NLP solves over the paper's ranges, medians and ratios")
    plan.set_defaults(func=run_bench_plan)
    observe = sub.add_parser(
        "observe", help="the observer: tracker frames/s (numpy vs OpenCV), recording msg/s",
        description="The built-in white-ball tracker and an OpenCV implementation of it on "
        "the same rendered mono8 frames (one core), and the bag writer taking a jump's "
        "stream (3 kHz actuator batches, 1000 Hz tracking and frames) as fast as it can: "
        "rates and headroom over what a jump needs.")
    observe.add_argument("--frames", type=int_in_range(10, 1_000_000), default=2000,
                         help="frames per tracker (default 2000)")
    observe.add_argument("--rows", type=int_in_range(16, 4096), default=64)
    observe.add_argument("--columns", type=int_in_range(16, 4096), default=512)
    observe.add_argument("--stream-s", type=positive_float, default=2.0, metavar="S",
                         help="seconds of a jump's stream to record (default 2)")
    observe.add_argument("--json", action="store_true", help="print one JSON object")
    observe.set_defaults(func=run_bench_observe)
    stream = sub.add_parser(
        "stream", help="segment streaming on a real-time rig while the planner solves cold",
        description="Streams a whole jump (planned first) through the executor on a "
        "real-time plugin (sim at its default 3000 Hz when installed, else loopback) while "
        "another process runs cold solves of the planner, with an ideal sleep-until-deadline "
        "loop beside it on its own thread (same load, same moment). Prints the share of late "
        "segments, the buffer's minimum fill and the host lateness (p50/p99/max) of both "
        "loops with their ratio, medians over the repeats.",
    )
    stream.add_argument("--plugin", default=None, metavar="NAME",
                        help="hardware plugin (default: sim if installed, else loopback)")
    stream.add_argument("--terrain", default="poppy_seeds", metavar="NAME",
                        help="terrain of the jump (default poppy_seeds)")
    stream.add_argument("--height", type=positive_float, default=0.06, metavar="METRES",
                        help="target apex height of the jump [m] (default 0.06)")
    stream.add_argument("--repeats", type=int_in_range(1, 100), default=3, metavar="R",
                        help="jumps streamed for the medians (default 3)")
    stream.add_argument("--no-load", action="store_true",
                        help="no background cold solves (the idle machine's figures)")
    stream.add_argument("--params-dir", type=Path, default=None, metavar="DIR",
                        help="directory with robot.yaml and terrains/")
    stream.add_argument("--driver", choices=["copley"], default=None,
                        help="instead: the copley driver against its simulated drive over "
                        "serial at 115200 baud and CANopen at 1 Mbit/s (buffer minimum fill, "
                        "link utilisation, highest sustained segment rate); give --height "
                        "the top of the reachable range for its longest plan")
    stream.add_argument("--json", action="store_true", help="print one JSON object")
    stream.set_defaults(func=run_bench_stream)
    nodes = sub.add_parser(
        "nodes", help="CPU seconds per jump of each node process of a launch profile",
        description="Starts a launch profile as `terrain-jump launch` does, runs `terrain-jump "
        "jump` a few times and reads each node process's CPU time (user + system, all "
        "threads) around every jump: what each node costs the cores a real-time jump shares. "
        "With --compare TREE another checkout (set up with `make setup`) runs the same jumps "
        "in alternating rounds; medians per jump and their ratio. Linux only.",
        epilog="example: git worktree add /tmp/old HEAD~3 && make -C /tmp/old setup && "
        "terrain-jump bench nodes --compare /tmp/old")
    nodes.add_argument("--profile", default="sim-copley-serial", metavar="NAME",
                       help="launch profile (default sim-copley-serial; see `terrain-jump "
                       "launch --help`)")
    nodes.add_argument("--jumps", type=int_in_range(1, 100), default=3, metavar="N",
                       help="jumps per round and tree (default 3)")
    nodes.add_argument("--rounds", type=int_in_range(1, 20), default=2, metavar="R",
                       help="rounds; with --compare the trees alternate (default 2)")
    nodes.add_argument("--height", type=positive_float, default=0.06, metavar="METRES",
                       help="target apex height of every jump [m] (default 0.06)")
    nodes.add_argument("--terrain", default="poppy_seeds", metavar="NAME",
                       help="terrain of the jumps (default poppy_seeds)")
    nodes.add_argument("--compare", type=Path, default=None, metavar="TREE",
                       help="another checkout's source root, run side by side")
    nodes.add_argument("--domain-id", type=int_in_range(0, 232), default=None, metavar="ID",
                       help="ROS_DOMAIN_ID of the runs (default: $ROS_DOMAIN_ID, else one "
                       "of this process's own)")
    nodes.add_argument("--json", action="store_true", help="print one JSON object")
    nodes.set_defaults(func=run_bench_nodes)
    bench.set_defaults(func=lambda args: report_error(
        "terrain-jump bench",
        "give a BENCHMARK: plan, observe, stream or nodes (`terrain-jump bench --help`)"))


def run_bench_nodes(args: argparse.Namespace) -> int:
    """Run the node CPU benchmark (exit 1 when a jump failed)."""
    from terrain_jump.resources import source_checkout
    from terrain_jump.suite import node_cpu
    from terrain_jump.suite.profiles import ProfileError, get_profile

    where = "terrain-jump bench nodes"
    try:
        get_profile(args.profile)
    except ProfileError as exc:
        return report_error(where, str(exc))
    if args.compare is not None and not args.compare.is_dir():
        return report_error(where, f"--compare: {str(args.compare)!r} is not a directory")
    tree = source_checkout()
    if tree is None:
        return report_error(where, "runs from a source checkout (its .venv and ros2_ws)")

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        runs = node_cpu.run_node_cpu(
            tree=tree, compare=args.compare.resolve() if args.compare else None,
            profile=args.profile, jumps=args.jumps, rounds=args.rounds,
            domain=args.domain_id if args.domain_id is not None else node_cpu.default_domain(),
            jump_args=("--height", str(args.height), "--terrain", args.terrain),
            progress=progress)
    except node_cpu.NodeCpuError as exc:
        return report_error(where, str(exc), EXIT_FAILED)
    if args.json:
        print(json.dumps([{"tree": str(r.tree), "cpu_s": r.cpu_s, "wall_s": r.wall_s,
                           "succeeded": r.succeeded, "failed": r.failed} for r in runs],
                         indent=1))
    else:
        print(node_cpu.format_node_cpu(runs, args.profile))
    return EXIT_FAILED if any(r.failed for r in runs) else 0


def _run_comparison(args: argparse.Namespace, terrains: list[str],
                    progress: Callable[[str], None]) -> int:
    """``bench plan --compare TREE``."""
    from terrain_jump.planning import bench_compare

    tree = args.compare
    if not (tree / "terrain_jump" / "terrain_jump" / "planning" / "service.py").is_file():
        return report_error("terrain-jump bench plan", f"--compare: {str(tree)!r} is not a "
                            f"source tree of this project (no terrain_jump/terrain_jump/"
                            f"planning/service.py)")
    try:
        result = bench_compare.run_comparison(
            other_tree=tree, terrains=terrains, repeats=args.repeats, nodes=args.nodes,
            params_dir=args.params_dir, progress=progress)
    except RuntimeError as exc:
        return report_error("terrain-jump bench plan", str(exc))
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(bench_compare.format_comparison(result))
    return 0


def run_bench_observe(args: argparse.Namespace) -> int:
    """The observer's benchmark: tracker frames/s (numpy vs OpenCV) and bag recording."""
    from terrain_jump.bags.bench import bench_recording
    from terrain_jump.observation.bench import bench_trackers

    tracker = bench_trackers(args.frames, (args.rows, args.columns))
    recording = bench_recording(args.stream_s)
    if args.json:
        print(json.dumps({"tracker": tracker, "recording": recording}, indent=2))
        return 0
    camera_hz = 1000.0
    rows = [
        ("tracker numpy+scipy (observer)", f"{tracker['numpy_frames_per_s']:,.0f} frames/s",
         f"{tracker['numpy_frames_per_s'] / camera_hz:.1f}x 1000 frames/s"),
        ("tracker OpenCV (comparison)", f"{tracker['opencv_frames_per_s']:,.0f} frames/s",
         f"{tracker['opencv_frames_per_s'] / camera_hz:.1f}x 1000 frames/s"),
        ("recording a jump's stream + frames", f"{recording['messages_per_s']:,.0f} msg/s "
         f"({recording['megabytes_per_s']:.0f} MB/s)",
         f"{recording['headroom']:.1f}x the {recording['needed_messages_per_s']:,.0f} msg/s "
         f"({recording['needed_megabytes_per_s']:.0f} MB/s) needed"),
    ]
    print(f"frames {args.rows} x {args.columns} mono8, {args.frames} per tracker; "
          f"centres agree within {tracker['max_centre_difference_px']:.3f} px")
    width = max(len(r[0]) for r in rows)
    print(f"{'benchmark':<{width}}  {'rate':<28}  headroom")
    for name, rate, headroom in rows:
        print(f"{name:<{width}}  {rate:<28}  {headroom}")
    return 0


def run_bench_plan(args: argparse.Namespace) -> int:
    """Run the planner benchmark."""
    from terrain_jump.errors import TerrainJumpError
    from terrain_jump.params import load_model_params, terrain_names
    from terrain_jump.planning import bench as plan_bench
    from terrain_jump.resources import default_params_dir

    params_dir = args.params_dir or default_params_dir()
    try:
        has_terrains = (params_dir / "terrains").is_dir()
    except (OSError, ValueError):  # too long, a NUL byte
        has_terrains = False
    if not has_terrains:
        return report_error("terrain-jump bench plan", f"no terrains/ directory in "
                            f"{str(params_dir)!r}")
    known = terrain_names(params_dir)
    terrains = args.terrains or ["rigid", "poppy_seeds"]
    unknown = [t for t in terrains if t not in known]
    if unknown:
        return report_error("terrain-jump bench plan", f"unknown terrain {unknown[0]!r}; "
                            f"known terrains: {', '.join(known)}")
    for terrain in terrains:  # a broken parameter file is bad input, found before any solve
        try:
            load_model_params(terrain, args.params_dir)
        except TerrainJumpError as exc:
            return report_error("terrain-jump bench plan", str(exc))

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    if args.compare is not None:
        return _run_comparison(args, terrains, progress)
    result = plan_bench.run(terrains=terrains, repeats=args.repeats, params_dir=args.params_dir,
                            nodes=args.nodes, with_plan=not args.no_plan, progress=progress,
                            range_mode=args.range_mode)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(plan_bench.format_table(result))
    return 0


def _cold_solves(terrain: str, params_dir: str | None, stop: Any) -> None:
    """The background load (in its own process): cold solves, one after another, until
    ``stop`` is set. Targets cycle so that nothing is reused between solves."""
    from terrain_jump.params import load_model_params
    from terrain_jump.planning.planner import plan_jump

    params = load_model_params(terrain, params_dir)
    targets = (0.04, 0.05, 0.07, 0.08)
    k = 0
    while not stop.is_set():
        plan_jump(params, targets[k % len(targets)], should_stop=stop.is_set)
        k += 1


@contextlib.contextmanager
def _cold_solve_load(terrain: str, params_dir: Path | None) -> Iterator[object]:
    """A process running cold solves for as long as the block runs."""
    context = multiprocessing.get_context("spawn")
    stop = context.Event()
    worker = context.Process(target=_cold_solves, daemon=True,
                             args=(terrain, None if params_dir is None else str(params_dir), stop))
    worker.start()
    try:
        time.sleep(1.0)  # let it get past its imports and into IPOPT
        yield worker
    finally:
        stop.set()
        worker.join(timeout=30.0)
        if worker.is_alive():
            worker.terminate()
            worker.join(timeout=5.0)


def run_bench_stream(args: argparse.Namespace) -> int:
    """Run the streaming benchmark (exit 1 when a jump did not succeed)."""
    from terrain_jump.errors import TerrainJumpError
    from terrain_jump.execution import bench as stream_bench
    from terrain_jump.hardware.registry import installed_plugins
    from terrain_jump.params import load_model_params
    from terrain_jump.planning.planner import plan_jump

    where = "terrain-jump bench stream"
    if args.plugin is not None and args.plugin not in installed_plugins():
        return report_error(where, f"no hardware plugin named {args.plugin!r}; installed: "
                            f"{', '.join(installed_plugins()) or 'none'}")
    try:
        params = load_model_params(args.terrain, args.params_dir)
    except TerrainJumpError as exc:
        return report_error(where, str(exc))

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    progress(f"planning {args.height * 1e3:.0f} mm on {args.terrain} ...")
    outcome = plan_jump(params, args.height)
    if outcome.plan is None:
        return report_error(where, f"no plan to stream: {outcome.message}")
    load = None if args.no_load else (lambda: _cold_solve_load(args.terrain, args.params_dir))
    if args.driver == "copley":
        try:
            with (load() if load is not None else contextlib.nullcontext()):
                rows = stream_bench.copley_rows(outcome.plan, params, repeats=args.repeats,
                                                progress=progress)
        except stream_bench.BenchError as exc:
            return report_error(where, str(exc), EXIT_FAILED)
        print(json.dumps(rows, indent=1) if args.json else stream_bench.format_copley_table(rows))
        return EXIT_FAILED if rows["failed"] else 0
    try:
        result = stream_bench.run(
            outcome.plan, params, plugin=args.plugin, repeats=args.repeats, load=load,
            load_name="none" if args.no_load else "cold solves in another process",
            progress=progress)
    except stream_bench.BenchError as exc:  # the plugin does not start: a failed job
        return report_error(where, str(exc), EXIT_FAILED)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(stream_bench.format_table(result))
    return EXIT_FAILED if result["failed_repeats"] else 0
