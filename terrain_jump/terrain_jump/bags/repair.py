"""Repair of a bag whose recorder died (SIGKILL, power loss): back to a readable bag.

Such a bag has no metadata.yaml and its MCAP file no summary or footer; the
chunk the recorder held in memory is lost. ``mcap``'s ``NonSeekingReader``
walks the file from its start, and with ``log_time_order=False`` yields the
messages of each complete chunk as it reads it (with the default ordering it
would wait for the index at the end and yield nothing); the first incomplete
record ends the walk. The messages recovered are written again, with their
schemas (the embedded .msg texts), their channels' ``offered_qos_profiles`` and
their log times, as a new bag by ``rosbags``; then the new MCAP file and its
metadata.yaml take the damaged file's place, which stays in the bag directory
as ``<name>.mcap.damaged`` (nothing recorded is thrown away).
"""

from __future__ import annotations

import os
import shutil
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from terrain_jump.bags.errors import (
    BagCorruptError,
    BagError,
    BagNotFoundError,
    BagTruncatedError,
    BagWriteError,
)
from terrain_jump.bags.reader import MCAP_MAGIC, load_metadata, storage_files

DAMAGED_SUFFIX = ".damaged"


@dataclass(frozen=True)
class RepairResult:
    """What a repair did."""

    path: Path
    repaired: bool  # False: the bag was whole, nothing changed
    messages_recovered: int
    counts: dict[str, int]  # per topic
    damaged_file: Path | None  # the original storage file, kept
    stopped_because: str  # why the walk ended (the damage found), "" when whole


def _type_hash(msgtype: str, msgdef: str, channel_meta: dict[str, str]) -> str:
    """RIHS01 of a type from its embedded definition (the channel's own when it has one)."""
    if channel_meta.get("topic_type_hash", "").startswith("RIHS01_"):
        return channel_meta["topic_type_hash"]
    store = get_typestore(Stores.EMPTY)
    try:
        store.register(get_types_from_msg(msgdef, msgtype))
        return str(store.hash_rihs01(msgtype))
    except Exception as exc:  # any parse failure of a foreign definition: say which type
        raise BagCorruptError(f"cannot parse the embedded definition of {msgtype}: {exc}") \
            from None


def _salvage(file: Path) -> tuple[list[tuple[Any, Any, Any]], str]:
    """(schema, channel, message) of every complete chunk, and why the walk ended."""
    recovered: list[tuple[Any, Any, Any]] = []
    with open(file, "rb") as stream:
        if stream.read(8) != MCAP_MAGIC:
            raise BagCorruptError(f"{file} is not an MCAP file (no MCAP magic at its start): "
                                  "nothing to repair")
        stream.seek(0)
        reader = NonSeekingReader(stream)
        try:
            for item in reader.iter_messages(log_time_order=False):
                recovered.append(item)
        except (McapError, EOFError, ValueError, KeyError, struct.error) as exc:
            return recovered, f"{type(exc).__name__}: {exc}".rstrip(": ")
    return recovered, ""


def repair_bag(path: str | os.PathLike[str]) -> RepairResult:
    """Make a bag cut short readable up to its last complete chunk (see the module).

    A whole bag is left as it is (``repaired=False``). BagTruncatedError when no
    complete chunk survived, BagCorruptError when the file is not MCAP,
    BagWriteError when the directory cannot be written (checked before any change).
    """
    bag = Path(path)
    if not bag.is_dir():
        raise BagNotFoundError(f"no bag directory at {bag}")
    try:
        load_metadata(bag)
        return RepairResult(bag, False, 0, {}, None, "")
    except BagTruncatedError:
        pass
    files = [f for f in storage_files(bag) if f.suffix == ".mcap"]
    if not files:
        raise BagNotFoundError(f"{bag} holds no .mcap file to repair")
    if len(files) > 1:
        raise BagError(f"{bag} holds {len(files)} .mcap files; repair handles one "
                       f"({', '.join(f.name for f in files)})")
    source = files[0]
    for where in (bag, bag.parent):
        if not os.access(where, os.W_OK | os.X_OK):
            raise BagWriteError(f"cannot repair {bag}: {where} is not writable")
    recovered, why = _salvage(source)
    if not recovered:
        raise BagTruncatedError(f"{source} holds no complete chunk ({why or 'empty'}): the "
                                "recorder was killed before it flushed anything")

    work = bag.parent / f".{bag.name}.repair-{os.getpid()}"
    fresh = work / bag.name
    counts: dict[str, int] = {}
    try:
        work.mkdir()
        writer = Writer(fresh, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        connections: dict[int, Any] = {}
        for schema, channel, message in recovered:
            if channel.id not in connections:
                msgdef = schema.data.decode() if schema is not None else ""
                msgtype = schema.name if schema is not None else ""
                connections[channel.id] = writer.add_connection(
                    channel.topic, msgtype, msgdef=msgdef,
                    rihs01=_type_hash(msgtype, msgdef, dict(channel.metadata)),
                    serialization_format=channel.message_encoding,
                    offered_qos_profiles=parse_qos(channel.metadata.get(
                        "offered_qos_profiles", "")))
            writer.write(connections[channel.id], message.log_time, message.data)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        writer.set_custom_data("repaired_from", source.name + DAMAGED_SUFFIX)
        writer.set_custom_data("repair_stopped_at", why or "end of file")
        writer.close()
        damaged = source.with_name(source.name + DAMAGED_SUFFIX)
        if damaged.exists():
            raise BagError(f"{damaged} exists already (an earlier repair?): move it away first")
        os.replace(source, damaged)
        os.replace(fresh / f"{bag.name}.mcap", bag / f"{bag.name}.mcap")
        old_meta = bag / "metadata.yaml"
        if old_meta.exists():
            os.replace(old_meta, bag / ("metadata.yaml" + DAMAGED_SUFFIX))
        os.replace(fresh / "metadata.yaml", old_meta)
    except OSError as exc:
        raise BagWriteError(f"cannot repair {bag}: {exc.strerror or exc}") from exc
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return RepairResult(bag, True, len(recovered), counts, damaged, why)
