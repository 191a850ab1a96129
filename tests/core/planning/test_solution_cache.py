"""The solution cache heals: bad entries are moved aside with a warning, an unwritable
cache is reported once and planning goes on, a bad reachable range is found again."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from terrain_jump.params import load_model_params
from terrain_jump.planning.outcome import WarmHints
from terrain_jump.planning.solution_cache import CacheWarning, SolutionCache

# Sizes of a made-up NLP (the cache reads them from the structure string).
N_VARS, N_CONS = 12, 5
STRUCTURE = f"test-stance_flight-n5-v{N_VARS}-g{N_CONS}"


@pytest.fixture(scope="module")
def params():
    return load_model_params("rigid")


def _guess(value: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.full(N_VARS, value), np.zeros(N_VARS), np.ones(N_CONS)


def _cache(tmp_path: Path, params) -> SolutionCache:
    return SolutionCache(tmp_path / "cache", params, 5, structure=STRUCTURE)


def _aside(cache: SolutionCache, name: str) -> list[Path]:
    return sorted(cache.directory.glob(f"{name}.bad-*"))


def test_a_good_entry_round_trips(tmp_path: Path, params) -> None:
    cache = _cache(tmp_path, params)
    cache.store(0.05, _guess(0.25), 1.5, WarmHints(0.001))
    hit = _cache(tmp_path, params).nearest(0.051)  # a fresh instance reads the disk
    assert hit is not None and hit.target_m == 0.05 and hit.hints.target_offset_m == 0.001
    assert np.all(hit.guess[0] == 0.25) and hit.guess[2].shape == (N_CONS,)


@pytest.mark.parametrize("damage", ["truncate", "empty", "garbage"])
def test_an_unreadable_entry_is_moved_aside_with_a_warning(tmp_path, params, damage) -> None:
    cache = _cache(tmp_path, params)
    cache.store(0.05, _guess(), 1.0)
    path = cache.directory / "target_0.05000.npz"
    data = path.read_bytes()
    path.write_bytes({"truncate": data[: len(data) // 2], "empty": b"",
                      "garbage": b"\x00\xffnot a zip"}[damage])
    fresh = _cache(tmp_path, params)
    with pytest.warns(CacheWarning, match=r"bad cache entry .*target_0\.05000\.npz"):
        assert fresh.nearest(0.05) is None
    assert not path.exists() and len(_aside(fresh, path.name)) == 1
    # The target is solved as if absent: a new solution is stored in its place.
    fresh.store(0.05, _guess(0.75), 2.0)
    assert np.all(_cache(tmp_path, params).nearest(0.05).guess[0] == 0.75)


def _write_entry(path: Path, **arrays) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    base = dict(zip(("primal", "lam_x", "lam_g"), _guess()), objective=np.array(1.0),
                target_offset=np.array(0.0))
    base.update(arrays)
    with open(path, "wb") as fh:
        np.savez(fh, **base)


@pytest.mark.parametrize("arrays, reason", [
    ({"primal": np.full(N_VARS, np.nan), "objective": np.array(1e-9)}, "NaN"),
    ({"lam_g": np.array([0.0, np.inf, 0.0, 0.0, 0.0])}, "NaN or infinite"),
    ({"objective": np.array(np.nan)}, "NaN"),
    ({"objective": np.array(-1.0)}, "negative objective"),
    ({"primal": np.zeros(N_VARS + 3), "lam_x": np.zeros(N_VARS + 3)}, "this NLP has 12"),
    ({"lam_x": np.zeros(N_VARS - 1)}, "inconsistent shapes"),
    ({"target_offset": np.array(1e6)}, "implausible target offset"),
    ({"objective": np.array("cheap")}, "not numeric"),
])
def test_an_entry_that_is_not_a_solution_of_this_nlp_is_moved_aside(
        tmp_path, params, arrays, reason) -> None:
    cache = _cache(tmp_path, params)
    _write_entry(cache.directory / "target_0.05000.npz", **arrays)
    with pytest.warns(CacheWarning, match=reason):
        assert cache.nearest(0.05) is None
    assert len(_aside(cache, "target_0.05000.npz")) == 1


def test_a_nan_entry_with_a_low_objective_is_replaced_by_a_real_solution(tmp_path, params):
    cache = _cache(tmp_path, params)
    _write_entry(cache.directory / "target_0.05000.npz", primal=np.full(N_VARS, np.nan),
                 objective=np.array(0.0))
    with pytest.warns(CacheWarning):
        cache.store(0.05, _guess(0.5), 3.0)  # worse objective than the bad entry's 0.0
    assert np.all(cache.nearest(0.05).guess[0] == 0.5)


def test_the_nearest_good_entry_is_offered_when_the_nearest_is_bad(tmp_path, params):
    cache = _cache(tmp_path, params)
    cache.store(0.06, _guess(0.6), 1.0)
    (cache.directory / "target_0.05000.npz").write_bytes(b"")
    fresh = _cache(tmp_path, params)
    with pytest.warns(CacheWarning):
        hit = fresh.nearest(0.05)
    assert hit is not None and hit.target_m == 0.06
    assert fresh.targets() == [0.06]


def test_a_solution_that_is_not_finite_is_never_stored(tmp_path, params) -> None:
    cache = _cache(tmp_path, params)
    cache.store(0.05, _guess(np.nan), 0.0)
    cache.store(0.05, _guess(), float("nan"))
    assert cache.targets() == [] and not cache.directory.exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_read_only_cache_is_reported_once_and_planning_goes_on(tmp_path, params) -> None:
    cache = _cache(tmp_path, params)
    cache.directory.mkdir(parents=True)
    cache.directory.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        with pytest.warns(CacheWarning, match="cannot be written") as caught:
            cache.store(0.05, _guess(), 1.0)
            cache.store(0.06, _guess(), 1.0)
            cache.store_reachable(0.01, 0.1)
        assert len([w for w in caught if issubclass(w.category, CacheWarning)]) == 1
        assert cache.nearest(0.05) is None
    finally:
        cache.directory.chmod(stat.S_IRWXU)


def test_a_cache_dir_naming_a_file_is_reported_and_planning_goes_on(tmp_path, params) -> None:
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    cache = SolutionCache(not_a_dir, params, 5, structure=STRUCTURE)
    with pytest.warns(CacheWarning, match="cannot be written"):
        cache.store(0.05, _guess(), 1.0)
    assert cache.nearest(0.05) is None and cache.load_reachable() is None


@pytest.mark.parametrize("text", [
    '{"low_m": NaN, "high_m": 0.2}', '{"low_m": 0.1, "high_m": 0.05}',
    '{"low_m": 0.0, "high_m": 0.05}', '{"low_m": -0.01, "high_m": 0.05}',
    '{"low_m": 0.01, "high_m": 1e9}', '{"low_m": "0.01", "high_m": 0.05}',
    '{"low_m": 0.01}', "[0.01, 0.05]", "not json", '{"low_m": 0.01, "high_m": Infinity}',
])
def test_a_bad_reachable_range_is_moved_aside_and_not_used(tmp_path, params, text) -> None:
    cache = _cache(tmp_path, params)
    cache.directory.mkdir(parents=True)
    (cache.directory / "reachable.json").write_text(text)
    with pytest.warns(CacheWarning, match="reachable.json"):
        assert cache.load_reachable() is None
    assert len(_aside(cache, "reachable.json")) == 1
    cache.store_reachable(0.01, 0.09)
    assert cache.load_reachable() == (0.01, 0.09)


def test_a_non_utf8_reachable_range_is_moved_aside(tmp_path, params) -> None:
    cache = _cache(tmp_path, params)
    cache.directory.mkdir(parents=True)
    (cache.directory / "reachable.json").write_bytes(b'{"low_m": 0.01, "high_m": \xff}')
    with pytest.warns(CacheWarning):
        assert cache.load_reachable() is None


def test_a_good_reachable_range_is_kept(tmp_path, params) -> None:
    cache = _cache(tmp_path, params)
    cache.store_reachable(0.012, 0.095)
    assert json.loads((cache.directory / "reachable.json").read_text()) == {
        "low_m": 0.012, "high_m": 0.095}
    assert cache.load_reachable() == (0.012, 0.095)


def test_entries_respect_the_umask_so_a_shared_cache_stays_readable(tmp_path, params) -> None:
    old = os.umask(0o022)
    try:
        cache = _cache(tmp_path, params)
        cache.store(0.05, _guess(), 1.0)
        cache.store_reachable(0.01, 0.1)
    finally:
        os.umask(old)
    for name in ("target_0.05000.npz", "reachable.json"):
        assert stat.S_IMODE((cache.directory / name).stat().st_mode) == 0o644


def test_the_landing_candidate_is_kept_and_a_bad_or_missing_one_is_only_a_hint(
        tmp_path: Path, params) -> None:
    import warnings

    cache = _cache(tmp_path, params)
    cache.store(0.05, _guess(), 1.0, WarmHints(0.001, landing_candidate=3))
    hit = _cache(tmp_path, params).nearest(0.05)
    assert hit is not None and hit.hints.landing_candidate == 3
    # an entry written before the candidate was stored, and one with a nonsense value:
    # the solution is still offered, without a candidate (-1), and nothing is moved aside
    path = cache.directory / "target_0.06000.npz"
    for extra in ({}, {"landing_candidate": np.array(2.5)},
                  {"landing_candidate": np.array([1, 2])}):
        np.savez(path, primal=_guess()[0], lam_x=_guess()[1], lam_g=_guess()[2],
                 objective=np.array(1.0), target_offset=np.array(0.0), **extra)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            hit = _cache(tmp_path, params).nearest(0.06)
        assert hit is not None and hit.target_m == 0.06 and hit.hints.landing_candidate == -1
        assert not _aside(cache, path.name)


def test_the_limit_and_contact_factors_are_kept_and_bad_ones_are_only_hints(
        tmp_path: Path, params) -> None:
    import warnings

    cache = _cache(tmp_path, params)
    cache.store(0.05, _guess(), 1.0, WarmHints(0.001, 2, (0.98, 0.95), (2.0, 1.0, 4.0)))
    hit = _cache(tmp_path, params).nearest(0.05)
    assert hit is not None and hit.hints == WarmHints(0.001, 2, (0.98, 0.95), (2.0, 1.0, 4.0))
    # older entries (no factors) and nonsense factors: the solution is still offered, with
    # the defaults, and nothing is moved aside
    path = cache.directory / "target_0.06000.npz"
    for extra in ({}, {"limit_scale": np.array([0.9])},
                  {"limit_scale": np.array([1.5, 0.9])},
                  # the planner's own bound (outcome.LIMIT_SCALE_LOW, exclusive)
                  {"limit_scale": np.array([0.5, 0.9])},
                  {"limit_scale": np.array([np.nan, 0.9])},
                  {"limit_scale": np.array(["a", "b"])},
                  {"contact_scale": np.array([0.5])},
                  {"contact_scale": np.array([2.0, 101.0])},
                  {"contact_scale": np.array([[2.0]])}):
        np.savez(path, primal=_guess()[0], lam_x=_guess()[1], lam_g=_guess()[2],
                 objective=np.array(1.0), target_offset=np.array(0.0), **extra)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            hit = _cache(tmp_path, params).nearest(0.06)
        assert hit is not None and hit.target_m == 0.06, extra
        assert hit.hints.limit_scale == (1.0, 1.0) and hit.hints.contact_scale == (), extra
        assert not _aside(cache, path.name)
