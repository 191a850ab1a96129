"""Persistent cache of NLP solutions, for warm starts, and of reachable ranges.

Layout (one directory per parameter set, node count and NLP
formulation, so a changed parameter file or planner never warm-starts from a
stale solution)::

    <cache_dir>/<terrain>-<fingerprint>-n<nodes>-<structure>/
        target_0.06000.npz     primal, lam_x, lam_g, objective of one solution, and the
                               hints its plan learnt (target offset, landing candidate,
                               limit and contact factors)
        reachable.json         {"low_m": ..., "high_m": ...}

Files are written atomically (temporary file, then rename), so a crash or a
concurrent reader never sees half a file. Every entry is checked when read (a
readable archive, finite values, the shapes of this NLP, a finite objective
>= 0): a bad one is moved aside as ``<name>.bad-<timestamp>`` with a
:class:`CacheWarning` naming it, and its target is solved as if it were absent.
A cache that cannot be written (a read-only directory, a path naming a file)
is reported once per directory and planning goes on without it.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import threading
import time
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from terrain_jump.files import atomic_write
from terrain_jump.params import ModelParams
from terrain_jump.planning.outcome import (
    NO_HINTS,
    WarmHints,
    usable_contact_scale,
    usable_limit_scale,
)

_TARGET_FILE = re.compile(r"^target_(\d+\.\d{5})\.npz$")
# The NLP's structure string ends in -v<variables>-g<constraints> (JumpNLP.structure).
_STRUCTURE_SIZES = re.compile(r"-v(\d+)-g(\d+)$")
# A reachable range outside (0, this] is no range of a hopper (its hops are centimetres).
MAX_REACHABLE_M = 10.0
# What reading an archive can raise when the file is truncated, empty or not an archive.
_READ_ERRORS = (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile)


class CacheWarning(UserWarning):
    """A cache entry that was bad (moved aside) or a cache that cannot be written."""

Guess = tuple[np.ndarray, np.ndarray, np.ndarray]


class CachedSolution:
    """A stored solution: its target, the IPOPT point, and the hints its planning learnt
    (each the default when not recorded or not usable)."""

    def __init__(self, target_m: float, guess: Guess, hints: WarmHints = NO_HINTS):
        self.target_m = target_m
        self.guess = guess
        self.hints = hints


def _factors(data: object, name: str, usable: Callable[[tuple[float, ...]], bool]
             ) -> tuple[float, ...] | None:
    """An entry's factor array ``name`` when ``usable`` (outcome.usable_limit_scale or
    usable_contact_scale) says so, else None (also when absent): a hint, so a bad one is
    dropped, not the entry."""
    try:
        if name not in data:  # type: ignore[operator]
            return None
        value = np.asarray(data[name])  # type: ignore[index]
        if value.ndim != 1 or not np.issubdtype(value.dtype, np.floating) or value.size > 100:
            return None
        if not np.all(np.isfinite(value)):
            return None
    except _READ_ERRORS:
        return None
    factors = tuple(float(v) for v in value)
    return factors if usable(factors) else None


def _landing_candidate(data: object) -> int:
    """An entry's landing candidate, -1 when absent (older entries) or not a small
    integer: a hint, so a bad one is dropped, not the entry."""
    try:
        if "landing_candidate" not in data:  # type: ignore[operator]
            return -1
        value = np.asarray(data["landing_candidate"])  # type: ignore[index]
        if value.size != 1 or not np.issubdtype(value.dtype, np.integer):
            return -1
        index = int(value)
    except _READ_ERRORS:
        return -1
    return index if 0 <= index < 1000 else -1


def default_cache_dir() -> Path:
    """$TERRAIN_JUMP_CACHE, else $XDG_CACHE_HOME/terrain_jump, else ~/.cache/terrain_jump."""
    env = os.environ.get("TERRAIN_JUMP_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "terrain_jump"


class SolutionCache:
    """Solutions of one parameter set and node count, on disk and indexed in memory."""

    def __init__(
        self,
        cache_dir: str | os.PathLike[str],
        params: ModelParams,
        nodes: int,
        *,
        structure: str = "",
    ):
        """``structure``: the NLP's :attr:`~terrain_jump.planning.nlp.JumpNLP.structure` (solutions
        of another formulation live elsewhere and are never offered)."""
        suffix = f"-{hashlib.sha256(structure.encode()).hexdigest()[:8]}" if structure else ""
        self.directory = (
            Path(cache_dir) / f"{params.terrain.name}-{params.fingerprint()}-n{nodes}{suffix}"
        )
        self._lock = threading.Lock()
        self._targets: list[float] | None = None
        sizes = _STRUCTURE_SIZES.search(structure)
        # (variables, constraints) an entry must have; None: only consistency is checked.
        self._sizes = (int(sizes.group(1)), int(sizes.group(2))) if sizes else None
        self._write_failed = False

    def _entry_problem(self, data: object) -> str | None:
        """What is wrong with a loaded entry (an ``np.load`` archive), or None."""
        try:
            arrays = {k: np.asarray(data[k]) for k in  # type: ignore[index]
                      ("primal", "lam_x", "lam_g", "objective")}
            offset = np.asarray(data["target_offset"]) if (  # type: ignore[index]
                "target_offset" in data) else np.array(0.0)  # type: ignore[operator]
        except _READ_ERRORS as exc:
            return f"unreadable ({type(exc).__name__}: {exc})"
        for name, value in (*arrays.items(), ("target_offset", offset)):
            if not np.issubdtype(value.dtype, np.floating) and not np.issubdtype(
                    value.dtype, np.integer):
                return f"{name!r} is not numeric ({value.dtype})"
            if not np.all(np.isfinite(value)):
                return f"{name!r} holds NaN or infinite values"
        primal, lam_x, lam_g = arrays["primal"], arrays["lam_x"], arrays["lam_g"]
        if primal.ndim != 1 or lam_x.shape != primal.shape or lam_g.ndim != 1:
            return (f"inconsistent shapes: primal {primal.shape}, lam_x {lam_x.shape}, "
                    f"lam_g {lam_g.shape}")
        if self._sizes is not None and (primal.size, lam_g.size) != self._sizes:
            return (f"{primal.size} variables and {lam_g.size} constraints, this NLP has "
                    f"{self._sizes[0]} and {self._sizes[1]}")
        if arrays["objective"].size != 1 or offset.size != 1:
            return "the objective or the target offset is not one number"
        if float(arrays["objective"]) < 0.0:  # an integral of a square
            return f"negative objective {float(arrays['objective'])!r}"
        if abs(float(offset)) > MAX_REACHABLE_M:
            return f"implausible target offset {float(offset)!r} m"
        return None

    def _move_aside(self, path: Path, reason: str) -> None:
        """Rename a bad file to ``<name>.bad-<timestamp>`` (kept for a post-mortem) and warn."""
        aside = path.with_name(f"{path.name}.bad-{time.strftime('%Y%m%dT%H%M%S')}")
        try:
            os.replace(path, aside)
            where = f"moved aside to {aside.name}"
        except OSError as exc:  # a read-only cache: ignore the entry, leave the file
            where = f"ignored (cannot move it aside: {exc.strerror})"
        warnings.warn(f"bad cache entry {path}: {reason}; {where}", CacheWarning, stacklevel=3)

    def _load_entry(self, path: Path) -> tuple[Guess, float, CachedSolution] | None:
        """(guess, objective, the entry as a CachedSolution without its target) of a valid
        entry; a bad one is moved aside."""
        try:
            # Our own handle: np.load leaks its file when the archive is bad.
            with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
                problem = self._entry_problem(data)
                if problem is None:
                    guess = (np.asarray(data["primal"], dtype=float).copy(),
                             np.asarray(data["lam_x"], dtype=float).copy(),
                             np.asarray(data["lam_g"], dtype=float).copy())
                    offset = float(data["target_offset"]) if "target_offset" in data else 0.0
                    limits = _factors(data, "limit_scale", usable_limit_scale) or (1.0, 1.0)
                    contacts = _factors(data, "contact_scale", usable_contact_scale) or ()
                    entry = CachedSolution(math.nan, guess, WarmHints(
                        offset, _landing_candidate(data), (limits[0], limits[1]), contacts))
                    return guess, float(data["objective"]), entry
        except FileNotFoundError:
            return None  # removed by another process since the index was read
        except _READ_ERRORS as exc:
            problem = f"unreadable ({type(exc).__name__}: {exc})"
        self._move_aside(path, problem)
        return None

    def _write(self, path: Path, write: object) -> bool:
        """Write a file of the cache atomically; a cache that cannot be written is
        reported once (a :class:`CacheWarning`) and then left alone."""
        if self._write_failed:
            return False
        try:
            atomic_write(path, write, make_dirs=True)  # type: ignore[arg-type]
            return True
        except OSError as exc:
            self._write_failed = True
            warnings.warn(f"the solution cache {self.directory} cannot be written "
                          f"({exc.strerror or exc}); planning goes on without storing "
                          f"solutions", CacheWarning, stacklevel=3)
            return False

    def _index(self) -> list[float]:
        if self._targets is None:
            targets = []
            if self.directory.is_dir():
                for entry in self.directory.iterdir():
                    match = _TARGET_FILE.match(entry.name)
                    if match:
                        targets.append(float(match.group(1)))
            self._targets = sorted(targets)
        return self._targets

    def targets(self) -> list[float]:
        """Targets [m] with a stored solution."""
        with self._lock:
            return list(self._index())

    def _path(self, target_m: float) -> Path:
        return self.directory / f"target_{target_m:.5f}.npz"

    def store(
        self, target_m: float, guess: Guess, objective: float, hints: WarmHints = NO_HINTS,
    ) -> None:
        """Keep a solution (replacing one for the same target only if it is better), with
        the hints its planning learnt for neighbours."""
        primal, lam_x, lam_g = guess
        key = round(target_m, 5)
        with self._lock:
            existing = self._path(key)
            if not (self._sizes is None or (len(primal), len(lam_g)) == self._sizes) or not (
                    all(np.all(np.isfinite(v)) for v in guess) and math.isfinite(objective)
                    and objective >= 0.0 and math.isfinite(hints.target_offset_m)):
                return  # never store what the next read would refuse
            if existing.exists():
                old = self._load_entry(existing)
                if old is not None and old[1] <= objective:
                    return

            def write(fh: object) -> None:
                np.savez(fh, primal=primal, lam_x=lam_x, lam_g=lam_g,  # type: ignore[arg-type]
                         objective=np.array(objective),
                         target_offset=np.array(hints.target_offset_m),
                         landing_candidate=np.array(int(hints.landing_candidate)),
                         limit_scale=np.array(hints.limit_scale, dtype=float),
                         contact_scale=np.array(hints.contact_scale, dtype=float))

            if not self._write(existing, write):
                return
            index = self._index()
            if key not in index:
                index.append(key)
                index.sort()

    def nearest(self, target_m: float) -> CachedSolution | None:
        """The stored solution whose target is closest to ``target_m``, if any."""
        with self._lock:
            candidates = sorted(self._index(), key=lambda t: abs(t - target_m))
            for key in candidates:
                entry = self._load_entry(self._path(key))
                if entry is not None:
                    entry[2].target_m = key
                    return entry[2]
                self._index().remove(key)  # bad or gone: its target is solved afresh
            return None

    def load_reachable(self) -> tuple[float, float] | None:
        """The cached reachable range (low, high) [m], if known."""
        path = self.directory / "reachable.json"
        problem: str | None
        try:
            text = path.read_bytes().decode("utf-8")
        except (FileNotFoundError, NotADirectoryError):
            return None  # not found yet (or the cache directory is no directory)
        except (OSError, UnicodeDecodeError) as exc:
            problem = f"unreadable ({type(exc).__name__})"
        else:
            try:
                data = json.loads(text)
                low, high = data["low_m"], data["high_m"]
                problem = _range_problem(low, high)
            except (ValueError, KeyError, TypeError) as exc:
                problem = f"not a range ({type(exc).__name__}: {exc})"
            if problem is None:
                return float(low), float(high)
        with self._lock:
            self._move_aside(path, problem)
        return None

    def store_reachable(self, low_m: float, high_m: float) -> None:
        """Cache the reachable range (one that :meth:`load_reachable` would refuse is not kept)."""
        if _range_problem(low_m, high_m) is not None:
            return
        text = json.dumps({"low_m": low_m, "high_m": high_m}).encode()
        with self._lock:
            self._write(self.directory / "reachable.json", lambda fh: fh.write(text))


def _range_problem(low: object, high: object) -> str | None:
    """What is wrong with a reachable range (low, high) [m], or None."""
    for value in (low, high):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"not numbers: {low!r} to {high!r}"
    if not (math.isfinite(low) and math.isfinite(high)):  # type: ignore[arg-type]
        return f"not finite: {low!r} to {high!r}"
    if not 0.0 < low <= high <= MAX_REACHABLE_M:  # type: ignore[operator]
        return f"not a range in (0, {MAX_REACHABLE_M:g}] m: {low!r} to {high!r}"
    return None
