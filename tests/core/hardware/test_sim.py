"""terrain_jump.hardware.sim: the simulated rig against independent physics.

Expected values come from elsewhere than the rig:

* the hop height of a whole plan streamed through the rig equals what
  ``simulate()`` finds for the curve the drive interpolates (the plan's command
  resampled at the segment points): the rig integrates that same curve on the
  stepped plant, which agrees with a whole-command run to ~0.1 um
  (terrain_jump.simulation.plant's docstring; 0.2 um allowed here, where 2 ms
  segments restart the integrator less often than test_plant's 1 um case:
  2e-8 is found, and PVT velocities off by 1 % already move the hop ~1 um).
  Against the plan's own predicted apex the bound is looser
  (20 um): the resampling error of 2 ms segments and the planner's
  collocation error come on top;
* the rest state is model.rest_state, and the motor then carries its own
  weight: current = m_m g / K_m;
* a mismatch factor makes the rig integrate the scaled parameter set, so the
  hop is simulate() on ``params.scaled(...)``; softer grains (sigma_rft
  halved) take more of the thrust, so the hop is lower;
* the camera: frames at k / rate; at rest the tracked height is pure noise,
  whose std after rounding to whole pixels is sqrt(sigma^2 + 1/12) px
  (independent uniform rounding error), to within the sampling error of the
  std estimate (~1/sqrt(2N)).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping

import numpy as np
import pytest

from hardware_support import short_plan
from pvt_support import pvt_points, resampled, smooth_points
from terrain_jump import model
from terrain_jump.execution import ExecutionStatus, Executor
from terrain_jump.hardware.component import HardwareComponent
from terrain_jump.hardware.interface import (
    CallbackReturn,
    PluginConfig,
    ReturnType,
    Segment,
    SegmentSchedule,
)
from terrain_jump.hardware.sim import MISMATCH_FACTORS, SimRig, SimRigConfigError
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan
from terrain_jump.simulation import simulate

HOP_TOL_M = 2e-7
PLAN_HOP_TOL_M = 2e-5
WAIT_S = 120.0  # a hang guard only: nothing here asserts how long anything takes


def configured(params: ModelParams, **parameters: object) -> SimRig:
    rig = SimRig()
    config = PluginConfig(params, params.terrain.name, parameters)  # type: ignore[arg-type]
    assert rig.on_configure(config) is CallbackReturn.SUCCESS
    assert rig.on_activate() is CallbackReturn.SUCCESS
    return rig


def wait_until(condition, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


def stream(rig: SimRig, points: list[Segment], *, end: bool = True) -> None:
    """Feed every point as the buffer frees slots, then end the motion and wait for it."""
    schedule = SegmentSchedule(points[1].duration_s, len(points), points[-1].time_s)
    assert rig.prepare_motion(schedule).ok
    sent = rig.write(points).accepted
    assert rig.start_motion().ok
    deadline = time.monotonic() + WAIT_S
    while sent < len(points):
        result = rig.write(points[sent:])
        assert result.status is ReturnType.OK, result.message
        sent += result.accepted
        if result.accepted == 0:
            time.sleep(0.001)
        assert time.monotonic() < deadline, "streaming hung"
    if end:
        assert rig.end_motion().ok
        wait_until(lambda: rig.buffer_status().motion_done, "motion_done")


@pytest.fixture
def shutdown_after():
    rigs: list[SimRig] = []
    yield rigs.append
    for rig in rigs:
        rig.on_shutdown()


@pytest.mark.slow
@pytest.mark.parametrize("segment_s", [0.002, 0.010], ids=["2 ms whole", "10 ms in steps"])
def test_a_streamed_plan_hops_as_simulate_does_on_the_same_curve(
        poppy_params: ModelParams, poppy_plan: Plan, shutdown_after, segment_s: float) -> None:
    """2 ms segments go to the plant whole, 10 ms ones (longer than WHOLE_SEGMENT_MAX_S)
    in servo-step pieces of the same cubic: the curve, and so the hop, is the same."""
    points = pvt_points(poppy_plan.command(), segment_s)
    expected = simulate(poppy_params, resampled(points)).hop_height_m
    assert expected is not None
    rig = configured(poppy_params, realtime=False)
    shutdown_after(rig)
    stream(rig, points)
    status = rig.buffer_status()
    assert status.executed == len(points) and status.underruns == 0
    hop = rig.plant_summary()["hop_height_m"]
    assert hop is not None
    assert abs(hop - expected) < HOP_TOL_M
    if segment_s == 0.002:  # 10 ms points resample the plan's curve coarsely (0.2 mm here)
        assert abs(hop - poppy_plan.predicted_apex_height_m) < PLAN_HOP_TOL_M
    # The camera saw the jump: its highest frame is at least the hop (the rod peaks
    # at or after the CoM apex), within a pixel.
    wait_until(lambda: rig.settled, "rest after the jump")
    heights = rig.take_camera_samples().rod_height_m
    assert max(heights) >= hop - 1e-4
    state = rig.read().state
    assert state is not None and not state.in_motion and state.fault == ""


def test_at_rest_the_rig_is_in_the_model_rest_state(rigid_params: ModelParams,
                                                    shutdown_after) -> None:
    rig = configured(rigid_params, realtime=False)
    shutdown_after(rig)
    rest = model.rest_state(rigid_params)
    weight_current_a = (rigid_params.robot.motor_mass_kg * rigid_params.robot.gravity_m_per_s2
                        / rigid_params.drive.force_constant_n_per_a)
    before = rig.read()
    assert before.status is ReturnType.OK and before.state is not None
    assert before.state.position_m == pytest.approx(rest[0] - rest[2], abs=1e-12)
    assert before.state.current_a == pytest.approx(weight_current_a, rel=1e-9)
    # Half a second of a held command: nothing moves.
    points = [Segment(k, k * 0.002, 0.0 if k == 0 else 0.002, 0.0, 0.0) for k in range(251)]
    stream(rig, points)
    after = rig.read().state
    assert after is not None and after.time_s >= 0.5
    assert after.position_m == pytest.approx(rest[0] - rest[2], abs=1e-9)
    assert abs(after.velocity_m_per_s) < 1e-9
    assert after.current_a == pytest.approx(weight_current_a, rel=1e-6)
    heights = rig.take_camera_samples().rod_height_m
    assert len(heights) > 0 and max(abs(h) for h in heights) == 0.0


@pytest.mark.slow
def test_softer_grains_lower_the_hop_as_simulate_on_the_scaled_set(
        poppy_params: ModelParams, poppy_plan: Plan, shutdown_after) -> None:
    points = pvt_points(poppy_plan.command())
    curve = resampled(points)
    nominal = simulate(poppy_params, curve).hop_height_m
    scaled = poppy_params.scaled({"terrain.resistive_stress_n_per_m3": 0.5})
    expected = simulate(scaled, curve).hop_height_m
    assert nominal is not None and expected is not None
    rig = configured(poppy_params, realtime=False, terrain_resistance_scale=0.5)
    shutdown_after(rig)
    stream(rig, points)
    hop = rig.plant_summary()["hop_height_m"]
    assert hop is not None
    assert hop < nominal - 1e-3  # softer grains absorb more of the thrust
    assert abs(hop - expected) < HOP_TOL_M


@pytest.mark.parametrize("name", sorted(MISMATCH_FACTORS))
def test_each_mismatch_factor_scales_its_parameter(poppy_params: ModelParams, name: str,
                                                   shutdown_after) -> None:
    rig = configured(poppy_params, **{name: 1.5})
    shutdown_after(rig)
    assert rig.model == poppy_params.scaled({MISMATCH_FACTORS[name]: 1.5})


def test_terrain_mismatch_on_rigid_ground_is_refused(rigid_params: ModelParams) -> None:
    rig = SimRig()
    with pytest.raises(SimRigConfigError, match="terrain_drag_scale.*rigid"):
        rig.on_configure(PluginConfig(rigid_params, "rigid", {"terrain_drag_scale": 2.0}))
    with pytest.raises(SimRigConfigError, match="unknown parameter 'servo_hz'"):
        rig.on_configure(PluginConfig(rigid_params, "rigid", {"servo_hz": 3000}))


def test_camera_frames_come_at_the_rate_with_the_pixel_noise_asked(
        rigid_params: ModelParams, shutdown_after) -> None:
    rate_hz, noise_px, mpp = 2000, 3.0, 2e-4
    rig = configured(rigid_params, realtime=False, camera_rate_hz=rate_hz,
                     camera_noise_px=noise_px, metres_per_pixel=mpp, seed=7)
    shutdown_after(rig)
    duration_s = 2.0
    points = [Segment(k, k * 0.01, 0.0 if k == 0 else 0.01, 0.0, 0.0)
              for k in range(int(duration_s / 0.01) + 1)]
    stream(rig, points)
    wait_until(lambda: rig.settled, "rest")
    frames = rig.take_camera_samples()
    times = np.asarray(frames.time_s)
    heights = np.asarray(frames.rod_height_m)
    n_expected = int(round(rig.read().state.time_s * rate_hz))  # type: ignore[union-attr]
    assert abs(len(times) - n_expected) <= 1 and len(times) >= duration_s * rate_hz
    assert np.allclose(np.diff(times), 1.0 / rate_hz, atol=1e-9)
    assert np.allclose(heights / mpp, np.round(heights / mpp), atol=1e-6)  # whole pixels
    expected_std = math.sqrt(noise_px**2 + 1.0 / 12.0) * mpp
    relative_se = 1.0 / math.sqrt(2.0 * len(heights))
    assert abs(np.std(heights) / expected_std - 1.0) < 5.0 * relative_se
    assert abs(np.mean(heights)) < 5.0 * expected_std / math.sqrt(len(heights))
    assert len(rig.take_camera_samples().time_s) == 0  # handed out once


def test_an_underrun_is_counted_and_the_actuator_holds(rigid_params: ModelParams,
                                                       shutdown_after) -> None:
    rig = configured(rigid_params, realtime=True)
    shutdown_after(rig)
    points = smooth_points(0.4, 0.004)[:21]  # the first 40 ms: rising, the rest never comes
    schedule = SegmentSchedule(0.002, 201, 0.4)
    assert rig.prepare_motion(schedule).ok
    assert rig.write(points).accepted == len(points)
    assert rig.start_motion().ok
    wait_until(lambda: rig.buffer_status().underruns > 0, "an underrun")
    status = rig.buffer_status()
    assert status.underruns == 1 and status.executed == len(points) and not status.motion_done
    first = rig.read().state
    assert first is not None and not first.in_motion and "underrun" in first.fault
    time.sleep(0.2)
    later = rig.read().state
    assert later is not None and later.time_s > first.time_s
    assert later.commanded_position_m == first.commanded_position_m == points[-1].position_m
    assert abs(later.position_m - points[-1].position_m) < 1e-3
    refused = rig.write(smooth_points(0.4, 0.004)[21:30])
    assert refused.status is ReturnType.ERROR and refused.accepted == 0
    assert rig.on_deactivate() is CallbackReturn.SUCCESS
    assert rig.read().state.fault == ""  # type: ignore[union-attr]


def test_fast_mode_waits_for_points_instead_of_underrunning(rigid_params: ModelParams,
                                                            shutdown_after) -> None:
    rig = configured(rigid_params, realtime=False)
    shutdown_after(rig)
    points = smooth_points(0.4, 0.004)
    stream(rig, points[:21], end=False)
    wait_until(lambda: rig.buffer_status().executed == 21, "the points given")
    time.sleep(0.1)
    status = rig.buffer_status()
    assert status.executed == 21 and status.underruns == 0
    state = rig.read().state
    assert state is not None and state.in_motion
    assert state.time_s == pytest.approx(points[20].time_s, abs=1e-9)
    sent = 21
    while sent < len(points):  # and on it goes
        sent += rig.write(points[sent:]).accepted
        time.sleep(0.001)
    assert rig.end_motion().ok
    wait_until(lambda: rig.buffer_status().motion_done, "motion_done")
    assert rig.buffer_status().executed == len(points)


def test_an_emergency_stop_from_another_thread_holds_the_position(
        rigid_params: ModelParams, shutdown_after) -> None:
    rig = configured(rigid_params, realtime=True)
    shutdown_after(rig)
    points = smooth_points(2.0, 0.01)
    schedule = SegmentSchedule(0.002, len(points), 2.0)
    assert rig.prepare_motion(schedule).ok
    sent = rig.write(points).accepted
    assert rig.start_motion().ok
    stopper = threading.Timer(0.3, rig.emergency_stop, args=("test stop",))
    stopper.start()
    deadline = time.monotonic() + WAIT_S
    while rig.read().state.in_motion:  # type: ignore[union-attr]
        sent += rig.write(points[sent:]).accepted
        time.sleep(0.002)
        assert time.monotonic() < deadline
    stopper.join()
    first = rig.read().state
    assert first is not None and "emergency stop: test stop" in first.fault
    executed = rig.buffer_status().executed
    time.sleep(0.2)
    later = rig.read().state
    assert later is not None and later.commanded_position_m == first.commanded_position_m
    assert rig.buffer_status().executed == executed < len(points)
    assert rig.write(points[sent:]).status is ReturnType.ERROR
    assert not rig.prepare_motion(schedule).ok  # latched until deactivated
    assert rig.on_deactivate() is CallbackReturn.SUCCESS
    assert rig.on_activate() is CallbackReturn.SUCCESS
    assert rig.prepare_motion(schedule).ok


def test_bad_segments_are_refused_and_change_nothing(rigid_params: ModelParams,
                                                     shutdown_after) -> None:
    rig = configured(rigid_params, realtime=False)
    shutdown_after(rig)
    points = smooth_points(0.1, 0.002)
    assert rig.prepare_motion(SegmentSchedule(0.002, len(points), 0.1)).ok
    bad_cases: Mapping[str, list[Segment]] = {
        "NaN": [points[0], Segment(1, 0.002, 0.002, math.nan, 0.0)],
        "index": [points[0], Segment(2, 0.002, 0.002, 0.0, 0.0)],
        "whole number of ms": [points[0], Segment(1, 0.0015, 0.0015, 0.0, 0.0)],
        "previous point's": [points[0], Segment(1, 0.003, 0.002, 0.0, 0.0)],
    }
    for words, segments in bad_cases.items():
        result = rig.write(segments)
        assert result.status is ReturnType.ERROR and result.accepted == 0, words
        assert words in result.message
        assert rig.buffer_status().free_slots == 32
    assert not rig.start_motion().ok  # nothing was taken: no point 0
    assert rig.write(points[:40]).accepted == 32  # at most the free slots
    assert rig.buffer_status().free_slots == 0
    assert rig.write(points[32:]).accepted == 0


@pytest.mark.slow
def test_the_executor_streams_a_plan_through_the_sim_rig(poppy_params: ModelParams,
                                                         poppy_plan: Plan) -> None:
    """The whole chain (HardwareComponent, Executor, its streamer) on the sim in fast mode:
    the hop is simulate()'s on the curve of the points, as when the test streams itself."""
    expected = simulate(poppy_params, resampled(pvt_points(poppy_plan.command()))).hop_height_m
    assert expected is not None
    component = HardwareComponent("sim", watchdog_timeout_s=5.0)
    try:
        assert component.configure(poppy_params, "poppy_seeds", {"realtime": False}).ok
        assert component.activate().ok
        result = Executor(component).execute(poppy_plan)
        assert result.status is ExecutionStatus.SUCCEEDED, result.message
        assert result.segments_sent == result.segments_total == len(
            pvt_points(poppy_plan.command()))
        assert result.underruns == 0 and result.late_segments == 0
        rig = component.plugin
        assert isinstance(rig, SimRig)
        hop = rig.plant_summary()["hop_height_m"]
        assert hop is not None and abs(hop - expected) < HOP_TOL_M
        camera = component.camera()
        assert camera is not None
        assert max(camera.take_camera_samples().rod_height_m) >= hop - 1e-4
    finally:
        component.shutdown()


def test_a_real_time_jump_through_the_executor_succeeds(rigid_params: ModelParams) -> None:
    """Paced on the wall clock (a deep buffer, so a loaded test machine cannot drain it)."""
    component = HardwareComponent("sim", watchdog_timeout_s=5.0)
    try:
        assert component.configure(rigid_params, "rigid", {"buffer_depth": 128}).ok
        assert component.activate().ok
        plan = short_plan(rigid_params, duration_s=0.3, amplitude_m=0.005)
        result = Executor(component).execute(plan)
        assert result.status is ExecutionStatus.SUCCEEDED, result.message
        assert result.underruns == 0 and result.missed_segments == 0
        assert component.buffer_status().motion_done
        state = component.read().state
        assert state is not None and not state.in_motion
        assert state.commanded_position_m == pytest.approx(plan.landing_z_d[-1], abs=1e-12)
    finally:
        component.shutdown()


def test_the_same_seed_gives_the_same_camera_frames(rigid_params: ModelParams,
                                                    shutdown_after) -> None:
    points = [Segment(k, k * 0.01, 0.0 if k == 0 else 0.01, 0.0, 0.0) for k in range(21)]
    frames = []
    for seed in (3, 3, 4):
        rig = configured(rigid_params, realtime=False, camera_noise_px=2.0, seed=seed)
        shutdown_after(rig)
        stream(rig, points)
        for _ in range(5):
            rig.read()  # reads draw sensor noise from their own stream
        wait_until(lambda rig=rig: rig.settled, "rest")
        frames.append(rig.take_camera_samples().rod_height_m)
    n = min(len(f) for f in frames)
    assert n >= 200
    assert list(frames[0][:n]) == list(frames[1][:n])
    assert list(frames[0][:n]) != list(frames[2][:n])


def test_an_abort_within_a_long_segment_holds_within_a_few_servo_steps(
        rigid_params: ModelParams, shutdown_after) -> None:
    """100 ms segments go to the plant in servo-step pieces: the hold comes where the
    drive was (a few steps later at most), not at the end of the segment."""
    rig = configured(rigid_params, realtime=True)
    shutdown_after(rig)
    points = smooth_points(1.0, 0.01, segment_s=0.1)  # rising for 0.5 s
    assert rig.prepare_motion(SegmentSchedule(0.1, len(points), 1.0)).ok
    assert rig.write(points).accepted == len(points)
    assert rig.start_motion().ok
    wait_until(lambda: rig.read().state.time_s >= 0.25, "a quarter second")  # type: ignore[union-attr]
    before = rig.read().state
    assert rig.emergency_stop("test").ok
    assert before is not None and before.time_s < 0.3  # still inside the segment to 0.3 s
    wait_until(lambda: not rig.read().state.in_motion, "the stop")  # type: ignore[union-attr]
    held = rig.read().state.commanded_position_m  # type: ignore[union-attr]
    # When the held position was commanded: bisection on the rising PVT curve.
    curve = resampled(points)
    lo, hi = 0.0, 0.5
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(curve.evaluate(np.array([mid]))[0][0]) < held else (lo, mid)
    servo_step_s = 1.0 / 3000
    assert before.time_s - servo_step_s <= lo <= before.time_s + 0.02  # a segment is 0.1 s
