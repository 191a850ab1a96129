"""The registry, the component's lifecycle, its guards and watchdog, and the loopback drive."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator, Sequence

import pytest

from hardware_support import StallingDrive, model
from terrain_jump.hardware.component import HardwareComponent, PluginCallError
from terrain_jump.hardware.interface import (
    CallbackReturn,
    HardwarePlugin,
    LifecycleState,
    PluginConfig,
    ReturnType,
    Segment,
    SegmentSchedule,
)
from terrain_jump.hardware.loopback import LoopbackDrive, hermite
from terrain_jump.hardware.registry import (
    ENTRY_POINT_GROUP,
    PluginLoadError,
    UnknownPluginError,
    installed_plugins,
    load_plugin_class,
)

SCHEDULE = SegmentSchedule(segment_duration_s=0.002, segment_count=11, duration_s=0.02)


@pytest.fixture
def active() -> Iterator[HardwareComponent]:
    """A loopback component, configured and active."""
    component = HardwareComponent("loopback")
    assert component.configure(model(), "poppy_seeds", {}).ok
    assert component.activate().ok
    yield component
    component.shutdown()


def ramp(count: int, dt: float = 0.002, start: int = 0) -> list[Segment]:
    """Points of z = 0.01 t (m), one every dt."""
    return [Segment(k, k * dt, 0.0 if k == 0 else dt, 0.01 * k * dt, 0.01)
            for k in range(start, start + count)]


def test_loopback_is_installed_under_the_group() -> None:
    assert ENTRY_POINT_GROUP == "terrain_jump.hardware"
    assert installed_plugins()["loopback"] == "terrain_jump.hardware.loopback:LoopbackDrive"
    assert load_plugin_class("loopback") is LoopbackDrive


def test_an_unknown_plugin_lists_the_installed_ones() -> None:
    with pytest.raises(UnknownPluginError, match="loopback"):
        load_plugin_class("no_such_drive")
    component = HardwareComponent("no_such_drive")
    result = component.configure(model(), "poppy_seeds", {})
    assert result.status is CallbackReturn.FAILURE
    assert "no_such_drive" in result.message and "loopback" in result.message
    assert component.state is LifecycleState.UNCONFIGURED


def test_a_broken_entry_point_is_a_load_error(tmp_path, monkeypatch) -> None:
    """A distribution on the path whose entry point names a module that fails to import."""
    dist = tmp_path / "broken_drive-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-drive\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        f"[{ENTRY_POINT_GROUP}]\nbroken = broken_drive_mod:Drive\nnotaplugin = math:pi\n")
    (tmp_path / "broken_drive_mod.py").write_text("raise ImportError('no driver library')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "broken" in installed_plugins()
    with pytest.raises(PluginLoadError, match="no driver library"):
        load_plugin_class("broken")
    with pytest.raises(PluginLoadError, match="not a subclass"):
        load_plugin_class("notaplugin")


def test_lifecycle_runs_through_its_states() -> None:
    component = HardwareComponent("loopback")
    assert component.state is LifecycleState.UNCONFIGURED
    steps = [(lambda: component.configure(model(), "poppy_seeds"), LifecycleState.INACTIVE),
             (component.activate, LifecycleState.ACTIVE),
             (component.deactivate, LifecycleState.INACTIVE),
             (component.cleanup, LifecycleState.UNCONFIGURED),
             (component.shutdown, LifecycleState.FINALIZED)]
    for step, state in steps:
        result = step()
        assert result.status is CallbackReturn.SUCCESS, result.message
        assert result.state is state and component.state is state


def test_transitions_in_the_wrong_state_fail_and_change_nothing() -> None:
    component = HardwareComponent("loopback")
    result = component.activate()
    assert result.status is CallbackReturn.FAILURE and "unconfigured" in result.message
    assert component.configure(model(), "poppy_seeds").ok
    again = component.configure(model(), "poppy_seeds")
    assert again.status is CallbackReturn.FAILURE and component.state is LifecycleState.INACTIVE
    assert component.deactivate().status is CallbackReturn.FAILURE
    component.shutdown()


def test_parameters_are_checked_and_completed() -> None:
    component = HardwareComponent("loopback")
    result = component.configure(model(), "poppy_seeds", {"buffer_size": 64})
    assert result.status is CallbackReturn.FAILURE
    assert "buffer_size" in result.message and "buffer_depth" in result.message
    result = component.configure(model(), "poppy_seeds", {"buffer_depth": "64"})
    assert result.status is CallbackReturn.FAILURE and "integer" in result.message
    assert component.state is LifecycleState.UNCONFIGURED and component.plugin is None
    assert component.configure(model(), "poppy_seeds", {"buffer_depth": 8}).ok
    assert component.config is not None
    assert dict(component.config.parameters) == {"buffer_depth": 8, "segment_ms": 2,
                                                 "realtime": True}
    assert component.activate().ok
    assert component.buffer_status().depth == 8
    component.shutdown()


def test_calls_in_the_wrong_state_are_errors_with_a_reason() -> None:
    component = HardwareComponent("loopback")
    assert component.read().status is ReturnType.ERROR
    assert component.configure(model(), "poppy_seeds").ok
    assert component.read().ok  # INACTIVE reads
    result = component.write(ramp(2))
    assert result.status is ReturnType.ERROR and "active" in result.message
    with pytest.raises(PluginCallError, match="active"):
        component.buffer_status()
    assert component.activate().ok
    refused = component.write(ramp(2))
    assert refused.status is ReturnType.ERROR and "prepare_motion" in refused.message
    component.shutdown()


def test_write_takes_at_most_the_free_slots(active: HardwareComponent) -> None:
    assert active.prepare_motion(SCHEDULE).ok
    result = active.write(ramp(50))
    assert result.ok and result.accepted == 32
    status = active.buffer_status()
    assert status.free_slots == 0 and status.fill == 32 and status.executed == 0


def test_a_plugin_exception_becomes_an_error_result() -> None:
    class Broken(LoopbackDrive):
        def write(self, segments: Sequence[Segment]):  # type: ignore[no-untyped-def]
            raise OSError("port closed")

    component = HardwareComponent("broken", plugin_class=Broken)
    assert component.configure(model(), "poppy_seeds").ok and component.activate().ok
    assert component.prepare_motion(SCHEDULE).ok
    result = component.write(ramp(3))
    assert result.status is ReturnType.ERROR
    assert "OSError" in result.message and "port closed" in result.message
    assert component.stats()["write"].count == 1
    component.shutdown()


def test_a_transition_that_raises_goes_through_on_error() -> None:
    class NoActivate(LoopbackDrive):
        errors = 0

        def on_activate(self) -> CallbackReturn:
            raise RuntimeError("amplifier does not answer")

        def on_error(self) -> CallbackReturn:
            NoActivate.errors += 1
            return CallbackReturn.SUCCESS

    component = HardwareComponent("noactivate", plugin_class=NoActivate)
    assert component.configure(model(), "poppy_seeds").ok
    result = component.activate()
    assert result.status is CallbackReturn.ERROR and "does not answer" in result.message
    assert component.state is LifecycleState.UNCONFIGURED and NoActivate.errors == 1
    component.shutdown()


def test_the_watchdog_stops_a_stalled_call() -> None:
    component = HardwareComponent("stalling", plugin_class=StallingDrive, watchdog_timeout_s=0.3)
    assert component.configure(model(), "poppy_seeds").ok and component.activate().ok
    plugin = component.plugin
    assert isinstance(plugin, StallingDrive)
    plugin.stall_after = 0
    assert component.prepare_motion(SCHEDULE).ok
    result = component.write(ramp(3))  # blocks until the watchdog's emergency stop
    assert result.status is ReturnType.ERROR
    assert component.stalled and "write" in component.stall_message
    assert plugin.released.is_set() and "watchdog" in component.estop_reason
    # no motion until deactivate; then a clean start
    assert "emergency stop" in component.prepare_motion(SCHEDULE).message
    assert component.deactivate().ok and not component.stalled
    assert component.activate().ok and component.prepare_motion(SCHEDULE).ok
    component.shutdown()


def test_a_slow_transition_does_not_trip_the_watchdog() -> None:
    # Connecting (a serial handshake, DDS discovery) may take longer than any motion
    # call may; the watchdog guards motion only, as ros2_control's transitions have no
    # deadline.
    class SlowConnect(LoopbackDrive):
        def on_configure(self, config: PluginConfig) -> CallbackReturn:
            time.sleep(0.5)
            return super().on_configure(config)

    component = HardwareComponent("slowconnect", plugin_class=SlowConnect,
                                  watchdog_timeout_s=0.1)
    assert component.configure(model(), "poppy_seeds").ok
    assert not component.stalled and component.estop_reason == ""
    assert component.activate().ok and component.prepare_motion(SCHEDULE).ok
    component.shutdown()


def test_emergency_stop_from_another_thread_while_running(active: HardwareComponent) -> None:
    assert active.prepare_motion(SCHEDULE).ok
    assert active.write(ramp(32, dt=0.01)).accepted == 32
    assert active.start_motion().ok
    stopper = threading.Thread(target=active.emergency_stop, args=("operator",))
    stopper.start()
    stopper.join(timeout=5.0)
    state = active.read().state
    assert state is not None and not state.in_motion and "operator" in state.fault
    assert active.write(ramp(1, start=32)).status is ReturnType.ERROR
    assert active.deactivate().ok


def test_loopback_consumes_in_real_time_and_ends_on_the_last_point(
        active: HardwareComponent) -> None:
    points = ramp(11, dt=0.005)
    assert active.prepare_motion(SCHEDULE).ok
    assert active.write(points).accepted == 11
    assert active.start_motion().ok and active.end_motion().ok
    deadline = time.monotonic() + 5.0
    while not active.buffer_status().motion_done and time.monotonic() < deadline:
        time.sleep(0.005)
    status = active.buffer_status()
    assert status.motion_done and status.executed == 11 and status.underruns == 0
    state = active.read().state
    assert state is not None
    assert state.position_m == pytest.approx(points[-1].position_m)
    assert not state.in_motion


def test_loopback_counts_an_underrun_when_it_runs_dry(active: HardwareComponent) -> None:
    assert active.prepare_motion(SCHEDULE).ok
    assert active.write(ramp(3, dt=0.001)).accepted == 3
    assert active.start_motion().ok
    time.sleep(0.02)  # the drive needs 2 ms for its buffer: it is dry long before this
    status = active.buffer_status()
    assert status.underruns == 1 and status.fill == 0 and status.executed == 3


def test_hermite_meets_its_end_points_and_slopes() -> None:
    """The cubic through (0, 1) at s=0 and (2, -1) at s=0.5: ends and slopes as given."""
    assert hermite(0.0, 1.0, 2.0, -1.0, 0.5, 0.0) == pytest.approx((0.0, 1.0))
    assert hermite(0.0, 1.0, 2.0, -1.0, 0.5, 0.5) == pytest.approx((2.0, -1.0))
    # midpoint of a Hermite cubic: (p0 + p1)/2 + h (v0 - v1)/8
    assert hermite(0.0, 1.0, 2.0, -1.0, 0.5, 0.25)[0] == pytest.approx(1.0 + 0.5 * 2.0 / 8)


def test_shipped_plugins_are_hardware_plugins() -> None:
    for name in installed_plugins():
        if name in {"loopback", "sim"}:
            assert issubclass(load_plugin_class(name), HardwarePlugin)


def test_stats_count_every_call_and_loopback_is_no_camera(active: HardwareComponent) -> None:
    for _ in range(7):
        assert active.read().ok
    stats = active.stats()["read"]
    assert stats.count == 7 and 0.0 <= stats.p50_s <= stats.p99_s <= stats.max_s
    assert active.camera() is None


def test_a_camera_plugin_is_handed_out() -> None:
    from terrain_jump.hardware.interface import CameraSamples

    class WithCamera(LoopbackDrive):
        def take_camera_samples(self) -> CameraSamples:
            return CameraSamples(time_s=[0.0], rod_height_m=[0.001])

    component = HardwareComponent("camera", plugin_class=WithCamera)
    assert component.configure(model(), "poppy_seeds").ok
    camera = component.camera()
    assert camera is not None and list(camera.take_camera_samples().rod_height_m) == [0.001]
    component.shutdown()


def test_shutdown_from_active_finalizes_and_refuses_everything_after() -> None:
    component = HardwareComponent("loopback")
    assert component.configure(model(), "poppy_seeds").ok and component.activate().ok
    plugin = component.plugin
    assert isinstance(plugin, LoopbackDrive)
    assert component.shutdown().ok and component.state is LifecycleState.FINALIZED
    assert not plugin.enabled and not plugin.configured
    assert component.activate().status is CallbackReturn.FAILURE
    assert component.read().status is ReturnType.ERROR
    assert component.shutdown().status is CallbackReturn.FAILURE


def test_the_watchdog_leaves_exactly_the_lifecycle_transitions_alone() -> None:
    """Read off the plugin API (its on_* methods): these six, and no motion call."""
    from terrain_jump.hardware.component import _UNWATCHED_CALLS

    assert _UNWATCHED_CALLS == {"on_configure", "on_activate", "on_deactivate", "on_cleanup",
                                "on_shutdown", "on_error"}
