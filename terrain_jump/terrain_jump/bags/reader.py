"""Reading bags: messages decoded with the definitions the bag embeds, and ``bag info``.

Any rosbag2 bag that ``rosbags`` reads (MCAP or SQLite storage) is accepted, the
suite's own and those recorded elsewhere. Problems become the errors of
``bags.errors``: no bag there (``BagNotFoundError``), a bag cut short by a killed
recorder (``BagTruncatedError``, which ``bags.repair`` fixes), unreadable files
(``BagCorruptError``), and topics that are not in it (``MissingTopicError``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import yaml
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2.errors import ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys.base import TypesysError

from terrain_jump import topics
from terrain_jump.bags.errors import (
    BagCorruptError,
    BagNotFoundError,
    BagTruncatedError,
    MissingTopicError,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"
_READ_ERRORS = (AnyReaderError, ReaderError, SerdeError, TypesysError, KeyError, ValueError,
                EOFError, IndexError, AssertionError, UnicodeDecodeError, yaml.YAMLError)


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: its raw CDR bytes and, when decoded, the message object."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    message: Any = None


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag, as metadata.yaml lists it."""

    name: str
    msgtype: str
    message_count: int
    serialization_format: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)


@dataclass(frozen=True)
class BagInfo:
    """What ``ros2 bag info`` says of a bag, plus the jump it holds (when it is one)."""

    path: Path
    files: list[str]
    size_bytes: int
    storage_identifier: str
    ros_distro: str
    version: int
    start_time_ns: int
    duration_ns: int
    message_count: int
    topics: list[TopicInfo]
    custom_data: dict[str, str]
    jump: dict[str, Any] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """The time from the first to the last message."""
        return self.duration_ns / 1e9

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "path": str(self.path), "files": self.files, "size_bytes": self.size_bytes,
            "storage_identifier": self.storage_identifier, "ros_distro": self.ros_distro,
            "version": self.version, "start_time_ns": self.start_time_ns,
            "end_time_ns": self.start_time_ns + self.duration_ns,
            "duration_s": self.duration_s, "message_count": self.message_count,
            "topics": [{"name": t.name, "type": t.msgtype, "count": t.message_count,
                        "serialization_format": t.serialization_format,
                        "offered_qos_profiles": t.offered_qos_profiles} for t in self.topics],
            "custom_data": self.custom_data, "jump": self.jump,
        }


def storage_files(path: Path) -> list[Path]:
    """The storage files (.mcap, .db3) of a bag directory."""
    return sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3") and p.is_file())


def load_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of a bag, after checking the bag is whole."""
    bag = Path(path)
    if not bag.exists():
        raise BagNotFoundError(f"no bag at {bag}")
    if not bag.is_dir():
        raise BagNotFoundError(f"{bag} is not a bag directory (a rosbag2 bag is a directory "
                               "holding metadata.yaml and its storage files)")
    meta_path = bag / "metadata.yaml"
    if not meta_path.is_file():
        if storage_files(bag):
            raise BagTruncatedError(
                f"{bag} has no metadata.yaml: its recorder did not finish (killed?); "
                f"`terrain-jump bag repair {bag}` recovers what it flushed")
        raise BagNotFoundError(f"{bag} holds no bag (no metadata.yaml, no .mcap or .db3)")
    try:
        with open(meta_path, encoding="utf-8") as stream:
            meta = yaml.safe_load(stream)
        info = meta["rosbag2_bagfile_information"]
        files = [bag / str(name) for name in info["relative_file_paths"]]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagCorruptError(f"{meta_path} is not rosbag2 metadata: {exc}") from None
    for file in files:
        if not file.is_file():
            raise BagCorruptError(f"{bag}: metadata.yaml lists {file.name}, which is missing")
        if file.suffix == ".mcap":
            _check_mcap_ends(file)
    return dict(info)


def _check_mcap_ends(file: Path) -> None:
    size = file.stat().st_size
    with open(file, "rb") as stream:
        head = stream.read(8)
        stream.seek(max(size - 8, 0))
        tail = stream.read(8)
    if head != MCAP_MAGIC:
        raise BagCorruptError(f"{file} is not an MCAP file (no MCAP magic at its start)")
    if tail != MCAP_MAGIC:
        raise BagTruncatedError(f"{file} is cut short (no MCAP footer): `terrain-jump bag "
                                f"repair {file.parent}` recovers its complete chunks")


def read_messages(path: str | os.PathLike[str], topic_names: Iterable[str] | None = None, *,
                  decode: bool = True) -> Iterator[BagMessage]:
    """The messages of a bag in log-time order, of ``topic_names`` only when given
    (every name must be in the bag: MissingTopicError names what is there)."""
    bag = Path(path)
    load_metadata(bag)
    wanted = None if topic_names is None else list(topic_names)
    try:
        with AnyReader([bag]) as reader:
            present = {c.topic for c in reader.connections}
            if wanted is not None:
                missing = [t for t in wanted if t not in present]
                if missing:
                    raise MissingTopicError(
                        f"{bag} has no topic {', '.join(missing)} (it has: "
                        f"{', '.join(sorted(present)) or 'none'}): a bag of another robot?")
            connections = [c for c in reader.connections
                           if wanted is None or c.topic in wanted]
            for connection, log_time, raw in reader.messages(connections=connections):
                message = reader.deserialize(raw, connection.msgtype) if decode else None
                yield BagMessage(connection.topic, connection.msgtype, int(log_time),
                                 bytes(raw), message)
    except MissingTopicError:
        raise
    except _READ_ERRORS as exc:
        raise BagCorruptError(f"cannot read the bag {bag}: {type(exc).__name__}: {exc}") from None
    except OSError as exc:
        raise BagCorruptError(f"cannot read the bag {bag}: {exc.strerror or exc}") from None


def _jump_summary(bag: Path, present: set[str]) -> dict[str, Any]:
    """The plan and apex of a suite bag (empty for other bags)."""
    wanted = [t for t in (topics.JUMP_PLAN_TOPIC, topics.APEX_TOPIC) if t in present]
    jump: dict[str, Any] = {}
    if not wanted:
        return jump
    for item in read_messages(bag, wanted):
        msg = item.message
        if item.topic == topics.JUMP_PLAN_TOPIC:
            jump.update(plan_id=msg.id, terrain=msg.terrain,
                        target_apex_height_m=float(msg.target_apex_height),
                        predicted_apex_height_m=float(msg.predicted_apex_height))
        elif item.topic == topics.APEX_TOPIC:
            jump.update(observed_apex_height_m=float(msg.apex_height),
                        observed_apex_time_s=float(msg.apex_time),
                        apex_samples_used=int(msg.samples_used))
    return jump


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """A bag's summary (metadata.yaml, checked against the storage it names)."""
    bag = Path(path)
    meta = load_metadata(bag)
    try:
        topic_list = [
            TopicInfo(t["topic_metadata"]["name"], t["topic_metadata"]["type"],
                      int(t["message_count"]),
                      t["topic_metadata"].get("serialization_format", "cdr"),
                      _qos_list(t["topic_metadata"].get("offered_qos_profiles")))
            for t in meta.get("topics_with_message_count") or []]
        files = [str(f) for f in meta["relative_file_paths"]]
        info = BagInfo(
            path=bag, files=files, size_bytes=sum((bag / f).stat().st_size for f in files),
            storage_identifier=str(meta.get("storage_identifier", "")),
            ros_distro=str(meta.get("ros_distro", "")), version=int(meta.get("version", 0)),
            start_time_ns=int(meta["starting_time"]["nanoseconds_since_epoch"]),
            duration_ns=int(meta["duration"]["nanoseconds"]),
            message_count=int(meta["message_count"]), topics=topic_list,
            custom_data={str(k): str(v) for k, v in (meta.get("custom_data") or {}).items()})
    except (KeyError, TypeError, ValueError) as exc:
        raise BagCorruptError(f"{bag}/metadata.yaml lacks or mangles {exc}") from None
    present = {t.name for t in topic_list if t.message_count}
    return BagInfo(**{**info.__dict__, "jump": _jump_summary(bag, present)})


def _qos_list(value: Any) -> list[dict[str, Any]]:
    if isinstance(value, str):  # version 8 wrote a YAML string
        value = yaml.safe_load(value) if value.strip() else []
    return [dict(v) for v in value or []]


def _human_size(size: int) -> str:
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024.0 or unit == "GiB":
            return f"{value:.1f} {unit}" if unit != "B" else f"{size} B"
        value /= 1024.0
    return f"{size} B"


def _time_text(ns: int) -> str:
    moment = datetime.fromtimestamp(ns // 1_000_000_000, tz=UTC)
    frac = ns % 1_000_000_000
    return (f"{moment.strftime('%b %e %Y %H:%M:%S')}.{frac:09d} "
            f"({ns // 1_000_000_000}.{frac:09d})")


def format_info(info: BagInfo) -> str:
    """The summary as ``ros2 bag info`` prints it (UTC), then the jump's plan and apex."""
    pad = 19
    lines = [
        f"{'Files:':<{pad}}{(chr(10) + ' ' * pad).join(info.files)}",
        f"{'Bag size:':<{pad}}{_human_size(info.size_bytes)}",
        f"{'Storage id:':<{pad}}{info.storage_identifier}",
        f"{'ROS Distro:':<{pad}}{info.ros_distro}",
        f"{'Duration:':<{pad}}{info.duration_ns // 1_000_000_000}."
        f"{info.duration_ns % 1_000_000_000:09d}s",
        f"{'Start:':<{pad}}{_time_text(info.start_time_ns)}",
        f"{'End:':<{pad}}{_time_text(info.start_time_ns + info.duration_ns)}",
        f"{'Messages:':<{pad}}{info.message_count}",
    ]
    topic_lines = [f"Topic: {t.name} | Type: {t.msgtype} | Count: {t.message_count} | "
                   f"Serialization Format: {t.serialization_format}" for t in info.topics]
    lines.append(f"{'Topic information:':<{pad}}" + (("\n" + " " * pad).join(topic_lines)))
    jump = info.jump
    if jump:
        lines.append("")
        for key, label, unit in (("plan_id", "Plan:", ""), ("terrain", "Terrain:", ""),
                                 ("target_apex_height_m", "Target apex:", "mm"),
                                 ("predicted_apex_height_m", "Predicted apex:", "mm"),
                                 ("observed_apex_height_m", "Observed apex:", "mm"),
                                 ("observed_apex_time_s", "Apex time:", "s")):
            if key in jump:
                value = jump[key]
                text = (f"{value * 1e3:.2f} mm" if unit == "mm" else
                        f"{value:.4f} s" if unit == "s" else str(value))
                lines.append(f"{label:<{pad}}{text}")
    return "\n".join(lines)


def require_topics(info: BagInfo, needed: Sequence[str]) -> None:
    """MissingTopicError unless every topic of ``needed`` has messages in the bag."""
    have = {t.name: t.message_count for t in info.topics}
    missing = [t for t in needed if not have.get(t)]
    if missing:
        raise MissingTopicError(f"{info.path} has no messages on {', '.join(missing)} (it has: "
                                f"{', '.join(sorted(have)) or 'none'}): a bag of another robot?")
