"""A written jump bag opens with rosbags and with mcap + mcap_ros2, every message as sent."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from terrain_jump import topics
from terrain_jump.bags.errors import (
    BagCorruptError,
    BagError,
    BagExistsError,
    BagNotFoundError,
    BagTruncatedError,
    BagWriteError,
    MissingTopicError,
    UnknownTopicError,
)
from terrain_jump.bags.messages import build_message, deserialize
from terrain_jump.bags.naming import bag_name, parse_bag_name
from terrain_jump.bags.reader import bag_info, format_info, read_messages, require_topics
from terrain_jump.bags.types import bag_typestore
from terrain_jump.bags.writer import JumpBagWriter, TopicSpec, suite_topics

from .conftest import IMAGE_TOPIC, RESULT_TOPIC, T0_NS, make_plan, write_jump_bag


def _fields(msg) -> dict:
    """A message (rosbags or mcap_ros2 object) as plain, comparable values."""
    slots = getattr(msg, "__slots__", None) or [k for k in vars(msg) if not k.startswith("_")]
    out = {}
    for name in slots:
        if name.startswith("_"):
            continue
        value = getattr(msg, name)
        if hasattr(value, "__slots__") or hasattr(value, "__dict__") and not isinstance(
                value, (np.ndarray, bytes, str)):
            value = _fields(value)
        elif isinstance(value, (np.ndarray, list, tuple, bytes)):
            value = [_fields(v) if hasattr(v, "__slots__") else v for v in list(value)]
        out[name] = value
    return out


def test_every_message_reads_back_as_sent_with_rosbags(jump_bag) -> None:
    path, sent = jump_bag
    got = list(read_messages(path))
    assert len(got) == len(sent.messages)
    store = bag_typestore()
    for (topic, t_ns, data), item in zip(sent.messages, got, strict=True):
        assert (item.topic, item.log_time_ns, item.data) == (topic, t_ns, data)
        assert _fields(item.message) == _fields(deserialize(item.msgtype, data,
                                                            typestore=store))
    plan = next(m.message for m in got if m.topic == topics.JUMP_PLAN_TOPIC)
    assert plan.id == "plan-42" and plan.terrain == "poppy_seeds"
    assert list(plan.z_d) == make_plan().z_d and plan.parameters_yaml == "robot: {}\n"
    assert plan.stamp.sec == T0_NS // 10**9


def test_every_message_decodes_with_mcap_ros2_from_the_embedded_definitions(jump_bag) -> None:
    path, sent = jump_bag
    store = bag_typestore()
    with open(path / f"{path.name}.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and reader.get_header().profile == "ros2"
        for channel in summary.channels.values():
            qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            expected = dict(topics.qos_for(channel.topic)) if channel.topic in \
                topics.RECORDED_TOPICS else None
            assert isinstance(qos, list) and len(qos) == 1
            if expected:
                assert qos[0]["reliability"] == expected["reliability"]
                assert qos[0]["durability"] == expected["durability"]
                assert qos[0]["depth"] == expected["depth"]
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
        decoded = list(reader.iter_decoded_messages(log_time_order=True))
    assert len(decoded) == len(sent.messages)
    for (topic, t_ns, data), (schema, channel, message, obj) in zip(
            sent.messages, decoded, strict=True):
        assert (channel.topic, message.log_time, message.data) == (topic, t_ns, data)
        reference = deserialize(schema.name, data, typestore=store)
        for name in ("plan_id", "apex_height", "samples_used", "encoding", "width", "message"):
            if hasattr(reference, name):
                assert getattr(obj, name) == getattr(reference, name)
        for name in ("time", "rod_height", "z_d", "motor_current"):
            if hasattr(reference, name):
                assert np.array_equal(np.asarray(getattr(obj, name)),
                                      getattr(reference, name))
        if topic == IMAGE_TOPIC:
            assert bytes(obj.data) == bytes(reference.data)


def test_metadata_is_version_9_mcap_with_qos_and_counts(jump_bag) -> None:
    path, sent = jump_bag
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == [f"{path.name}.mcap"]
    assert meta["custom_data"] == {"plan_id": "plan-42"}
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["topics_with_message_count"]}
    assert counts == sent.counts()
    for t in meta["topics_with_message_count"]:
        assert t["topic_metadata"]["offered_qos_profiles"]
        assert t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    info = bag_info(path)
    assert info.message_count == len(sent.messages)
    assert {t.name: t.message_count for t in info.topics} == sent.counts()
    assert info.duration_ns == sent.messages[-1][1] - T0_NS
    assert info.jump["target_apex_height_m"] == 0.05
    assert info.jump["observed_apex_height_m"] == pytest.approx(0.0497)
    text = format_info(info)
    assert "Storage id:        mcap" in text and "Messages:          63" in text
    assert (f"Topic: {topics.ROD_TRACK_TOPIC} | Type: {topics.ROD_TRACK_TYPE} | Count: 20 | "
            "Serialization Format: cdr") in text
    assert "Observed apex:     49.70 mm" in text
    require_topics(info, [topics.ROD_TRACK_TOPIC])
    with pytest.raises(MissingTopicError, match="/tf"):
        require_topics(info, ["/tf"])


def test_reading_only_some_topics_and_missing_ones(jump_bag) -> None:
    path, _ = jump_bag
    apex = list(read_messages(path, [topics.APEX_TOPIC]))
    assert len(apex) == 1 and apex[0].message.samples_used == 120
    with pytest.raises(MissingTopicError, match="no topic /joint_states.*it has: /actuator"):
        list(read_messages(path, ["/joint_states"]))


def test_writing_into_an_existing_path_is_refused_and_changes_nothing(jump_bag) -> None:
    path, _ = jump_bag
    before = {p.name: p.stat().st_mtime_ns for p in path.iterdir()}
    with pytest.raises(BagExistsError, match="exists already"):
        JumpBagWriter(path, suite_topics()).open()
    assert {p.name: p.stat().st_mtime_ns for p in path.iterdir()} == before
    empty = path.parent / "empty"
    empty.mkdir()
    with pytest.raises(BagExistsError):
        JumpBagWriter(empty, suite_topics()).open()
    assert list(empty.iterdir()) == []


def test_writer_refusals(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="at least one topic"):
        JumpBagWriter(tmp_path / "a", [])
    with pytest.raises(BagError, match="unknown message types"):
        JumpBagWriter(tmp_path / "a", [TopicSpec("/x", "nope_msgs/msg/X", topics.EVENT_QOS)])
    with pytest.raises(BagError, match="unknown"):
        JumpBagWriter(tmp_path / "a", [TopicSpec("/x", topics.APEX_TYPE, {"history": "x"})])
    with JumpBagWriter(tmp_path / "b", suite_topics()) as writer:
        with pytest.raises(UnknownTopicError, match="'/nope' is not a topic of this bag"):
            writer.write("/nope", b"\0\1\0\0")
    with pytest.raises(BagError, match="not open"):
        writer.write(topics.APEX_TOPIC, b"")
    with pytest.raises(BagError, match="no field bogus"):
        build_message(topics.APEX_TYPE, {"bogus": 1})


_READ_ONLY_WRITER = """
import os, sys
from terrain_jump.bags.errors import BagWriteError
from terrain_jump.bags.writer import JumpBagWriter, suite_topics
writer = JumpBagWriter(sys.argv[1], suite_topics())  # reads the definitions while root
os.setgid(65534); os.setuid(65534)
try:
    writer.open()
except BagWriteError as exc:
    print("BagWriteError:", exc)
"""


def test_a_read_only_directory_is_a_clear_error() -> None:
    base = Path(tempfile.mkdtemp(prefix="obscore-ro-"))  # under /tmp: nobody can reach it
    base.chmod(0o755)
    ro = base / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.geteuid() == 0:  # root writes anywhere: try as nobody, in a child process
            result = subprocess.run([sys.executable, "-c", _READ_ONLY_WRITER, str(ro / "bag")],
                                    capture_output=True, text=True, timeout=120)
            assert "BagWriteError: cannot create the bag" in result.stdout, result.stderr
            assert "is not writable" in result.stdout
        else:
            with pytest.raises(BagWriteError, match="is not writable"):
                JumpBagWriter(ro / "bag", suite_topics()).open()
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)
        shutil.rmtree(base)


def test_bad_paths_and_corrupt_files_give_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(BagNotFoundError, match="no bag at"):
        bag_info(tmp_path / "none")
    (tmp_path / "file").write_text("x")
    with pytest.raises(BagNotFoundError, match="not a bag directory"):
        bag_info(tmp_path / "file")
    (tmp_path / "emptydir").mkdir()
    with pytest.raises(BagNotFoundError, match="holds no bag"):
        list(read_messages(tmp_path / "emptydir"))
    path = tmp_path / "jump"
    write_jump_bag(path, n_batches=3)
    mcap = path / "jump.mcap"
    good = mcap.read_bytes()
    mcap.write_bytes(b"garbage!" + good[8:])
    with pytest.raises(BagCorruptError, match="not an MCAP file"):
        bag_info(path)
    mcap.write_bytes(good[:-100])
    with pytest.raises(BagTruncatedError, match="bag repair"):
        list(read_messages(path))
    # a file that ends as MCAP should but whose summary is garbage
    mcap.write_bytes(good[:-600] + bytes(range(256)) * 2 + good[-88:])
    with pytest.raises(BagCorruptError, match="cannot read the bag"):
        list(read_messages(path))
    (path / "metadata.yaml").write_text("just: text\n")
    with pytest.raises(BagCorruptError, match="not rosbag2 metadata"):
        bag_info(path)


def test_bag_names_sort_by_time_and_carry_the_jump() -> None:
    first = bag_name(T0_NS, "plan 7/a", "poppy_seeds", 0.05)
    later = bag_name(T0_NS + 1_000, "a-plan", "rigid", 0.1)
    assert first < later and sorted([later, first]) == [first, later]
    parts = parse_bag_name(first)
    assert parts.plan_id == "plan-7-a" and parts.terrain == "poppy-seeds"
    assert parts.target_apex_height_m == pytest.approx(0.05)
    assert int(parts.start_time.timestamp() * 1e6) == T0_NS // 1000
    with pytest.raises(BagError, match="nothing usable"):
        bag_name(T0_NS, "///", "rigid", 0.05)
    with pytest.raises(BagError, match="not a jump bag name"):
        parse_bag_name("rosbag2_2024_01_01")
    assert RESULT_TOPIC  # the result topic is recorded like any other (conftest)
