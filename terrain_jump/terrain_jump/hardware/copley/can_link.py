"""The CAN bus's budget: can the host keep the drive's PVT buffer from running dry?

Over CANopen a PVT point is one 8-byte RPDO frame (no reply), and every pass
of the host's loop polls by SDO: the buffer status (0x2012) and the statusword
twice (two ``buffer_status`` calls around the write) and the state (statusword,
positions, velocity) once, each an 8-byte request and an 8-byte reply plus the
drive's turnaround. A frame costs its worst-case bits at the bitrate
(:func:`.canopen_od.frame_bits`); the drive's heartbeat and other nodes' traffic
(``bus_load``) take their share of the bus first. The fill prediction is the
serial link's (:func:`.link.predict_fill`): the same loop played forward on
the same drive timing, with these costs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from terrain_jump.hardware.copley import canopen_od as cod
from terrain_jump.hardware.copley.link import predict_fill, shortest_segment_ms
from terrain_jump.hardware.interface import LinkCheck, SegmentSchedule

# SDO exchanges of one pass of the executor's loop (see the module docstring).
BUFFER_STATUS_SDOS = 2  # 0x2012 and 0x6041
READ_SDOS = 4  # 0x6041, 0x6064, 0x6062, 0x606C
PASS_SDOS = 2 * BUFFER_STATUS_SDOS + READ_SDOS


@dataclass(frozen=True)
class CanLinkBudget:
    """What one point and one pass of the host's loop cost on the bus."""

    bitrate: int  # [bit/s]
    buffer_depth: int  # PVT slots of the drive
    max_batch: int  # points the driver sends in one write call at most
    sdo_turnaround_s: float = 0.001  # [s] the drive's time from SDO request to reply
    heartbeat_ms: int = 0  # the drive's heartbeat period (0: none)
    bus_load: float = 0.0  # share of the bus other nodes' traffic takes (0..1)
    segment_frames: int = 1
    pass_sdos: int = PASS_SDOS

    @property
    def free_share(self) -> float:
        """Share of the bus left for this driver (after other traffic and the heartbeat)."""
        heartbeat = (cod.HEARTBEAT_FRAME_BITS * 1e3 / self.heartbeat_ms / self.bitrate
                     if self.heartbeat_ms > 0 else 0.0)
        return max(0.0, 1.0 - self.bus_load - heartbeat)

    @property
    def segment_bits(self) -> int:
        return self.segment_frames * cod.SEGMENT_FRAME_BITS

    @property
    def segment_s(self) -> float:
        """[s] one point on the bus."""
        share = self.free_share
        return math.inf if share <= 0.0 else self.segment_bits / (self.bitrate * share)

    @property
    def pass_s(self) -> float:
        """[s] the SDO polling of one pass: two frames and a turnaround per exchange."""
        share = self.free_share
        if share <= 0.0:
            return math.inf
        return self.pass_sdos * (2 * cod.SDO_FRAME_BITS / (self.bitrate * share)
                                 + self.sdo_turnaround_s)

    @property
    def segments_per_s(self) -> float:
        """What the bus carries for this driver with no polling."""
        return 1.0 / self.segment_s


def check_can_link(schedule: SegmentSchedule, budget: CanLinkBudget) -> LinkCheck:
    """Whether ``budget`` feeds ``schedule`` for the whole jump; if not, which limit and
    by how much, and the shortest whole-millisecond segment time that would pass."""
    required = schedule.segments_per_s
    carried = budget.segments_per_s
    ms = schedule.segment_duration_s * 1e3
    if budget.free_share <= 0.0:
        return LinkCheck(False, f"the bus is full: other traffic takes {budget.bus_load:.0%} "
                         f"and the heartbeat the rest of {budget.bitrate} bit/s",
                         0.0, required, None, math.inf)
    prediction = predict_fill(budget, schedule.segment_count, schedule.segment_duration_s)
    utilisation = required / carried
    if utilisation <= 1.0 and prediction.dry_at_s is None:
        return LinkCheck(True, "", carried, required, prediction.min_fill, utilisation)
    hint = shortest_segment_ms(schedule.duration_s, budget,
                               first_ms=math.floor(schedule.segment_duration_s * 1e3) + 1)
    advice = (f"use segment_ms >= {hint}" if hint is not None
              else f"no segment time up to {cod.MAX_SEGMENT_MS} ms passes: raise the bitrate")
    load = f", {budget.bus_load:.0%} of the bus taken by other traffic" if budget.bus_load else ""
    if utilisation > 1.0:
        message = (
            f"the {budget.bitrate} bit/s CAN bus carries {carried:.0f} segments/s "
            f"({budget.segment_bits} bits per segment frame at worst{load}), the plan needs "
            f"{required:.0f} ({ms:g} ms segments): {required - carried:.0f} segments/s short; "
            f"{advice}")
    else:
        assert prediction.dry_at_s is not None
        message = (
            f"on the {budget.bitrate} bit/s CAN bus the {budget.buffer_depth}-slot PVT buffer "
            f"runs dry {prediction.dry_at_s:.3f} s into the {schedule.duration_s:.3f} s jump "
            f"({ms:g} ms segments, {required:.0f}/s of {carried:.0f}/s the bus carries, "
            f"{budget.pass_sdos} SDO exchanges of {budget.sdo_turnaround_s * 1e3:g} ms "
            f"turnaround per pass{load}): predicted minimum fill {prediction.min_fill} slots; "
            f"{advice}")
    return LinkCheck(False, message, carried, required, prediction.min_fill, utilisation)
