"""The ros2_control bridge's ROS-free half: segments as trajectory points, JTC's spline,
JTC's checks of a trajectory, and the tracking monitor (on made-up times: no clock)."""

from __future__ import annotations

import pytest

from terrain_jump.hardware.interface import Segment
from terrain_jump.hardware.ros2_control import (
    SplineTrajectory,
    TrackingMonitor,
    TrajectoryPoint,
    duration_parts,
    message_bytes,
    trajectory_points,
    validate_trajectory,
)


def cubic(t: float) -> tuple[float, float]:
    """p(t) = 1 + 2 t - 3 t^2 + 4 t^3 and its derivative."""
    return 1.0 + 2.0 * t - 3.0 * t**2 + 4.0 * t**3, 2.0 - 6.0 * t + 12.0 * t**2


def test_points_are_relative_to_the_joint_at_the_start_and_scaled() -> None:
    segments = [Segment(0, 0.0, 0.0, 0.10, 0.0), Segment(1, 0.01, 0.01, 0.12, 2.0),
                Segment(2, 0.02, 0.01, 0.11, -1.0)]
    points = trajectory_points(segments, start_position=3.0, z0_m=0.10, units_per_m=100.0)
    assert [p.time_from_start_s for p in points] == [0.0, 0.01, 0.02]
    # 3 + (z - 0.1) * 100: 3, 5, 4 rad; velocities scaled alike, the last one 0 (held)
    assert [p.position for p in points] == pytest.approx([3.0, 5.0, 4.0])
    assert [p.velocity for p in points] == pytest.approx([0.0, 200.0, 0.0])


def test_the_spline_through_positions_and_velocities_of_a_cubic_is_that_cubic() -> None:
    times = [0.0, 0.13, 0.2, 0.5, 0.61]
    points = [TrajectoryPoint(t, *cubic(t)) for t in times]
    spline = SplineTrajectory(points)
    for t in (0.05, 0.13, 0.17, 0.33, 0.6):
        assert spline.sample(t) == pytest.approx(cubic(t), abs=1e-12)
    assert spline.sample(1.0) == (pytest.approx(cubic(0.61)[0]), 0.0)  # held at the end


def test_positions_only_are_interpolated_linearly() -> None:
    spline = SplineTrajectory([TrajectoryPoint(0.0, 0.0), TrajectoryPoint(2.0, 4.0)])
    assert spline.sample(0.5) == pytest.approx((1.0, 2.0))


def test_before_the_first_point_the_controller_goes_there_from_its_state() -> None:
    # From (0, 0) at t = 0 to (1, 0) at t = 1: the cubic 3 t^2 - 2 t^3.
    spline = SplineTrajectory([TrajectoryPoint(1.0, 1.0, 0.0), TrajectoryPoint(2.0, 1.0, 0.0)],
                              start=(0.0, 0.0))
    assert spline.sample(0.5) == pytest.approx((0.5, 1.5))
    assert spline.points_reached(0.99) == 0 and spline.points_reached(1.0) == 1


def test_jtc_checks_in_its_own_words() -> None:
    good = [TrajectoryPoint(0.0, 0.0, 0.0), TrajectoryPoint(0.1, 0.1, 0.0)]
    assert validate_trajectory(["hop"], good, ["hop"]) == ""
    assert validate_trajectory(["hop"], [], ["hop"]) == ""  # empty: stop and hold
    assert validate_trajectory(["knee"], good, ["hop"]) == (
        "Incoming joint knee doesn't match the controller's joints.")
    assert validate_trajectory(["hop"], good, ["hop", "knee"]) == (
        "Joints on incoming trajectory don't match the controller joints.")
    assert validate_trajectory(["hop"], good, ["hop", "knee"],
                               allow_partial_joints_goal=True) == ""
    moving = [TrajectoryPoint(0.0, 0.0, 0.0), TrajectoryPoint(0.1, 0.1, 0.5)]
    assert validate_trajectory(["hop"], moving, ["hop"]).startswith(
        "Velocity of last trajectory point of joint hop is not zero")
    repeated = [TrajectoryPoint(0.1, 0.0, 0.0), TrajectoryPoint(0.1, 0.1, 0.0)]
    assert "Time between points 0 and 1 is not strictly increasing" in validate_trajectory(
        ["hop"], repeated, ["hop"])


def test_durations_split_into_seconds_and_nanoseconds() -> None:
    assert duration_parts(1.25) == (1, 250_000_000)
    assert duration_parts(0.0) == (0, 0)


def test_the_message_grows_by_two_aligned_doubles_a_point() -> None:
    # a point: 4 lengths (4 bytes each), a position and a velocity (8 each, aligned to 8:
    # 4 bytes of padding before each), a Duration (8): 48 bytes (the whole size against
    # rclpy's own serialisation is in tests/nodes)
    assert message_bytes(12, ["hop"]) - message_bytes(10, ["hop"]) == 2 * (4 * 4 + 2 * 4 + 2 * 8
                                                                          + 8)


def monitor(**overrides: float) -> TrackingMonitor:
    # a ramp of 1 unit/s over 1 s, sent at t = 100 s
    ramp = SplineTrajectory([TrajectoryPoint(0.0, 0.0, 1.0), TrajectoryPoint(1.0, 1.0, 0.0)])
    settings = dict(state_timeout_s=0.2, path_tolerance=0.05, goal_tolerance=0.01,
                    goal_time_tolerance_s=0.5)
    settings.update(overrides)
    return TrackingMonitor(ramp, 100.0, **settings)


def test_a_joint_that_follows_ends_done() -> None:
    m = monitor()
    ramp = m.trajectory
    for k in range(0, 110):
        t = 100.0 + k * 0.01
        verdict = m.update(t, t, ramp.sample(k * 0.01)[0])
        assert verdict.error == ""
    assert verdict.done and verdict.executed == 2


def test_a_joint_that_stays_put_is_an_error_after_the_state_timeout() -> None:
    m = monitor()
    errors = []
    for k in range(0, 100):
        t = 100.0 + k * 0.01
        verdict = m.update(t, t, 0.0)  # JointState keeps coming, the joint does not move
        errors.append(verdict.error)
    # off by more than 0.05 from t = 0.05 s on, for more than 0.2 s: first error at 0.26 s
    first = next(k for k, e in enumerate(errors) if e)
    assert 25 <= first <= 27
    assert "the joint does not follow the trajectory" in errors[first]


def test_no_joint_state_is_an_error_and_a_joint_short_of_the_goal_too() -> None:
    m = monitor()
    assert m.update(100.0, 100.0, 0.0).error == ""
    assert "no JointState of the joint" in m.update(100.3, 100.0, 0.0).error
    m = monitor(path_tolerance=10.0)
    assert m.update(101.2, 101.2, 0.9).error == ""  # 0.2 s after the end, not there yet
    assert "did not reach the last point" in m.update(101.6, 101.6, 0.9).error


def test_a_joint_that_never_moves_under_a_short_stroke_is_an_error() -> None:
    # out to 0.2 and back within 0.2 s, shorter than the state timeout of 0.3 s: the path
    # check alone would pass a joint that stood still, and so would the goal (= the start)
    stroke = SplineTrajectory([TrajectoryPoint(0.0, 0.0, 0.0), TrajectoryPoint(0.1, 0.2, 0.0),
                               TrajectoryPoint(0.2, 0.0, 0.0)])
    m = TrackingMonitor(stroke, 0.0, state_timeout_s=0.3, path_tolerance=0.05,
                        goal_tolerance=0.01, goal_time_tolerance_s=1.0)
    verdicts = [m.update(k * 0.01, k * 0.01, 0.0) for k in range(60)]
    assert not any(v.done for v in verdicts)
    errors = [v.error for v in verdicts if v.error]
    assert errors and "it moved 0 from where it started" in errors[0]
