"""Bags: one rosbag2 bag (MCAP storage) per jump, written with ``rosbags``.

Exports:

* ``writer``: ``JumpBagWriter`` (records CDR bytes as they arrive, flushing a chunk
  every ``flush_interval_s`` so a killed recorder loses little), ``TopicSpec``,
  ``suite_topics()``;
* ``reader``: ``read_messages()``, ``bag_info()`` / ``format_info()`` (as
  ``ros2 bag info``), ``require_topics()``;
* ``repair``: ``repair_bag()`` for a bag whose recorder was killed;
* ``naming``: ``bag_name()`` / ``parse_bag_name()`` (time-sortable, plan, terrain, target);
* ``types``: ``bag_typestore()`` (Jazzy + terrain_msgs from its .msg texts);
* ``messages``: CDR from the core's dataclasses (tests, offline tools), and
  ``plan_from_message()`` (a decoded JumpPlan back to a ``Plan``);
* ``errors``: ``BagError`` and its subclasses;
* ``bench``: ``bench_recording()`` (messages/s and headroom over a jump's stream);
* ``playback``: ``DEFAULT_DISCOVERY_WAIT_S`` (a replay's wait before its first message);
* ``recorder``: ``JumpRecorder`` (the observer's: pre-roll ring buffer, one bag per
  jump, write errors kept rather than raised).

Replay (``terrain-jump bag play``) publishes over DDS, so it lives in
``terrain_jump.ros.player``.
"""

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
from terrain_jump.bags.naming import bag_name, parse_bag_name
from terrain_jump.bags.reader import BagInfo, BagMessage, bag_info, format_info, read_messages
from terrain_jump.bags.recorder import JumpRecorder
from terrain_jump.bags.repair import RepairResult, repair_bag
from terrain_jump.bags.writer import JumpBagWriter, TopicSpec, suite_topics

__all__ = [
    "BagCorruptError", "BagError", "BagExistsError", "BagInfo", "BagMessage",
    "BagNotFoundError", "BagTruncatedError", "BagWriteError", "JumpBagWriter", "JumpRecorder",
    "MissingTopicError", "RepairResult", "TopicSpec", "UnknownTopicError", "bag_info",
    "bag_name", "format_info", "parse_bag_name", "read_messages", "repair_bag", "suite_topics",
]
