"""``terrain-jump report``: the apex of a recorded jump, re-detected from its raw data.

    terrain-jump report BAG_OR_DIR... [--plot FILE.png] [--json]
    terrain-jump report BAG --image-topic TOPIC --metres-per-pixel M --zero-height-row ROW
                        [--threshold T] [--json]

A jump bag of the suite: the apex re-detected from ``/rod_track``, beside the
recorded ``/apex`` and the plan's target and prediction.

Several bags, or directories of bags (a directory that is a bag is one bag, any
other stands for its immediate subdirectories that are bags, sorted): a table of
target vs achieved, one row per jump, and a summary line (count, mean and mean
absolute error, error = re-detected apex - target). A bag that cannot be read, or
holds no flight, gets one line on stderr with its reason and the others are still
analysed. ``--json`` gives one object with ``jumps`` (each entry the single-bag
object), ``failed`` and ``summary``; for exactly one bag the single-bag fields stay
at the top level as well. ``--plot FILE.png`` with several bags writes one figure
per jump, FILE_1.png, FILE_2.png, ... in the order of the table.

With ``--image-topic``, a bag of camera frames only (``sensor_msgs/Image``, mono8
or rgb8, on TOPIC; MCAP or SQLite storage, recorded here or elsewhere): the
built-in white-ball tracker on every frame (image rows grow downwards; ROW is the
row of the ball's centre at zero height), then the ballistic apex fit. Prints the
apex height above the rest height seen before motion and its time since the
first frame; ``--json`` gives one object with ``apex_height_m``, ``apex_time_s``,
``frames_used``, ``frames_rejected`` and more.

Exit codes: 0 found, 1 no apex in the data (no flight, too few samples), 2 bad
input (flags, a bag that cannot be read, a topic that is not in it). With several
bags: 2 only when none could be read, 1 when none gave an apex, else 0.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from terrain_jump import topics
from terrain_jump.analysis.frames import apex_from_frames
from terrain_jump.analysis.jump_report import (
    JumpReport,
    JumpReportSet,
    expand_bag_paths,
    report_jump_bag,
    report_jump_bags,
)
from terrain_jump.bags.errors import BagError
from terrain_jump.cli.args import int_in_range, positive_float
from terrain_jump.cli.exits import EXIT_FAILED, EXIT_OK, EXIT_USAGE, report_error
from terrain_jump.observation.apex import ObservationError

PROG = "terrain-jump report"


def finite_float(text: str) -> float:
    """Any finite number (a row may lie outside the image)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def add_parser(subparsers: Any) -> None:
    """Register ``report``."""
    report = subparsers.add_parser(
        "report", help="the apex of a recorded jump, re-detected from its tracking or frames",
        description="A jump bag of the suite: re-detect the apex from /rod_track and compare "
        "it with the recorded /apex and the plan's target and prediction; several bags (or "
        "directories of bags) give a table of target vs achieved and its summary, and "
        "--plot FILE.png one figure per jump (FILE_1.png, ...). With --image-topic (one bag): "
        "run the built-in white-ball tracker and the ballistic apex fit on the camera frames "
        "(sensor_msgs/Image, mono8 or rgb8) of any rosbag2 bag (MCAP or SQLite) and report "
        "the apex height above the rest height seen before motion. Exit code: 0 found, 1 no "
        "apex in the data, 2 bad input.")
    report.add_argument("bags", nargs="+", metavar="BAG_OR_DIR",
                        help="jump bags, or directories holding bags (one with --image-topic)")
    report.add_argument("--image-topic", metavar="TOPIC",
                        help="the topic of the camera frames (a frames-only bag)")
    report.add_argument("--metres-per-pixel", type=positive_float, metavar="M",
                        help="the camera's scale at the ball [m/pixel] (with --image-topic)")
    report.add_argument("--zero-height-row", type=finite_float, metavar="ROW",
                        help="the image row of the ball's centre at zero height (rows grow "
                        "downwards)")
    report.add_argument("--threshold", type=int_in_range(1, 254), default=128, metavar="T",
                        help="grey level above which a pixel is the ball (default 128)")
    report.add_argument("--plot", metavar="FILE.png", default=None,
                        help="a jump bag: write the figure of the jump (command, measured "
                        "actuator, rod height, apex)")
    report.add_argument("--json", action="store_true", help="one JSON object on stdout")
    report.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    """Analyse a jump bag, or a frame bag with --image-topic."""
    camera = {"--metres-per-pixel": args.metres_per_pixel,
              "--zero-height-row": args.zero_height_row}
    if args.image_topic is None:
        given = [flag for flag, value in camera.items() if value is not None]
        if given:
            return report_error(PROG, f"{' and '.join(given)} need --image-topic (they "
                                "calibrate the frames of a camera topic)")
        bags = expand_bag_paths(args.bags)
        if len(bags) == 1:
            return _report_jump(args, bags[0])
        return _report_jumps(args, bags)
    if len(args.bags) != 1:
        return report_error(PROG, f"--image-topic analyses one bag, {len(args.bags)} were "
                            "given (run it once per bag)")
    args.bag = args.bags[0]
    missing = [flag for flag, value in camera.items() if value is None]
    if missing:
        return report_error(PROG, f"--image-topic needs {' and '.join(missing)} (the "
                            "camera's calibration)")
    try:
        result = apex_from_frames(args.bag, args.image_topic,
                                  metres_per_pixel=args.metres_per_pixel,
                                  zero_height_row=args.zero_height_row,
                                  threshold=args.threshold)
    except BagError as exc:
        return report_error(PROG, str(exc), EXIT_USAGE)
    except ObservationError as exc:
        return report_error(PROG, f"no apex in the frames of {args.image_topic}: {exc}",
                            EXIT_FAILED)
    if args.json:
        print(json.dumps(result.as_dict(), indent=2))
        return EXIT_OK
    apex = result.apex
    reasons = ", ".join(f"{k} {v}" for k, v in result.rejected_by_reason.items()) or "none"
    print(f"bag:              {result.bag}")
    print(f"image topic:      {result.image_topic} ({result.frames_total} frames)")
    print(f"frames used:      {result.frames_used}")
    print(f"frames rejected:  {result.frames_rejected} ({reasons})")
    print(f"apex height:      {apex.apex_height_m * 1e3:.2f} mm above rest")
    print(f"apex time:        {apex.apex_time_s:.4f} s after the first frame "
          f"(motion from {apex.motion_start_time_s:.4f} s, times from {result.time_base})")
    print(f"fit:              {apex.samples_used} samples, {apex.samples_rejected} rejected, "
          f"RMS residual {apex.fit_rms_residual_m * 1e3:.3f} mm")
    return EXIT_OK


def _report_jump(args: argparse.Namespace, bag: Path) -> int:
    """Target, prediction, recorded and re-detected apex of a suite jump bag."""
    try:
        result = report_jump_bag(bag)
    except BagError as exc:
        return report_error(PROG, str(exc), EXIT_USAGE)
    except ObservationError as exc:
        return report_error(PROG, f"no apex in {topics.ROD_TRACK_TOPIC}: {exc}", EXIT_FAILED)
    data = result.as_dict()
    if args.plot:
        from terrain_jump.analysis.jump_report import plot_jump_report

        try:
            data["plot"] = str(plot_jump_report(result, args.plot))
        except OSError as exc:
            return report_error(PROG, f"--plot {args.plot}: {exc.strerror or exc}", EXIT_USAGE)
    if args.json:
        # today's single-bag object, and the several-bag shape beside it
        summary = JumpReportSet([result], []).summary()
        print(json.dumps({**data, "jumps": [dict(data)], "failed": [], "summary": summary},
                         indent=2))
        return EXIT_OK

    print(f"bag:                 {result.bag}")
    print(f"plan:                {result.plan_id or '-'} on {result.terrain or '-'}")
    print(f"target apex:         {mm(result.target_apex_height_m)}")
    print(f"predicted apex:      {mm(result.predicted_apex_height_m)}")
    print(f"recorded apex:       {mm(result.recorded_apex_height_m)}")
    print(f"re-detected apex:    {mm(result.apex.apex_height_m)} at "
          f"{result.apex.apex_time_s:.4f} s ({result.apex.samples_used} samples, "
          f"RMS {result.apex.fit_rms_residual_m * 1e3:.3f} mm)")
    print(f"achieved - target:   {mm(data['achieved_minus_target_m'])}")
    print(f"camera samples:      {result.track_samples} ({result.samples_out_of_order} out of "
          "order, skipped)")
    if args.plot:
        print(f"figure:              {data['plot']}")
    return EXIT_OK


def mm(value: float | None) -> str:
    """A height in mm for the text output, ``-`` when unknown."""
    return "-" if value is None else f"{value * 1e3:8.2f} mm"


def _report_jumps(args: argparse.Namespace, bags: list[Path]) -> int:
    """Target vs achieved over several jump bags."""
    results = report_jump_bags(bags)
    for failure in results.failures:
        print(f"{PROG}: {failure.bag}: {failure.message}", file=sys.stderr)
    if results.readable_count == 0:
        return report_error(PROG, f"none of the {len(bags)} bags could be read", EXIT_USAGE)
    if not results.reports:
        return report_error(PROG, f"no apex in any of the {len(bags)} bags", EXIT_FAILED)
    data = results.as_dict()
    if args.plot:
        from terrain_jump.analysis.jump_report import plot_jump_report

        figure = Path(args.plot)
        for index, (report, entry) in enumerate(
                zip(results.reports, data["jumps"], strict=True), start=1):
            path = figure.with_name(f"{figure.stem}_{index}{figure.suffix or '.png'}")
            try:
                entry["plot"] = str(plot_jump_report(report, path))
            except OSError as exc:
                return report_error(PROG, f"--plot {path}: {exc.strerror or exc}", EXIT_USAGE)
    if args.json:
        print(json.dumps(data, indent=2))
        return EXIT_OK
    print(format_table(results.reports))
    summary = data["summary"]
    line = (f"{summary['analysed']} of {summary['bags']} bags analysed, "
            f"{summary['with_target']} with a target")
    if summary["mean_error_m"] is not None:
        line += (f": mean error {summary['mean_error_m'] * 1e3:+.2f} mm, "
                 f"MAE {summary['mean_abs_error_m'] * 1e3:.2f} mm")
    print(line)
    for entry in data["jumps"]:
        if "plot" in entry:
            print(f"figure: {entry['plot']}")
    return EXIT_OK


def format_table(reports: list[JumpReport]) -> str:
    """One row per jump: plan id, terrain, target, predicted, recorded apex, re-detected
    apex and error (re-detected - target), heights in mm."""
    def cell(value: float | None, sign: bool = False) -> str:
        if value is None:
            return "-"
        return f"{value * 1e3:+.2f}" if sign else f"{value * 1e3:.2f}"

    head = ["plan", "terrain", "target", "predicted", "recorded", "re-detected", "error"]
    rows = [[r.plan_id or r.bag.name, r.terrain or "-", cell(r.target_apex_height_m),
             cell(r.predicted_apex_height_m), cell(r.recorded_apex_height_m),
             cell(r.apex.apex_height_m), cell(r.as_dict()["achieved_minus_target_m"], True)]
            for r in reports]
    widths = [max(len(row[i]) for row in [head, *rows]) for i in range(len(head))]

    def line(row: list[str]) -> str:
        return "  ".join(v.ljust(w) if i < 2 else v.rjust(w)
                         for i, (v, w) in enumerate(zip(row, widths, strict=True))).rstrip()

    return "\n".join([line(head) + "   [mm]", *(line(row) for row in rows)])
