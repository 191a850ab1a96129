"""terrain_jump.simulation.plant: the stepped plant against whole-command runs, and refusals.

A simulated rig or drive receives its command segment by segment and advances
the plant at its servo rate, knowing only what it has received. The jump must
not depend on that: stepped at 1 ms and at 1/3 ms, fed a few samples ahead of
the step being made, the plant must reach the hop height of a whole-command
``simulate()`` run to 1 um, through the same events at the same times.

Tolerances: ``simulate()`` integrates to rtol 1e-8 and locates events to
1e-10 s (its own error, against rtol 1e-11, is ~3e-9 m and ~3e-9 s). A
stepped plant restarts the integrator at every step (3000 restarts per
second at 3 kHz), and each restart adds its own local error, so the two agree
less closely than either agrees with the truth: 1 um on the hop (the
requirement), 2 us on event times (under 1 % of the 1/3 ms servo period;
the slowest guard, the foot coming to rest in the grains, moves most).

Other expectations are derived here: the rest state's forces from the masses,
a cubic Hermite piece's midpoint in closed form, liftoff where eq 4's load
vanishes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import CommandError, TerrainJumpError
from terrain_jump.params import ModelParams, load_model_params
from terrain_jump.planning import plan_jump
from terrain_jump.simulation import (
    CommandUnderrunError,
    Plant,
    SimulationError,
    SimulationResult,
    simulate,
)

TERRAINS = ["rigid", "poppy_seeds"]
STEPS_S = {"1 ms": 1e-3, "1/3 ms": 1.0 / 3000.0}
HOP_TOL_M = 1e-6
EVENT_TIME_TOL_S = 2e-6
LEAD_S = 2e-3  # how far ahead of the step being made the command has arrived


@pytest.fixture(scope="module")
def params() -> dict[str, ModelParams]:
    return {name: load_model_params(name) for name in TERRAINS}


@pytest.fixture(scope="module")
def commands(params: dict[str, ModelParams]) -> dict[tuple[str, str], HermiteCommand]:
    """A real 60 mm plan per terrain, and a sine test command (10 Hz, 20 mm, sampled at 2 kHz)."""
    out = {}
    for terrain in TERRAINS:
        outcome = plan_jump(params[terrain], 0.06)
        assert outcome.success and outcome.plan is not None, outcome.message
        plan = outcome.plan
        out[terrain, "plan 60 mm"] = HermiteCommand.from_samples(plan.time, plan.z_d,
                                                                 plan.zdot_d)
        out[terrain, "sine"] = HermiteCommand.sine(amplitude_m=0.020, frequency_hz=10.0)
    return out


@pytest.fixture(scope="module")
def whole_runs(params, commands) -> dict[tuple[str, str], SimulationResult]:
    return {key: simulate(params[key[0]], command) for key, command in commands.items()}


def run_stepped(params: ModelParams, command: HermiteCommand, step_s: float, end_s: float,
                *, samples: bool = False) -> tuple[Plant, list]:
    """Step a plant to end_s, feeding the command as a drive's buffer receives it.

    Segments of 1-3 samples are appended only when the command received is
    less than LEAD_S ahead of the step about to be made; every other segment
    repeats the last sample received (the other ones start after it). Times of
    step k are t0 + k step_s, computed afresh (no accumulated sum). Returns
    the plant and the steps made.
    """
    t, z, v = command.time_s, command.position_m, command.velocity_m_per_s
    plant = Plant(params, start_position_m=float(z[0]), start_time_s=float(t[0]))
    next_sample, segments, steps = 0, 0, []
    k = 0
    while True:
        k += 1
        target = float(t[0]) + k * step_s
        while not plant.finished and plant.command_end_s < target + LEAD_S:
            size = 1 + segments % 3
            first = next_sample - 1 if (segments % 2 and next_sample > 0) else next_sample
            last = min(next_sample + size, len(t))
            plant.append(t[first:last], z[first:last], v[first:last])
            next_sample, segments = last, segments + 1
            if next_sample == len(t):
                plant.finish()
        steps.append(plant.advance_to(min(target, end_s), samples=samples))
        if target >= end_s:
            return plant, steps


@pytest.mark.parametrize("step", list(STEPS_S))
@pytest.mark.parametrize("case", ["plan 60 mm", "sine"])
@pytest.mark.parametrize("terrain", TERRAINS)
def test_stepped_plant_jumps_as_the_whole_command_run(params, commands, whole_runs, terrain,
                                                      case, step) -> None:
    whole = whole_runs[terrain, case]
    assert whole.left_ground and whole.hop_height_m is not None
    # a hair past the whole run's end, so an event it ends at is reached here too
    end_s = float(whole.time_s[-1]) + EVENT_TIME_TOL_S
    plant, _ = run_stepped(params[terrain], commands[terrain, case], STEPS_S[step], end_s)
    assert plant.time_s == end_s
    assert plant.hop_height_m == pytest.approx(whole.hop_height_m, abs=HOP_TOL_M)
    events = [e for e in plant.events if e.time_s <= end_s]
    assert [(e.name, e.phase_before, e.phase_after) for e in events] == [
        (e.name, e.phase_before, e.phase_after) for e in whole.events]
    for mine, theirs in zip(events, whole.events):
        assert mine.time_s == pytest.approx(theirs.time_s, abs=EVENT_TIME_TOL_S), mine.name
    assert plant.liftoff_time_s == pytest.approx(whole.liftoff_time_s, abs=EVENT_TIME_TOL_S)
    assert plant.apex_time_s == pytest.approx(whole.apex_time_s, abs=EVENT_TIME_TOL_S)
    apex = plant.apex_state
    assert apex is not None
    i = int(np.argmin(np.abs(whole.time_s - whole.apex_time_s)))
    assert apex == pytest.approx(whole.states[:, i], abs=1e-5)  # m, m/s (velocities ~1 m/s)


def test_steps_land_on_the_times_asked_for_and_their_samples_tile_time(params, commands) -> None:
    """Step k ends at exactly t0 + k dt; its samples lie in (t_{k-1}, t_k], the last at t_k."""
    step_s, end_s = 1e-3, 0.15
    command = commands["poppy_seeds", "sine"]
    plant, steps = run_stepped(params["poppy_seeds"], command, step_s, end_s, samples=True)
    previous = float(command.time_s[0])
    for k, step in enumerate(steps, start=1):
        target = min(float(command.time_s[0]) + k * step_s, end_s)
        assert step.time_s[-1] == target
        assert np.all(step.time_s > previous) and np.all(np.diff(step.time_s) >= 0.0)
        assert step.states.shape == (7, len(step.time_s)) and len(step.phase) == len(step.time_s)
        previous = target
    assert plant.time_s == end_s
    events = [e for s in steps for e in s.events]
    assert events == plant.events and events  # the thrust ploughs the foot in: events happen
    # without samples, a step gives only its end
    lean = plant.advance_to(end_s + step_s)
    assert lean.time_s.tolist() == [end_s + step_s]
    assert np.array_equal(lean.states[:, 0], plant.state)


# --- physics at rest and of the command --------------------------------------------


@pytest.mark.parametrize("terrain", TERRAINS)
def test_rest_is_an_equilibrium_and_its_forces_carry_the_weights(params, terrain) -> None:
    """At rest: F_m carries the motor (m_m g), the spring motor + rod, the ground all of it."""
    p = params[terrain]
    robot = p.robot
    g = robot.gravity_m_per_s2
    plant = Plant(p, start_position_m=0.004)
    plant.finish()  # no command: the start position held
    rest = plant.state
    forces = plant.forces()
    assert forces.motor_n == pytest.approx(robot.motor_mass_kg * g, rel=1e-9)
    assert forces.spring_n == pytest.approx((robot.motor_mass_kg + robot.rod_mass_kg) * g,
                                            rel=1e-9)
    total = (robot.motor_mass_kg + robot.rod_mass_kg + robot.foot_mass_kg) * g
    assert forces.ground_n == pytest.approx(total, rel=1e-9)
    assert rest[0] - rest[2] == pytest.approx(0.004, abs=1e-12)  # the drive holds z_d
    for _ in range(3):
        plant.advance_to(plant.time_s + 0.1)
    assert plant.time_s == pytest.approx(0.3, abs=1e-15)
    assert np.max(np.abs(plant.state - rest)) < 1e-9
    assert plant.events == [] and plant.hop_height_m is None and plant.liftoff_time_s is None


def test_command_is_cubic_hermite_between_samples_and_held_after_finish(params) -> None:
    """Midpoint of a Hermite piece: (z0 + z1) / 2 + h (v0 - v1) / 8; slope there
    3 (z1 - z0) / (2 h) - (v0 + v1) / 4. A segment that starts after the last
    sample is joined to it by such a piece; after finish(), z_d is held with zero velocity."""
    plant = Plant(params["rigid"], start_position_m=0.001)
    plant.append([0.0, 0.010], [0.001, 0.003], [0.2, -0.1])
    plant.append([0.016, 0.020], [0.002, 0.002], [0.05, 0.0])  # joined by a new piece

    def midpoint(t0, z0, v0, t1, z1, v1):
        h = t1 - t0
        return (z0 + z1) / 2 + h * (v0 - v1) / 8, 3 * (z1 - z0) / (2 * h) - (v0 + v1) / 4

    for piece in [(0.0, 0.001, 0.2, 0.010, 0.003, -0.1), (0.010, 0.003, -0.1, 0.016, 0.002, 0.05)]:
        z_mid, v_mid = midpoint(*piece)
        z, v, _ = plant.command_at(0.5 * (piece[0] + piece[3]))
        assert z == pytest.approx(z_mid, abs=1e-15) and v == pytest.approx(v_mid, abs=1e-12)
    assert plant.command_at(0.016)[:2] == pytest.approx((0.002, 0.05), abs=1e-15)
    with pytest.raises(CommandUnderrunError, match="received so far ends at 0.02 s"):
        plant.command_at(0.021)
    plant.finish()
    assert plant.command_at(0.5) == (0.002, 0.0, 0.0)


def test_stop_on_liftoff_stops_where_the_ground_load_vanishes(params, commands) -> None:
    """stop_on returns at the event; on rigid ground F_s + m_f g = 0 there (eq 4 by hand)."""
    p = params["rigid"]
    robot = p.robot
    command = commands["rigid", "sine"]
    plant = Plant(p)
    plant.append(command.time_s, command.position_m, command.velocity_m_per_s)
    plant.finish()
    step = plant.advance_to(0.3, stop_on={"liftoff"})
    assert step.stopped_on is not None and step.stopped_on.name == "liftoff"
    assert plant.time_s == step.stopped_on.time_s < 0.3 and plant.phase == "flight"
    z_r, zd_r, z_f, zd_f = plant.state[[2, 3, 4, 5]]
    f_s = robot.spring_stiffness_n_per_m * (z_f - z_r + robot.spring_rest_length_m) - \
        robot.spring_damping_n_s_per_m * (zd_r - zd_f)
    assert f_s + robot.foot_mass_kg * robot.gravity_m_per_s2 == pytest.approx(0.0, abs=1e-5)
    assert plant.liftoff_time_s == plant.time_s and plant.apex_time_s is None
    step = plant.advance_to(0.3, stop_on={"apex"})  # and on, to the apex
    assert step.stopped_on is not None and step.stopped_on.name == "apex"
    assert plant.hop_height_m is not None and plant.hop_height_m > 0.01


# --- refusals ----------------------------------------------------------------------


def snapshot(plant: Plant) -> tuple:
    return (plant.time_s, plant.state.tolist(), plant.phase, list(plant.events),
            plant.command_end_s, plant.finished, plant.halted)


@pytest.fixture
def running(params) -> Plant:
    """A plant 10 ms into a sine on poppy seeds, command received to 20 ms."""
    t = np.array([0.0, 0.005, 0.01, 0.015, 0.02])
    w = 2 * np.pi * 10.0
    plant = Plant(params["poppy_seeds"])
    plant.append(t, 0.02 * np.sin(w * t), 0.02 * w * np.cos(w * t))
    plant.advance_to(0.010)
    return plant


@pytest.mark.parametrize(
    ("advance", "error", "match"),
    [
        (0.005, SimulationError, r"cannot advance backwards: t = 0.005 s is before the "
                                 r"plant's time 0.01 s"),
        (0.0201, CommandUnderrunError, r"cannot advance to t = 0.0201 s: the command received "
                                       r"so far ends at 0.02 s"),
        (float("nan"), SimulationError, "the time must be finite, got nan"),
        (math.inf, SimulationError, "the time must be finite, got inf"),
    ],
)
def test_bad_advances_are_refused_and_change_nothing(running, advance, error, match) -> None:
    before = snapshot(running)
    with pytest.raises(error, match=match):
        running.advance_to(advance)
    assert snapshot(running) == before
    assert issubclass(error, TerrainJumpError)
    running.advance_to(0.015)  # still usable
    assert running.time_s == 0.015


@pytest.mark.parametrize(
    ("segment", "match"),
    [
        (([0.02, float("nan")], [0.002, 0.003], [0.1, 0.1]), r"command time\[1\] is nan"),
        (([0.02, 0.021], [0.002, float("nan")], [0.1, 0.1]), r"command z_d\[1\] is nan"),
        (([0.021, 0.021, 0.022], [0.0] * 3, [0.0] * 3),
         r"strictly increasing: time\[1\] = 0.021 s after time\[0\] = 0.021 s"),
        (([0.022, 0.021], [0.0] * 2, [0.0] * 2), r"strictly increasing"),
        (([0.019, 0.021], [0.0] * 2, [0.0] * 2),
         r"starts at t = 0.019 s, before the end of the command received so far \(0.02 s\)"),
        (([0.02, 0.021], [0.0, 0.0], [0.0, 0.0]), r"does not join at t = 0.02 s: z_d = 0.0 m"),
        (([0.02, 0.021], ["z", 0.0], [0.0, 0.0]), r"command z_d must be numbers"),
        (([0.021, 0.022], [0.0], [0.0, 0.0]), r"non-empty and of equal length, got 2, 1, 2"),
        (([], [], []), r"non-empty"),
    ],
)
def test_bad_segments_are_refused_and_change_nothing(running, segment, match) -> None:
    before = snapshot(running)
    command_then = running.command_at(0.02)
    with pytest.raises(CommandError, match=match):
        running.append(*segment)
    assert snapshot(running) == before
    assert running.command_at(0.02) == command_then


def test_a_segment_must_join_in_velocity_too(running) -> None:
    z_end, v_end, _ = running.command_at(0.02)
    with pytest.raises(CommandError, match=r"does not join at t = 0.02 s: zdot_d = "):
        running.append([0.02, 0.021], [z_end, z_end], [v_end + 1e-6, 0.0])
    running.append([0.02, 0.021], [z_end, z_end], [v_end, 0.0])  # joining exactly: accepted
    assert running.command_end_s == 0.021


def test_first_segment_must_start_at_the_start_position(params) -> None:
    plant = Plant(params["rigid"], start_position_m=0.001)
    before = snapshot(plant)
    with pytest.raises(CommandError, match=r"z_d = 0.002 m, the start position is 0.001 m"):
        plant.append([0.0, 0.01], [0.002, 0.002], [0.0, 0.0])
    assert snapshot(plant) == before
    with pytest.raises(CommandUnderrunError, match="ends at 0.0 s"):
        plant.advance_to(0.001)  # nothing received yet
    plant.append([0.0, 0.01], [0.001, 0.002], [0.3, 0.0])  # the first velocity is free
    assert plant.command_at(0.0)[1] == 0.3


def test_finish_closes_the_command(running) -> None:
    running.finish()
    running.finish()  # again: nothing happens
    before = snapshot(running)
    with pytest.raises(CommandError, match="finished: no samples can be appended"):
        running.append([0.02, 0.03], [0.0, 0.0], [0.0, 0.0])
    assert snapshot(running) == before
    running.advance_to(0.05)  # past the last sample: the command holds
    assert running.time_s == 0.05


def test_a_chattering_plant_halts_and_refuses_to_go_on(params, commands) -> None:
    """max_events reached: the step ends there, later advances are refused."""
    command = commands["poppy_seeds", "sine"]
    plant = Plant(params["poppy_seeds"], max_events=2)
    plant.append(command.time_s, command.position_m, command.velocity_m_per_s)
    plant.finish()
    step = plant.advance_to(0.3)
    assert plant.halted == "stopped after 2 phase changes (chattering contact?)"
    assert len(plant.events) == 2 and plant.time_s == plant.events[-1].time_s < 0.3
    assert step.time_s[-1] == plant.time_s
    before = snapshot(plant)
    with pytest.raises(SimulationError, match="the plant has stopped at t = .* stopped after 2"):
        plant.advance_to(0.3)
    assert snapshot(plant) == before


def test_bad_options_are_refused(params) -> None:
    with pytest.raises(SimulationError, match="tolerances must be in"):
        Plant(params["rigid"], rtol=0.0)
    with pytest.raises(SimulationError, match="max_events must be >= 1"):
        Plant(params["rigid"], max_events=0)
    with pytest.raises(SimulationError, match="start_position_m must be finite"):
        Plant(params["rigid"], start_position_m=float("nan"))
    plant = Plant(params["rigid"])
    plant.finish()
    with pytest.raises(SimulationError, match=r"unknown event name\(s\) \['touchdown'\]"):
        plant.advance_to(0.01, stop_on={"touchdown"})


@pytest.mark.parametrize("case", ["plan 60 mm", "sine"])
@pytest.mark.parametrize("terrain", TERRAINS)
def test_long_advances_in_small_windows_jump_as_in_the_widest(
        params, commands, whole_runs, terrain, case, monkeypatch) -> None:
    """A long advance integrates each chunk with the smallest command window that holds
    its pieces (plant.LONG_WINDOW_SIZES): the same jump, to the integrator's tolerance, as
    with every chunk in the widest window, and the small windows are really used."""
    import terrain_jump.simulation.plant as plant_module

    small = whole_runs[terrain, case]
    monkeypatch.setattr(plant_module, "LONG_WINDOW_SIZES", (plant_module.WINDOW_INTERVALS,))
    wide = simulate(params[terrain], commands[terrain, case])
    assert small.hop_height_m == pytest.approx(wide.hop_height_m, abs=HOP_TOL_M)
    assert [e.name for e in small.events] == [e.name for e in wide.events]
    for a, b in zip(small.events, wide.events):
        assert a.time_s == pytest.approx(b.time_s, abs=EVENT_TIME_TOL_S)
    monkeypatch.undo()
    plant = Plant(params[terrain], start_position_m=float(commands[terrain, case].position_m[0]),
                  start_time_s=float(commands[terrain, case].time_s[0]))
    command = commands[terrain, case]
    plant.append(command.time_s, command.position_m, command.velocity_m_per_s)
    plant.finish()
    plant.advance_to(float(command.time_s[-1]))
    windows = {key[1] for key in plant._functions}
    # a plan's pieces are 3-8 ms (a few per 20 ms chunk), the sine's 0.5 ms (40 per chunk)
    if case == "plan 60 mm":
        assert min(windows) <= 8, windows
    else:
        assert plant_module.WINDOW_INTERVALS in windows, windows


def test_landings_after_counts_the_touchdowns_after_a_time_only() -> None:
    from terrain_jump.simulation import SimulationEvent, landings_after

    def event(t: float, name: str) -> SimulationEvent:
        return SimulationEvent(t, name, "flight", "stance")

    events = [event(0.10, "liftoff"), event(0.12, "landing"),  # a hop before the apex
              event(0.30, "liftoff"), event(0.35, "apex"), event(0.40, "landing"),
              event(0.45, "liftoff"), event(0.47, "landing"), event(0.50, "foot_stopped")]
    assert landings_after(events, 0.35) == 2  # the landing and one bounce
    assert landings_after(events, 0.47) == 0  # strictly after
    assert landings_after(events, 0.0) == 3
    assert landings_after([], 0.0) == 0
