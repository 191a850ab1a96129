"""Scaffolding every node of the suite shares: parameters, start-up errors, logging, main().

A node package keeps only its own glue (services, topics, actions) and a table
of :class:`ParameterSpec`; this module gives it

* :class:`ParameterSpec` -> ``rcl_interfaces/ParameterDescriptor`` (description,
  type, read-only flag, integer or floating-point range), so ``ros2 param
  describe`` shows units and ranges, and rclpy enforces the ranges on the
  parameter files and on ``ros2 param set``;
* :class:`SuiteNode`: an rclpy Node that declares its whole table up front and
  refuses a key of the parameter file that it does not declare (rclpy would
  silently ignore a misspelt key and run with the default), naming the key
  and the file;
* :class:`StartupError`: raised by a node's constructor when it cannot run;
* :func:`console`: an INFO line on stderr for when the context is already shut
  down (rclpy's SIGINT handler does that first) and /rosout logging fails;
* :func:`run_node`: the console entry point's body (init, a
  MultiThreadedExecutor, exit codes, clean shutdown).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
import rclpy.logging
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from terrain_jump.errors import TerrainJumpError

#: Exit code of a node that could not start (bad parameter, missing file...).
EXIT_STARTUP_FAILED = 1
#: Threads of the node's executor: a long service callback (a solve) in a
#: reentrant group must not block the parameter services.
DEFAULT_EXECUTOR_THREADS = 4
#: How long run_node waits for the executor's callbacks to finish on shutdown [s].
EXECUTOR_SHUTDOWN_TIMEOUT_S = 5.0

ParameterDefault = bool | int | float | str


class StartupError(TerrainJumpError, RuntimeError):
    """The node cannot start; the message says why and what to do."""


class ParameterSpecError(TerrainJumpError, ValueError):
    """A node's parameter table is inconsistent (a programming error, found at import)."""


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter of a node.

    The ROS type follows the default's Python type (bool, int, float, str), as
    rclpy infers it; a range must match that type and contain the default.
    Descriptions start with the unit in brackets when there is one (``[s] ...``).
    """

    name: str
    default: ParameterDefault
    description: str
    read_only: bool = False
    int_range: tuple[int, int] | None = None
    float_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        where = f"parameter {self.name!r}"
        if not self.name or not self.description.strip():
            raise ParameterSpecError(f"{where}: a parameter needs a name and a description")
        if not isinstance(self.default, (bool, int, float, str)):
            raise ParameterSpecError(
                f"{where}: default {self.default!r} is a {type(self.default).__name__}; "
                f"expected bool, int, float or str"
            )
        if self.int_range is not None and self.float_range is not None:
            raise ParameterSpecError(f"{where}: give an integer or a float range, not both")
        if self.int_range is not None:
            self._check_range(self.int_range, int, "an integer range")
        if self.float_range is not None:
            self._check_range(self.float_range, float, "a float range")

    def _check_range(self, bounds: tuple[Any, Any], kind: type, label: str) -> None:
        where = f"parameter {self.name!r}"
        # bool is an int in Python, but a ROS bool has no range.
        if type(self.default) is not kind:
            raise ParameterSpecError(
                f"{where}: {label} needs a default of type {kind.__name__}, got "
                f"{self.default!r}"
            )
        low, high = bounds
        if not low <= high:
            raise ParameterSpecError(f"{where}: empty range [{low}, {high}]")
        if not low <= self.default <= high:
            raise ParameterSpecError(
                f"{where}: default {self.default!r} is outside its range [{low}, {high}]"
            )

    @property
    def type(self) -> int:
        """The ``rcl_interfaces/ParameterType`` constant of this parameter."""
        if isinstance(self.default, bool):  # before int: bool is an int subclass
            return int(ParameterType.PARAMETER_BOOL)
        if isinstance(self.default, int):
            return int(ParameterType.PARAMETER_INTEGER)
        if isinstance(self.default, float):
            return int(ParameterType.PARAMETER_DOUBLE)
        return int(ParameterType.PARAMETER_STRING)

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor rclpy declares the parameter with."""
        d = ParameterDescriptor(
            name=self.name, description=self.description, type=self.type,
            read_only=self.read_only,
        )
        if self.float_range is not None:
            low, high = self.float_range
            d.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
            ]
        if self.int_range is not None:
            low_i, high_i = self.int_range
            d.integer_range = [IntegerRange(from_value=int(low_i), to_value=int(high_i), step=1)]
        return d


def check_parameter_table(specs: Iterable[ParameterSpec]) -> tuple[ParameterSpec, ...]:
    """The table as a tuple; ParameterSpecError when a name appears twice."""
    table = tuple(specs)
    seen: set[str] = set()
    for spec in table:
        if spec.name in seen:
            raise ParameterSpecError(f"parameter {spec.name!r} appears twice in the table")
        seen.add(spec.name)
    return table


def params_files_from_argv(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` arguments among the ROS arguments (for messages)."""
    files = []
    for i, arg in enumerate(argv[:-1]):
        if arg == "--params-file":
            files.append(argv[i + 1])
    return files


def console(name: str, text: str) -> None:
    """An INFO line on stderr in rcutils' format, for when the context is shut
    down (rclpy's SIGINT handler does that first) and logging to /rosout fails."""
    print(f"[INFO] [{time.time():.9f}] [{name}]: {text}", file=sys.stderr, flush=True)


def declare_all(node: Node, specs: Sequence[ParameterSpec], argv: Sequence[str]) -> None:
    """Declare every parameter of ``specs`` on ``node``, then refuse unknown keys.

    rclpy ignores keys of the params file that no one declares: a typo would
    silently fall back to the default. StartupError names the key(s), the
    parameter file(s) among ``argv`` and the parameters the node knows. An
    override out of range or of the wrong type raises rclpy's
    ParameterException (run_node reports it with the files); ParameterSpecError
    when a name appears twice in ``specs``.
    """
    # A name twice would surface as rclpy's ParameterAlreadyDeclaredException,
    # which run_node would blame on the parameter files.
    for spec in check_parameter_table(specs):
        node.declare_parameter(spec.name, spec.default, spec.descriptor())
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(n for n in overrides if not node.has_parameter(n))
    if unknown:
        files = params_files_from_argv(argv)
        where = f" in {', '.join(files)}" if files else ""
        raise StartupError(
            f"unknown parameter(s) {', '.join(unknown)}{where} for node "
            f"{node.get_name()!r}; it knows: {', '.join(s.name for s in specs)}"
        )


class SuiteNode(Node):
    """An rclpy Node with a declared parameter table; base of the suite's nodes.

    Subclasses set ``PARAMETERS`` (a tuple of ParameterSpec) and may override
    :meth:`stop` (background work to end before the node is destroyed).
    ``argv`` is the process's arguments (for naming the parameter files in
    messages; default ``sys.argv``); other keyword arguments go to rclpy's Node
    (``context``, ``cli_args``, ``parameter_overrides``...). Raises
    StartupError for an unknown parameter key, rclpy's ParameterException for
    a value out of range or of the wrong type.
    """

    PARAMETERS: tuple[ParameterSpec, ...] = ()

    def __init__(
        self, node_name: str, *, argv: Sequence[str] | None = None, **node_kwargs: Any
    ) -> None:
        super().__init__(node_name, **node_kwargs)
        self._argv = list(sys.argv if argv is None else argv)
        declare_all(self, self.PARAMETERS, [*self._argv, *(node_kwargs.get("cli_args") or [])])

    def log_info(self, text: str) -> None:
        """An INFO line through the node's logger, or on stderr once the context is down."""
        if self.context.ok():
            self.get_logger().info(text)
        else:
            console(self.get_name(), text)

    def stop(self) -> None:
        """End background work before the node is destroyed (nothing by default)."""


def run_node(
    factory: Callable[[list[str]], Node],
    node_name: str,
    args: list[str] | None = None,
    *,
    num_threads: int = DEFAULT_EXECUTOR_THREADS,
) -> int:
    """Run one node until Ctrl-C / shutdown; the body of a node's ``main()``.

    ``factory(argv)`` builds the node (``argv``: ``args``, else ``sys.argv``).
    Returns the exit code: 0 after a clean stop (SIGINT, an external
    shutdown), 1 when the node cannot start (StartupError, or a parameter
    rclpy refuses), logged as FATAL ``cannot start: ...``. On the way out the
    node's ``stop()`` runs (when it has one), the executor is shut down, a
    ``stopped`` line is printed after a clean run, and the context is shut
    down.
    """
    argv = list(sys.argv if args is None else args)
    rclpy.init(args=args)
    logger = rclpy.logging.get_logger(node_name)
    node: Node | None = None
    executor = MultiThreadedExecutor(num_threads=num_threads)
    code = 0
    try:
        node = factory(argv)
        executor.add_node(node)
        executor.spin()
    except StartupError as exc:
        logger.fatal(f"cannot start: {exc}")
        code = EXIT_STARTUP_FAILED
    except ParameterException as exc:
        files = params_files_from_argv(argv)
        where = f" (parameter files: {', '.join(files)})" if files else ""
        logger.fatal(f"cannot start: bad parameter: {exc}{where}")
        code = EXIT_STARTUP_FAILED
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        stop = getattr(node, "stop", None)
        if callable(stop):
            stop()
        executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_TIMEOUT_S)
        if code == 0:
            console(node_name if node is None else node.get_name(), "stopped")
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
