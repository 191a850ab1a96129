"""The conformance suite (terrain_jump.hardware.conformance) on every shipped plugin.

Each class runs every check of the suite through the real HardwareComponent, the
plugin found by its entry-point name, as a lab's own test file would.
"""

from __future__ import annotations

from collections.abc import Sequence

import pytest

from terrain_jump.hardware.conformance import PluginConformance
from terrain_jump.hardware.interface import ReadResult, Result, ReturnType, Segment, WriteResult
from terrain_jump.hardware.loopback import LoopbackDrive


class TestLoopbackConformance(PluginConformance):
    plugin_name = "loopback"


class TestLoopbackFastConformance(PluginConformance):
    plugin_name = "loopback"
    parameters = {"realtime": False, "buffer_depth": 16}


class TestSimConformance(PluginConformance):
    plugin_name = "sim"


class TestSimFastOnGrainsConformance(PluginConformance):
    plugin_name = "sim"
    terrain = "poppy_seeds"
    parameters = {"realtime": False, "camera_noise_px": 1.0, "position_noise_m": 1e-5}


# --- the suite catches what it is there to catch ---------------------------------------


class OverfillingDrive(LoopbackDrive):
    """Takes every point it is given, whatever its free slots."""

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        self._buffer.extend(segments)
        self.received.extend(segments)
        return WriteResult(ReturnType.OK, accepted=len(segments))


class DeafToStopDrive(LoopbackDrive):
    """Says it stopped, and goes on."""

    def emergency_stop(self, reason: str) -> Result:
        return Result.success()


class UnpoweredReadDrive(LoopbackDrive):
    """Reads fail until activated (the contract says read works INACTIVE)."""

    def read(self) -> ReadResult:
        if not self.enabled:
            return ReadResult(ReturnType.ERROR, "drive not enabled")
        return super().read()


@pytest.mark.parametrize(("plugin_class", "check"), [
    (OverfillingDrive, "test_write_takes_at_most_the_free_slots"),
    (DeafToStopDrive, "test_an_emergency_stop_from_another_thread_stops_the_motion"),
    (UnpoweredReadDrive, "test_read_works_inactive_and_active"),
], ids=["overfilling write", "deaf to a stop", "no read while inactive"])
def test_the_suite_fails_a_plugin_that_breaks_the_contract(plugin_class, check: str) -> None:
    class Suite(PluginConformance):
        plugin_name = "broken"
        motion_timeout_s = 3.0

    Suite.plugin_class = plugin_class
    suite = Suite()
    suite.setup_method()
    try:
        with pytest.raises(AssertionError):
            getattr(suite, check)()
    finally:
        suite.teardown_method()
    # The same check passes on the plugin it was broken from.
    Suite.plugin_class = LoopbackDrive
    suite.setup_method()
    try:
        getattr(suite, check)()
    finally:
        suite.teardown_method()
