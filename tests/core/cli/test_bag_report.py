"""``terrain-jump bag info|repair`` and ``terrain-jump report`` on real bags: a frames-only
bag of a synthetic jump (known apex) written as another lab's recorder would (rosbags,
MCAP or SQLite), jump bags, and bad flags and bad bags."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from core.bags.conftest import (  # the tests' own helpers (pytest pythonpath)
    make_plan,
    write_jump_bag,
)
from terrain_jump import topics
from terrain_jump.bags.messages import apex_cdr, image_cdr, plan_cdr, rod_track_cdr
from terrain_jump.bags.writer import JumpBagWriter, suite_topics
from terrain_jump.observation.apex import ApexObservation
from terrain_jump.observation.synthetic import SyntheticJump, synthetic_track
from terrain_jump.observation.tracker import render_ball_frame

T0_NS = 1_797_000_000_000_000_000
MPP = 0.5e-3  # metres per pixel
ZERO_ROW = 220.0
SHAPE = (256, 32)
JUMP = SyntheticJump(apex_rise_m=0.05, takeoff_rise_m=0.012, rest_height_m=0.004)


def _frames(rate_hz: float = 500.0, duration_s: float = 0.6, encoding: str = "mono8"):
    rng = np.random.default_rng(1)
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    rows = ZERO_ROW - JUMP.height_m(t) / MPP
    for t_s, row in zip(t, rows, strict=True):
        frame = render_ball_frame(SHAPE, [(float(row), 15.3, 5.0)], noise_sigma=2.0, rng=rng,
                                  encoding=encoding)
        yield int(T0_NS + round(t_s * 1e9)), frame


def write_frame_bag(path: Path, *, storage=StoragePlugin.MCAP, encoding="mono8",
                    bad_frames: bool = False, topic: str = "/cam/image") -> int:
    """Frames only, as a recorder elsewhere writes them; returns the bad frames added."""
    store = get_typestore(Stores.ROS2_JAZZY)
    bad = 0
    with Writer(path, version=9, storage_plugin=storage) as writer:
        conn = writer.add_connection(topic, "sensor_msgs/msg/Image", typestore=store)
        last_ns = T0_NS
        for k, (t_ns, frame) in enumerate(_frames(encoding=encoding)):
            writer.write(conn, t_ns + 50_000, image_cdr(frame, t_ns))
            last_ns = t_ns
            if bad_frames and k % 40 == 20:  # after the rest: one bad frame of each kind
                kind = (k // 40) % 5
                if kind == 0:
                    data = image_cdr(np.full(SHAPE, 20, np.uint8), t_ns + 1000)  # no ball
                elif kind == 1:
                    data = image_cdr(render_ball_frame(SHAPE, [(50, 8, 4), (200, 24, 4)]),
                                     t_ns + 1000)  # two blobs
                elif kind == 2:
                    data = image_cdr(render_ball_frame((128, 32), [(50, 8, 4)]),
                                     t_ns + 1000)  # another size
                elif kind == 3:
                    data = image_cdr(frame, t_ns - 5_000_000)  # stamp out of order
                else:
                    data = image_cdr(frame, t_ns + 3_600 * 10**9)  # stamp in the future
                writer.write(conn, t_ns + 60_000, data)
                bad += 1
        del last_ns
    return bad


@pytest.mark.parametrize("storage, encoding", [(StoragePlugin.MCAP, "mono8"),
                                               (StoragePlugin.SQLITE3, "rgb8")])
def test_report_of_a_frames_only_bag_finds_the_known_apex(cli, tmp_path: Path, storage,
                                                         encoding) -> None:
    bag = tmp_path / "frames"
    write_frame_bag(bag, storage=storage, encoding=encoding)
    code, out, err = cli("report", str(bag), "--image-topic", "/cam/image",
                         "--metres-per-pixel", str(MPP), "--zero-height-row", str(ZERO_ROW),
                         "--json")
    assert code == 0, err
    result = json.loads(out)
    assert abs(result["apex_height_m"] - JUMP.apex_rise_m) < 0.0002
    assert abs(result["apex_time_s"] - JUMP.apex_time_s) < 0.002
    assert result["frames_used"] == 300 and result["frames_rejected"] == 0
    assert result["rest_height_m"] == pytest.approx(JUMP.rest_height_m, abs=0.0001)


def test_bad_frames_are_skipped_and_counted(cli, tmp_path: Path) -> None:
    bag = tmp_path / "frames"
    bad = write_frame_bag(bag, bad_frames=True)
    code, out, err = cli("report", str(bag), "--image-topic", "/cam/image",
                         "--metres-per-pixel", str(MPP), "--zero-height-row", str(ZERO_ROW),
                         "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["frames_rejected"] == bad and result["frames_used"] == 300
    assert result["rejected_by_reason"] == {"bad_format": 1, "in_the_future": 1, "no_ball": 2,
                                            "out_of_order": 1, "several_blobs": 2}
    assert abs(result["apex_height_m"] - JUMP.apex_rise_m) < 0.0002
    code, out, _ = cli("report", str(bag), "--image-topic", "/cam/image",
                       "--metres-per-pixel", str(MPP), "--zero-height-row", str(ZERO_ROW))
    assert code == 0 and "apex height:      50.0" in out and "frames rejected:  7" in out


@pytest.mark.parametrize("flags, message", [
    (["--metres-per-pixel", "0", "--zero-height-row", "1"], "finite number > 0"),
    (["--metres-per-pixel", "nan", "--zero-height-row", "1"], "finite number > 0"),
    (["--metres-per-pixel", "1e-3", "--zero-height-row", "inf"], "finite number"),
    (["--metres-per-pixel", "1e-3"], "needs --zero-height-row"),
    (["--metres-per-pixel", "1e-3", "--zero-height-row", "1", "--threshold", "255"],
     "--threshold"),
])
def test_report_bad_flags(capsys, tmp_path: Path, flags, message) -> None:
    from terrain_jump.cli.main import main
    try:
        code = main(["report", str(tmp_path), "--image-topic", "/x", *flags])
    except SystemExit as exc:  # argparse's own refusals
        code = int(exc.code or 0)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1


def test_report_bad_bags(cli, tmp_path: Path) -> None:
    args = ["--metres-per-pixel", str(MPP), "--zero-height-row", str(ZERO_ROW)]
    code, out, err = cli("report", str(tmp_path / "none"), "--image-topic", "/cam", *args)
    assert code == 2 and out == "" and "no bag at" in err and err.count("\n") == 1
    jump = tmp_path / "jump"
    write_jump_bag(jump, n_batches=2)
    code, _, err = cli("report", str(jump), "--image-topic", "/cam", *args)
    assert code == 2 and "has no topic /cam" in err
    code, _, err = cli("report", str(jump), "--image-topic", "/apex", *args)
    assert code == 2 and "carries terrain_msgs/msg/ApexObservation, not sensor_msgs" in err
    # the frames of a camera that saw no jump: exit 1, the analysis failed
    frames = tmp_path / "still"
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(frames, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/cam", "sensor_msgs/msg/Image", typestore=store)
        for k in range(50):
            writer.write(conn, T0_NS + k * 10**7, image_cdr(
                render_ball_frame(SHAPE, [(200.0, 16.0, 5.0)]), T0_NS + k * 10**7))
    code, _, err = cli("report", str(frames), "--image-topic", "/cam", *args)
    assert code == 1 and "no apex in the frames of /cam: no flight" in err


def test_bag_info_prints_and_json(cli, tmp_path: Path) -> None:
    bag = tmp_path / "jump"
    sent = write_jump_bag(bag, n_batches=4)
    code, out, err = cli("bag", "info", str(bag))
    assert code == 0, err
    assert "Storage id:        mcap" in out and f"Messages:          {len(sent.messages)}" in out
    assert "Plan:              plan-42" in out and "Target apex:       50.00 mm" in out
    code, out, _ = cli("bag", "info", str(bag), "--json")
    info = json.loads(out)
    assert code == 0 and info["message_count"] == len(sent.messages)
    assert {t["name"]: t["count"] for t in info["topics"]} == sent.counts()
    assert info["jump"]["plan_id"] == "plan-42"


def test_bag_repair_and_bad_bags(cli, tmp_path: Path) -> None:
    bag = tmp_path / "jump"
    write_jump_bag(bag, n_batches=4)
    code, out, _ = cli("bag", "repair", str(bag))
    assert code == 0 and "the bag is whole" in out
    mcap = bag / "jump.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-200])
    code, _, err = cli("bag", "info", str(bag))
    assert code == 2 and "bag repair" in err and err.count("\n") == 1
    code, out, err = cli("bag", "repair", str(bag), "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["repaired"] and result["messages_recovered"] > 0
    code, out, _ = cli("bag", "info", str(bag), "--json")
    assert code == 0 and json.loads(out)["message_count"] == result["messages_recovered"]
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(b"\0" * 100)
    code, _, err = cli("bag", "repair", str(tmp_path / "junk"))
    assert code == 2 and "not an MCAP file" in err
    code, _, err = cli("bag", "repair", str(tmp_path / "nothing"))
    assert code == 2 and "no bag directory" in err
    code, _, err = cli("bag")
    assert code == 2 and "give an ACTION" in err


def _jump_bag_with_track(path: Path, *, with_apex: bool = True) -> None:
    """A suite jump bag whose /rod_track is a synthetic jump (one batch sent twice)."""
    t, h = synthetic_track(JUMP, rate_hz=1000.0, noise_m=0.0003, seed=5)
    with JumpBagWriter(path, suite_topics()) as writer:
        writer.write(topics.JUMP_PLAN_TOPIC, plan_cdr(make_plan()), T0_NS)
        for k in range(0, t.size, 20):
            data = rod_track_cdr("plan-42", T0_NS + k * 10**6, t[k:k + 20], h[k:k + 20])
            writer.write(topics.ROD_TRACK_TOPIC, data, T0_NS + k * 10**6 + 1)
            if k == 100:  # a batch delivered twice
                writer.write(topics.ROD_TRACK_TOPIC, data, T0_NS + k * 10**6 + 2)
        if with_apex:
            obs = ApexObservation("plan-42", 0.0499, JUMP.apex_time_s, 3e-4, 140, 0)
            writer.write(topics.APEX_TOPIC, apex_cdr(obs, stamp_ns=T0_NS + 7 * 10**8),
                         T0_NS + 7 * 10**8)


def test_report_of_a_jump_bag_redetects_the_apex_and_compares(cli, tmp_path: Path) -> None:
    bag = tmp_path / "jump"
    _jump_bag_with_track(bag)
    code, out, err = cli("report", str(bag), "--json")
    assert code == 0, err
    result = json.loads(out)
    assert abs(result["apex_height_m"] - JUMP.apex_rise_m) < 0.0003
    assert result["target_apex_height_m"] == 0.05 and result["plan_id"] == "plan-42"
    assert result["recorded_apex_height_m"] == pytest.approx(0.0499)
    assert result["redetected_minus_recorded_m"] == pytest.approx(
        result["apex_height_m"] - 0.0499)
    assert result["samples_out_of_order"] == 20 and result["track_samples"] == 720
    code, out, _ = cli("report", str(bag))
    assert code == 0 and "target apex:            50.00 mm" in out
    assert "recorded apex:          49.90 mm" in out


def test_report_of_a_jump_bag_without_tracking_and_flag_mixes(cli, tmp_path: Path) -> None:
    jump = tmp_path / "notrack"
    with JumpBagWriter(jump, suite_topics()) as writer:
        writer.write(topics.JUMP_PLAN_TOPIC, plan_cdr(make_plan()), T0_NS)
    code, _, err = cli("report", str(jump))
    assert code == 2 and "no messages on /rod_track" in err and "another robot" in err
    code, _, err = cli("report", str(jump), "--metres-per-pixel", "1e-3")
    assert code == 2 and "--metres-per-pixel need --image-topic" in err
    code, _, err = cli("report", str(jump), "--image-topic", "/cam")
    assert code == 2 and "needs --metres-per-pixel and --zero-height-row" in err
