"""The observer's recorder: serialized messages as they arrive, one bag per jump, with pre-roll.

ROS-free (the observer node hands it CDR bytes from ``raw=True`` subscriptions).
Between jumps every message goes into a ring buffer that keeps the last
``preroll_s`` seconds (by receive time); ``start()`` opens the jump's bag and
writes the ring buffer's contents first, so the rest height before motion and
the latched plan are in the bag; then ``record()`` writes each message as it
comes until ``finish()`` closes the bag.

A bag that cannot be written (a read-only or full bag directory) never stops
the observer: ``start()`` and ``record()`` catch the ``BagWriteError``, keep it
in ``last_error`` (the node logs it), give the bag up (what was flushed stays
readable) and go on buffering; ``errors`` counts them.
"""

from __future__ import annotations

import collections
import os
import threading
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

from terrain_jump.bags.errors import BagError, BagWriteError
from terrain_jump.bags.naming import bag_name
from terrain_jump.bags.writer import DEFAULT_FLUSH_INTERVAL_S, JumpBagWriter, TopicSpec

DEFAULT_PREROLL_S = 0.5


class JumpRecorder:
    """One bag per jump in ``bag_dir`` (see the module). Thread-safe."""

    def __init__(self, bag_dir: str | os.PathLike[str], topic_specs: Iterable[TopicSpec], *,
                 preroll_s: float = DEFAULT_PREROLL_S,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
                 keep_latest: Iterable[str] = ()) -> None:
        if not preroll_s >= 0.0:
            raise BagError(f"preroll_s must be >= 0, got {preroll_s}")
        self.bag_dir = Path(bag_dir).expanduser()
        self.topic_specs = list(topic_specs)
        self._names = {s.name for s in self.topic_specs}
        self.preroll_s = float(preroll_s)
        self.flush_interval_s = flush_interval_s
        # Latched topics (the plan): their latest message is kept however old, as a
        # late-joining subscriber of a transient-local topic would get it.
        self._keep_latest = set(keep_latest)
        self._latest: dict[str, tuple[int, bytes]] = {}
        self._ring: collections.deque[tuple[str, int, bytes]] = collections.deque()
        self._lock = threading.Lock()
        self._writer: JumpBagWriter | None = None
        #: The last write problem (empty: none) and how many there were.
        self.last_error = ""
        self.errors = 0

    @property
    def recording(self) -> Path | None:
        """The bag being written, or None."""
        writer = self._writer
        return None if writer is None else writer.path

    def record(self, topic: str, data: bytes | memoryview, log_time_ns: int | None = None
               ) -> None:
        """One serialized message: into the open bag, else into the pre-roll buffer."""
        if topic not in self._names:
            return
        now = time.time_ns() if log_time_ns is None else log_time_ns
        payload = bytes(data)
        with self._lock:
            if topic in self._keep_latest:
                self._latest[topic] = (now, payload)
            if self._writer is not None:
                self._write_locked(topic, payload, now)
                return
            self._ring.append((topic, now, payload))
            horizon = now - int(self.preroll_s * 1e9)
            while self._ring and self._ring[0][1] < horizon:
                self._ring.popleft()

    def start(self, plan_id: str, terrain: str, target_apex_height_m: float, *,
              start_time_ns: int | None = None,
              custom_data: Mapping[str, str] | None = None,
              head: Iterable[tuple[str, int, bytes]] = ()) -> Path | None:
        """Open the jump's bag (named by ``bags.naming``) and write the pre-roll into it,
        with ``head`` (topic, log time, bytes): messages the caller kept for this jump
        (its plan, which may be older than the pre-roll), in log-time order with the rest.

        A bag still open is finished first. Returns the bag's path, or None when it
        cannot be written (``last_error`` says why; the recorder keeps buffering).
        """
        self.finish()
        start_ns = time.time_ns() if start_time_ns is None else start_time_ns
        try:
            name = bag_name(start_ns, plan_id or "unknown", terrain or "unknown",
                            max(target_apex_height_m, 0.0))
        except BagError as exc:
            self._fail(str(exc))
            return None
        with self._lock:
            writer = JumpBagWriter(self.bag_dir / name, self.topic_specs,
                                   flush_interval_s=self.flush_interval_s,
                                   custom_data=custom_data)
            try:
                if not self.bag_dir.is_dir():
                    self.bag_dir.mkdir(parents=True, exist_ok=True)
                writer.open()
            except (BagError, OSError) as exc:
                self._fail_locked(str(exc) if isinstance(exc, BagError) else
                                  f"cannot create the bag directory {self.bag_dir}: "
                                  f"{exc.strerror or exc}")
                return None
            self._writer = writer
            held = list(self._ring) + [(t, n, bytes(d)) for t, n, d in head]
            self._ring.clear()
            buffered = {(t, n) for t, n, _ in held}
            for topic, (t_ns, payload) in self._latest.items():
                if (topic, t_ns) not in buffered:  # the latched plan, older than the pre-roll
                    held.append((topic, t_ns, payload))
            for topic, t_ns, payload in sorted(held, key=lambda m: m[1]):
                if self._writer is None:
                    break
                self._write_locked(topic, payload, t_ns)
            return None if self._writer is None else writer.path

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of the open bag's metadata (nothing when none is open)."""
        with self._lock:
            if self._writer is not None:
                self._writer.set_custom_data(key, value)

    def finish(self) -> Path | None:
        """Close the open bag (summary, footer, metadata.yaml); its path, or None."""
        with self._lock:
            writer, self._writer = self._writer, None
            if writer is None:
                return None
            try:
                return writer.close()
            except BagWriteError as exc:
                self._fail_locked(str(exc))
                return None

    def counts(self) -> dict[str, int]:
        """Messages written per topic into the open bag (empty when none is open)."""
        writer = self._writer
        return {} if writer is None else dict(writer.counts)

    def _write_locked(self, topic: str, payload: bytes, t_ns: int) -> None:
        writer = self._writer
        assert writer is not None
        try:
            writer.write(topic, payload, t_ns)
        except BagWriteError as exc:
            self._writer = None
            try:
                writer.close()
            except (BagWriteError, OSError):
                pass  # what was flushed before stays readable (bag repair)
            self._fail_locked(str(exc))

    def _fail(self, message: str) -> None:
        with self._lock:
            self._fail_locked(message)

    def _fail_locked(self, message: str) -> None:
        self.last_error = message
        self.errors += 1
