"""The suite harness: run a job against a freshly launched sim suite, then stop it.

Used by ``terrain-jump demo`` and ``bench/bench_service.py`` (and the place for
any tool that needs "a suite of its own for the length of one job"):

* :func:`run_with_suite` starts the sim suite with the launcher
  (:mod:`terrain_jump.suite.launcher`, what ``terrain-jump launch`` runs) in the
  main thread, runs the job in a worker thread, and stops the suite as Ctrl-C
  would once the job is done;
* :func:`free_domain_id` / :func:`pick_domain_id` / :func:`service_already_there`
  choose a DDS domain where no other suite serves /plan_jump, and
  :func:`check_single_server` checks again once the own suite is up.

The job talks to the suite with the clients of :mod:`terrain_jump.ros.clients`
on their own rclpy Contexts (the launcher owns the main thread's signals).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from terrain_jump.errors import TerrainJumpError
from terrain_jump.resources import default_params_dir
from terrain_jump.ros.clients import NoServiceError, PlanJumpClient
from terrain_jump.suite import launcher, workspace
from terrain_jump.suite.profiles import get_profile


class _PrefixedOut:
    """A text stream that prints each line it gets with a prefix (the launcher's)."""

    def __init__(self, prefix: str, stream: IO[str] | None = None) -> None:
        self.prefix, self.stream, self._buffer = prefix, stream, ""

    def write(self, text: str) -> int:
        self._buffer += text
        while "\n" in self._buffer:
            line, self._buffer = self._buffer.split("\n", 1)
            print(f"{self.prefix}{line}", file=self.stream or sys.stdout, flush=True)
        return len(text)

    def flush(self) -> None:
        pass


class SuiteError(TerrainJumpError, RuntimeError):
    """The suite could not be started (the message says why)."""


@dataclass
class SuiteRun:
    """What :func:`run_with_suite` saw."""

    launcher_exit: int
    run_dir: Path
    result: Any = None
    error: BaseException | None = None
    interrupted: bool = False  # a signal from outside (Ctrl-C), not our own stop


def pick_domain_id(requested: int | None) -> int:
    """The DDS domain for a self-contained run: ``requested``, else
    $ROS_DOMAIN_ID, else a run-specific one (1 + pid % 100, as the tests)."""
    if requested is not None:
        return requested
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if text.isdigit():
        return int(text)
    return 1 + os.getpid() % 100


def service_already_there(domain: int, wait_s: float = 2.0) -> bool:
    """Whether some /plan_jump already answers on ``domain`` (another suite).

    DDS discovery of a running server takes from a few ms to over a second,
    so this can miss one: :func:`check_single_server` checks again once the
    own suite is up.
    """
    with PlanJumpClient(node_name="terrain_jump_probe", domain=domain) as probe:
        try:
            probe.wait_for_service(wait_s)
        except NoServiceError:
            return False
    return True


def free_domain_id(requested: int | None, tries: int = 5) -> tuple[int | None, str]:
    """A domain with no /plan_jump on it, and a note for the user.

    An explicitly requested domain is used or refused (None); otherwise the
    next ids are tried when the first one is taken.
    """
    first = pick_domain_id(requested)
    if not service_already_there(first):
        return first, ""
    if requested is not None:
        return None, (f"a /plan_jump service is already running on ROS_DOMAIN_ID={first}; "
                      f"this starts its own suite: stop the other one or choose another id")
    for k in range(1, tries):
        domain = (first + 10 * k) % 100 + 1
        if not service_already_there(domain):
            return domain, (f"ROS_DOMAIN_ID={first} already has a /plan_jump service "
                            f"(another suite): using ROS_DOMAIN_ID={domain}")
    return None, f"no free ROS_DOMAIN_ID found near {first}: give one with --domain-id"


class DuplicateServerError(TerrainJumpError, RuntimeError):
    """Another suite serves /plan_jump on the same domain."""


def check_single_server(client: PlanJumpClient, domain: int, settle_s: float = 1.0) -> None:
    """Raise DuplicateServerError when more than our own planner serves /plan_jump
    (requests would go to both, and either answer may come back)."""
    count = client.count_servers(settle_s)
    if count > 1:
        raise DuplicateServerError(
            f"{count} /plan_jump servers on ROS_DOMAIN_ID={domain}: another suite runs on "
            f"this domain; stop it or choose another id"
        )


def run_with_suite(
    job: Callable[[threading.Event], Any],
    *,
    log_root: Path,
    domain: int,
    params_override: str | None = None,
    launch_prefix: str = "[launch] ",
    launch_stream: IO[str] | None = None,
) -> SuiteRun:
    """Start the sim suite, run ``job(suite_down)`` in a worker thread, stop the suite.

    ``job`` gets an event that is set when the suite has gone (a node died,
    or Ctrl-C); it should give up then. When the job returns (or raises),
    the suite is stopped as Ctrl-C would stop it. ``params_override`` is the
    text of a ROS parameter file applied after params/ (like ``--params``).
    The launcher's lines go to ``launch_stream`` (default stdout), prefixed.
    Must be called from the main thread. Raises SuiteError before anything
    starts if the suite cannot be started.
    """
    try:
        env = workspace.ros_environment()
    except workspace.WorkspaceNotBuiltError as exc:
        raise SuiteError(str(exc)) from None
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") or "LOCALHOST"
    log_root.mkdir(parents=True, exist_ok=True)
    override: Path | None = None
    if params_override is not None:
        override = log_root / "override.yaml"
        override.write_text(params_override, encoding="utf-8")
    profile = get_profile("sim")
    try:
        from terrain_jump.ros.parameters import NODE_PARAMETERS

        nodes = launcher.resolve_nodes(
            profile, env=env, params_dir=default_params_dir(), params_override=override,
            parameter_tables=NODE_PARAMETERS,
        )
        run_dir = launcher.make_run_dir(log_root, profile.name)
    except (launcher.LaunchError, OSError) as exc:
        raise SuiteError(str(exc)) from None
    node_env = launcher.node_environment(env, run_dir)
    suite = launcher.Launcher(
        nodes, env=node_env, run_dir=run_dir, out=_PrefixedOut(launch_prefix, launch_stream),  # type: ignore[arg-type]
    )

    suite_down = threading.Event()
    we_stop = threading.Event()
    box: dict[str, Any] = {}

    def worker() -> None:
        try:
            box["result"] = job(suite_down)
        except BaseException as exc:  # reported by the caller
            box["error"] = exc
        finally:
            # The launcher has installed its signal handlers once it has
            # written commands.txt (its first act after that): only then is a
            # SIGINT ours to send. Ctrl-C in the terminal does the same.
            while not suite_down.is_set() and not (run_dir / "commands.txt").exists():
                time.sleep(0.05)
            if not suite_down.is_set():
                we_stop.set()
                os.kill(os.getpid(), signal.SIGINT)

    thread = threading.Thread(target=worker, name="suite-job", daemon=True)
    thread.start()
    code = suite.run()  # returns when a node dies or on SIGINT (ours or Ctrl-C)
    suite_down.set()
    thread.join(timeout=30.0)
    return SuiteRun(
        launcher_exit=code,
        run_dir=run_dir,
        result=box.get("result"),
        error=box.get("error"),
        interrupted=not we_stop.is_set() and code == 0,
    )
