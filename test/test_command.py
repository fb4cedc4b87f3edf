# SPDX-License-Identifier: Apache-2.0
"""
Commands and trajectories through the joint (``ujoint_ros.command``), pure: no ROS.

The trajectories are checked as joint_trajectory_controller would play them, with splines
that scipy builds (``BPoly.from_derivatives``: the Hermite polynomial through positions and
velocities, and accelerations too; ``np.interp`` for positions alone), not the package's own
polynomials, on a grid far denser than the conversion's own checks.
"""

import math

import numpy as np
import pytest
from scipy.interpolate import BPoly
from ujoint_ros.command import (CommandConverter, CUBIC, evaluate, input_trajectory,
                                interpolation, LINEAR, QUINTIC, trajectory)
from ujoint_ros.model import CardanJoint

A30 = math.radians(30.0)
INERTIA = (2.0e-4, 3.8e-4, 2.0e-4)
TWO_PI = 2.0 * math.pi


def scipy_spline(traj):
    """Return f(t) -> position of a trajectory as joint_trajectory_controller interpolates it."""
    if traj.velocities is None:
        return lambda t: np.interp(t, traj.times, traj.positions)
    columns = [traj.positions, traj.velocities]
    if traj.accelerations is not None:
        columns.append(traj.accelerations)
    spline = BPoly.from_derivatives(traj.times, np.column_stack(columns))
    return spline


def scipy_rates(traj):
    """Return position, velocity, acceleration functions of a Hermite trajectory (scipy)."""
    columns = [traj.positions, traj.velocities]
    if traj.accelerations is not None:
        columns.append(traj.accelerations)
    spline = BPoly.from_derivatives(traj.times, np.column_stack(columns))
    return spline, spline.derivative(1), spline.derivative(2)


def dense_error(joint, output, converted, offset, bend=None, per_segment=400):
    """Return max |output spline - joint(input spline)| (rad) on a dense grid, by scipy."""
    t = np.unique(np.concatenate([np.linspace(a, b, per_segment) for a, b in zip(
        converted.times[:-1], converted.times[1:])]))
    wanted = scipy_spline(output)(t)
    if converted.velocities is None:
        phi1 = np.interp(t, converted.times, converted.positions)
        # A line between two points: its speed, no acceleration (as the controller commands).
        omega1 = np.zeros_like(t)
        epsilon1 = np.zeros_like(t)
    else:
        p, v, a = scipy_rates(converted)
        phi1, omega1, epsilon1 = p(t), v(t), a(t)
    keywords = {}
    if bend is not None:
        keywords = dict(zip(('shaft_angle', 'shaft_angle_rate', 'shaft_angle_acceleration'),
                            bend(t)))
    mapped = joint.solve(phi1 - offset, omega1, epsilon1, **keywords).output_angle
    return np.abs(mapped - wanted).max()


def uniform_output(kind, speed=TWO_PI, duration=2.0, points=9):
    t = np.linspace(0.0, duration, points)
    p = speed * t
    v = np.full_like(t, speed) if kind != LINEAR else None
    a = np.zeros_like(t) if kind == QUINTIC else None
    return trajectory(t, p, v, a)


def moving_bend(t):
    t = np.asarray(t, dtype=float)
    return (0.45 + 0.15 * np.sin(2.0 * t), 0.3 * np.cos(2.0 * t), -0.6 * np.sin(2.0 * t))


@pytest.mark.parametrize('kind', [LINEAR, CUBIC, QUINTIC])
@pytest.mark.parametrize('beta', [0.0, 1.0, 0.5 * math.pi])
@pytest.mark.parametrize('bend', [None, moving_bend], ids=['fixed', 'moving'])
def test_converted_trajectory_maps_within_tolerance_between_points(kind, beta, bend):
    joint = CardanJoint(A30, beta, INERTIA)
    output = uniform_output(kind)
    tolerance = 1e-4
    converted, offset, error = input_trajectory(joint, output, tolerance, bend=bend)
    assert interpolation(converted) == kind
    assert error <= tolerance
    # Points were added (the joint's image of a spline is no spline), at whole nanoseconds,
    # and every output point is still there.
    assert converted.times.size > output.times.size
    ns = converted.times * 1e9
    np.testing.assert_allclose(ns, np.round(ns), atol=1e-3)
    assert np.all(np.diff(converted.times) > 0.0)
    assert set(output.times) <= set(converted.times)
    assert dense_error(joint, output, converted, offset, bend) <= tolerance


def test_a_tighter_tolerance_adds_points_and_holds():
    joint = CardanJoint(A30, 0.3, INERTIA)
    output = uniform_output(QUINTIC, duration=4.0)
    counts = []
    for tolerance in (1e-3, 1e-5, 1e-7):
        converted, offset, _ = input_trajectory(joint, output, tolerance)
        assert dense_error(joint, output, converted, offset) <= tolerance
        counts.append(converted.times.size)
    assert counts[0] < counts[1] < counts[2]


def test_each_point_is_the_exact_inverse_of_the_output_spline():
    joint = CardanJoint(0.7, 0.2, INERTIA)
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.2, 0.5, 8)) - 0.2
    output = trajectory(t, np.cumsum(rng.normal(0.0, 1.0, 8)), rng.normal(0.0, 2.0, 8),
                        rng.normal(0.0, 3.0, 8), rng.normal(0.0, 1.0, 8))
    converted, offset, _ = input_trajectory(joint, output, 1e-6)
    p, v, a = scipy_rates(output)
    effort = np.interp(converted.times, output.times, output.efforts)
    forward = joint.solve(converted.positions - offset, converted.velocities,
                          converted.accelerations, converted.efforts)
    np.testing.assert_allclose(forward.output_angle, p(converted.times), atol=1e-10)
    np.testing.assert_allclose(forward.output_speed, v(converted.times), atol=1e-9)
    np.testing.assert_allclose(forward.output_acceleration, a(converted.times), atol=1e-7)
    np.testing.assert_allclose(forward.output_torque, effort, atol=1e-10)


def test_uniform_output_speed_needs_a_motor_speed_between_cos_a_and_its_inverse():
    joint = CardanJoint(A30, 0.0)
    converted, _, _ = input_trajectory(joint, uniform_output(QUINTIC), 1e-6)
    ratio = converted.velocities / TWO_PI
    # omega1 = omega2 / f, f in [cos a, 1/cos a]: the motor's speed swings the other way.
    assert ratio.min() == pytest.approx(math.cos(A30), rel=1e-3)
    assert ratio.max() == pytest.approx(1.0 / math.cos(A30), rel=1e-3)


def test_turn_count_is_kept_from_the_reference_and_never_wrapped():
    joint = CardanJoint(A30, 0.4)
    output = uniform_output(CUBIC, duration=5.0, points=11)   # five output turns
    reference = 41.0 * TWO_PI + 0.2
    converted, offset, _ = input_trajectory(joint, output, 1e-4, reference_angle=reference)
    assert offset == pytest.approx(41.0 * TWO_PI)
    assert abs(converted.positions[0] - reference) < math.pi
    assert np.all(np.diff(converted.positions) > 0.0)
    assert converted.positions[-1] - converted.positions[0] == pytest.approx(5 * TWO_PI)


def test_single_point_trajectory_is_converted_alone():
    joint = CardanJoint(A30)
    converted, offset, error = input_trajectory(joint, trajectory([1.5], [0.3], [1.0]), 1e-4)
    assert converted.times.tolist() == [1.5] and error == 0.0
    forward = joint.solve(float(converted.positions[0]), float(converted.velocities[0]))
    assert forward.output_angle == pytest.approx(0.3, abs=1e-12)
    assert forward.output_speed == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize('arguments, words', [
    (([0.0, 0.0], [0.0, 1.0]), 'increase strictly'),
    (([0.0, 1.0], [0.0, math.nan]), 'positions must be finite'),
    (([0.0, 1.0], [0.0, 1.0], None, [0.0, 0.0]), 'accelerations need velocities'),
    (([0.0, 1.0], [0.0, 1.0], [1.0]), 'velocities has 1 values for 2 points'),
    (([], []), 'at least one point'),
])
def test_bad_trajectories_are_refused_naming_the_problem(arguments, words):
    with pytest.raises(ValueError, match=words):
        trajectory(*arguments)


def test_a_tolerance_that_cannot_be_met_within_max_points_is_refused():
    joint = CardanJoint(A30)
    with pytest.raises(ValueError, match='misses the tolerance'):
        input_trajectory(joint, uniform_output(LINEAR), 1e-9, max_points=50)


def test_evaluate_follows_the_controllers_quintic():
    output = trajectory([0.0, 1.0, 3.0], [0.0, 1.0, -1.0], [0.5, 0.0, 2.0], [0.0, -1.0, 3.0])
    t = np.linspace(0.0, 3.0, 301)
    p, v, a = evaluate(output, t)
    sp, sv, sa = scipy_rates(output)
    np.testing.assert_allclose(p, sp(t), atol=1e-12)
    np.testing.assert_allclose(v, sv(t), atol=1e-11)
    np.testing.assert_allclose(a, sa(t), atol=1e-10)


# --- Single commands. ---

def test_position_command_keeps_the_measured_turn_and_converts_speed_and_effort():
    joint = CardanJoint(A30, 0.6, INERTIA)
    converter = CommandConverter(joint)
    converter.measured(0.0, -12.0 * TWO_PI + 3.0, 0.0)
    command = converter.convert(0.01, position=3.1, velocity=4.0, effort=1.5)
    assert converter.offset == pytest.approx(-12.0 * TWO_PI)
    assert abs(command.position - (-12.0 * TWO_PI + 3.0)) < math.pi
    state = joint.solve_input(3.1, 4.0, 0.0)
    forward = joint.solve(command.position - converter.offset, command.velocity,
                          state.input_acceleration, command.effort)
    assert forward.output_angle == pytest.approx(3.1, abs=1e-12)
    assert forward.output_speed == pytest.approx(4.0, abs=1e-12)
    assert forward.output_torque == pytest.approx(1.5, abs=1e-12)
    # The offset stays: a later command many turns on is not wrapped back.
    later = converter.convert(0.02, position=3.1 + 20.0 * TWO_PI)
    assert later.position - command.position == pytest.approx(20.0 * TWO_PI)


def test_velocity_command_is_converted_at_the_motors_angle():
    joint = CardanJoint(A30, 0.0)
    converter = CommandConverter(joint)
    assert converter.source == 'none'
    first = converter.convert(0.0, velocity=2.0)   # at phi1 = 0: f = cos a
    assert first.position is None and first.effort is None
    assert first.velocity == pytest.approx(2.0 / math.cos(A30), rel=1e-12)
    assert converter.source == 'last command'
    # Dead reckoning from the last command: at t = 0.5 s the motor is at phi1 = omega1 * 0.5.
    second = converter.convert(0.5, velocity=2.0)
    phi1 = first.velocity * 0.5
    assert second.angle == pytest.approx(phi1)
    assert joint.solve(phi1, second.velocity).output_speed == pytest.approx(2.0, rel=1e-12)
    # A measured motor takes over.
    converter.measured(0.6, 0.5 * math.pi, 1.0)
    third = converter.convert(0.6, velocity=2.0)
    assert converter.source == 'measured input'
    assert third.velocity == pytest.approx(2.0 * math.cos(A30), rel=1e-12)


def test_effort_alone_is_converted_at_the_motors_speed():
    joint = CardanJoint(A30, 0.0, INERTIA)
    converter = CommandConverter(joint)
    converter.measured(0.0, 0.3, 5.0)
    command = converter.convert(0.0, effort=2.0)
    assert command.position is None and command.velocity is None
    state = joint.solve_input(joint.solve(0.3, 5.0).output_angle,
                              joint.solve(0.3, 5.0).output_speed, 0.0)
    forward = joint.solve(0.3, 5.0, state.input_acceleration, command.effort)
    assert forward.output_torque == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize('fields, words', [
    ({}, 'needs a position'), ({'position': math.inf}, 'position must be finite'),
    ({'velocity': math.nan}, 'velocity must be finite')])
def test_bad_commands_are_refused(fields, words):
    with pytest.raises(ValueError, match=words):
        CommandConverter(CardanJoint(A30)).convert(0.0, **fields)


def test_moving_bend_command_round_trips():
    joint = CardanJoint(A30, 0.2, INERTIA)
    converter = CommandConverter(joint)
    bend = (0.7, 0.4, -1.0)
    command = converter.convert(0.0, position=1.0, velocity=3.0, bend=bend)
    forward = joint.solve(command.position, command.velocity, 0.0, shaft_angle=bend[0],
                          shaft_angle_rate=bend[1], shaft_angle_acceleration=bend[2])
    assert forward.output_angle == pytest.approx(1.0, abs=1e-12)
    assert forward.output_speed == pytest.approx(3.0, abs=1e-12)


def test_a_reference_is_not_advanced_across_a_stamp_of_another_clock():
    joint = CardanJoint(A30, 0.0)
    converter = CommandConverter(joint)
    converter.measured(1.0, 0.25, 3.0)
    assert converter.reference(1.5) == pytest.approx((0.25 + 1.5, 3.0))
    # A wall-clock stamp beside a sim-time one, or a stamp before the measurement: not advanced.
    assert converter.reference(1.7e9) == (0.25, 3.0)
    assert converter.reference(0.5) == (0.25, 3.0)
