# SPDX-License-Identifier: Apache-2.0
"""
Dynamics of the joint model: the moment on the cross, the output torque, the shaft moments.

References: Euler's equations and the kinetic energy evaluated on the pin geometry of
``test_model_reference`` (body rate by the chain rule, its rate by central differences), the
power balance of the joint, the equilibrium of the cross, the pins' freedom to turn, the
paper's Theorem 4 and the classical secondary couples of a massless cross.
"""

import math

from model_reference import (central_difference, E3, output_angle_sweep, pin_frames,
                             random_rigid_inertia)
import numpy as np
from scipy.spatial.transform import Rotation

from ujoint_ros.model import CardanJoint, solve


W0 = 2.0 * math.pi
STEP = 3e-5
JOINTS = ((0.5, 0.0), (1.0, 1.3), (1.35, -2.4))


def input_angle(t):
    """Return phi1(t) (rad): a variable-speed input, always turning forward."""
    return W0 * t + 0.5 * np.sin(3.0 * t) + 0.1 * np.cos(7.0 * t)


def input_speed(t):
    """Return omega1(t) (rad/s), the exact derivative of :func:`input_angle`."""
    return W0 + 1.5 * np.cos(3.0 * t) - 0.7 * np.sin(7.0 * t)


def input_acceleration(t):
    """Return epsilon1(t) (rad/s^2), the exact derivative of :func:`input_speed`."""
    return -4.5 * np.sin(3.0 * t) - 4.9 * np.cos(7.0 * t)


def input_torque(t):
    """Return T1(t) (N*m), a varying input torque."""
    return 3.0 + 2.0 * np.sin(2.0 * t) - 1.0 * np.cos(5.0 * t)


def sample_times(seed):
    """Return seeded random sample times (s) over ten input turns."""
    return np.random.default_rng(seed).uniform(0.0, 10.0, 300)


def reference_motion(a, beta, t):
    """
    Return the pin reference's Omega (rad/s) and Omega' (rad/s^2, central differences) at t.

    Both in the cross frame; the input follows :func:`input_angle`.
    """
    def rate(time):
        return pin_frames(input_angle(time) + beta, a, input_speed(time))['body_rate']
    return rate(t), central_difference(rate, t, STEP)


def euler_moment(inertia, rate, acceleration):
    """Return I Omega' + Omega x (I Omega) (N*m) for I = diag(inertia)."""
    inertia = np.asarray(inertia)
    return inertia * acceleration + np.cross(rate, inertia * rate)


def solve_along(joint, t, torque=True):
    """Return the model's solution along the variable-speed input (with T1(t)) at times t."""
    return joint.solve(input_angle(t), input_speed(t), input_acceleration(t),
                       input_torque(t) if torque else None)


def dot(u, v):
    """Return the row-wise dot product of two arrays of vectors."""
    return np.sum(u * v, axis=-1)


def test_cross_moment_is_euler_on_the_pin_geometry():
    """M = I Omega' + Omega x (I Omega) with Omega, Omega' of the pin reference, any inertia."""
    rng = np.random.default_rng(21)
    t = sample_times(22)
    for a, beta in JOINTS:
        inertia = random_rigid_inertia(rng)
        rate, acceleration = reference_motion(a, beta, t)
        expected = euler_moment(inertia, rate, acceleration)
        moment = solve_along(CardanJoint(a, beta, inertia), t).cross_moment
        assert np.max(np.abs(moment - expected)) < 1e-9 * np.max(np.abs(expected))


def test_theorem_4_holds_at_constant_input_speed():
    """The paper's Theorem 4 at epsilon1 = 0, with Omega, Omega' of the pin reference."""
    rng = np.random.default_rng(23)
    t = np.linspace(0.0, 2.0, 400)
    for a, beta in JOINTS:
        i1, i2, i3 = inertia = random_rigid_inertia(rng)

        def rate(time, a=a, beta=beta):
            return pin_frames(4.0 * time + beta, a, 4.0 + 0.0 * time)['body_rate']

        o, do = rate(t), central_difference(rate, t, STEP)
        expected = np.stack([i1 * do[:, 0] + o[:, 1] * o[:, 2] * (i3 - i2),
                             (i2 + (i1 - i3)) * do[:, 1],
                             (i3 - (i2 - i1)) * do[:, 2]], axis=-1)
        moment = CardanJoint(a, beta, inertia).solve(4.0 * t, 4.0, 0.0).cross_moment
        assert np.max(np.abs(moment - expected)) < 1e-9 * np.max(np.abs(expected))


def test_theorem_4_does_not_hold_with_input_acceleration():
    """With epsilon1 != 0 Theorem 4 misses the terms the general Euler equations keep."""
    i1, i2, i3 = inertia = (1.0, 1.5, 2.0)
    t = sample_times(24)
    a, beta = JOINTS[1]
    solution = solve_along(CardanJoint(a, beta, inertia), t)
    o, do = solution.body_rate, solution.body_acceleration
    theorem = np.stack([i1 * do[:, 0] + o[:, 1] * o[:, 2] * (i3 - i2),
                        (i2 + (i1 - i3)) * do[:, 1], (i3 - (i2 - i1)) * do[:, 2]], axis=-1)
    assert np.max(np.abs(solution.cross_moment - theorem)) > 1.0


def test_kinetic_energy_is_that_of_the_pin_geometry():
    """K = 1/2 Omega^T I Omega with the reference's Omega."""
    rng = np.random.default_rng(25)
    t = sample_times(26)
    for a, beta in JOINTS:
        inertia = random_rigid_inertia(rng)
        rate, _ = reference_motion(a, beta, t)
        expected = 0.5 * dot(rate, inertia * rate)
        energy = solve_along(CardanJoint(a, beta, inertia), t).kinetic_energy
        assert np.max(np.abs(energy - expected)) < 1e-12 * np.max(expected)


def test_power_balance_with_random_inertia():
    """T1 omega1 - T2 omega2 = Omega . M = dK/dt, and T2 is the power balance's."""
    rng = np.random.default_rng(27)
    t = sample_times(28)
    for a, beta in JOINTS:
        inertia = random_rigid_inertia(rng)
        solution = solve_along(CardanJoint(a, beta, inertia), t)

        def energy(time, a=a, beta=beta, inertia=inertia):
            rate = pin_frames(input_angle(time) + beta, a, input_speed(time))['body_rate']
            return 0.5 * dot(rate, inertia * rate)

        energy_rate = central_difference(energy, t, STEP)
        output_speed = pin_frames(input_angle(t) + beta, a, input_speed(t))['output_speed']
        flow = input_torque(t) * input_speed(t) - solution.output_torque * output_speed
        scale = np.max(np.abs(energy_rate))
        assert scale > 1.0
        assert np.max(np.abs(flow - energy_rate)) < 1e-9 * scale
        assert np.max(np.abs(dot(solution.body_rate, solution.cross_moment) - energy_rate)) < (
            1e-9 * scale)
        expected_torque = (input_torque(t) * input_speed(t) - energy_rate) / output_speed
        assert np.max(np.abs(solution.output_torque - expected_torque)) < 1e-9 * np.max(
            np.abs(expected_torque))


def test_shaft_moments_balance_the_cross_and_carry_the_torques():
    """
    Input moment . e3 = -T1, output moment . d = +T2, their sum = -R M.

    The input yoke's moment on the cross (minus the input shaft moment) has no component along
    the input-yoke pin, the output yoke's none along the output-yoke pin: the pins turn freely.
    """
    rng = np.random.default_rng(29)
    count = 500
    a = rng.uniform(0.0, 1.4, count)
    beta = rng.uniform(-math.pi, math.pi, count)
    phi1 = rng.uniform(-30.0, 30.0, count)
    omega1 = rng.uniform(-20.0, 20.0, count)
    epsilon1 = rng.uniform(-50.0, 50.0, count)
    torque1 = rng.uniform(-100.0, 100.0, count)
    inertia = random_rigid_inertia(rng, count)
    solution = solve(a, beta, inertia, phi1, omega1, epsilon1, torque1)
    pins = pin_frames(phi1 + beta, a)
    on_input, on_output = solution.input_shaft_moment, solution.output_shaft_moment
    frame = Rotation.from_quat(solution.cross_quaternion).as_matrix()
    moment_in_base = np.einsum('nij,nj->ni', frame, solution.cross_moment)
    scale = np.max(np.abs(on_input)) + np.max(np.abs(on_output))
    assert np.max(np.abs(dot(on_input, E3) + torque1)) < 1e-12 * scale
    assert np.max(np.abs(dot(on_output, pins['d']) - solution.output_torque)) < 1e-12 * scale
    assert np.max(np.abs(on_input + on_output + moment_in_base)) < 1e-12 * scale
    assert np.max(np.abs(dot(on_input, pins['pa']))) < 1e-12 * scale
    assert np.max(np.abs(dot(on_output, pins['pb']))) < 1e-12 * scale


def test_massless_cross_gives_the_classical_secondary_couples():
    """
    With I = 0: T2 = T1 / f; the input couple is T1 tan a |cos theta|.

    The output couple is T2 tan a |sin phi2(theta)|, phi2(theta) the output yoke's angle from
    the shafts' plane (its assembly position at theta = 0).
    """
    theta = np.linspace(0.0, 6.0 * math.pi, 3001)
    rng = np.random.default_rng(31)
    for a in (0.2, 0.8, 1.3):
        for beta in (0.0, 0.6, -2.0):
            omega1 = rng.uniform(0.5, 10.0, theta.shape)
            torque1 = rng.uniform(-50.0, 50.0, theta.shape)
            solution = CardanJoint(a, beta).solve(theta - beta, omega1,
                                                  rng.uniform(-9.0, 9.0, theta.shape), torque1)
            pins = pin_frames(theta, a, omega1)
            assert np.max(np.abs(solution.cross_moment)) == 0.0
            ratio = pins['output_speed'] / omega1
            torque2 = solution.output_torque
            assert np.max(np.abs(torque2 - torque1 / ratio)) < 1e-12 * np.max(np.abs(torque2))
            on_input, on_output = solution.input_shaft_moment, solution.output_shaft_moment
            d = pins['d']
            across_input = np.linalg.norm(on_input - dot(on_input, E3)[:, None] * E3, axis=-1)
            across_output = np.linalg.norm(on_output - dot(on_output, d)[:, None] * d, axis=-1)
            output_yoke_angle = output_angle_sweep(theta, a)
            expected_input = np.abs(torque1) * math.tan(a) * np.abs(np.cos(theta))
            expected_output = np.abs(torque2) * math.tan(a) * np.abs(np.sin(output_yoke_angle))
            assert np.max(np.abs(across_input - expected_input)) < 1e-12 * np.max(
                expected_input)
            assert np.max(np.abs(across_output - expected_output)) < 1e-12 * np.max(
                expected_output)


def test_output_torque_without_input_torque_is_none():
    """Without T1 the model gives no output torque and no shaft moments."""
    solution = CardanJoint(0.5, 0.0, (1.0, 1.0, 1.0)).solve(0.3, 2.0, 1.0)
    assert solution.output_torque is None
    assert solution.input_shaft_moment is None
    assert solution.output_shaft_moment is None
