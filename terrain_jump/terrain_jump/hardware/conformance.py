"""The conformance suite of the plugin API: what every hardware plugin must pass.

A lab's driver package checks its plugin by subclassing :class:`PluginConformance`
in one of its own test files (pytest collects the ``test_*`` methods)::

    from terrain_jump.hardware.conformance import PluginConformance

    class TestMyDrive(PluginConformance):
        plugin_name = "my_drive"            # its entry-point name
        parameters = {"port": "/dev/ttyUSB0"}

Every check goes through :class:`~terrain_jump.hardware.component.HardwareComponent`,
as the executor does: the plugin is looked up by name through its entry point
(set ``plugin_class`` to test a class that is not installed), configured with
``parameters`` on the ``terrain`` parameter set, and driven through the lifecycle
of :mod:`terrain_jump.hardware.interface`. The checks:

* lifecycle: configure, activate, deactivate, cleanup, configure again, shutdown
  reach their states, and every status is the enum the interface names, never
  a boolean; a call in the wrong state is refused with a status and a message;
* parameters: an unknown name, and a value of the wrong type, fail configure;
* read works INACTIVE and ACTIVE and gives finite values;
* write takes at most the free slots the buffer reported;
* a short jump (a raised-cosine stroke of ``jump_amplitude_m`` over
  ``jump_duration_s``, at the plugin's default segment duration) ends with
  ``motion_done`` and the measured position within ``position_tolerance_m`` of
  the last point;
* an emergency stop from another thread while a motion streams stops it: not in
  motion, the commanded position held, no more points executed, writes
  refused; deactivate then works, and the next motion can be prepared;
* cleanup and shutdown end in UNCONFIGURED and FINALIZED.

Plain ``assert`` statements with messages: the module imports nothing from
pytest, so a lab may run it under any runner that calls ``setup_method`` /
``teardown_method``. Nothing here asserts how long a call takes; waits have
generous deadlines (``motion_timeout_s``) only so a broken plugin fails
instead of hanging.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import ClassVar

from terrain_jump.hardware.component import HardwareComponent, TransitionResult
from terrain_jump.hardware.interface import (
    ActuatorState,
    BufferStatus,
    CallbackReturn,
    CameraSamples,
    HardwarePlugin,
    LifecycleState,
    LinkCheck,
    ReadResult,
    Result,
    ReturnType,
    Segment,
    SegmentSchedule,
    SegmentTiming,
    WriteResult,
)
from terrain_jump.params import ModelParams, load_model_params

__all__ = ["PluginConformance", "smooth_stroke"]


def smooth_stroke(duration_s: float, amplitude_m: float, segment_s: float) -> list[Segment]:
    """PVT points of a raised cosine z_d = a/2 (1 - cos(2 pi t / T)): out to a and back
    to 0 over T, zero velocity at both ends (point 0 at t = 0)."""
    n = max(2, int(round(duration_s / segment_s)))
    w = 2.0 * math.pi / (n * segment_s)
    points = []
    for k in range(n + 1):
        t = k * segment_s
        points.append(Segment(k, t, 0.0 if k == 0 else segment_s,
                              0.5 * amplitude_m * (1.0 - math.cos(w * t)),
                              0.5 * amplitude_m * w * math.sin(w * t)))
    return points


def _schedule(points: list[Segment]) -> SegmentSchedule:
    return SegmentSchedule(points[1].duration_s, len(points), points[-1].time_s)


class PluginConformance:
    """Base test class: set ``plugin_name`` (and ``parameters``) in a subclass named ``Test*``."""

    #: The plugin's entry-point name in the ``terrain_jump.hardware`` group.
    plugin_name: ClassVar[str] = ""
    #: The plugin's own parameters (names without the ``<plugin>.`` prefix).
    parameters: ClassVar[Mapping[str, object]] = {}
    #: A plugin class to use instead of the entry point's (not installed yet).
    plugin_class: ClassVar[type[HardwarePlugin] | None] = None
    #: The terrain of the rig's parameter set (``params/terrains/<name>.yaml``).
    terrain: ClassVar[str] = "rigid"
    #: The short jump: a smooth stroke this long and this high.
    jump_duration_s: ClassVar[float] = 0.3
    jump_amplitude_m: ClassVar[float] = 0.005
    #: How close the measured position must end to the last point.
    position_tolerance_m: ClassVar[float] = 1e-3
    #: The motion an emergency stop interrupts (long enough to still be running).
    stop_motion_s: ClassVar[float] = 3.0
    #: Deadline of any wait (a hang guard, not a timing requirement).
    motion_timeout_s: ClassVar[float] = 60.0
    #: The component's watchdog (generous: a loaded test machine is slow).
    watchdog_timeout_s: ClassVar[float] = 2.0

    _components: list[HardwareComponent]

    # --- set-up ------------------------------------------------------------------------

    def setup_method(self, method: object = None) -> None:
        assert self.plugin_name, f"{type(self).__name__}: set plugin_name to the plugin's name"
        self._components = []

    def teardown_method(self, method: object = None) -> None:
        for component in self._components:
            if component.state is LifecycleState.ACTIVE:
                component.emergency_stop("conformance test teardown")
            if component.state is not LifecycleState.FINALIZED:
                component.shutdown()

    def model_params(self) -> ModelParams:
        """The rig's parameter set the plugin is configured with."""
        return load_model_params(self.terrain)

    def new_component(self) -> HardwareComponent:
        """An unconfigured component of the plugin (shut down after the test)."""
        component = HardwareComponent(self.plugin_name, watchdog_timeout_s=self.watchdog_timeout_s,
                                      plugin_class=self.plugin_class)
        self._components.append(component)
        return component

    def configured_component(self) -> HardwareComponent:
        """A component configured with ``parameters`` (INACTIVE)."""
        component = self.new_component()
        result = component.configure(self.model_params(), self.terrain, dict(self.parameters))
        self.check_transition(result, CallbackReturn.SUCCESS, LifecycleState.INACTIVE,
                              "configure")
        return component

    def active_component(self) -> HardwareComponent:
        """A component configured and activated (ACTIVE)."""
        component = self.configured_component()
        self.check_transition(component.activate(), CallbackReturn.SUCCESS,
                              LifecycleState.ACTIVE, "activate")
        return component

    # --- checks used by the tests ---------------------------------------------------------

    @staticmethod
    def check_transition(result: TransitionResult, status: CallbackReturn,
                         state: LifecycleState, what: str) -> None:
        """A transition's result is the enum, with the status and state expected."""
        assert isinstance(result, TransitionResult), f"{what}: returned {result!r}"
        assert type(result.status) is CallbackReturn, (
            f"{what}: status {result.status!r} is not a CallbackReturn")
        assert result.status is status, (
            f"{what}: expected {status.value}, got {result.status.value}: {result.message}")
        assert result.state is state, f"{what}: expected state {state.value}, got {result.state}"
        if status is not CallbackReturn.SUCCESS:
            assert result.message, f"{what}: a refused transition must say why"

    @staticmethod
    def check_ok(result: Result, what: str) -> None:
        """An OK result, its status the ReturnType enum."""
        assert isinstance(result, Result), f"{what}: returned {result!r}, not a Result"
        assert type(result.status) is ReturnType, (
            f"{what}: status {result.status!r} is not a ReturnType (statuses are enums, "
            f"not booleans)")
        assert result.status is ReturnType.OK, f"{what}: {result.status.value}: {result.message}"

    @staticmethod
    def check_refused(result: Result, what: str) -> None:
        """A refusal: ReturnType.ERROR with a message."""
        assert isinstance(result, Result), f"{what}: returned {result!r}, not a Result"
        assert type(result.status) is ReturnType, f"{what}: status {result.status!r} not an enum"
        assert result.status is ReturnType.ERROR, f"{what}: should be refused, got OK"
        assert result.message, f"{what}: a refusal must say why"

    def check_state(self, result: ReadResult, what: str) -> ActuatorState:
        """A read that worked, with finite values."""
        self.check_ok(result, what)
        assert isinstance(result, ReadResult), f"{what}: not a ReadResult: {result!r}"
        state = result.state
        assert isinstance(state, ActuatorState), f"{what}: no ActuatorState: {state!r}"
        for name in ("time_s", "position_m", "velocity_m_per_s", "commanded_position_m",
                     "current_a"):
            value = getattr(state, name)
            assert isinstance(value, float | int) and math.isfinite(value), (
                f"{what}: {name} = {value!r} is not a finite number")
        assert isinstance(state.in_motion, bool), f"{what}: in_motion must be a bool"
        assert isinstance(state.fault, str), f"{what}: fault must be a str"
        return state

    def wait_for(self, condition: Callable[[], bool], what: str) -> None:
        """Poll until condition() (a hang guard of motion_timeout_s)."""
        deadline = time.monotonic() + self.motion_timeout_s
        while not condition():
            assert time.monotonic() < deadline, (
                f"{what}: not within {self.motion_timeout_s:g} s")
            time.sleep(0.005)

    def points(self, component: HardwareComponent, duration_s: float) -> list[Segment]:
        """The smooth stroke at the plugin's default segment duration."""
        timing = component.segment_timing()
        return smooth_stroke(duration_s, self.jump_amplitude_m, timing.default_s)

    def stream(self, component: HardwareComponent, points: list[Segment],
               stop: threading.Event | None = None) -> int:
        """Prepare, fill, start and top up the buffer from its free slots; end the motion.

        Returns how many points the plugin took. With ``stop``: sends the first half
        only, then waits for ``stop`` (no end_motion), so that a plugin that runs
        as fast as points come is still in motion when it is stopped. Stops early
        when a write is refused.
        """
        self.check_ok(component.prepare_motion(_schedule(points)), "prepare_motion")
        status = component.buffer_status()
        free, depth = status.free_slots, status.depth
        first = component.write(points)
        self.check_ok(first, "write (first)")
        assert 0 < first.accepted <= free, (
            f"the first write took {first.accepted} points with {free} free slots")
        sent = first.accepted
        self.check_ok(component.start_motion(), "start_motion")
        deadline = time.monotonic() + self.motion_timeout_s
        while sent < len(points):
            if stop is not None and (stop.is_set() or sent >= len(points) // 2):
                stop.wait(self.motion_timeout_s)
                return sent
            result = component.write(points[sent:])
            if result.status is not ReturnType.OK:
                return sent
            # Slots free up while the drive runs, so the bound here is the depth (the
            # exact free-slot bound is checked before start_motion).
            assert result.accepted <= depth, (
                f"write took {result.accepted} points into a {depth}-slot buffer")
            sent += result.accepted
            if result.accepted == 0:
                time.sleep(0.001)
            assert time.monotonic() < deadline, "streaming did not finish"
        self.check_ok(component.end_motion(), "end_motion")
        return sent

    # --- the tests -------------------------------------------------------------------------

    def test_lifecycle_reaches_each_state(self) -> None:
        component = self.new_component()
        assert component.state is LifecycleState.UNCONFIGURED
        model, terrain, parameters = self.model_params(), self.terrain, dict(self.parameters)
        steps: list[tuple[str, Callable[[], TransitionResult], LifecycleState]] = [
            ("configure", lambda: component.configure(model, terrain, parameters),
             LifecycleState.INACTIVE),
            ("activate", component.activate, LifecycleState.ACTIVE),
            ("deactivate", component.deactivate, LifecycleState.INACTIVE),
            ("activate again", component.activate, LifecycleState.ACTIVE),
            ("deactivate again", component.deactivate, LifecycleState.INACTIVE),
            ("cleanup", component.cleanup, LifecycleState.UNCONFIGURED),
            ("configure again", lambda: component.configure(model, terrain, parameters),
             LifecycleState.INACTIVE),
            ("shutdown", component.shutdown, LifecycleState.FINALIZED),
        ]
        for what, step, state in steps:
            self.check_transition(step(), CallbackReturn.SUCCESS, state, what)
            assert component.state is state, f"after {what}: {component.state}"

    def test_wrong_state_calls_are_refused_with_a_status(self) -> None:
        component = self.new_component()
        stroke = smooth_stroke(0.05, self.jump_amplitude_m, 0.002)
        schedule = _schedule(stroke)
        unconfigured = LifecycleState.UNCONFIGURED
        self.check_transition(component.activate(), CallbackReturn.FAILURE, unconfigured,
                              "activate while unconfigured")
        self.check_transition(component.deactivate(), CallbackReturn.FAILURE, unconfigured,
                              "deactivate while unconfigured")
        self.check_refused(component.read(), "read while unconfigured")
        self.check_refused(component.write(stroke), "write while unconfigured")

        component = self.configured_component()
        inactive = LifecycleState.INACTIVE
        self.check_transition(component.configure(self.model_params(), self.terrain,
                                                  dict(self.parameters)),
                              CallbackReturn.FAILURE, inactive, "configure while inactive")
        self.check_transition(component.deactivate(), CallbackReturn.FAILURE, inactive,
                              "deactivate while inactive")
        self.check_refused(component.prepare_motion(schedule), "prepare_motion while inactive")
        self.check_refused(component.write(stroke), "write while inactive")
        self.check_refused(component.start_motion(), "start_motion while inactive")

        self.check_transition(component.activate(), CallbackReturn.SUCCESS,
                              LifecycleState.ACTIVE, "activate")
        active = LifecycleState.ACTIVE
        self.check_transition(component.cleanup(), CallbackReturn.FAILURE, active,
                              "cleanup while active")
        self.check_transition(component.activate(), CallbackReturn.FAILURE, active,
                              "activate while active")
        self.check_refused(component.write(stroke), "write before prepare_motion")
        self.check_refused(component.start_motion(), "start_motion before prepare_motion")
        assert component.state is active

    def test_unknown_and_mistyped_parameters_fail_configure(self) -> None:
        component = self.new_component()
        unknown = {**self.parameters, "no_such_parameter_of_any_plugin": 1}
        result = component.configure(self.model_params(), self.terrain, unknown)
        self.check_transition(result, CallbackReturn.FAILURE, LifecycleState.UNCONFIGURED,
                              "configure with an unknown parameter")
        assert "no_such_parameter_of_any_plugin" in result.message, result.message
        plugin_class = self.plugin_class
        if plugin_class is None:
            from terrain_jump.hardware.registry import load_plugin_class

            plugin_class = load_plugin_class(self.plugin_name)
        for spec in plugin_class.PARAMETERS:
            wrong = {**self.parameters, spec.name: [spec.default]}  # a list is no parameter type
            result = component.configure(self.model_params(), self.terrain, wrong)
            self.check_transition(result, CallbackReturn.FAILURE, LifecycleState.UNCONFIGURED,
                                  f"configure with {spec.name} = a list")
            assert spec.name in result.message, result.message
        # Still configurable with good parameters afterwards.
        self.check_transition(component.configure(self.model_params(), self.terrain,
                                                  dict(self.parameters)),
                              CallbackReturn.SUCCESS, LifecycleState.INACTIVE, "configure")

    def test_read_works_inactive_and_active(self) -> None:
        component = self.configured_component()
        state = self.check_state(component.read(), "read while inactive")
        assert not state.in_motion, "in motion before any motion"
        self.check_transition(component.activate(), CallbackReturn.SUCCESS,
                              LifecycleState.ACTIVE, "activate")
        state = self.check_state(component.read(), "read while active")
        assert not state.in_motion, "in motion before start_motion"
        assert state.fault == "", f"a fault right after activate: {state.fault}"

    def test_timing_buffer_and_link_are_reported(self) -> None:
        component = self.active_component()
        timing = component.segment_timing()
        assert isinstance(timing, SegmentTiming), f"segment_timing returned {timing!r}"
        assert 0.0 < timing.min_s <= timing.default_s <= timing.max_s, timing
        assert timing.accepts(timing.default_s), f"the default is not accepted: {timing}"
        points = self.points(component, self.jump_duration_s)
        check = component.check_link(_schedule(points))
        assert isinstance(check, LinkCheck), f"check_link returned {check!r}"
        self.check_ok(component.prepare_motion(_schedule(points)), "prepare_motion")
        status = component.buffer_status()
        assert isinstance(status, BufferStatus), f"buffer_status returned {status!r}"
        assert status.depth > 0 and status.free_slots == status.depth, (
            f"after prepare_motion the buffer must be empty: {status}")
        assert status.executed == 0 and not status.motion_done, status

    def test_write_takes_at_most_the_free_slots(self) -> None:
        component = self.active_component()
        points = self.points(component, self.jump_duration_s)
        self.check_ok(component.prepare_motion(_schedule(points)), "prepare_motion")
        depth = component.buffer_status().depth
        many = points[: depth + 10] if len(points) > depth + 10 else points
        first = component.write(many)
        self.check_ok(first, "write")
        assert isinstance(first, WriteResult), f"write returned {first!r}"
        assert 0 < first.accepted <= depth, f"took {first.accepted} with {depth} free slots"
        status = component.buffer_status()
        assert status.free_slots == depth - first.accepted, (
            f"took {first.accepted} of {depth} slots, reports {status.free_slots} free")
        if status.free_slots == 0:
            again = component.write(points[first.accepted:])
            self.check_ok(again, "write to a full buffer")
            assert again.accepted == 0, f"a full buffer took {again.accepted} more points"

    def test_a_short_jump_ends_with_motion_done_near_the_last_point(self) -> None:
        component = self.active_component()
        points = self.points(component, self.jump_duration_s)
        sent = self.stream(component, points)
        assert sent == len(points), f"the plugin took {sent} of {len(points)} points"
        self.wait_for(lambda: component.buffer_status().motion_done, "motion_done")
        status = component.buffer_status()
        assert status.executed >= len(points) - 1, (
            f"motion_done after {status.executed} of {len(points)} points")
        self.wait_for(lambda: not self.check_state(component.read(), "read").in_motion,
                      "not in motion after motion_done")
        self.wait_for(
            lambda: abs(self.check_state(component.read(), "read").position_m
                        - points[-1].position_m) < self.position_tolerance_m,
            f"the measured position within {self.position_tolerance_m} m of the last point")
        state = self.check_state(component.read(), "read after the jump")
        assert state.fault == "", f"a fault after a clean jump: {state.fault}"
        camera = component.camera()
        if camera is not None:
            samples = camera.take_camera_samples()
            assert isinstance(samples, CameraSamples), f"camera gave {samples!r}"
            assert len(samples.time_s) == len(samples.rod_height_m), "camera arrays differ"
        self.check_transition(component.deactivate(), CallbackReturn.SUCCESS,
                              LifecycleState.INACTIVE, "deactivate after the jump")

    def test_an_emergency_stop_from_another_thread_stops_the_motion(self) -> None:
        component = self.active_component()
        points = self.points(component, self.stop_motion_s)
        stop = threading.Event()
        streamed: list[int] = []
        failures: list[BaseException] = []

        def run() -> None:
            try:
                streamed.append(self.stream(component, points, stop))
            except BaseException as exc:  # reported by the test thread
                failures.append(exc)

        streamer = threading.Thread(target=run, name="conformance-streamer", daemon=True)
        streamer.start()
        self.wait_for(lambda: bool(failures) or component.buffer_status().executed
                      >= max(2, len(points) // 10), "a tenth of the motion")
        assert not failures, f"streaming failed: {failures[0]!r}"
        before = self.check_state(component.read(), "read before the stop")
        assert before.in_motion and before.fault == "", (
            f"not in motion before the emergency stop (fault: {before.fault!r}); a real-time "
            f"plugin may need a longer stop_motion_s")
        self.check_ok(component.emergency_stop("conformance test"), "emergency_stop")
        stop.set()
        streamer.join(self.motion_timeout_s)
        assert not streamer.is_alive(), "the streaming thread did not end after the stop"
        assert not failures, f"streaming failed: {failures[0]!r}"
        self.wait_for(lambda: not self.check_state(component.read(), "read").in_motion,
                      "not in motion after the emergency stop")
        held = self.check_state(component.read(), "read after the stop")
        executed = component.buffer_status().executed
        time.sleep(0.2)
        later = self.check_state(component.read(), "read after the stop")
        assert later.commanded_position_m == held.commanded_position_m, (
            f"the commanded position moved after the stop: {held.commanded_position_m} -> "
            f"{later.commanded_position_m}")
        assert component.buffer_status().executed == executed < len(points), (
            "points went on executing after the emergency stop")
        self.check_refused(component.write(points[streamed[0]:] or points[-1:]),
                           "write after an emergency stop")
        self.check_transition(component.deactivate(), CallbackReturn.SUCCESS,
                              LifecycleState.INACTIVE, "deactivate after an emergency stop")
        self.check_transition(component.activate(), CallbackReturn.SUCCESS,
                              LifecycleState.ACTIVE, "activate after the stop")
        self.check_ok(component.prepare_motion(_schedule(points)), "prepare_motion after")

    def test_cleanup_and_shutdown_end_the_lifecycle(self) -> None:
        component = self.configured_component()
        self.check_transition(component.cleanup(), CallbackReturn.SUCCESS,
                              LifecycleState.UNCONFIGURED, "cleanup")
        self.check_refused(component.read(), "read after cleanup")
        self.check_transition(component.shutdown(), CallbackReturn.SUCCESS,
                              LifecycleState.FINALIZED, "shutdown from unconfigured")
        self.check_transition(component.configure(self.model_params(), self.terrain,
                                                  dict(self.parameters)),
                              CallbackReturn.FAILURE, LifecycleState.FINALIZED,
                              "configure after shutdown")
        active = self.active_component()
        self.check_transition(active.shutdown(), CallbackReturn.SUCCESS,
                              LifecycleState.FINALIZED, "shutdown from active")
        self.check_refused(active.read(), "read after shutdown")
