"""Fixtures of the core's CLI tests: a private solution cache and an in-process runner;
the ``timing`` mark of the tests paced on the wall clock."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from terrain_jump.cli.main import main

CORE_TESTS = Path(__file__).resolve().parent
#: Folders whose tests are paced on the wall clock (the sim rig in real time, drives on
#: pseudo-terminals at a baud rate and on CAN with reply timeouts, the streamer's
#: lateness, watchdogs): marked ``timing``, run alone by tools/run_pytest.sh. A test
#: elsewhere that is timed so is marked by hand.
TIMING_FOLDERS = (CORE_TESTS / "hardware", CORE_TESTS / "execution")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the tests of TIMING_FOLDERS ``timing``."""
    for item in items:
        if any(folder in Path(str(item.path)).parents for folder in TIMING_FOLDERS):
            item.add_marker(pytest.mark.timing)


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
