"""The type store registers terrain_msgs from its .msg/.action texts; the RIHS01 hashes a
bag carries are the ones rosidl generated for the built workspace (so rosbag2 and the
nodes agree with the bag about every type)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from terrain_jump.bags.errors import BagError
from terrain_jump.bags.types import bag_typestore, terrain_msgs_types
from terrain_jump.resources import msg_definitions_dir

ROOT = Path(__file__).resolve().parents[3]
INSTALLED = ROOT / "ros2_ws" / "install" / "terrain_msgs" / "share" / "terrain_msgs"


def test_every_definition_is_registered() -> None:
    names = set(terrain_msgs_types(msg_definitions_dir()))
    for msg in (msg_definitions_dir() / "msg").glob("*.msg"):
        assert f"terrain_msgs/msg/{msg.stem}" in names
    for action in (msg_definitions_dir() / "action").glob("*.action"):
        for part in ("Goal", "Result", "Feedback"):
            assert f"terrain_msgs/action/{action.stem}_{part}" in names


@pytest.mark.skipif(not INSTALLED.is_dir(), reason="the ROS workspace is not built")
def test_type_hashes_are_rosidls() -> None:
    store = bag_typestore()
    compared = 0
    for path in sorted(INSTALLED.glob("*/*.json")):
        for entry in json.loads(path.read_text())["type_hashes"]:
            # messages and actions (services are not recorded, so not registered)
            if entry["type_name"].startswith("terrain_msgs/") and \
                    entry["type_name"] in store.fielddefs:
                assert store.hash_rihs01(entry["type_name"]) == entry["hash_string"], path
                compared += 1
    assert compared >= 7  # 4 messages and the 3 parts of ExecuteJump


def test_broken_definitions_are_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / "msg").mkdir()
    (tmp_path / "msg" / "Bad.msg").write_text("float64[ x\n")
    with pytest.raises(BagError, match="cannot parse the definitions"):
        terrain_msgs_types(tmp_path)
    with pytest.raises(BagError, match="no message definitions"):
        terrain_msgs_types(tmp_path / "none")
    (tmp_path / "msg" / "Bad.msg").write_text("float64 x\n")
    (tmp_path / "action").mkdir()
    (tmp_path / "action" / "Two.action").write_text("float64 a\n---\nfloat64 b\n")
    with pytest.raises(BagError, match="three parts"):
        terrain_msgs_types(tmp_path)
