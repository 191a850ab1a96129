"""Fixtures of the core's CLI tests: a private solution cache and an in-process runner."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from terrain_jump.cli.main import main


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    """The solution cache of this test only (the user's ~/.cache stays untouched)."""
    monkeypatch.setenv("TERRAIN_JUMP_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture
def cli(capsys) -> Callable[..., tuple[int, str, str]]:
    """``cli("plan", ...)`` runs ``terrain-jump`` in this process: (exit code, stdout, stderr)."""

    def run(*argv: str) -> tuple[int, str, str]:
        code = main(list(argv))
        out, err = capsys.readouterr()
        return code, out, err

    return run
