"""The plugin API's conformance suite on ``copley``: over serial against a drive-sim process
per test, over CANopen against the simulated CAN drive on a virtual bus per test."""

from __future__ import annotations

import tempfile
import uuid
from pathlib import Path

from copley_support import COUNTS_PER_M, DriveProcess
from terrain_jump.hardware.conformance import PluginConformance
from terrain_jump.hardware.copley.canopen_sim import CanopenSimulatedDrive


class TestCopleySerialConformance(PluginConformance):
    plugin_name = "copley"

    def setup_method(self, method: object = None) -> None:
        super().setup_method(method)
        self._directory = tempfile.TemporaryDirectory(prefix="copley-conformance-")
        self._drive = DriveProcess(Path(self._directory.name))
        self.parameters = {"port": self._drive.port, "baud": 115200,  # type: ignore[misc]
                           "counts_per_m": COUNTS_PER_M}

    def teardown_method(self, method: object = None) -> None:
        try:
            super().teardown_method(method)
        finally:
            self._drive.close()
            self._directory.cleanup()


class TestCopleyCanopenConformance(PluginConformance):
    """The same suite over CANopen: the simulated CAN drive (a canopen LocalNode) on a
    virtual bus of its own per test."""

    plugin_name = "copley"

    def setup_method(self, method: object = None) -> None:
        super().setup_method(method)
        channel = f"copley-conformance-{uuid.uuid4().hex[:12]}"
        self._can_drive = CanopenSimulatedDrive(self.model_params(), can_channel=channel,
                                                counts_per_m=COUNTS_PER_M)
        self._can_drive.start()
        self.parameters = {"transport": "canopen", "can_channel": channel,  # type: ignore[misc]
                           "counts_per_m": COUNTS_PER_M}

    def teardown_method(self, method: object = None) -> None:
        try:
            super().teardown_method(method)
        finally:
            self._can_drive.close()
