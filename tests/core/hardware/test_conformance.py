"""The conformance suite (terrain_jump.hardware.conformance) on every shipped plugin.

Each class runs every check of the suite through the real HardwareComponent, the
plugin found by its entry-point name, as a lab's own test file would.
"""

from __future__ import annotations

from terrain_jump.hardware.conformance import PluginConformance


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
