"""The report of one of the suite's jump bags: the apex re-detected from the raw
tracking (``/rod_track``), against the apex the observer recorded (``/apex``) and
the plan's target and prediction (``/jump_plan``).

Camera samples whose time is not after the previous sample's (a batch out of
order, a repeated batch) are skipped and counted.

Several bags (``report_jump_bags``): each bag, or each bag directly inside a directory
of bags, reported in turn; one that cannot be read or holds no flight is kept as a
:class:`BagFailure` with its reason and the rest are still analysed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from terrain_jump import topics
from terrain_jump.bags.errors import BagError
from terrain_jump.bags.reader import bag_info, read_messages, require_topics
from terrain_jump.observation.apex import ApexObservation, ObservationError, detect_apex


@dataclass(frozen=True)
class JumpReport:
    """Target, prediction, recorded and re-detected apex of one jump bag."""

    bag: Path
    plan_id: str
    terrain: str
    target_apex_height_m: float | None
    predicted_apex_height_m: float | None
    recorded_apex_height_m: float | None
    recorded_apex_time_s: float | None
    apex: ApexObservation  # re-detected from the raw tracking
    track_samples: int
    samples_out_of_order: int
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)  # for the plot

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        def diff(a: float | None) -> float | None:
            return None if a is None else self.apex.apex_height_m - a

        return {
            "bag": str(self.bag), "plan_id": self.plan_id, "terrain": self.terrain,
            "apex_height_m": self.apex.apex_height_m, "apex_time_s": self.apex.apex_time_s,
            "target_apex_height_m": self.target_apex_height_m,
            "predicted_apex_height_m": self.predicted_apex_height_m,
            "recorded_apex_height_m": self.recorded_apex_height_m,
            "recorded_apex_time_s": self.recorded_apex_time_s,
            "achieved_minus_target_m": diff(self.target_apex_height_m),
            "achieved_minus_predicted_m": diff(self.predicted_apex_height_m),
            "redetected_minus_recorded_m": diff(self.recorded_apex_height_m),
            "fit_rms_residual_m": self.apex.fit_rms_residual_m,
            "fit_samples_used": self.apex.samples_used,
            "fit_samples_rejected": self.apex.samples_rejected,
            "track_samples": self.track_samples,
            "samples_out_of_order": self.samples_out_of_order,
        }


def report_jump_bag(bag: str | os.PathLike[str], *, top_fraction: float | None = None,
                    fit_gravity: bool | None = None) -> JumpReport:
    """Re-detect the apex of a jump bag and put it beside what was recorded and planned.

    The fit's ``top_fraction`` and ``fit_gravity`` default to the observer's that
    recorded the bag (its parameters in the metadata's custom_data), else to
    ``detect_apex``'s own defaults.
    """
    path = Path(bag)
    info = bag_info(path)
    try:
        observer = json.loads(info.custom_data.get("observer_parameters", "{}"))
    except ValueError:
        observer = {}
    fit: dict[str, Any] = {}
    top = top_fraction if top_fraction is not None else observer.get("apex_top_fraction")
    if isinstance(top, (int, float)):
        fit["top_fraction"] = float(top)
    gravity = fit_gravity if fit_gravity is not None else observer.get("apex_fit_gravity")
    if isinstance(gravity, bool):
        fit["fit_gravity"] = gravity
    require_topics(info, [topics.ROD_TRACK_TOPIC])
    times: list[np.ndarray] = []
    heights: list[np.ndarray] = []
    plan: Any = None
    apex_msg: Any = None
    actuator: dict[str, list[np.ndarray]] = {"time": [], "z_d": [], "actuator_position": []}
    wanted = [t.name for t in info.topics if t.message_count and t.name in (
        topics.ROD_TRACK_TOPIC, topics.JUMP_PLAN_TOPIC, topics.APEX_TOPIC,
        topics.ACTUATOR_STATE_TOPIC)]
    for item in read_messages(path, wanted):
        if item.topic == topics.ACTUATOR_STATE_TOPIC:
            for key, values in actuator.items():
                values.append(np.asarray(getattr(item.message, key), dtype=float))
        elif item.topic == topics.ROD_TRACK_TOPIC:
            times.append(np.asarray(item.message.time, dtype=float))
            heights.append(np.asarray(item.message.rod_height, dtype=float))
        elif item.topic == topics.JUMP_PLAN_TOPIC:
            plan = item.message
        else:
            apex_msg = item.message
    t = np.concatenate(times) if times else np.zeros(0)
    h = np.concatenate(heights) if heights else np.zeros(0)
    # keep each sample only when it is later than every sample kept before it
    keep = np.zeros(t.size, dtype=bool)
    latest = -np.inf
    for i, value in enumerate(t):
        if value > latest:
            keep[i], latest = True, value
    plan_id = plan.id if plan is not None else (apex_msg.plan_id if apex_msg else "")
    apex = detect_apex(t[keep], h[keep], plan_id=plan_id, **fit)
    return JumpReport(
        bag=path, plan_id=plan_id, terrain=plan.terrain if plan is not None else "",
        target_apex_height_m=float(plan.target_apex_height) if plan is not None else None,
        predicted_apex_height_m=(float(plan.predicted_apex_height) if plan is not None
                                 else None),
        recorded_apex_height_m=float(apex_msg.apex_height) if apex_msg is not None else None,
        recorded_apex_time_s=float(apex_msg.apex_time) if apex_msg is not None else None,
        apex=apex, track_samples=int(t.size), samples_out_of_order=int(t.size - keep.sum()),
        series={"track_time_s": t[keep], "rod_height_m": h[keep],
                **{f"actuator_{key}": np.concatenate(v) if v else np.zeros(0)
                   for key, v in actuator.items()}})


def is_bag_dir(path: Path) -> bool:
    """A directory that is itself a rosbag2 bag: it holds metadata.yaml or a storage file
    (.mcap, .db3; a bag whose recorder was killed has no metadata.yaml yet)."""
    if not path.is_dir():
        return False
    return (path / "metadata.yaml").is_file() or any(
        p.suffix in (".mcap", ".db3") and p.is_file() for p in path.iterdir())


def expand_bag_paths(paths: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """The bags named by ``paths``, in the order given: a bag directory is one bag; any
    other directory stands for its immediate subdirectories that are bags, sorted by name.
    A path that is neither (missing, a file, a directory without bags) is kept as it is,
    so that reading it reports why it is not a bag."""
    out: list[Path] = []
    for given in paths:
        path = Path(given)
        if path.is_dir() and not is_bag_dir(path):
            inner = sorted(p for p in path.iterdir() if is_bag_dir(p))
            if inner:
                out.extend(inner)
                continue
        out.append(path)
    return out


@dataclass(frozen=True)
class BagFailure:
    """A bag that gave no report: ``unreadable`` (not a bag, corrupt, of another robot) or
    ``no_apex`` (readable, but its tracking holds no flight to fit)."""

    bag: Path
    reason: str  # "unreadable" | "no_apex"
    message: str

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"bag": str(self.bag), "reason": self.reason, "error": self.message}


@dataclass(frozen=True)
class JumpReportSet:
    """The reports of several jump bags (target vs achieved) and the bags that gave none."""

    reports: list[JumpReport]
    failures: list[BagFailure]

    @property
    def readable_count(self) -> int:
        """Bags that could be read (with or without an apex in them)."""
        return len(self.reports) + sum(f.reason == "no_apex" for f in self.failures)

    def summary(self) -> dict[str, Any]:
        """Count, mean and mean absolute of achieved - target over the jumps with a target
        (a bag without its plan has none) [m]."""
        errors = [e for r in self.reports
                  if (e := r.as_dict()["achieved_minus_target_m"]) is not None]
        return {
            "bags": len(self.reports) + len(self.failures), "analysed": len(self.reports),
            "failed": len(self.failures), "with_target": len(errors),
            "mean_error_m": float(np.mean(errors)) if errors else None,
            "mean_abs_error_m": float(np.mean(np.abs(errors))) if errors else None}

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: ``jumps`` (each a :meth:`JumpReport.as_dict`), ``failed``, ``summary``."""
        return {"jumps": [r.as_dict() for r in self.reports],
                "failed": [f.as_dict() for f in self.failures], "summary": self.summary()}


def report_jump_bags(paths: Sequence[str | os.PathLike[str]]) -> JumpReportSet:
    """:func:`report_jump_bag` on each bag of ``paths`` (see :func:`expand_bag_paths`); a bag
    that fails is recorded with its reason and the others are still analysed."""
    reports: list[JumpReport] = []
    failures: list[BagFailure] = []
    for bag in expand_bag_paths(paths):
        try:
            reports.append(report_jump_bag(bag))
        except BagError as exc:
            failures.append(BagFailure(bag, "unreadable", str(exc)))
        except ObservationError as exc:
            failures.append(BagFailure(
                bag, "no_apex", f"no apex in {topics.ROD_TRACK_TOPIC}: {exc}"))
    return JumpReportSet(reports, failures)


def plot_jump_report(report: JumpReport, path: str | os.PathLike[str]) -> Path:
    """The report's figure: command and measured actuator, the rod's height and the apex."""
    from terrain_jump.plots.jump import plot_recorded_jump

    s = report.series
    return plot_recorded_jump(
        path, title=f"{report.plan_id or report.bag.name} on {report.terrain or '?'}",
        actuator_time_s=s["actuator_time"], z_d_m=s["actuator_z_d"],
        actuator_position_m=s["actuator_actuator_position"], track_time_s=s["track_time_s"],
        rod_height_m=s["rod_height_m"], apex_time_s=report.apex.apex_time_s,
        apex_height_m=report.apex.apex_height_m, rest_height_m=report.apex.rest_height_m,
        target_apex_height_m=report.target_apex_height_m,
        predicted_apex_height_m=report.predicted_apex_height_m)
