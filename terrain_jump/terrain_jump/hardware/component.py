"""The wrapper that owns a hardware plugin: lifecycle, locking, timing and the watchdog.

A plugin (:class:`~terrain_jump.hardware.interface.HardwarePlugin`) only does
each step; :class:`HardwareComponent` decides whether a step may happen now.
It looks the plugin up by name at ``configure`` (so an unknown name is a
FAILURE listing the installed plugins, not a crash at start-up), checks the
plugin's parameters against its declared table, keeps the lifecycle state of
the interface's docstring, serialises plugin calls with a lock, times every
call, and runs a watchdog thread: a call that has not returned within
``watchdog_timeout_s`` marks the component stalled and the watchdog calls
``plugin.emergency_stop`` itself (from its own thread, as the contract allows).
Lifecycle transitions are not watched (as in ros2_control, they have no
deadline): opening a link or waiting for DDS discovery takes seconds, and nothing
moves during a transition.

Exceptions of a plugin never escape: a transition that raises is an ERROR
(through ``on_error``), a call that raises is ``ReturnType.ERROR`` with the
exception's text.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from terrain_jump.hardware.interface import (
    BufferStatus,
    CallbackReturn,
    CameraSource,
    HardwareError,
    HardwarePlugin,
    LifecycleState,
    LinkCheck,
    PluginConfig,
    ReadResult,
    Result,
    ReturnType,
    Segment,
    SegmentSchedule,
    SegmentTiming,
    WriteResult,
    declared_parameters,
)
from terrain_jump.hardware.registry import PluginLoadError, UnknownPluginError, load_plugin_class
from terrain_jump.parameter_spec import ParameterDefault
from terrain_jump.params import ModelParams

#: Plugin calls the watchdog leaves alone: the lifecycle transitions (no motion), i.e.
#: the plugin API's ``on_*`` methods, read off the API so that a new one cannot be missed.
_UNWATCHED_CALLS = frozenset(name for name in vars(HardwarePlugin) if name.startswith("on_"))
T = TypeVar("T")
R = TypeVar("R", bound=Result)

DEFAULT_WATCHDOG_TIMEOUT_S = 0.5
# Durations kept per call name for the percentiles (a jump makes a few thousand calls).
_TIMING_WINDOW = 20_000


class PluginCallError(HardwareError):
    """A query of the plugin (segment timing, buffer status) failed or came in the wrong state."""


@dataclass(frozen=True)
class TransitionResult:
    """What a lifecycle transition did and the state the component is in afterwards."""

    status: CallbackReturn
    state: LifecycleState
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status is CallbackReturn.SUCCESS


@dataclass(frozen=True)
class TimingStats:
    """How long one kind of plugin call took (over the last calls, at most 20000)."""

    count: int  # calls in all
    p50_s: float  # [s]
    p99_s: float  # [s]
    max_s: float  # [s] over all calls


class _Timings:
    """Per-call-name durations: a bounded window for percentiles, count and max over all."""

    def __init__(self) -> None:
        self._window: dict[str, collections.deque[float]] = {}
        self._count: dict[str, int] = {}
        self._max: dict[str, float] = {}
        self._lock = threading.Lock()

    def add(self, name: str, duration_s: float) -> None:
        with self._lock:
            self._window.setdefault(name, collections.deque(maxlen=_TIMING_WINDOW)).append(
                duration_s)
            self._count[name] = self._count.get(name, 0) + 1
            self._max[name] = max(self._max.get(name, 0.0), duration_s)

    def snapshot(self) -> dict[str, TimingStats]:
        with self._lock:
            out = {}
            for name, window in sorted(self._window.items()):
                values = np.fromiter(window, dtype=float)
                out[name] = TimingStats(self._count[name], float(np.percentile(values, 50)),
                                        float(np.percentile(values, 99)), self._max[name])
            return out


class HardwareComponent:
    """One hardware plugin behind its lifecycle (see the module docstring).

    ``plugin_class`` skips the entry-point lookup (a test's own plugin class);
    ``plugin_name`` still names it in messages.
    """

    def __init__(self, plugin_name: str, *, watchdog_timeout_s: float = DEFAULT_WATCHDOG_TIMEOUT_S,
                 plugin_class: type[HardwarePlugin] | None = None) -> None:
        if not (math.isfinite(watchdog_timeout_s) and watchdog_timeout_s > 0.0):
            raise ValueError(f"watchdog_timeout_s must be > 0, got {watchdog_timeout_s!r}")
        self.plugin_name = plugin_name
        self.watchdog_timeout_s = float(watchdog_timeout_s)
        self._plugin_class = plugin_class
        self._plugin: HardwarePlugin | None = None
        self._state = LifecycleState.UNCONFIGURED
        self._lock = threading.RLock()
        self._timings = _Timings()
        # Motion bookkeeping: prepared (prepare_motion succeeded), estopped (an emergency
        # stop since: no more motion until deactivate).
        self._prepared = False
        self._estop_reason = ""
        self._stalled = False
        self._stall_message = ""
        # The call in progress, for the watchdog: (name, start monotonic [s], sequence).
        self._current: tuple[str, float, int] | None = None
        self._sequence = 0
        self._watchdog_fired = -1
        self._watchdog_stop = threading.Event()
        self._watchdog: threading.Thread | None = None
        self.config: PluginConfig | None = None

    # --- properties ------------------------------------------------------------------

    @property
    def state(self) -> LifecycleState:
        """The lifecycle state now."""
        return self._state

    @property
    def plugin(self) -> HardwarePlugin | None:
        """The plugin instance (None before configure)."""
        return self._plugin

    @property
    def stalled(self) -> bool:
        """True once the watchdog found a plugin call that did not return in time
        (cleared by a successful deactivate)."""
        return self._stalled

    @property
    def stall_message(self) -> str:
        """What the watchdog found ("" while not stalled)."""
        return self._stall_message

    @property
    def estop_reason(self) -> str:
        """Why the last emergency stop came ("" when none since the last deactivate)."""
        return self._estop_reason

    def stats(self) -> dict[str, TimingStats]:
        """Timing statistics per plugin call name (``write``, ``read``, ...)."""
        return self._timings.snapshot()

    def camera(self) -> CameraSource | None:
        """The plugin when it also acts as the rig's camera, else None."""
        return self._plugin if isinstance(self._plugin, CameraSource) else None

    # --- the guarded call ------------------------------------------------------------

    def _timed(self, name: str, call: Callable[[], T]) -> T:
        """Run one plugin call under the lock, timed and watched (exceptions pass through)."""
        if not self._lock.acquire(timeout=self.watchdog_timeout_s):
            busy = self._current[0] if self._current else "another call"
            raise _Busy(f"the {self.plugin_name} plugin is still in {busy} (no return within "
                        f"the watchdog's {self.watchdog_timeout_s:g} s)")
        try:
            self._sequence += 1
            start = time.monotonic()
            self._current = (name, start, self._sequence)
            try:
                return call()
            finally:
                self._current = None
                self._timings.add(name, time.monotonic() - start)
        finally:
            self._lock.release()

    def _watch(self) -> None:
        """The watchdog thread: emergency stop on a call that has not returned in time."""
        period = max(self.watchdog_timeout_s / 10.0, 0.001)
        while not self._watchdog_stop.wait(period):
            current = self._current
            if current is None:
                continue
            name, start, sequence = current
            if name in _UNWATCHED_CALLS:
                continue
            stuck_s = time.monotonic() - start
            if stuck_s > self.watchdog_timeout_s and sequence != self._watchdog_fired:
                self._watchdog_fired = sequence
                self._stalled = True
                self._stall_message = (
                    f"watchdog: the {self.plugin_name} plugin's {name} has not returned after "
                    f"{stuck_s:.3f} s (timeout {self.watchdog_timeout_s:g} s): emergency stop")
                self.emergency_stop(self._stall_message)

    def _start_watchdog(self) -> None:
        if self._watchdog is None or not self._watchdog.is_alive():
            self._watchdog_stop.clear()
            self._watchdog = threading.Thread(target=self._watch, daemon=True,
                                              name=f"watchdog-{self.plugin_name}")
            self._watchdog.start()

    def _stop_watchdog(self) -> None:
        self._watchdog_stop.set()
        if self._watchdog is not None and self._watchdog is not threading.current_thread():
            self._watchdog.join(timeout=1.0)
        self._watchdog = None

    # --- lifecycle -------------------------------------------------------------------

    def _wrong_state(self, transition: str, allowed: Sequence[LifecycleState]) -> TransitionResult:
        return TransitionResult(
            CallbackReturn.FAILURE, self._state,
            f"{transition} needs the {self.plugin_name} component "
            f"{' or '.join(s.value for s in allowed)}, it is {self._state.value}")

    def _transition(self, name: str, call: Callable[[], CallbackReturn],
                    success: LifecycleState) -> TransitionResult:
        """Run a transition: SUCCESS -> ``success``; FAILURE -> stay; ERROR -> on_error."""
        assert self._plugin is not None
        try:
            status = self._timed(name, call)
            message = ""
        except _Busy as exc:
            return TransitionResult(CallbackReturn.FAILURE, self._state, str(exc))
        except Exception as exc:  # a plugin's exception is an ERROR, never a crash
            status, message = CallbackReturn.ERROR, f"{name} raised {type(exc).__name__}: {exc}"
        if not isinstance(status, CallbackReturn):
            status, message = CallbackReturn.ERROR, (
                f"{name} returned {status!r}, not a CallbackReturn")
        if status is CallbackReturn.SUCCESS:
            self._state = success
            return TransitionResult(status, success, "")
        if status is CallbackReturn.FAILURE:
            return TransitionResult(status, self._state,
                                    message or f"the {self.plugin_name} plugin's {name} failed")
        return self._on_error(message or f"the {self.plugin_name} plugin's {name} returned ERROR")

    def _on_error(self, message: str) -> TransitionResult:
        """After an ERROR: on_error decides between UNCONFIGURED and FINALIZED."""
        assert self._plugin is not None
        plugin = self._plugin
        self._prepared = False
        try:
            recovered = self._timed("on_error", plugin.on_error) is CallbackReturn.SUCCESS
        except Exception as exc:
            recovered = False
            message += f"; on_error raised {type(exc).__name__}: {exc}"
        self._state = LifecycleState.UNCONFIGURED if recovered else LifecycleState.FINALIZED
        if not recovered:
            self._stop_watchdog()
        return TransitionResult(CallbackReturn.ERROR, self._state, message)

    def configure(self, model: ModelParams, terrain: str,
                  parameters: Mapping[str, object] | None = None) -> TransitionResult:
        """UNCONFIGURED -> INACTIVE: find the plugin, check its parameters, ``on_configure``.

        ``parameters`` are the plugin's own (names without the ``<plugin>.`` prefix);
        unknown names and values its table refuses are a FAILURE naming them, and the
        declared defaults fill the rest.
        """
        if self._state is not LifecycleState.UNCONFIGURED:
            return self._wrong_state("configure", [LifecycleState.UNCONFIGURED])
        try:
            plugin_class = self._plugin_class or load_plugin_class(self.plugin_name)
        except (UnknownPluginError, PluginLoadError) as exc:
            return TransitionResult(CallbackReturn.FAILURE, self._state, str(exc))
        checked, problem = _check_parameters(self.plugin_name, plugin_class,
                                             dict(parameters or {}))
        if problem:
            return TransitionResult(CallbackReturn.FAILURE, self._state, problem)
        try:
            plugin = plugin_class()
        except Exception as exc:
            return TransitionResult(CallbackReturn.FAILURE, self._state,
                                    f"the {self.plugin_name} plugin cannot be created: "
                                    f"{type(exc).__name__}: {exc}")
        self._plugin = plugin
        self.config = PluginConfig(model=model, terrain=terrain, parameters=checked)
        self._start_watchdog()
        config = self.config
        return self._transition("on_configure", lambda: plugin.on_configure(config),
                                LifecycleState.INACTIVE)

    def activate(self) -> TransitionResult:
        """INACTIVE -> ACTIVE (``on_activate``: the drive is enabled, holding)."""
        if self._state is not LifecycleState.INACTIVE or self._plugin is None:
            return self._wrong_state("activate", [LifecycleState.INACTIVE])
        self._prepared = False
        return self._transition("on_activate", self._plugin.on_activate, LifecycleState.ACTIVE)

    def deactivate(self) -> TransitionResult:
        """ACTIVE -> INACTIVE (``on_deactivate``: motion stopped, drive disabled).

        Clears an emergency stop and the stalled mark: the next activate starts clean.
        """
        if self._state is not LifecycleState.ACTIVE or self._plugin is None:
            return self._wrong_state("deactivate", [LifecycleState.ACTIVE])
        result = self._transition("on_deactivate", self._plugin.on_deactivate,
                                  LifecycleState.INACTIVE)
        if result.ok:
            self._prepared = False
            self._estop_reason = ""
            self._stalled = False
            self._stall_message = ""
        return result

    def cleanup(self) -> TransitionResult:
        """INACTIVE -> UNCONFIGURED (``on_cleanup``: the link is closed)."""
        if self._state is not LifecycleState.INACTIVE or self._plugin is None:
            return self._wrong_state("cleanup", [LifecycleState.INACTIVE])
        return self._transition("on_cleanup", self._plugin.on_cleanup,
                                LifecycleState.UNCONFIGURED)

    def shutdown(self) -> TransitionResult:
        """Any state -> FINALIZED (``on_shutdown``: stop, disable, close)."""
        if self._state is LifecycleState.FINALIZED:
            return self._wrong_state("shutdown", [LifecycleState.UNCONFIGURED,
                                                  LifecycleState.INACTIVE,
                                                  LifecycleState.ACTIVE])
        message = ""
        status = CallbackReturn.SUCCESS
        if self._plugin is not None:
            try:
                status = self._timed("on_shutdown", self._plugin.on_shutdown)
            except Exception as exc:
                status, message = CallbackReturn.ERROR, (
                    f"on_shutdown raised {type(exc).__name__}: {exc}")
        self._state = LifecycleState.FINALIZED
        self._prepared = False
        self._stop_watchdog()
        return TransitionResult(status if isinstance(status, CallbackReturn)
                                else CallbackReturn.ERROR, self._state, message)

    # --- state and queries -----------------------------------------------------------

    def _needs(self, what: str, *states: LifecycleState) -> str:
        """Why ``what`` cannot run in this state ("" when it can)."""
        if self._plugin is None or self._state not in states:
            return (f"{what} needs the {self.plugin_name} component "
                    f"{' or '.join(s.value for s in states)}, it is {self._state.value}")
        return ""

    def read(self) -> ReadResult:
        """The drive's state (INACTIVE or ACTIVE)."""
        refusal = self._needs("read", LifecycleState.INACTIVE, LifecycleState.ACTIVE)
        if refusal:
            return ReadResult(ReturnType.ERROR, refusal)
        assert self._plugin is not None
        plugin = self._plugin
        return self._result("read", plugin.read, ReadResult)

    def segment_timing(self) -> SegmentTiming:
        """The segment durations the drive takes; PluginCallError when it cannot say."""
        plugin = self._plugin
        return self._query("segment_timing", lambda: _need(plugin).segment_timing(),
                           LifecycleState.INACTIVE, LifecycleState.ACTIVE)

    def buffer_status(self) -> BufferStatus:
        """The drive's buffer now (ACTIVE); PluginCallError when it cannot say."""
        plugin = self._plugin
        return self._query("buffer_status", lambda: _need(plugin).buffer_status(),
                           LifecycleState.ACTIVE)

    def _query(self, name: str, call: Callable[[], T], *states: LifecycleState) -> T:
        refusal = self._needs(name, *states)
        if refusal:
            raise PluginCallError(refusal)
        try:
            return self._timed(name, call)
        except _Busy as exc:
            raise PluginCallError(str(exc)) from None
        except Exception as exc:
            raise PluginCallError(f"the {self.plugin_name} plugin's {name} raised "
                                  f"{type(exc).__name__}: {exc}") from exc

    def check_link(self, schedule: SegmentSchedule) -> LinkCheck:
        """Whether the link keeps the buffer ahead of ``schedule`` (a failing check, not an
        exception, when the plugin cannot say)."""
        refusal = self._needs("check_link", LifecycleState.INACTIVE, LifecycleState.ACTIVE)
        if refusal:
            return LinkCheck(ok=False, message=refusal)
        assert self._plugin is not None
        plugin = self._plugin
        try:
            check = self._timed("check_link", lambda: plugin.check_link(schedule))
        except Exception as exc:
            return LinkCheck(ok=False, message=f"the {self.plugin_name} plugin's check_link "
                             f"raised {type(exc).__name__}: {exc}")
        if not isinstance(check, LinkCheck):
            return LinkCheck(ok=False, message=f"the {self.plugin_name} plugin's check_link "
                             f"returned {check!r}, not a LinkCheck")
        return check

    # --- motion ----------------------------------------------------------------------

    def _result(self, name: str, call: Callable[[], object], kind: type[R]) -> R:
        """Run a call that returns a Result of ``kind``; exceptions become ERROR."""
        try:
            result = self._timed(name, call)
        except _Busy as exc:
            return kind(ReturnType.ERROR, str(exc))
        except Exception as exc:
            return kind(ReturnType.ERROR, f"the {self.plugin_name} plugin's {name} raised "
                        f"{type(exc).__name__}: {exc}")
        if not isinstance(result, kind):
            return kind(ReturnType.ERROR, f"the {self.plugin_name} plugin's {name} returned "
                        f"{result!r:.100}, not a {kind.__name__}")
        return result

    def _motion_refusal(self, what: str, *, prepared: bool) -> str:
        refusal = self._needs(what, LifecycleState.ACTIVE)
        if refusal:
            return refusal
        if self._estop_reason:
            return (f"{what} refused: emergency stop ({self._estop_reason}); deactivate and "
                    f"activate the {self.plugin_name} component first")
        if prepared and not self._prepared:
            return f"{what} refused: call prepare_motion first"
        return ""

    def prepare_motion(self, schedule: SegmentSchedule) -> Result:
        """Before a jump: the plugin clears its buffer and latches the start (ACTIVE)."""
        refusal = self._motion_refusal("prepare_motion", prepared=False)
        if refusal:
            return Result.error(refusal)
        assert self._plugin is not None
        plugin = self._plugin
        result = self._result("prepare_motion", lambda: plugin.prepare_motion(schedule),
                                      Result)
        self._prepared = result.ok
        return result

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        """Queue segments (after prepare_motion); says how many the plugin took."""
        refusal = self._motion_refusal("write", prepared=True)
        if refusal:
            return WriteResult(ReturnType.ERROR, refusal)
        assert self._plugin is not None
        plugin = self._plugin
        result = self._result("write", lambda: plugin.write(segments), WriteResult)
        if result.ok and not 0 <= result.accepted <= len(segments):
            return WriteResult(ReturnType.ERROR,
                               f"the {self.plugin_name} plugin's write says it took "
                               f"{result.accepted} of {len(segments)} segments")
        return result

    def start_motion(self) -> Result:
        """The drive starts executing its buffer."""
        refusal = self._motion_refusal("start_motion", prepared=True)
        if refusal:
            return Result.error(refusal)
        assert self._plugin is not None
        return self._result("start_motion", self._plugin.start_motion, Result)

    def end_motion(self) -> Result:
        """No more segments: the drive ends on the last one."""
        refusal = self._motion_refusal("end_motion", prepared=True)
        if refusal:
            return Result.error(refusal)
        assert self._plugin is not None
        result = self._result("end_motion", self._plugin.end_motion, Result)
        self._prepared = False
        return result

    def emergency_stop(self, reason: str) -> Result:
        """Stop now, from any thread; takes no lock (a stalled call may hold it).

        Further motion is refused until :meth:`deactivate`.
        """
        self._estop_reason = reason or "emergency stop"
        self._prepared = False
        plugin = self._plugin
        if plugin is None:
            return Result.error(f"emergency stop: the {self.plugin_name} component has no "
                                f"plugin yet (unconfigured)")
        start = time.monotonic()
        try:
            result = plugin.emergency_stop(self._estop_reason)
        except Exception as exc:  # the contract says it must not raise; still never crash
            result = Result.error(f"the {self.plugin_name} plugin's emergency_stop raised "
                                  f"{type(exc).__name__}: {exc}")
        self._timings.add("emergency_stop", time.monotonic() - start)
        if not isinstance(result, Result):
            return Result.error(f"the {self.plugin_name} plugin's emergency_stop returned "
                                f"{result!r:.100}, not a Result")
        return result


def _need(plugin: HardwarePlugin | None) -> HardwarePlugin:
    """The plugin (the state checks ran before: it exists)."""
    assert plugin is not None
    return plugin


class _Busy(Exception):
    """The lock could not be taken within the watchdog timeout (a call is stuck)."""


def _check_parameters(plugin_name: str, plugin_class: type[HardwarePlugin],
                      parameters: dict[str, object]) -> tuple[dict[str, ParameterDefault], str]:
    """The parameters completed with defaults, and why they are refused ("" if not)."""
    table = declared_parameters(plugin_class)
    unknown = sorted(set(parameters) - set(table))
    if unknown:
        declared = ", ".join(sorted(table)) or "none"
        return {}, (f"unknown parameter(s) of the {plugin_name} plugin: {', '.join(unknown)}; "
                    f"it declares: {declared}")
    checked: dict[str, ParameterDefault] = {}
    for name, spec in table.items():
        if name not in parameters:
            checked[name] = spec.default
            continue
        problem = spec.check_value(parameters[name])
        if problem:
            return {}, f"{plugin_name} plugin: {problem}"
        checked[name] = parameters[name]  # type: ignore[assignment]
    return checked, ""
