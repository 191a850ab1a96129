"""The streaming benchmark (``terrain-jump bench stream``): is the drive's buffer kept ahead?

Each repeat streams a whole jump through the executor on a real-time plugin
(``sim`` at a 3000 Hz servo rate when it is installed, else ``loopback``) while
a background load runs (the CLI passes cold solves of the planner in another
process) and, beside it on its own thread, an ideal loop that does nothing but
sleep until the same deadlines for as long: the same load, the same in-process
plugin threads, the same moment, so the ratio is the streamer's own cost. The table
gives medians over the repeats: the share of segments that reached the drive
after it needed them, the buffer's minimum fill, and the host's lateness
(wake-up minus deadline, p50/p99/max) of both loops with their ratio.

Goals (the executor issue): no segment late enough to drain the buffer (none
late at all), and the buffer never below a quarter full.
"""

from __future__ import annotations

import contextlib
import statistics
import threading
import time
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from typing import Any

import numpy as np

from terrain_jump.execution.executor import Executor
from terrain_jump.execution.outcome import ExecutionError
from terrain_jump.execution.streamer import poll_period
from terrain_jump.hardware.component import HardwareComponent
from terrain_jump.hardware.interface import HardwareError
from terrain_jump.hardware.registry import installed_plugins, load_plugin_class
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan

PREFERRED_PLUGINS = ("sim", "loopback")
SERVO_RATE_HZ = 3000.0
Load = Callable[[], AbstractContextManager[object]]


class BenchError(ExecutionError):
    """The benchmark cannot run (no plugin, or the component does not start)."""


def default_plugin() -> str:
    """``sim`` when it is installed and loads, else ``loopback``."""
    for name in PREFERRED_PLUGINS:
        if name in installed_plugins():
            try:
                load_plugin_class(name)
            except HardwareError:
                continue
            return name
    raise BenchError(f"neither of {', '.join(PREFERRED_PLUGINS)} is installed")


def bench_parameters(plugin: str) -> dict[str, object]:
    """The benchmark's setting of a plugin: real-time pacing, and a 3000 Hz servo rate (the
    classic Accelnet's) when the plugin has one; each only when the plugin declares it."""
    wanted: dict[str, float | bool] = {"realtime": True, "servo_rate_hz": SERVO_RATE_HZ}
    chosen: dict[str, object] = {}
    for spec in load_plugin_class(plugin).PARAMETERS:
        if spec.name in wanted:
            value = wanted[spec.name]
            # the declared type (an integer rate stays an integer)
            chosen[spec.name] = type(spec.default)(value)
    return chosen


def ideal_loop(duration_s: float, period_s: float) -> dict[str, float]:
    """Lateness of a loop that only sleeps until deadlines ``period_s`` apart."""
    lateness = []
    start = time.monotonic()
    deadline = start + period_s
    while deadline - start <= duration_s:
        now = time.monotonic()
        if deadline > now:
            time.sleep(deadline - now)
        woke = time.monotonic()
        lateness.append(max(woke - deadline, 0.0))
        deadline += period_s * max(1, int(np.ceil((woke - deadline) / period_s)))
    values = np.asarray(lateness or [0.0])
    return {"lateness_p50_s": float(np.percentile(values, 50)),
            "lateness_p99_s": float(np.percentile(values, 99)),
            "max_lateness_s": float(values.max()), "wakeups": len(lateness)}


def run(plan: Plan, model: ModelParams, *, plugin: str | None = None,
        parameters: Mapping[str, object] | None = None, repeats: int = 3,
        load: Load | None = None, load_name: str = "none",
        progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Stream ``plan`` ``repeats`` times under ``load``; the figures and their medians."""
    name = plugin or default_plugin()
    chosen = {**bench_parameters(name), **dict(parameters or {})}
    component = HardwareComponent(name)
    started = component.configure(model, plan.terrain, chosen)
    if started.ok:
        started = component.activate()
    if not started.ok:
        component.shutdown()
        raise BenchError(f"the {name} plugin does not start: {started.message}")
    executor = Executor(component)
    runs: list[dict[str, Any]] = []
    try:
        with (load() if load is not None else contextlib.nullcontext()):
            prepared = executor.prepare(plan)
            period = poll_period(component.buffer_status().depth,
                                 prepared.schedule.segment_duration_s)
            for k in range(repeats):
                # The ideal loop runs beside the stream, on its own thread: the same load,
                # the same in-process plugin threads, the same moment.
                box: list[dict[str, float]] = []
                beside = threading.Thread(
                    target=lambda out=box: out.append(ideal_loop(prepared.schedule.duration_s,
                                                                 period)),
                    daemon=True, name="ideal-loop")
                beside.start()
                result = executor.execute(plan)
                beside.join()
                ideal = box[0]
                runs.append({
                    "status": result.status.value, "message": result.message,
                    "stream": {
                        "late_share": result.late_segments / max(result.segments_sent, 1),
                        "late_segments": result.late_segments,
                        "missed_segments": result.missed_segments,
                        "min_buffer_fill": result.min_buffer_fill,
                        "underruns": result.underruns,
                        "lateness_p50_s": result.lateness_p50_s,
                        "lateness_p99_s": result.lateness_p99_s,
                        "max_lateness_s": result.max_lateness_s,
                    },
                    "ideal": ideal,
                    "segments": result.segments_sent, "buffer_depth": result.buffer_depth,
                    "segment_duration_s": result.segment_duration_s,
                    "poll_period_s": period, "duration_s": result.duration_s,
                })
                if progress is not None:
                    progress(f"repeat {k + 1}/{repeats}: {result.status.value}, "
                             f"{result.segments_sent} segments, "
                             f"{result.late_segments} late, min fill {result.min_buffer_fill}"
                             f"/{result.buffer_depth}, max lateness "
                             f"{result.max_lateness_s * 1e3:.2f} ms (ideal "
                             f"{ideal['max_lateness_s'] * 1e3:.2f} ms)")
    finally:
        component.shutdown()
    summary = _summary(name, plan, load_name, runs)
    summary["parameters"] = {k: v for k, v in chosen.items()}
    return summary


def _median(runs: list[dict[str, Any]], loop: str, key: str) -> float:
    return float(statistics.median(r[loop][key] for r in runs))


def _summary(plugin: str, plan: Plan, load_name: str,
             runs: list[dict[str, Any]]) -> dict[str, Any]:
    first = runs[0]
    stream = {key: _median(runs, "stream", key) for key in first["stream"]}
    ideal = {key: _median(runs, "ideal", key) for key in
             ("lateness_p50_s", "lateness_p99_s", "max_lateness_s")}
    ratio = {key: (stream[key] / ideal[key] if ideal[key] > 0 else None) for key in ideal}
    depth = int(first["buffer_depth"])
    worst_fill = min(r["stream"]["min_buffer_fill"] for r in runs)
    return {
        "plugin": plugin, "plan_id": plan.id, "load": load_name, "repeats": len(runs),
        "segments": first["segments"], "buffer_depth": depth,
        "segment_duration_s": first["segment_duration_s"],
        "poll_period_s": first["poll_period_s"],
        "stream": stream, "ideal": ideal, "ratio": ratio,
        "failed_repeats": sum(r["status"] != "succeeded" for r in runs),
        "failures": [r["message"] for r in runs if r["status"] != "succeeded"],
        "goals": {
            "every_jump_succeeded": all(r["status"] == "succeeded" for r in runs),
            "no_late_segment": all(r["stream"]["late_segments"] == 0 for r in runs),
            "buffer_above_quarter": worst_fill >= depth / 4,
            "worst_min_buffer_fill": worst_fill,
        },
        "runs": runs,
    }


def format_table(result: dict[str, Any]) -> str:
    """The benchmark as a text table."""
    s, i, r = result["stream"], result["ideal"], result["ratio"]

    def ms(value: float | None) -> str:
        return "-" if value is None else f"{value * 1e3:.3f}"

    def x(value: float | None) -> str:
        return "-" if value is None else f"{value:.2f}x"

    lines = [
        f"stream benchmark: plugin {result['plugin']}, plan {result['plan_id']}, "
        f"{result['segments']} segments of {result['segment_duration_s'] * 1e3:g} ms, "
        f"buffer {result['buffer_depth']} slots, poll every "
        f"{result['poll_period_s'] * 1e3:g} ms, load: {result['load']}, "
        f"median of {result['repeats']}",
        "plugin parameters: " + (", ".join(f"{k}={v}" for k, v in
                                           result.get("parameters", {}).items()) or "defaults"),
        "",
        f"{'figure':<28} {'streamer':>12} {'ideal loop':>12} {'ratio':>8}",
        f"{'late segments (share)':<28} {s['late_share']:>12.2%} {'-':>12} {'-':>8}",
        f"{'missed segments':<28} {s['missed_segments']:>12.0f} {'-':>12} {'-':>8}",
        f"{'drive underruns':<28} {s['underruns']:>12.0f} {'-':>12} {'-':>8}",
        f"{'buffer min fill (slots)':<28} {s['min_buffer_fill']:>12.0f} {'-':>12} {'-':>8}",
    ]
    for key, label in (("lateness_p50_s", "host lateness p50 [ms]"),
                       ("lateness_p99_s", "host lateness p99 [ms]"),
                       ("max_lateness_s", "host lateness max [ms]")):
        lines.append(f"{label:<28} {ms(s[key]):>12} {ms(i[key]):>12} {x(r[key]):>8}")
    g = result["goals"]
    lines += [
        "",
        f"jumps that did not succeed ...... {result['failed_repeats']} of {result['repeats']}",
        *(f"  {message}" for message in result["failures"]),
        f"goal: no segment late ........... {'met' if g['no_late_segment'] else 'MISSED'}",
        f"goal: buffer >= 1/4 full ........ "
        f"{'met' if g['buffer_above_quarter'] else 'MISSED'} (worst min fill "
        f"{g['worst_min_buffer_fill']} of {result['buffer_depth']})",
    ]
    return "\n".join(lines)


# --- the Copley driver over its two links (``bench stream --driver copley``) ------------------

COPLEY_SERIAL_BAUD = 115200
COPLEY_CAN_BITRATE = 1_000_000
COPLEY_COUNTS_PER_M = 1e6


def copley_rows(plan: Plan, model: ModelParams, *, repeats: int = 1,
                progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The ``copley`` plugin streaming ``plan`` through the executor to the simulated drive,
    over serial at 115200 baud (a pty) and over CANopen at 1 Mbit/s (a virtual CAN bus):
    per link the buffer's minimum fill (measured, worst of the repeats; and predicted),
    the link's utilisation (segments/s the plan needs over what the link carries), and
    the highest segment rate the link sustains for a jump this long (the shortest
    whole-millisecond segment time whose buffer never runs dry, inverted)."""
    from terrain_jump.hardware.copley import CopleyDrive
    from terrain_jump.hardware.copley.canopen_sim import CanopenSimulatedDrive
    from terrain_jump.hardware.copley.drive_sim import PvtDriveCore, SimulatedCopleyDrive
    from terrain_jump.hardware.copley.link import shortest_segment_ms

    rows: list[dict[str, Any]] = []
    for link in ("serial", "can"):
        start = float(plan.z_d[0])
        drive: PvtDriveCore
        if link == "serial":
            serial = SimulatedCopleyDrive(model, counts_per_m=COPLEY_COUNTS_PER_M,
                                          start_position_m=start)
            port = serial.start()
            drive = serial
            parameters: dict[str, object] = {"port": port, "baud": COPLEY_SERIAL_BAUD}
            name = f"serial {COPLEY_SERIAL_BAUD} baud"
        else:
            channel = f"bench-{time.monotonic_ns()}"
            can_drive = CanopenSimulatedDrive(model, can_channel=channel,
                                              counts_per_m=COPLEY_COUNTS_PER_M,
                                              start_position_m=start)
            can_drive.start()
            drive = can_drive
            parameters = {"transport": "canopen", "can_channel": channel,
                          "bitrate": COPLEY_CAN_BITRATE}
            name = f"CANopen {COPLEY_CAN_BITRATE} bit/s"
        parameters["counts_per_m"] = COPLEY_COUNTS_PER_M
        component = HardwareComponent("copley")
        try:
            started = component.configure(model, plan.terrain, parameters)
            if started.ok:
                started = component.activate()
            if not started.ok:
                raise BenchError(f"copley over {name} does not start: {started.message}")
            executor = Executor(component)
            prepared = executor.prepare(plan)
            results = [executor.execute(plan) for _ in range(repeats)]
            plugin = component.plugin
            assert isinstance(plugin, CopleyDrive)
            fastest_ms = shortest_segment_ms(prepared.schedule.duration_s, plugin.link_costs())
        finally:
            component.shutdown()
            drive.close()
        check = prepared.link
        row: dict[str, Any] = {
            "link": name, "segment_ms": prepared.schedule.segment_duration_s * 1e3,
            "segments": prepared.schedule.segment_count,
            "duration_s": prepared.schedule.duration_s,
            "statuses": [r.status.value for r in results],
            "failures": [r.message for r in results if r.status.value != "succeeded"],
            "buffer_depth": results[0].buffer_depth,
            "min_buffer_fill": min(r.min_buffer_fill for r in results),
            "underruns": max(r.underruns for r in results),
            "predicted_min_fill": None if check is None else check.predicted_min_fill,
            "link_segments_per_s": None if check is None else check.link_segments_per_s,
            "link_utilisation": None if check is None else check.utilisation,
            "fastest_segment_ms": fastest_ms,
            "highest_segment_rate_hz": None if fastest_ms is None else 1e3 / fastest_ms,
        }
        rows.append(row)
        if progress is not None:
            progress(f"copley over {name}: {', '.join(row['statuses'])}, min fill "
                     f"{row['min_buffer_fill']}/{row['buffer_depth']}")
    return {"driver": "copley", "plan_id": plan.id, "terrain": plan.terrain,
            "repeats": repeats, "rows": rows,
            "failed": sum(len(r["failures"]) for r in rows)}


def format_copley_table(result: dict[str, Any]) -> str:
    """The Copley rows as a text table."""
    def opt(value: float | None, fmt: str) -> str:
        return "-" if value is None else format(value, fmt)

    lines = [f"copley streaming benchmark: plan {result['plan_id']} on {result['terrain']}, "
             f"{result['repeats']} jump(s) per link, against the simulated drive",
             f"{'link':<24} {'segment':>8} {'points':>7} {'min fill':>9} {'predicted':>9} "
             f"{'utilisation':>11} {'carried/s':>10} {'max rate/s':>10}"]
    for row in result["rows"]:
        lines.append(
            f"{row['link']:<24} {row['segment_ms']:>6g}ms {row['segments']:>7} "
            f"{row['min_buffer_fill']:>5}/{row['buffer_depth']:<3} "
            f"{opt(row['predicted_min_fill'], 'd'):>9} "
            f"{opt(row['link_utilisation'], '.1%'):>11} "
            f"{opt(row['link_segments_per_s'], '.0f'):>10} "
            f"{opt(row['highest_segment_rate_hz'], '.0f'):>10}")
        for failure in row["failures"]:
            lines.append(f"  failed: {failure}")
    lines.append("min fill: the buffer's lowest fill while points were still to come (worst "
                 "repeat); utilisation: the plan's segments/s over what the link carries; "
                 "max rate: the highest segment rate the link feeds for a jump this long "
                 "(1000/s is the 1 ms floor of a Copley segment).")
    return "\n".join(lines)
