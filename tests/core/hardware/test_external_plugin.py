"""A plugin from a separate distribution: installed, found by name, conformant, and jumping.

``examples/minimal_drive_plugin`` is built and installed with pip, as a lab would
install its own driver package, but into a temporary target directory (a copy
of the source is built, so no build files land in the repository, and nothing
lands in the venv). That directory is put on sys.path for this module only:
importlib.metadata then sees the distribution's entry point, and the registry,
the conformance suite and the executor find ``minimal_example`` by name, as
they would after a ``pip install``.
"""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
import sysconfig
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

import pytest

from hardware_support import short_plan
from terrain_jump.execution import ExecutionStatus, Executor
from terrain_jump.hardware.component import HardwareComponent
from terrain_jump.hardware.conformance import PluginConformance
from terrain_jump.hardware.registry import installed_plugins, load_plugin_class
from terrain_jump.params import load_model_params

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "minimal_drive_plugin"
NAME = "minimal_example"
DISTRIBUTION = "minimal-drive-plugin"


def _venv_has_it() -> bool:
    site = Path(sysconfig.get_paths()["purelib"])
    return any(site.glob("minimal_drive_plugin*")) or any(site.glob("minimal-drive-plugin*"))


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The example installed into a temporary target, on sys.path for this module."""
    assert not _venv_has_it(), "the example is installed in the venv: uninstall it first"
    work = tmp_path_factory.mktemp("external_plugin")
    source, target = work / "source", work / "site"
    shutil.copytree(EXAMPLE, source)
    done = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
         "--no-index", "--quiet", "--target", str(target), str(source)],
        capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    sys.path.insert(0, str(target))
    importlib.invalidate_caches()
    try:
        yield target
    finally:
        sys.path.remove(str(target))
        for module in [m for m in sys.modules if m.split(".")[0] == "minimal_drive_plugin"]:
            del sys.modules[module]
        importlib.invalidate_caches()


def test_the_registry_finds_the_external_plugin_by_name(installed: Path) -> None:
    assert metadata.distribution(DISTRIBUTION).version == "0.1.0"
    assert installed_plugins()[NAME] == "minimal_drive_plugin.drive:MinimalDrive"
    plugin_class = load_plugin_class(NAME)
    assert plugin_class.__module__ == "minimal_drive_plugin.drive"
    assert Path(sys.modules[plugin_class.__module__].__file__ or "").is_relative_to(installed)
    assert not _venv_has_it()  # installed in the target only
    assert not (EXAMPLE / "build").exists() and not list(EXAMPLE.glob("*.egg-info"))


class TestMinimalExampleConformance(PluginConformance):
    plugin_name = NAME

    @pytest.fixture(autouse=True)
    def _installed(self, installed: Path) -> None:
        """Every check runs with the example installed."""


def test_the_executor_runs_a_jump_with_the_external_plugin(installed: Path) -> None:
    params = load_model_params("rigid")
    component = HardwareComponent(NAME, watchdog_timeout_s=2.0)
    try:
        assert component.configure(params, "rigid", {}).ok
        assert component.activate().ok
        plan = short_plan(params)
        result = Executor(component).execute(plan)
        assert result.status is ExecutionStatus.SUCCEEDED, result.message
        assert result.segments_sent == result.segments_total > 2
        assert result.missed_segments == 0
        state = component.read().state
        assert state is not None and not state.in_motion
        assert state.position_m == pytest.approx(plan.landing_z_d[-1], abs=1e-9)
    finally:
        component.shutdown()


def test_an_unknown_name_lists_the_external_plugin(installed: Path) -> None:
    component = HardwareComponent("no_such_drive")
    result = component.configure(load_model_params("rigid"), "rigid", {})
    assert not result.ok
    assert NAME in result.message and "sim" in result.message and "loopback" in result.message
