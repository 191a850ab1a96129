"""Helpers of the Copley driver's tests: the PVT segments of a plan, the plugin's
parameters, and the streaming loop as the executor runs it (through the interface)."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from terrain_jump.hardware.copley import CopleyDrive
from terrain_jump.hardware.copley.protocol import CopleyProtocolError
from terrain_jump.hardware.interface import (
    CallbackReturn,
    PluginConfig,
    Segment,
    SegmentSchedule,
    declared_parameters,
)
from terrain_jump.parameter_spec import ParameterDefault
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan

ORIGIN_COUNTS = 123_456  # the drive's position at power-on: commands are relative to it
COUNTS_PER_M = 1e6


def plan_segments(plan: Plan, segment_s: float) -> tuple[SegmentSchedule, list[Segment]]:
    """The plan's whole command sampled every segment_s from t = 0 (held after its end)."""
    command = plan.command()
    end = command.end_time_s
    count = math.ceil(end / segment_s - 1e-9) + 1
    times = np.arange(count) * segment_s
    z, zdot, _ = command.evaluate(np.minimum(times, end))
    zdot = np.where(times > end, 0.0, zdot)
    segments = [Segment(k, float(times[k]), 0.0 if k == 0 else segment_s, float(z[k]),
                        float(zdot[k])) for k in range(count)]
    return SegmentSchedule(segment_s, count, float(times[-1])), segments


def parameters(port: str, **overrides: ParameterDefault) -> dict[str, ParameterDefault]:
    """The plugin's parameters: its defaults, this port, the tests' counts per metre."""
    values: dict[str, ParameterDefault] = {n: s.default for n, s in
                                 declared_parameters(CopleyDrive).items()}
    values.update(port=port, counts_per_m=COUNTS_PER_M, **overrides)
    return values


def can_parameters(channel: str, **overrides: ParameterDefault) -> dict[str, ParameterDefault]:
    """The plugin's parameters for the CANopen transport on this python-can channel
    (``virtual`` unless overridden)."""
    values = parameters("", transport="canopen", can_channel=channel)
    values.update(overrides)
    return values


def configure_can(rigid: ModelParams, channel: str,
                  **overrides: ParameterDefault) -> CopleyDrive:
    """A configured and activated plugin over CANopen (asserts both transitions succeed)."""
    plugin = CopleyDrive()
    config = PluginConfig(rigid, "rigid", can_parameters(channel, **overrides))
    assert plugin.on_configure(config) is CallbackReturn.SUCCESS, plugin.last_message
    assert plugin.on_activate() is CallbackReturn.SUCCESS, plugin.last_message
    return plugin


def unique_multicast_group() -> str:
    """A udp_multicast channel (an IPv4 group) of this test alone: processes of other
    tests on this machine use other groups, so their frames never meet."""
    token = uuid.uuid4().int
    return f"239.{74 + token % 100}.{token >> 8 & 0xFF}.{1 + (token >> 16) % 254}"


def configure(rigid: ModelParams, port: str, **overrides: ParameterDefault) -> CopleyDrive:
    """A configured and activated plugin (asserts both transitions succeed)."""
    plugin = CopleyDrive()
    config = PluginConfig(rigid, "rigid", parameters(port, **overrides))
    assert plugin.on_configure(config) is CallbackReturn.SUCCESS, plugin.last_message
    assert plugin.on_activate() is CallbackReturn.SUCCESS, plugin.last_message
    return plugin


@dataclass
class StreamOutcome:
    error: str  # "" : the move ended with motion_done
    passes: int
    sent: int
    min_fill_while_feeding: int | None
    underruns: int


def stream(plugin: CopleyDrive, schedule: SegmentSchedule, segments: Sequence[Segment],
           *, max_passes: int = 200_000) -> StreamOutcome:
    """The executor's loop: prepare, pre-fill, start, then read / free slots / write until
    the drive reports the move done or a call fails (its message)."""
    prepared = plugin.prepare_motion(schedule)
    if not prepared.ok:
        return StreamOutcome(prepared.message, 0, 0, None, 0)
    sent, passes, min_fill, underruns = 0, 0, None, 0
    try:
        while sent < len(segments):  # pre-fill: nothing moves yet
            written = plugin.write(segments[sent:])
            assert written.ok, written.message
            if written.accepted == 0:
                break
            sent += written.accepted
        started = plugin.start_motion()
        if not started.ok:
            return StreamOutcome(started.message, 0, sent, None, 0)
        while passes < max_passes:
            passes += 1
            state = plugin.read()
            if not state.ok:
                return StreamOutcome(state.message, passes, sent, min_fill, underruns)
            status = plugin.buffer_status()
            underruns = status.underruns
            if sent < len(segments):
                min_fill = status.fill if min_fill is None else min(min_fill, status.fill)
                written = plugin.write(segments[sent:])
                if not written.ok:
                    return StreamOutcome(written.message, passes, sent, min_fill, underruns)
                sent += written.accepted
            elif not status.motion_done:
                ended = plugin.end_motion()
                assert ended.ok, ended.message
            else:
                return StreamOutcome("", passes, sent, min_fill, underruns)
    except CopleyProtocolError as exc:  # what the component turns into ERROR
        return StreamOutcome(str(exc), passes, sent, min_fill, underruns)
    return StreamOutcome(f"not done after {max_passes} passes", passes, sent, min_fill,
                         underruns)


class DriveProcess:
    """``terrain-jump drive-sim`` as its own process, as a real drive is its own machine
    (sharing the tests' interpreter, its threads would wait on the host's for the GIL).
    Its state is read from its status file; :meth:`close` returns its record."""

    def __init__(self, directory: Path, *, baud: int = 9600, inject: Sequence[str] = (),
                 can_channel: str | None = None) -> None:
        """A serial drive on a pty, or with ``can_channel`` a CANopen drive on that
        udp_multicast group (its :attr:`port` is then the channel)."""
        directory.mkdir(parents=True, exist_ok=True)
        self.status_path = directory / "drive-status.json"
        self.record_path = directory / "drive-record.json"
        link = (["--transport", "serial", "--baud", str(baud)] if can_channel is None else
                ["--transport", "can", "--can-interface", "udp_multicast", "--can-channel",
                 can_channel])
        argv = [sys.executable, "-m", "terrain_jump.cli", "drive-sim", *link,
                "--origin-counts", str(ORIGIN_COUNTS),
                "--counts-per-m", str(COUNTS_PER_M), "--status-file", str(self.status_path),
                "--record-file", str(self.record_path), "--duration-s", "240"]
        for spec in inject:
            argv += ["--inject", spec]
        self.process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True)
        assert self.process.stdout is not None
        self.port = self.process.stdout.readline().strip()
        expected = "/dev/" if can_channel is None else can_channel
        assert self.port.startswith(expected), self.process.stderr.read() if \
            self.process.stderr else ""

    def status(self) -> dict[str, Any]:
        """The drive's state as it last wrote it (waits for the first write)."""
        for _ in range(200):
            try:
                return dict(json.loads(self.status_path.read_text()))
            except (FileNotFoundError, json.JSONDecodeError):
                time.sleep(0.02)
        raise AssertionError("the drive process wrote no status")

    def wait_until_still(self, *, polls: int = 200) -> bool:
        """True once the drive reports no motion (polled, bounded by a count)."""
        for _ in range(polls):
            if not self.status()["moving"]:
                return True
            time.sleep(0.05)
        return False

    def close(self) -> dict[str, Any]:
        """Stop the drive; its record (every executed point, the rig's hop height)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        self.process.wait(timeout=20)
        return dict(json.loads(self.record_path.read_text()))
