# SPDX-License-Identifier: Apache-2.0
"""
The driveline model against an independent 3-D pin computation and the classical cases.

The reference (test/driveline_reference.py) shares no code with ujoint_ros: it solves each
shaft's angle from the pins' orthogonality with scipy's root finding and Rotation.
"""

import math
from pathlib import Path

from driveline_reference import PinChain, random_driveline
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from ujoint_ros.driveline import Driveline, DrivelineError
from ujoint_ros.model import CardanJoint

EXAMPLE = Path(__file__).resolve().parent.parent / 'config' / 'driveline_example.yaml'


def bend_plane_normals(points):
    axes = [b - a for a, b in zip(points[:-1], points[1:])]
    return [np.cross(u, v) / np.linalg.norm(np.cross(u, v)) for u, v in zip(axes, axes[1:])]


def random_pair(seed):
    """Return (rng, Driveline, PinChain) of one random non-planar three-joint driveline."""
    rng = np.random.default_rng(seed)
    points, yoke, phasing = random_driveline(rng)
    return rng, Driveline(points, yoke, phasing), PinChain(points, yoke, phasing)


@pytest.mark.parametrize('seed', range(8))
def test_every_shaft_angle_equals_the_pin_computation_on_random_nonplanar_drivelines(seed):
    rng, line, reference = random_pair(seed)
    normals = bend_plane_normals(line.points)
    assert abs(np.dot(normals[0], normals[1])) < 0.999, 'the draw is not non-planar'
    for phi1 in rng.uniform(-7.0, 7.0, 4):
        expected = reference.angles(phi1)
        got = line.solve(float(phi1), 1.0).angle
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize('seed', range(4))
def test_each_cross_holds_the_two_pins_of_the_pin_computation(seed):
    rng, line, reference = random_pair(100 + seed)
    phi1 = float(rng.uniform(-4.0, 4.0))
    s = line.solve(phi1, 1.0)
    pins = reference.cross_pins(reference.angles(phi1))
    for quaternion, (first, second) in zip(s.cross_quaternion, pins):
        cross = Rotation.from_quat(quaternion).as_matrix()
        # Lines: the cross's x is the pin on shaft i, its z the pin on shaft i+1.
        assert abs(abs(np.dot(cross[:, 0], first)) - 1.0) < 1e-9
        assert abs(abs(np.dot(cross[:, 2], second)) - 1.0) < 1e-9
        assert abs(np.dot(first, second)) < 1e-9


@pytest.mark.parametrize('seed', range(3))
def test_shaft_speeds_and_accelerations_are_the_pin_computations_derivatives(seed):
    rng, line, reference = random_pair(200 + seed)
    phi1, h = float(rng.uniform(-3.0, 3.0)), 1e-4
    before, at, after = (reference.angles(phi1 + d) for d in (-h, 0.0, h))
    omega1 = 2.5
    s = line.solve(phi1, omega1, 0.0)
    # At constant input speed, d/dt = omega1 d/dphi1.
    np.testing.assert_allclose(s.speed, omega1 * (after - before) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(s.acceleration,
                               omega1 ** 2 * (after - 2 * at + before) / h ** 2, atol=1e-4)


def in_plane(bends, signs):
    """Return the points of a driveline bent in the y-z plane by ``bends`` (rad), left/right."""
    direction, heading, points = np.array([0.0, 0.0, 1.0]), 0.0, [np.zeros(3)]
    points.append(points[-1] + 0.5 * direction)
    for bend, sign in zip(bends, signs):
        heading += sign * bend
        direction = np.array([0.0, math.sin(heading), math.cos(heading)])
        points.append(points[-1] + 0.7 * direction)
    return np.array(points)


@pytest.mark.parametrize('arrangement, signs', [('Z', (1, -1)), ('W', (1, 1))])
@pytest.mark.parametrize('bend_deg', [5.0, 20.0, 40.0])
def test_w_and_z_arrangements_in_phase_turn_at_constant_velocity(arrangement, signs, bend_deg):
    bend = math.radians(bend_deg)
    points = in_plane((bend, bend), signs)
    line = Driveline(points, [1.0, 0.0, 0.0], [0.0])
    phi1 = np.linspace(-7.0, 7.0, 1001)
    s = line.solve(phi1, 3.0)
    np.testing.assert_allclose(s.speed[:, -1], 3.0, rtol=0, atol=3e-12)
    np.testing.assert_allclose(s.angle[:, -1], phi1, rtol=0, atol=1e-12)
    assert np.abs(s.acceleration[:, -1]).max() < 1e-11
    # ... and the intermediate shaft does not.
    assert np.ptp(s.speed[:, 1]) > 3.0 * 0.5 * (1.0 / math.cos(bend) - math.cos(bend))
    reference = PinChain(points, [1.0, 0.0, 0.0], [0.0])
    assert abs(reference.angles(2.3)[-1] - 2.3) < 1e-9


def two_planes(rng, bend):
    """Return points of two equal bends in planes turned by a random angle about shaft 2."""
    u1 = np.array([0.0, 0.0, 1.0])
    u2 = np.array([0.0, math.sin(bend), math.cos(bend)])
    # Shaft 3 leaves shaft 2 as shaft 2 leaves shaft 1 (a Z), the bend turned about u2.
    mirror = Rotation.from_rotvec(u2 * math.pi).apply(u1)   # u1 reflected through u2: a W
    turned = Rotation.from_rotvec(u2 * rng.uniform(0.3, 2.8)).apply(mirror)
    p = [np.zeros(3), 0.4 * u1]
    p.append(p[-1] + 0.9 * u2)
    p.append(p[-1] + 0.6 * turned)
    return np.array(p)


@pytest.mark.parametrize('seed', range(4))
def test_equal_bends_in_two_planes_are_constant_velocity_exactly_when_phased_as_the_planes(
        seed):
    rng = np.random.default_rng(300 + seed)
    bend = math.radians(rng.uniform(5.0, 35.0))
    points = two_planes(rng, bend)
    normals = bend_plane_normals(points)
    assert abs(np.dot(normals[0], normals[1])) < 0.99
    line = Driveline(points, rng.normal(size=3), [0.0])
    np.testing.assert_allclose(line.bends, (bend, bend), atol=1e-12)
    rotation, = line.plane_rotations()
    phi1 = np.linspace(-4.0, 4.0, 801)
    for phasing in (rotation, rotation + math.pi, rotation - math.pi):
        s = line.with_phasing([phasing]).solve(phi1, 2.0)
        np.testing.assert_allclose(s.speed[:, -1], 2.0, rtol=0, atol=2e-12)
        reference = PinChain(points, line.shaft_frames[0][:, 0], [phasing])
        assert abs(reference.angles(1.7)[-1] - 1.7) < 1e-9
    single_swing = 1.0 / math.cos(bend) - math.cos(bend)
    for offset in (0.05, 0.4, -1.0, 1.5):
        s = line.with_phasing([rotation + offset]).solve(phi1, 1.0)
        # A phasing error d leaves a swing of about 2 tan a sin a |sin d| (small angles).
        assert np.ptp(s.speed[:, -1]) > 0.5 * single_swing * abs(math.sin(offset))


def test_plane_rotation_is_measured_from_the_first_bend_plane_about_the_intermediate_shaft():
    rng = np.random.default_rng(7)
    points = two_planes(rng, math.radians(15.0))
    line = Driveline(points, [1.0, 0.0, 0.0], [0.0])
    rotation, = line.plane_rotations()
    n1, n2 = bend_plane_normals(points)
    u2 = (points[2] - points[1]) / np.linalg.norm(points[2] - points[1])
    turned = Rotation.from_rotvec(u2 * rotation).apply(n1)
    assert abs(abs(np.dot(turned, n2)) - 1.0) < 1e-12


def test_the_chain_equals_chained_single_joint_models_with_their_torques():
    line = Driveline.from_file(EXAMPLE, cross_inertia=(2e-4, 3.8e-4, 2e-4))
    rng = np.random.default_rng(5)
    phi, omega, epsilon, torque = rng.uniform(-5, 5, 50), rng.uniform(-40, 40, 50), \
        rng.uniform(-100, 100, 50), rng.uniform(-20, 20, 50)
    s = line.solve(phi, omega, epsilon, torque)
    state = (phi, omega, epsilon, torque)
    for i, (a, b) in enumerate(zip(line.bends, line.yoke_phases)):
        joint = CardanJoint(a, b, (2e-4, 3.8e-4, 2e-4))
        out = joint.solve(*state)
        state = (out.output_angle, out.output_speed, out.output_acceleration, out.output_torque)
        for field, value in zip(('angle', 'speed', 'acceleration', 'torque'), state):
            np.testing.assert_allclose(getattr(s, field)[:, i + 1], value, rtol=1e-12,
                                       atol=1e-12, err_msg=field)
    # One float sample gives the same numbers as the arrays.
    one = line.solve(float(phi[3]), float(omega[3]), float(epsilon[3]), float(torque[3]))
    np.testing.assert_allclose(one.angle, s.angle[3], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(one.cross_quaternion, s.cross_quaternion[3], atol=1e-14)


def test_shaft_inertias_take_their_torque_as_the_energy_balance_says():
    """tau_0 omega_0 - T_load omega_end = d/dt (shafts' and crosses' kinetic energy)."""
    inertia = (0.01, 0.03, 0.02, 0.005)
    cross = (2e-4, 3.8e-4, 2e-4)
    line = Driveline.from_file(EXAMPLE, shaft_inertia=inertia, cross_inertia=cross)
    t = np.linspace(0.0, 2.0, 200001)
    dt = t[1] - t[0]
    phi = 3.0 * t + 0.8 * np.sin(2.0 * t)
    omega = 3.0 + 1.6 * np.cos(2.0 * t)
    epsilon = -3.2 * np.sin(2.0 * t)
    s = line.solve(phi, omega, epsilon, 7.0 + np.cos(t))
    energy = 0.5 * (np.asarray(inertia) * s.speed ** 2).sum(axis=-1) + sum(
        j.kinetic_energy for j in s.joints)
    power = s.torque[:, 0] * s.speed[:, 0] - s.load_torque * s.speed[:, -1]
    np.testing.assert_allclose(np.gradient(energy, dt)[1:-1], power[1:-1], rtol=0, atol=1e-6)
    assert np.abs(s.torque[:, 0] - s.load_torque).max() > 0.1   # the inertias matter


def test_a_bend_at_the_lock_or_a_bad_file_is_refused_with_its_name(tmp_path):
    with pytest.raises(DrivelineError, match='joint 1'):
        Driveline([[0, 0, 0], [0, 0, 1], [0, 1, 1]], [1, 0, 0])
    with pytest.raises(DrivelineError, match='along the input shaft'):
        Driveline([[0, 0, 0], [0, 0, 1], [0, 0.1, 2]], [0, 0, 2])
    with pytest.raises(DrivelineError, match='phasing'):
        Driveline([[0, 0, 0], [0, 0, 1], [0, 0.1, 2], [0, 0.1, 3]], [1, 0, 0], [])
    bad = tmp_path / 'bad.yaml'
    bad.write_text('driveline: {points: [[0, 0, 0], [1, 0, 0]], input_yoke: [0, 0, 1]}\n')
    with pytest.raises(DrivelineError, match=str(bad)):
        Driveline.from_file(bad)
    with pytest.raises(DrivelineError, match='missing.yaml'):
        Driveline.from_file(tmp_path / 'missing.yaml')


def test_the_example_is_three_joints_in_more_than_one_plane():
    line = Driveline.from_file(EXAMPLE)
    assert len(line.joints) == 3 and line.shaft_count == 4
    normals = bend_plane_normals(line.points)
    assert all(abs(np.dot(n1, n2)) < 0.99 for n1, n2 in zip(normals, normals[1:]))
    assert line.frame == 'base_link'
