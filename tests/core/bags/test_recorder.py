"""The observer's recorder: pre-roll into the jump's bag, a bag per start, write errors kept."""

from __future__ import annotations

from pathlib import Path

from terrain_jump import topics
from terrain_jump.bags.messages import rod_track_cdr, serialize
from terrain_jump.bags.reader import read_messages
from terrain_jump.bags.recorder import JumpRecorder
from terrain_jump.bags.writer import suite_topics

T0_NS = 1_797_000_000_000_000_000


def test_the_preroll_and_the_latched_plan_open_the_bag(tmp_path: Path) -> None:
    rec = JumpRecorder(tmp_path, suite_topics(), preroll_s=0.5,
                       keep_latest=[topics.JUMP_PLAN_TOPIC])
    rec.record(topics.JUMP_PLAN_TOPIC, serialize(topics.JUMP_PLAN_TYPE, {"id": "plan-42"}), T0_NS)
    # 2 s of rest tracking at 10 batches/s before the jump (received at 0.1 .. 2.0 s):
    # the last 0.5 s is kept, from 1.5 s on (the batches of times 1.4 .. 1.9).
    for k in range(20):
        t_ns = T0_NS + (k + 1) * 100_000_000
        rec.record(topics.ROD_TRACK_TOPIC, rod_track_cdr("", t_ns, [k * 0.1], [0.0]), t_ns)
    rec.record("/not_recorded", b"x", T0_NS)
    path = rec.start("plan-42", "poppy_seeds", 0.05, start_time_ns=T0_NS + 2_050_000_000)
    assert path is not None and path.parent == tmp_path and "plan-42" in path.name
    end_ns = T0_NS + 2_100_000_000
    rec.record(topics.ROD_TRACK_TOPIC, rod_track_cdr("plan-42", end_ns, [2.1], [0.01]), end_ns)
    assert rec.finish() == path and rec.recording is None
    got = list(read_messages(path))
    assert got[0].topic == topics.JUMP_PLAN_TOPIC  # older than the pre-roll, kept as latched
    track = [m.message for m in got if m.topic == topics.ROD_TRACK_TOPIC]
    assert [round(float(m.time[0]), 1) for m in track] == [1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.1]
    assert track[-1].plan_id == "plan-42"


def test_a_bag_dir_that_cannot_be_made_is_an_error_kept_not_raised(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    rec = JumpRecorder(blocker / "bags", suite_topics())
    rec.record(topics.ROD_TRACK_TOPIC, rod_track_cdr("", T0_NS, [0.0], [0.0]), T0_NS)
    assert rec.start("plan-1", "rigid", 0.05) is None
    assert rec.errors == 1 and str(blocker / "bags") in rec.last_error
    # The recorder goes on buffering; a later start in a usable place would work.
    rec.record(topics.ROD_TRACK_TOPIC, rod_track_cdr("", T0_NS, [0.1], [0.0]), T0_NS + 1)
    assert rec.recording is None and rec.finish() is None
