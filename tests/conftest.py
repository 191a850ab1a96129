"""Shared set-up of the system tests.

- DDS traffic stays on this machine and on a domain of this run:
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID are put in os.environ
  here, so nodes the tests start inherit them. The run's first domain is
  1 + pid % 100 (TERRAIN_JUMP_TEST_DOMAIN_ID overrides it; the xdist workers inherit
  it from the controller); a run without xdist, and each xdist worker, has a block of
  suite_support.DOMAIN_BLOCK domains of its own from there (domain_of_worker):
  ROS_DOMAIN_ID is the block's first, suite_support.spare_domain(k) the others.
- Run without the ROS workspace's environment (``.venv/bin/pytest`` with
  nothing sourced), pytest re-executes itself once with it
  (terrain_jump.suite.workspace.ensure_ros_environment), when the workspace is built.
- Every test outside ``tests/core/`` needs DDS or the built workspace and is marked
  ``ros`` here; a core test that does is marked by hand. ``make test`` runs the
  ``not ros`` selection with ``TERRAIN_JUMP_NO_ROS=1``: no re-execution, and any
  import of rclpy or terrain_msgs fails, which proves the core runs without ROS.
- Under ``CI=true`` a ROS test that cannot run (workspace not built) fails the run
  instead of being skipped.
- Fixtures: ``ros_domain_id``, ``ros_context`` (an isolated rclpy Context on
  that domain, shut down after the test) and ``spin_in_thread`` (spins an
  executor in a daemon thread until the test ends).
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from suite_support import domain_of_worker

#: The run's first domain, which its xdist workers inherit (set here in the controller).
_BASE = int(os.environ.get("TERRAIN_JUMP_TEST_DOMAIN_ID") or 1 + os.getpid() % 100)
os.environ["TERRAIN_JUMP_TEST_DOMAIN_ID"] = str(_BASE)
DOMAIN_ID = domain_of_worker(_BASE, os.environ.get("PYTEST_XDIST_WORKER", ""))
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

_WORKSPACE_PROBLEM: str | None = None
CORE_TESTS = Path(__file__).resolve().parent / "core"
NO_ROS = os.environ.get("TERRAIN_JUMP_NO_ROS") == "1"
#: What the ROS-free run must never import.
ROS_MODULES = ("rclpy", "terrain_msgs", "rcl_interfaces", "builtin_interfaces", "action_msgs")


def pytest_configure(config: pytest.Config) -> None:
    """Re-execute pytest with the workspace's environment when it lacks it."""
    global _WORKSPACE_PROBLEM
    if NO_ROS:
        for name in ROS_MODULES:
            sys.modules[name] = None  # type: ignore[assignment]  # import now raises
        _WORKSPACE_PROBLEM = "TERRAIN_JUMP_NO_ROS=1: ROS imports are blocked"
        return
    from terrain_jump.suite import workspace

    try:
        ws = workspace.find_workspace()
        if workspace.environment_ready(ws=ws):
            return
        if os.environ.get("PYTEST_XDIST_WORKER"):
            raise workspace.WorkspaceNotBuiltError("not re-executing an xdist worker")
        # Give the terminal back before replacing the process (pytest captures
        # the standard streams while it loads conftest files).
        capman = config.pluginmanager.getplugin("capturemanager")
        if capman is not None:
            capman.suspend_global_capture(in_=True)
        workspace.ensure_ros_environment()  # re-executes; returns only if ready
    except workspace.WorkspaceNotBuiltError as exc:
        _WORKSPACE_PROBLEM = str(exc)


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    """The ROS-free run collects tests/core only (the rest imports rclpy at the top)."""
    if NO_ROS and collection_path.suffix == ".py" and CORE_TESTS not in collection_path.parents:
        return collection_path.name.startswith("test_") or None
    return None


def pytest_collectreport(report: pytest.CollectReport) -> None:
    """Under CI=true a test module skipped at import (pytest.importorskip of rclpy, say)
    fails the run: a broken workspace must not pass as "everything skipped"."""
    if report.skipped and os.environ.get("CI") == "true" and not NO_ROS:
        report.outcome = "failed"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test outside tests/core ``ros``; without the workspace they skip
    (fail under CI=true, where a silently skipped ROS test would hide a broken build)."""
    for item in items:
        if CORE_TESTS not in Path(str(item.path)).parents:
            item.add_marker(pytest.mark.ros)
    if _WORKSPACE_PROBLEM is None or NO_ROS:
        return
    for item in items:
        if item.get_closest_marker("ros") is None:
            continue
        if os.environ.get("CI") == "true":
            item.add_marker(pytest.mark.usefixtures("_ros_workspace_required"))
        else:
            item.add_marker(pytest.mark.skip(reason=f"ROS workspace: {_WORKSPACE_PROBLEM}"))


@pytest.fixture
def _ros_workspace_required() -> None:
    pytest.fail(f"CI=true and the ROS workspace is not usable: {_WORKSPACE_PROBLEM}")


def pytest_report_header(config: pytest.Config) -> list[str]:
    lines = [f"ROS_DOMAIN_ID={DOMAIN_ID} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"]
    if _WORKSPACE_PROBLEM:
        lines.append(f"ROS workspace NOT in the environment: {_WORKSPACE_PROBLEM}")
    return lines


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    """The ROS_DOMAIN_ID of this test run (also in os.environ)."""
    return DOMAIN_ID


@pytest.fixture
def ros_context(ros_domain_id: int) -> Iterator[Any]:
    """An rclpy Context of its own, initialised on this run's domain."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    try:
        yield ctx
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)


@pytest.fixture
def spin_in_thread() -> Iterator[Callable[[Any], threading.Thread]]:
    """``spin_in_thread(executor)``: spin it in a daemon thread; shut down at teardown."""
    started: list[tuple[Any, threading.Thread]] = []

    def start(executor: Any) -> threading.Thread:
        thread = threading.Thread(target=_spin, args=(executor,), daemon=True)
        thread.start()
        started.append((executor, thread))
        return thread

    yield start
    for executor, thread in reversed(started):
        executor.shutdown(timeout_sec=5.0)
        thread.join(timeout=5.0)


def _spin(executor: Any) -> None:
    from rclpy.executors import ExternalShutdownException

    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
