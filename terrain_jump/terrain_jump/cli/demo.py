"""``terrain-jump demo`` (``make demo``): the main job end to end, real results only.

1. starts the sim suite with the launcher (``terrain_jump.suite.launcher``, what
   ``terrain-jump launch`` runs) on a DDS domain of its own, logging to a
   temporary directory;
2. asks the running planner node over DDS (``/plan_jump``) for the same apex
   height on poppy seeds and on rigid ground;
3. executes the poppy-seeds plan on the simulated rig through the executor
   node (``/execute_jump``), the hop height as the rig's camera saw it on
   ``/rod_track``;
4. stops the suite cleanly (SIGINT to every node, as Ctrl-C would);
5. executes each returned plan in the core's forward simulator on its own
   terrain, and the rigid-ground plan also on poppy seeds (the paper's
   control group: a plan that ignores the terrain falls short);
6. prints a table (target, predicted, simulated hop, error, solve time), the
   jump on the sim rig, and writes plots and the plans to ``out/demo/``;
7. ends with the bag the observer recorded of the rig's jump (in
   ``out/demo/bags/``), its ``bag info`` and its ``report`` (figure
   ``out/demo/jump_report.png``).

The suite runs in the main thread (the launcher handles signals there); the
requests run in a worker thread with their own rclpy context. Ctrl-C stops
the suite and the demo (exit 130). The harness that does this
(:func:`terrain_jump.ros.harness.run_with_suite`, shared with
``bench/bench_service.py``) is imported when the demo runs, after
:func:`terrain_jump.suite.workspace.ensure_ros_environment`.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from terrain_jump.cli.args import positive_float
from terrain_jump.cli.exits import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    report_error,
    ros_domain_problem,
)

PROG = "terrain-jump demo"
TERRAINS = ("poppy_seeds", "rigid")


def say(text: str) -> None:
    """A progress line."""
    print(f"[demo] {text}", flush=True)


# --- the demo ------------------------------------------------------------------


@dataclass
class Asked:
    """One /plan_jump call of the demo."""

    terrain: str
    target_m: float
    success: bool
    message: str
    round_trip_s: float
    plan: Any = None  # terrain_jump.plan.Plan


@dataclass
class Jumped:
    """The demo's jump on the simulated rig (/execute_jump)."""

    plan_id: str
    success: bool
    status: str
    message: str
    hop_height_m: float | None  # as the rig's camera saw it on /rod_track
    segments_sent: int
    late_segments: int
    min_buffer_fill: int
    buffer_depth: int
    observed_apex_height_m: float | None = None  # the observer's fit (/apex)
    bag: str = ""  # the observer's bag of the jump (/jump_bag)


@dataclass
class Row:
    """One simulated execution of a returned plan."""

    plan_terrain: str
    executed_on: str
    target_m: float
    predicted_m: float
    simulated_m: float | None
    solve_time_s: float
    iterations: int
    warm_start_from: str
    round_trip_s: float
    sim_message: str
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def error_pct(self) -> float:
        """(simulated - target) / target [%]; -100 % when the robot did not jump."""
        hop = 0.0 if self.simulated_m is None else self.simulated_m
        return (hop - self.target_m) / self.target_m * 100.0


def _domain(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= value <= 232:
        raise argparse.ArgumentTypeError(f"a ROS domain id is in [0, 232], got {value}")
    return value


DESCRIPTION = """\
The suite end to end, with real results only:

  1. starts the sim suite (what `terrain-jump launch` runs) on a DDS domain of
     its own, logging to a new directory;
  2. asks the running planner over DDS (/plan_jump) for the same apex height on
     poppy seeds and on rigid ground;
  3. executes the poppy-seeds plan on the simulated rig (/execute_jump, the sim
     plugin), the hop height as the rig's camera saw it (/rod_track);
  4. stops the suite (as Ctrl-C would);
  5. simulates each plan on its own terrain, and the rigid-ground plan also on
     poppy seeds (the paper's control group: a plan that ignores the terrain
     falls short);
  6. prints a table (target, predicted, simulated hop, error, solve time) and
     writes the plans and plots to --out-dir.

Ctrl-C stops the suite and the demo (exit 130). Exit code: 0 done, 1 a plan
failed or the suite did not come up, 2 bad input."""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``demo`` subcommand."""
    from terrain_jump.resources import repo_root

    parser = subparsers.add_parser(
        "demo",
        help="the main job end to end: launch the suite, plan over DDS, jump on the sim "
             "rig, simulate, plot",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--height", type=positive_float, default=0.06, metavar="METRES",
                        help="target apex height for both terrains [m] (default 0.06, the "
                             "paper's 60 mm)")
    parser.add_argument("--cold", action="store_true",
                        help="ask for cold starts from zeros, as the paper did (default: the "
                             "node warm-starts from its solution cache when it has one)")
    parser.add_argument("--time-limit", type=positive_float, default=10.0, metavar="S",
                        help="IPOPT time limit per request [s] (default 10)")
    parser.add_argument("--out-dir", type=Path, default=repo_root() / "out" / "demo",
                        metavar="DIR", help="where plots and plans go (default out/demo/)")
    parser.add_argument("--log-dir", type=Path, metavar="DIR",
                        help="where the suite logs (default: a new temporary directory, "
                             "kept and printed)")
    parser.add_argument("--cache-dir", type=Path, metavar="DIR",
                        help="the planner's solution cache (default: a new empty one in the "
                             "log directory, so every run plans from scratch as on a fresh "
                             "machine; give ~/.cache/terrain_jump to use and fill the usual one)")
    parser.add_argument("--domain-id", type=_domain, metavar="N",
                        help="ROS_DOMAIN_ID for the suite and the requests (default: "
                             "$ROS_DOMAIN_ID, else one of this run)")
    parser.add_argument("--timeout", type=positive_float, default=60.0, metavar="S",
                        help="how long the planner may take to come up [s] (default 60)")
    parser.add_argument("--json", action="store_true",
                        help="also print the results as one JSON object at the end")
    parser.set_defaults(func=run)
    return parser


def _error(text: str) -> int:
    return report_error(PROG, text)


DemoJob = Callable[[threading.Event], tuple[list[Asked], Jumped | None]]


def _jump_on_the_rig(asked: list[Asked], args: argparse.Namespace, domain: int,
                     suite_down: threading.Event) -> Jumped | None:
    """Execute the poppy-seeds plan on the sim rig (the executor's terrain)."""
    from terrain_jump.ros import conversions
    from terrain_jump.ros.clients import ExecuteJumpClient

    plan = next((a.plan for a in asked if a.success and a.terrain == "poppy_seeds"), None)
    if plan is None:
        return None
    with ExecuteJumpClient(node_name="terrain_jump_demo_jump", domain=domain) as client:
        say("waiting for /execute_jump ...")
        client.wait_for_server(args.timeout, should_stop=suite_down.is_set)
        say(f"executing {plan.id} on the simulated rig (/execute_jump) ...")
        out = client.execute(client.goal(conversions.plan_to_msg(plan)), args.timeout + 60.0,
                             should_stop=suite_down.is_set)
    r = out.result
    hop = out.hop_height_m
    say(f"  {r.status}: {r.message}; camera: "
        f"{'no samples' if hop is None else f'hop {hop * 1e3:.2f} mm'}")
    observed = None if out.observed_apex is None else float(out.observed_apex.apex_height)
    if out.bag:
        say(f"  observer: apex {'-' if observed is None else f'{observed * 1e3:.2f} mm'}, "
            f"bag {out.bag}")
    return Jumped(plan.id, out.success, r.status, r.message, hop, r.samples_sent,
                  r.late_samples, r.min_buffer_fill, r.buffer_depth, observed, out.bag)


def _ask_both(args: argparse.Namespace, domain: int) -> DemoJob:
    def job(suite_down: threading.Event) -> tuple[list[Asked], Jumped | None]:
        from terrain_jump.ros.clients import PlanJumpClient, answer_timeout_s
        from terrain_jump.ros.harness import check_single_server

        asked: list[Asked] = []
        with PlanJumpClient(node_name="terrain_jump_demo", domain=domain) as client:
            t0 = time.monotonic()
            say(f"waiting for /plan_jump on ROS_DOMAIN_ID={domain} ...")
            client.wait_for_service(args.timeout, should_stop=suite_down.is_set)
            check_single_server(client, domain)
            say(f"/plan_jump is up ({time.monotonic() - t0:.1f} s)")
            for terrain in TERRAINS:
                say(f"asking /plan_jump for {args.height * 1e3:.1f} mm on {terrain}"
                    f"{' (cold start)' if args.cold else ''} ...")
                req = client.request(args.height, terrain, cold_start=args.cold,
                                     time_limit=args.time_limit)
                r = client.call(req, answer_timeout_s(args.timeout, args.time_limit),
                                should_stop=suite_down.is_set)
                say(f"  {'ok' if r.success else 'REFUSED'}: {r.message} "
                    f"(round trip {r.round_trip_s * 1e3:.0f} ms)")
                asked.append(Asked(terrain, args.height, r.success, r.message,
                                   r.round_trip_s, r.plan() if r.success else None))
        return asked, _jump_on_the_rig(asked, args, domain, suite_down)

    return job


def _simulate_all(asked: list[Asked]) -> list[tuple[Row, Any, Any]]:
    """(row, plan, simulation) for each plan on its terrain, and rigid on poppy seeds."""
    from terrain_jump.params import load_model_params
    from terrain_jump.simulation.simulator import simulate

    by_terrain = {a.terrain: a for a in asked if a.success}
    runs = [(t, t) for t in TERRAINS if t in by_terrain]
    if "rigid" in by_terrain:
        runs.append(("rigid", "poppy_seeds"))  # the paper's control group
    out = []
    for plan_terrain, executed_on in runs:
        a = by_terrain[plan_terrain]
        plan = a.plan
        say(f"simulating the {plan_terrain} plan on {executed_on} ...")
        sim = simulate(load_model_params(executed_on), plan.command())
        say(f"  {sim.message}")
        out.append((Row(
            plan_terrain=plan_terrain, executed_on=executed_on,
            target_m=plan.target_apex_height_m, predicted_m=plan.predicted_apex_height_m,
            simulated_m=sim.hop_height_m, solve_time_s=plan.solve_time_s,
            iterations=plan.iterations, warm_start_from=plan.warm_start_from,
            round_trip_s=a.round_trip_s, sim_message=sim.message,
            extra={"peak_motor_force_n": sim.peak_motor_force_n, "plan_id": plan.id,
                   "objective": plan.objective,
                   "max_rod_rise_m": float(max(sim.state("z_r")) - sim.rest_state[2])},
        ), plan, sim))
    return out


def format_table(rows: list[Row]) -> str:
    """The results table."""
    head = (f"{'plan for':<12} {'executed on':<12} {'target':>9} {'predicted':>10} "
            f"{'simulated':>10} {'error':>8} {'IPOPT':>8} {'iter':>5} {'round trip':>10}  start")
    lines = [head, "-" * len(head)]
    for r in rows:
        sim = "no jump" if r.simulated_m is None else f"{r.simulated_m * 1e3:.2f} mm"
        err = f"{r.error_pct:+.1f} %"
        start = "warm" if r.warm_start_from else "cold"
        lines.append(
            f"{r.plan_terrain:<12} {r.executed_on:<12} {r.target_m * 1e3:>6.1f} mm "
            f"{r.predicted_m * 1e3:>7.2f} mm {sim:>10} {err:>8} "
            f"{r.solve_time_s * 1e3:>5.0f} ms {r.iterations:>5} {r.round_trip_s * 1e3:>7.0f} ms"
            f"  {start}"
        )
    return "\n".join(lines)


def _write_outputs(out_dir: Path, results: list[tuple[Row, Any, Any]]) -> list[Path]:
    from terrain_jump.plan import save_plan
    from terrain_jump.plots.plan import plot_plan
    from terrain_jump.plots.simulation import plot_comparison

    written: list[Path] = []
    saved: set[str] = set()
    for row, plan, sim in results:
        mm = f"{row.target_m * 1e3:g}mm"
        if row.plan_terrain not in saved:
            written.append(save_plan(plan, out_dir / f"plan_{row.plan_terrain}_{mm}.json"))
            saved.add(row.plan_terrain)
        name = (f"{row.plan_terrain}_{mm}.png" if row.plan_terrain == row.executed_on
                else f"{row.plan_terrain}_{mm}_on_{row.executed_on}.png")
        written.append(plot_plan(plan, out_dir / name, simulation=sim))
    if results:
        labels = [f"{r.plan_terrain} plan on {r.executed_on}: "
                  f"{'no jump' if r.simulated_m is None else f'{r.simulated_m * 1e3:.1f} mm'}"
                  for r, _, _ in results]
        written.append(plot_comparison(
            [s for _, _, s in results], labels, out_dir / "comparison.png",
            title=f"target {results[0][0].target_m * 1e3:g} mm: simulated rod height and "
                  f"motor force",
        ))
    return written


def _show_bag(jumped: Jumped | None, out_dir: Path) -> dict[str, Any] | None:
    """The end of the demo: the jump's bag, its ``bag info`` and its ``report`` (with the
    report's figure in ``out_dir``); None when there is no bag to show."""
    from terrain_jump.analysis.jump_report import plot_jump_report, report_jump_bag
    from terrain_jump.bags.errors import BagError
    from terrain_jump.bags.reader import bag_info, format_info
    from terrain_jump.observation.apex import ObservationError

    if jumped is None or not jumped.bag:
        print("\nno bag: the observer announced none for the jump")
        return None
    try:
        info = bag_info(jumped.bag)
        report = report_jump_bag(jumped.bag)
        figure = plot_jump_report(report, out_dir / "jump_report.png")
    except (BagError, ObservationError, OSError) as exc:
        print(f"\nthe bag {jumped.bag} cannot be reported: {exc}")
        return None
    data = report.as_dict()
    print(f"\nbag of the jump: {jumped.bag}\n")
    print(f"$ terrain-jump bag info {jumped.bag}")
    print(format_info(info))
    print(f"\n$ terrain-jump report {jumped.bag} --plot {figure}")
    print(f"re-detected apex {report.apex.apex_height_m * 1e3:.2f} mm at "
          f"{report.apex.apex_time_s:.4f} s ({report.apex.samples_used} samples, RMS "
          f"{report.apex.fit_rms_residual_m * 1e3:.3f} mm); recorded "
          f"{(report.recorded_apex_height_m or 0.0) * 1e3:.2f} mm; target "
          f"{(report.target_apex_height_m or 0.0) * 1e3:.2f} mm, predicted "
          f"{(report.predicted_apex_height_m or 0.0) * 1e3:.2f} mm; achieved - target "
          f"{(data['achieved_minus_target_m'] or 0.0) * 1e3:+.2f} mm")
    print(f"wrote {figure}")
    return {**data, "plot": str(figure)}


def run(args: argparse.Namespace) -> int:
    """Entry point of ``terrain-jump demo``."""
    from terrain_jump.suite import workspace

    domain_problem = None if args.domain_id is not None else ros_domain_problem()
    if domain_problem:
        return _error(f"{domain_problem} (or give --domain-id)")
    out_dir = args.out_dir.expanduser().resolve()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _error(f"--out-dir {out_dir}: {exc.strerror or exc}")
    if not os.access(out_dir, os.W_OK):
        return _error(f"--out-dir {out_dir}: the directory is not writable")
    try:
        workspace.ensure_ros_environment()  # re-executes this process when needed
    except workspace.WorkspaceNotBuiltError as exc:
        return _error(str(exc))
    from terrain_jump.ros.harness import SuiteError, free_domain_id, run_with_suite

    domain, note = free_domain_id(args.domain_id)
    if domain is None:
        return _error(note.replace("choose another id", "choose another --domain-id"))
    if note:
        say(note)
    log_root = (args.log_dir.expanduser().resolve() if args.log_dir is not None
                else Path(tempfile.mkdtemp(prefix="terrain_jump_demo_")))
    # The demo asks two questions and stops: no background prefill competing
    # for the CPU (params/planner_node.yaml turns it on for real runs), and by
    # default an empty solution cache of its own, so that every run shows what
    # a fresh machine gets (cold starts) and no stale cache entry can change it.
    cache_dir = (args.cache_dir.expanduser().resolve() if args.cache_dir is not None
                 else log_root / "cache")
    # The observer's bags go beside the demo's other outputs.
    bag_dir = out_dir / "bags"
    override = ("planner_node:\n  ros__parameters:\n    prefill_cache: false\n"
                f"    cache_dir: {json.dumps(str(cache_dir))}\n"
                f"observer_node:\n  ros__parameters:\n    bag_dir: {json.dumps(str(bag_dir))}\n")
    say(f"starting the sim suite (ROS_DOMAIN_ID={domain}, logs under {log_root}, "
        f"solution cache {cache_dir})")
    started = time.monotonic()
    try:
        run_ = run_with_suite(_ask_both(args, domain), log_root=log_root, domain=domain,
                              params_override=override)
    except SuiteError as exc:
        return _error(str(exc))
    if run_.interrupted:
        say("interrupted: the suite is stopped")
        return EXIT_INTERRUPTED
    if run_.error is not None:
        say(f"FAILED while asking the planner: {run_.error}")
        say(f"suite logs: {run_.run_dir}")
        return EXIT_FAILED
    clean = run_.launcher_exit == 0
    say(f"suite {'stopped cleanly' if clean else 'did NOT stop cleanly'} "
        f"({time.monotonic() - started:.1f} s after start; logs: {run_.run_dir})")
    asked, jumped = run_.result or ([], None)

    try:
        results = _simulate_all(asked)
        written = _write_outputs(out_dir, results)
    except KeyboardInterrupt:
        say("interrupted")
        return EXIT_INTERRUPTED
    rows = [r for r, _, _ in results]
    print()
    print(format_table(rows))
    print()
    for a in asked:
        if not a.success:
            print(f"no plan for {a.terrain}: {a.message}")
    for r in rows:
        if r.simulated_m is None:
            print(f"the {r.plan_terrain} plan on {r.executed_on} made no jump: {r.sim_message}; "
                  f"the rod rose at most {r.extra['max_rod_rise_m'] * 1e3:.1f} mm above rest")
    print("error = (simulated - target) / target; IPOPT = the plan's reported solve time; "
          "round trip = request to response over DDS")
    if jumped is not None:
        hop = ("no camera samples" if jumped.hop_height_m is None
               else f"{jumped.hop_height_m * 1e3:.2f} mm")
        print(f"\njump on the simulated rig (/execute_jump, sim plugin, poppy seeds): "
              f"{jumped.status}, hop height {hop} as its camera saw it (target "
              f"{args.height * 1e3:.1f} mm); {jumped.segments_sent} segments, "
              f"{jumped.late_segments} late, buffer at least {jumped.min_buffer_fill} of "
              f"{jumped.buffer_depth}")
        if not jumped.success:
            print(f"  {jumped.message}")
    for p in written:
        print(f"wrote {p}")
    bag_report = _show_bag(jumped, out_dir)
    if args.json:
        print(json.dumps({
            "domain_id": domain,
            "suite_log_dir": str(run_.run_dir),
            "suite_stopped_cleanly": clean,
            "requests": [{"terrain": a.terrain, "target_apex_height_m": a.target_m,
                          "success": a.success, "message": a.message,
                          "round_trip_s": a.round_trip_s} for a in asked],
            "runs": [{"plan_terrain": r.plan_terrain, "executed_on": r.executed_on,
                      "target_apex_height_m": r.target_m, "predicted_apex_height_m": r.predicted_m,
                      "simulated_hop_height_m": r.simulated_m, "error_pct": r.error_pct,
                      "solve_time_s": r.solve_time_s, "iterations": r.iterations,
                      "warm_start_from": r.warm_start_from, **r.extra} for r in rows],
            "files": [str(p) for p in written],
            "rig_jump": None if jumped is None else {
                "plan_id": jumped.plan_id, "success": jumped.success, "status": jumped.status,
                "message": jumped.message, "hop_height_m": jumped.hop_height_m,
                "segments_sent": jumped.segments_sent, "late_segments": jumped.late_segments,
                "min_buffer_fill": jumped.min_buffer_fill, "buffer_depth": jumped.buffer_depth,
                "observed_apex_height_m": jumped.observed_apex_height_m,
                "bag": jumped.bag or None,
            },
            "bag_report": bag_report,
        }, indent=1))
    ok = (clean and len(asked) == len(TERRAINS) and all(a.success for a in asked)
          and jumped is not None and jumped.success and bag_report is not None)
    return EXIT_OK if ok else EXIT_FAILED
