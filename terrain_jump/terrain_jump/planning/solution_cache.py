"""Persistent cache of NLP solutions, for warm starts, and of reachable ranges.

Layout (one directory per parameter set, node count and NLP
formulation, so a changed parameter file or planner never warm-starts from a
stale solution)::

    <cache_dir>/<terrain>-<fingerprint>-n<nodes>-<structure>/
        target_0.06000.npz     primal, lam_x, lam_g, objective of one solution
        reachable.json         {"low_m": ..., "high_m": ...}

Files are written atomically (temporary file, then rename), so a crash or a
concurrent reader never sees half a file; a file that fails to load is
ignored and removed.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import threading
from pathlib import Path

import numpy as np

from terrain_jump.files import atomic_write
from terrain_jump.params import ModelParams

_TARGET_FILE = re.compile(r"^target_(\d+\.\d{5})\.npz$")

Guess = tuple[np.ndarray, np.ndarray, np.ndarray]


class CachedSolution:
    """A stored solution: its target, the IPOPT point and the NLP target offset."""

    def __init__(self, target_m: float, guess: Guess, target_offset_m: float):
        self.target_m = target_m
        self.guess = guess
        self.target_offset_m = target_offset_m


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
        self, target_m: float, guess: Guess, objective: float, target_offset_m: float = 0.0
    ) -> None:
        """Keep a solution (replacing one for the same target only if it is better)."""
        primal, lam_x, lam_g = guess
        key = round(target_m, 5)
        with self._lock:
            existing = self._path(key)
            if existing.exists():
                try:
                    with np.load(existing) as old:
                        if float(old["objective"]) <= objective:
                            return
                except (OSError, ValueError, KeyError):
                    pass

            def write(fh: object) -> None:
                np.savez(fh, primal=primal, lam_x=lam_x, lam_g=lam_g,  # type: ignore[arg-type]
                         objective=np.array(objective),
                         target_offset=np.array(target_offset_m))

            atomic_write(existing, write, make_dirs=True)
            index = self._index()
            if key not in index:
                index.append(key)
                index.sort()

    def nearest(self, target_m: float) -> CachedSolution | None:
        """The stored solution whose target is closest to ``target_m``, if any."""
        with self._lock:
            candidates = sorted(self._index(), key=lambda t: abs(t - target_m))
            for key in candidates:
                path = self._path(key)
                try:
                    with np.load(path) as data:
                        guess = (data["primal"].copy(), data["lam_x"].copy(),
                                 data["lam_g"].copy())
                        offset = float(data["target_offset"]) if "target_offset" in data else 0.0
                        return CachedSolution(key, guess, offset)
                except (OSError, ValueError, KeyError):
                    path.unlink(missing_ok=True)  # unreadable: forget it
                    self._index().remove(key)
            return None

    def load_reachable(self) -> tuple[float, float] | None:
        """The cached reachable range (low, high) [m], if known."""
        path = self.directory / "reachable.json"
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            return float(data["low_m"]), float(data["high_m"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def store_reachable(self, low_m: float, high_m: float) -> None:
        """Cache the reachable range."""
        text = json.dumps({"low_m": low_m, "high_m": high_m}).encode()
        atomic_write(self.directory / "reachable.json", lambda fh: fh.write(text), make_dirs=True)
