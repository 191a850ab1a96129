"""The plugin API's conformance suite on ``copley``, against a drive-sim process per test."""

from __future__ import annotations

import tempfile
from pathlib import Path

from copley_support import COUNTS_PER_M, DriveProcess
from terrain_jump.hardware.conformance import PluginConformance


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
