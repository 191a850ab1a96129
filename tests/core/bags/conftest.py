"""A jump's worth of messages, serialized as the nodes would send them."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from terrain_jump import topics
from terrain_jump.bags.messages import (
    IMAGE_TYPE,
    apex_cdr,
    image_cdr,
    plan_cdr,
    rod_track_cdr,
    serialize,
    stamp,
)
from terrain_jump.bags.writer import JumpBagWriter, TopicSpec, suite_topics
from terrain_jump.commands import HermiteCommand
from terrain_jump.observation.apex import ApexObservation
from terrain_jump.observation.tracker import render_ball_frame
from terrain_jump.plan import Plan

T0_NS = 1_797_000_000_000_000_000
IMAGE_TOPIC = "/camera/image_raw"
RESULT_TOPIC = "/execute_jump/result"
RESULT_TYPE = "terrain_msgs/action/ExecuteJump_Result"


def make_plan() -> Plan:
    command = HermiteCommand.sine(amplitude_m=0.02, frequency_hz=10.0, cycles=1.0)
    n = len(command.time_s)
    return Plan(id="plan-42", terrain="poppy_seeds", target_apex_height_m=0.05,
                predicted_apex_height_m=0.0498, time=list(command.time_s),
                z_d=list(command.position_m), zdot_d=list(command.velocity_m_per_s),
                phase_names=["stance", "flight"], phase_start_index=[0, n // 2],
                liftoff_time_s=0.04, apex_time_s=0.1, parameters_yaml="robot: {}\n",
                stamp_unix_s=T0_NS / 1e9)


@dataclass
class Sent:
    """What was written: (topic, log time, bytes) in order."""

    messages: list[tuple[str, int, bytes]] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for topic, _, _ in self.messages:
            out[topic] = out.get(topic, 0) + 1
        return out


def jump_messages(n_batches: int = 20) -> list[tuple[str, int, bytes]]:
    """A plan, actuator and camera batches, frames, the apex and the result."""
    out = [(topics.JUMP_PLAN_TOPIC, T0_NS, plan_cdr(make_plan()))]
    rng = np.random.default_rng(0)
    for k in range(n_batches):
        t_ns = T0_NS + (k + 1) * 20_000_000
        t = (k * 20 + np.arange(20)) * 1e-3
        out.append((topics.ACTUATOR_STATE_TOPIC, t_ns, serialize(topics.ACTUATOR_STATE_TYPE, {
            "stamp": stamp(t_ns), "plan_id": "plan-42", "time": t, "z_d": np.sin(t),
            "actuator_position": np.sin(t) - 1e-4, "actuator_velocity": np.cos(t),
            "motor_current": rng.normal(size=20)})))
        out.append((topics.ROD_TRACK_TOPIC, t_ns + 1000,
                     rod_track_cdr("plan-42", t_ns, t, 0.05 * np.sin(3 * t))))
        frame = render_ball_frame((64, 32), [(30.0 - k, 16.0, 4.0)])
        out.append((IMAGE_TOPIC, t_ns + 2000, image_cdr(frame, t_ns)))
    end_ns = T0_NS + (n_batches + 1) * 20_000_000
    obs = ApexObservation("plan-42", 0.0497, 0.131, 1e-4, 120, 2)
    out.append((topics.APEX_TOPIC, end_ns, apex_cdr(obs, stamp_ns=end_ns,
                                                     target_apex_height_m=0.05)))
    out.append((RESULT_TOPIC, end_ns + 1, serialize(RESULT_TYPE, {
        "success": True, "message": "streamed", "samples_sent": 400})))
    return out


def extra_topics() -> list[TopicSpec]:
    return [TopicSpec(IMAGE_TOPIC, IMAGE_TYPE, topics.STREAM_QOS),
            TopicSpec(RESULT_TOPIC, RESULT_TYPE, topics.EVENT_QOS)]


def write_jump_bag(path: Path, n_batches: int = 20) -> Sent:
    sent = Sent(jump_messages(n_batches))
    with JumpBagWriter(path, suite_topics(extra_topics()),
                       custom_data={"plan_id": "plan-42"}) as writer:
        for topic, t_ns, data in sent.messages:
            writer.write(topic, data, t_ns)
    return sent


@pytest.fixture
def jump_bag(tmp_path: Path) -> tuple[Path, Sent]:
    path = tmp_path / "jump"
    return path, write_jump_bag(path)
