"""The writer of one jump's bag: rosbag2 layout, MCAP storage, written with ``rosbags``.

``JumpBagWriter(path, topics)`` makes the bag directory (never into an existing
path: ``BagExistsError``), and ``write(topic, cdr_bytes, log_time_ns)`` records
the serialized message as received, with no conversion. The layout is Jazzy's
(``metadata.yaml`` version 9 at close; one MCAP schema per type with the .msg
text and its dependencies; channel metadata ``offered_qos_profiles`` from
``terrain_jump.topics``).

Crash safety: rosbags keeps messages in an in-memory chunk until it reaches
1 MiB, which is longer than a whole jump; this writer closes the chunk and
flushes the file every ``flush_interval_s`` (and on ``flush()``), so a writer
killed with SIGKILL loses at most that much, and ``bags.repair`` recovers the
rest. This uses rosbags' MCAP storage object (``close_chunk``, ``bio``), checked
when the bag opens: the version is pinned in requirements.lock.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError

from terrain_jump import topics
from terrain_jump.bags.errors import BagError, BagExistsError, BagWriteError, UnknownTopicError
from terrain_jump.bags.types import bag_typestore

#: rosbag2's value of an infinite QoS duration (deadline, lifespan, lease).
_INFINITE = QosTime(9223372036, 854775807)
DEFAULT_FLUSH_INTERVAL_S = 0.1


@dataclass(frozen=True)
class TopicSpec:
    """A topic a bag records: name, message type and the QoS its publisher offers
    (the dictionaries of ``terrain_jump.topics``)."""

    name: str
    msgtype: str
    qos: Mapping[str, object]


def suite_topics(extra: Iterable[TopicSpec] = ()) -> list[TopicSpec]:
    """The topics a jump's bag records (``topics.RECORDED_TOPICS``), plus ``extra``."""
    specs = [TopicSpec(name, topics.endpoint(name).type, topics.qos_for(name))
             for name in topics.RECORDED_TOPICS]
    return specs + list(extra)


def rosbags_qos(qos: Mapping[str, object]) -> Qos:
    """A ``topics`` QoS dictionary as rosbags' Qos (durations infinite, liveliness
    automatic: what rclpy offers by default)."""
    try:
        history = QosHistory[str(qos["history"]).upper()]
        reliability = QosReliability[str(qos["reliability"]).upper()]
        durability = QosDurability[str(qos["durability"]).upper()]
    except KeyError as exc:
        raise BagError(f"QoS {dict(qos)} has no or an unknown {exc}") from None
    depth = qos.get("depth", 0)
    if not isinstance(depth, int):
        raise BagError(f"QoS depth must be an integer, got {depth!r}")
    return Qos(history, depth, reliability, durability, _INFINITE, _INFINITE,
               QosLiveliness.AUTOMATIC, _INFINITE, False)


def _write_error(path: Path, exc: OSError) -> BagWriteError:
    reason = exc.strerror or str(exc)
    return BagWriteError(f"cannot write the bag {path}: {reason} (a full disk or a read-only "
                         f"directory?); what was flushed before stays readable")


class JumpBagWriter:
    """One bag, written as messages arrive; use as a context manager (see the module)."""

    def __init__(self, path: str | os.PathLike[str], topic_specs: Iterable[TopicSpec], *,
                 typestore: Any | None = None,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
                 custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        self._specs = list(topic_specs)
        if not self._specs:
            raise BagError("a bag needs at least one topic")
        names = [s.name for s in self._specs]
        if len(set(names)) != len(names):
            twice = sorted({n for n in names if names.count(n) > 1})
            raise BagError(f"topics given twice: {twice}")
        if not flush_interval_s > 0.0:
            raise BagError(f"flush_interval_s must be > 0, got {flush_interval_s}")
        self._typestore = typestore or bag_typestore()
        unknown = [s.msgtype for s in self._specs if s.msgtype not in self._typestore.fielddefs]
        if unknown:
            raise BagError(f"unknown message types {unknown}: not in the type store")
        self._qos = {s.name: rosbags_qos(s.qos) for s in self._specs}
        self.flush_interval_s = flush_interval_s
        self._custom = dict(custom_data or {})
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}
        self._last_flush = 0.0
        self._dirty = False
        #: Messages written per topic.
        self.counts: dict[str, int] = {name: 0 for name in names}

    # --- lifetime ---------------------------------------------------------------------
    def open(self) -> Self:
        """Create the bag directory and its MCAP file; refuses an existing path."""
        try:
            exists = self.path.exists() or self.path.is_symlink()
        except OSError as exc:  # a parent we may not search
            raise _write_error(self.path, exc) from exc
        if exists:
            raise BagExistsError(f"{self.path} exists already: a bag is never written into an "
                                 "existing path (choose a new name)")
        parent = self.path.parent
        if parent.is_dir() and not os.access(parent, os.W_OK | os.X_OK):
            raise BagWriteError(f"cannot create the bag {self.path}: {parent} is not writable")
        writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            writer.open()
        except WriterError as exc:
            raise BagExistsError(str(exc)) from exc
        except OSError as exc:
            raise _write_error(self.path, exc) from exc
        storage = writer.storage
        if not all(hasattr(storage, a) for a in ("close_chunk", "bio", "chunk")):
            writer.abort()
            raise BagError("this rosbags version's MCAP storage has no close_chunk/bio/chunk: "
                           "install the version pinned in requirements.lock")
        try:
            for spec in self._specs:
                self._connections[spec.name] = writer.add_connection(
                    spec.name, spec.msgtype, typestore=self._typestore,
                    offered_qos_profiles=[self._qos[spec.name]])
        except OSError as exc:
            writer.abort()
            raise _write_error(self.path, exc) from exc
        for key, value in self._custom.items():
            writer.set_custom_data(key, value)
        self._writer = writer
        self._dirty = True  # the schemas and channels: flushed with the first messages
        self._last_flush = time.monotonic()
        return self

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        """True between open() and close()."""
        return self._writer is not None

    # --- writing ----------------------------------------------------------------------
    def write(self, topic: str, data: bytes | memoryview, log_time_ns: int | None = None) -> None:
        """Record one serialized (CDR) message; ``log_time_ns`` is the receive time
        (default: now). Flushes when ``flush_interval_s`` has passed since the last."""
        writer = self._require_open()
        connection = self._connections.get(topic)
        if connection is None:
            raise UnknownTopicError(f"{topic!r} is not a topic of this bag (topics: "
                                    f"{', '.join(self._connections)})")
        try:
            writer.write(connection, time.time_ns() if log_time_ns is None else log_time_ns,
                         data)
        except OSError as exc:
            raise _write_error(self.path, exc) from exc
        self.counts[topic] += 1
        self._dirty = True
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Close the chunk being built and hand it to the OS: it survives a SIGKILL."""
        writer = self._require_open()
        storage: Any = writer.storage
        try:
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        except OSError as exc:
            raise _write_error(self.path, exc) from exc
        self._dirty = False
        self._last_flush = time.monotonic()

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of metadata.yaml (the jump's plan id, terrain, target)."""
        self._require_open().set_custom_data(key, value)

    def close(self) -> Path:
        """Finish the bag: the MCAP summary and footer, then metadata.yaml. Idempotent."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.close()
            except OSError as exc:
                raise _write_error(self.path, exc) from exc
        return self.path

    @property
    def messages_written(self) -> int:
        """All messages written so far."""
        return sum(self.counts.values())

    def _require_open(self) -> Writer:
        if self._writer is None:
            raise BagError(f"the bag {self.path} is not open")
        return self._writer
