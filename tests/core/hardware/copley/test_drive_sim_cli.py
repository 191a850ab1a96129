"""``terrain-jump drive-sim``: a standalone simulated drive the plugin can talk to, and its
refusals of bad input."""

from __future__ import annotations

import subprocess
import sys

import pytest

from copley_support import configure
from terrain_jump.hardware.interface import CallbackReturn
from terrain_jump.params import ModelParams


def test_the_standalone_drive_prints_its_port_and_the_plugin_drives_it(
        rigid: ModelParams) -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "terrain_jump.cli", "drive-sim", "--transport", "serial",
         "--baud", "9600", "--origin-counts", "1000", "--duration-s", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout is not None
        port = process.stdout.readline().strip()
        assert port.startswith("/dev/")
        plugin = configure(rigid, port, baud=57600)
        state = plugin.read()
        assert state.ok and state.state is not None
        assert not state.state.in_motion and state.state.fault == ""
        assert plugin.buffer_status().depth == 32
        assert plugin.on_deactivate() is CallbackReturn.SUCCESS
        assert plugin.on_cleanup() is CallbackReturn.SUCCESS
    finally:
        process.terminate()
        process.wait(timeout=10)


@pytest.mark.parametrize(("argv", "message"), [
    (["--transport", "can", "--inject", "garble_reply:1"], "unknown fault 'garble_reply'"),
    (["--transport", "can", "--node-id", "0"], "--node-id must be in [1, 127]"),
    (["--transport", "can", "--can-interface", "socketcan", "--can-channel",
      "no-such-can-device"], "cannot open CAN interface 'socketcan'"),
    (["--inject", "smoke:3"], "unknown fault 'smoke'"),
    (["--inject", "stall:x"], "N must be a whole number"),
    (["--terrain", "lava"], "unknown terrain 'lava'"),
    (["--buffer-depth", "1"], "--buffer-depth must be in [2, 1024]"),
    (["--record-file", "/no/such/dir/record.json"], "--record-file"),
])
def test_bad_input_is_one_line_and_exit_2(cli, argv: list[str], message: str) -> None:
    code, out, err = cli("drive-sim", *argv)
    assert code == 2 and out == ""
    assert err.startswith("terrain-jump drive-sim: error: ") and message in err
    assert err.count("\n") == 1
