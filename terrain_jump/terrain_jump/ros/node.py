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
* :func:`run_node`: the console entry point's body (init, an executor of
  :mod:`terrain_jump.ros.executors` or rclpy's single-threaded one, exit codes,
  SIGINT / SIGTERM handled by the node itself, clean shutdown).

The tables themselves are ROS-free data (:mod:`terrain_jump.parameter_spec`), so
``terrain-jump launch`` checks parameter overrides against them without rclpy.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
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
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from terrain_jump.errors import TerrainJumpError
from terrain_jump.parameter_spec import (
    ParameterDefault,
    ParameterSpecError,
    check_parameter_table,
)
from terrain_jump.parameter_spec import ParameterSpec as CoreParameterSpec
from terrain_jump.ros.executors import SuiteMultiThreadedExecutor

__all__ = [
    "ParameterDefault", "ParameterSpec", "ParameterSpecError", "StartupError", "SuiteNode",
    "SINGLE_THREADED", "check_parameter_table", "console", "declare_all", "run_node",
]

#: Exit code of a node that could not start (bad parameter, missing file...).
EXIT_STARTUP_FAILED = 1
#: Threads of the node's executor: a long service callback (a solve) in a
#: reentrant group must not block the parameter services.
DEFAULT_EXECUTOR_THREADS = 4
#: ``num_threads`` of a node whose callbacks are short and share one mutually exclusive
#: group: a SingleThreadedExecutor, which is all such a node can use (one callback at
#: a time) and costs least: no hand-over to a worker thread per callback.
SINGLE_THREADED = 1
#: How long run_node waits for the executor's callbacks to finish on shutdown [s].
EXECUTOR_SHUTDOWN_TIMEOUT_S = 5.0
#: How often the spin loop looks at the stop flag its signal handler sets [s].
SPIN_POLL_S = 0.1

class StartupError(TerrainJumpError, RuntimeError):
    """The node cannot start; the message says why and what to do."""


class ParameterSpec(CoreParameterSpec):
    """A :class:`terrain_jump.parameter_spec.ParameterSpec` that knows its ROS
    descriptor (the tables themselves are ROS-free, so the launcher reads them too)."""

    @property
    def type(self) -> int:
        """The ``rcl_interfaces/ParameterType`` constant of this parameter."""
        return ros_type(self)

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor rclpy declares the parameter with."""
        return descriptor_of(self)


def ros_type(spec: CoreParameterSpec) -> int:
    """The ``rcl_interfaces/ParameterType`` constant of a parameter."""
    return int({
        "bool": ParameterType.PARAMETER_BOOL,
        "integer": ParameterType.PARAMETER_INTEGER,
        "double": ParameterType.PARAMETER_DOUBLE,
        "string": ParameterType.PARAMETER_STRING,
    }[spec.type_name])


def descriptor_of(spec: CoreParameterSpec) -> ParameterDescriptor:
    """The ParameterDescriptor rclpy declares a parameter with."""
    d = ParameterDescriptor(
        name=spec.name, description=spec.description, type=ros_type(spec),
        read_only=spec.read_only,
    )
    if spec.float_range is not None:
        low, high = spec.float_range
        d.floating_point_range = [
            FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
        ]
    if spec.int_range is not None:
        low_i, high_i = spec.int_range
        d.integer_range = [IntegerRange(from_value=int(low_i), to_value=int(high_i), step=1)]
    return d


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


def declare_all(node: Node, specs: Sequence[CoreParameterSpec], argv: Sequence[str]) -> None:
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
        node.declare_parameter(spec.name, spec.default, descriptor_of(spec))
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

    PARAMETERS: tuple[CoreParameterSpec, ...] = ()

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
    """Run one node until SIGINT / SIGTERM / shutdown; the body of a node's ``main()``.

    ``factory(argv)`` builds the node (``argv``: ``args``, else ``sys.argv``).
    ``num_threads``: the threads of a
    :class:`~terrain_jump.ros.executors.SuiteMultiThreadedExecutor` (rclpy's
    MultiThreadedExecutor, mended); :data:`SINGLE_THREADED` (1) spins a
    SingleThreadedExecutor instead.
    Returns the exit code: 0 after a clean stop (SIGINT, SIGTERM, an external
    shutdown), 1 when the node cannot start (StartupError, or a parameter
    rclpy refuses), logged as FATAL ``cannot start: ...``.

    Signals (when called in the main thread): SIGINT and SIGTERM only ask the
    spin loop to stop; rclpy's own handlers are not installed, because they shut
    the context down at once, so the answer of a request being served could not
    be sent any more ("cannot use Destroyable"), and a second SIGINT (``ros2
    launch`` sends one to the process group and one to the node) raised
    KeyboardInterrupt in the clean-up. On the way out the node's ``stop()`` runs
    with the context still up (it ends background work and in-flight requests),
    then the executor is shut down, a ``stopped`` line is printed after a clean
    run, the node is destroyed, the context shut down and the previous signal
    handlers put back.
    """
    if num_threads < 1:
        raise ValueError(f"run_node: num_threads must be >= 1, got {num_threads}")
    argv = list(sys.argv if args is None else args)
    stop_requested = threading.Event()
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda _signum, _frame: stop_requested.set())
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    else:  # signals belong to the main thread: leave them to rclpy
        rclpy.init(args=args)
    logger = rclpy.logging.get_logger(node_name)
    node: Node | None = None
    executor: Executor = (SingleThreadedExecutor() if num_threads == SINGLE_THREADED
                          else SuiteMultiThreadedExecutor(num_threads=num_threads))
    code = 0
    try:
        node = factory(argv)
        executor.add_node(node)
        # spin_once with a time-out: the Python signal handler runs between two calls.
        while not stop_requested.is_set() and node.context.ok():
            executor.spin_once(timeout_sec=SPIN_POLL_S)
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
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code
