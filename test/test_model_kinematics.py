# SPDX-License-Identifier: Apache-2.0
"""
Kinematics of the joint model: rates and accelerations of the cross and the output shaft.

References: the quaternion kinematic equation integrated with scipy ``solve_ivp`` (DOP853,
rtol = atol = 1e-12) from an independently computed body rate, central differences in time,
the pin geometry of ``test_model_reference`` and the classical results for a Cardan joint.
"""

import functools
import math

from model_reference import central_difference, pin_frames, pin_rates
import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from ujoint_ros.model import CardanJoint, solve, speed_ratio_bounds


NO_INERTIA = (0.0, 0.0, 0.0)
#: A variable-speed input: phi1(t) = W0 t + AMPLITUDE sin(WAVE t), rad, always turning forward.
W0 = 2.0 * math.pi
AMPLITUDE = 0.5
WAVE = 3.0
#: Ten input turns.
DURATION = 10.0


def input_angle(t):
    """Return phi1(t) (rad) of the variable-speed input."""
    return W0 * t + AMPLITUDE * np.sin(WAVE * t)


def input_speed(t):
    """Return omega1(t) (rad/s), the exact derivative of :func:`input_angle`."""
    return W0 + AMPLITUDE * WAVE * np.cos(WAVE * t)


def input_acceleration(t):
    """Return epsilon1(t) (rad/s^2), the exact derivative of :func:`input_speed`."""
    return -AMPLITUDE * WAVE * WAVE * np.sin(WAVE * t)


def solve_along(joint, t):
    """Return the model's solution along the variable-speed input at times ``t`` (s)."""
    t = np.asarray(t, dtype=float)
    return joint.solve(input_angle(t), input_speed(t), input_acceleration(t))


def quaternion_rate(q, body_rate):
    """Return q' = 1/2 q (x) (0, Omega) for q in (x, y, z, w) order (Hamilton product)."""
    x, y, z, w = q
    ox, oy, oz = body_rate
    return (0.5 * (w * ox + y * oz - z * oy), 0.5 * (w * oy + z * ox - x * oz),
            0.5 * (w * oz + x * oy - y * ox), -0.5 * (x * ox + y * oy + z * oz))


def relative_error(numeric, expected):
    """Return max |numeric - expected| over the largest |expected| (a trajectory's scale)."""
    return np.max(np.abs(numeric - expected)) / np.max(np.abs(expected))


@functools.lru_cache(maxsize=None)
def integrate_kinematics(a, beta):
    """
    Integrate q' = 1/2 q (x) (0, Omega) and phi2' = omega2 over ten variable-speed turns.

    Omega comes from the pin geometry (not the model); omega2 from the model. Returns the
    sample times (s), the states (q in (x, y, z, w), integral of omega2) and the model's
    solution at those times.
    """
    joint = CardanJoint(a, beta)

    def rates(t, state):
        theta = math.sin(WAVE * t) * AMPLITUDE + W0 * t + beta
        speed = float(input_speed(t))
        body_rate, _ = pin_rates(theta, a, speed)
        solution = joint.solve(theta - beta, speed, float(input_acceleration(t)))
        return quaternion_rate(state[:4], body_rate) + (solution.output_speed,)

    # The starting quaternion from the geometry; its sign picks the model's sheet.
    q0 = Rotation.from_matrix(pin_frames(beta, a)['frame']).as_quat()
    if np.dot(q0, joint.solve(0.0, 1.0).cross_quaternion) < 0.0:
        q0 = -q0
    times = np.linspace(0.0, DURATION, 2001)
    result = solve_ivp(rates, (0.0, DURATION), list(q0) + [0.0], method='DOP853',
                       t_eval=times, rtol=1e-12, atol=1e-12)
    assert result.success
    return times, result.y.T, solve_along(joint, times)


class TestQuaternionKinematicEquation:
    """Integrating q' = 1/2 q (x) Omega over ten variable-speed turns gives the closed form."""

    def test_reproduces_the_closed_form_quaternion(self):
        """The integrated quaternion stays on the model's q (no sign fix after t = 0)."""
        for a, beta in ((0.6, 0.0), (1.2, 0.4)):
            _, state, solution = integrate_kinematics(a, beta)
            assert np.max(np.abs(state[:, :4] - solution.cross_quaternion)) < 1e-8

    def test_integrated_output_speed_reproduces_the_output_angle(self):
        """The time integral of omega2 is phi2 over ten turns."""
        for a, beta in ((0.6, 0.0), (1.2, 0.4)):
            _, state, solution = integrate_kinematics(a, beta)
            assert abs(solution.output_angle[-1]) > 20.0 * math.pi - 1.0
            assert np.max(np.abs(state[:, 4] - solution.output_angle)) < 1e-8


class TestCentralDifferences:
    """Fourth-order central differences in time of a variable-speed motion give the rates."""

    STEP = 3e-5
    JOINTS = ((0.5, 0.0), (1.1, -0.7), (1.4, 2.0))

    @staticmethod
    def times():
        return np.random.default_rng(11).uniform(0.0, DURATION, 400)

    def difference(self, joint, field):
        t = self.times()

        def values(time):
            return np.asarray(getattr(solve_along(joint, time), field))
        return central_difference(values, t, self.STEP)

    def test_output_speed_is_the_rate_of_the_output_angle(self):
        """The time derivative of phi2 is omega2."""
        for a, beta in self.JOINTS:
            joint = CardanJoint(a, beta)
            expected = solve_along(joint, self.times()).output_speed
            assert relative_error(self.difference(joint, 'output_angle'), expected) < 1e-9

    def test_output_acceleration_is_the_rate_of_the_output_speed(self):
        """The time derivative of omega2 is epsilon2."""
        for a, beta in self.JOINTS:
            joint = CardanJoint(a, beta)
            expected = solve_along(joint, self.times()).output_acceleration
            assert relative_error(self.difference(joint, 'output_speed'), expected) < 1e-9

    def test_body_acceleration_is_the_rate_of_the_body_rate(self):
        """The time derivative of Omega is Omega' (components in the cross frame)."""
        for a, beta in self.JOINTS:
            joint = CardanJoint(a, beta)
            expected = solve_along(joint, self.times()).body_acceleration
            assert relative_error(self.difference(joint, 'body_rate'), expected) < 1e-9

    def test_body_rate_is_the_rate_of_the_cross_frame(self):
        """skew(Omega) = R^T dR/dt with R from the model's quaternion (scipy)."""
        for a, beta in self.JOINTS:
            joint = CardanJoint(a, beta)

            def frames(time, joint=joint):
                q = solve_along(joint, time).cross_quaternion
                return Rotation.from_quat(q).as_matrix()

            t = self.times()
            skew = np.swapaxes(frames(t), -1, -2) @ central_difference(frames, t, self.STEP)
            numeric = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
            expected = solve_along(joint, t).body_rate
            assert np.max(np.abs(skew + np.swapaxes(skew, -1, -2))) < 1e-9 * np.max(
                np.abs(expected))
            assert relative_error(numeric, expected) < 1e-9

    def test_roll_rate_is_the_first_body_rate(self):
        """The time derivative of gamma is Omega1: the cross turns about its input-yoke pin."""
        for a, beta in self.JOINTS:
            joint = CardanJoint(a, beta)
            expected = solve_along(joint, self.times()).body_rate[:, 0]
            assert relative_error(self.difference(joint, 'cross_roll'), expected) < 1e-9


def test_rates_match_the_pin_geometry():
    """Omega and omega2 equal the chain rule on the pin vectors for random samples."""
    rng = np.random.default_rng(12)
    a = rng.uniform(0.0, 1.4, 500)
    beta = rng.uniform(-math.pi, math.pi, 500)
    phi1 = rng.uniform(-30.0, 30.0, 500)
    omega1 = rng.uniform(-20.0, 20.0, 500)
    solution = solve(a, beta, NO_INERTIA, phi1, omega1, rng.uniform(-50.0, 50.0, 500))
    reference = pin_frames(phi1 + beta, a, omega1)
    assert np.max(np.abs(solution.body_rate - reference['body_rate'])) < 1e-12 * np.max(
        np.abs(reference['body_rate']))
    assert np.max(np.abs(solution.output_speed - reference['output_speed'])) < 1e-13 * np.max(
        np.abs(omega1))


def test_straight_joint_passes_the_input_through():
    """At a = 0: phi2 = phi1, omega2 = omega1, epsilon2 = epsilon1 for any yoke phase."""
    rng = np.random.default_rng(13)
    phi1 = rng.uniform(-30.0, 30.0, 300)
    omega1 = rng.uniform(-20.0, 20.0, 300)
    epsilon1 = rng.uniform(-50.0, 50.0, 300)
    for beta in (0.0, 0.5, -2.0, math.pi / 2):
        solution = CardanJoint(0.0, beta).solve(phi1, omega1, epsilon1)
        assert np.max(np.abs(solution.output_angle - phi1)) < 1e-13
        assert np.max(np.abs(solution.output_speed - omega1)) < 1e-13
        assert np.max(np.abs(solution.output_acceleration - epsilon1)) < 1e-12


def test_speed_ratio_stays_within_the_classical_bounds():
    """The ratio omega2/omega1 spans [cos a, 1/cos a]: cos a at theta = 0, pi, 1/cos a at pi/2."""
    theta = np.linspace(0.0, 2.0 * math.pi, 40001)
    for a in (0.1, 0.5, 1.0, 1.4):
        low, high = math.cos(a), 1.0 / math.cos(a)
        assert speed_ratio_bounds(a) == (low, high)
        for beta in (0.0, 1.0, -2.2):
            joint = CardanJoint(a, beta)
            ratio = joint.solve(theta - beta, 1.0).output_speed
            assert np.min(ratio) >= low * (1.0 - 1e-14)
            assert np.max(ratio) <= high * (1.0 + 1e-14)
            # The dense sweep reaches the bounds, at the positions the classical theory says.
            assert abs(np.min(ratio) - low) < 1e-12 and abs(np.max(ratio) - high) < 1e-12
            at = np.array([0.0, math.pi, 0.5 * math.pi, 1.5 * math.pi])
            extremes = joint.solve(at - beta, 1.0).output_speed
            assert np.allclose(extremes, [low, low, high, high], rtol=1e-12, atol=0.0)
            # Speed ratio is the same for a negative input speed: omega2 = f omega1.
            backwards = joint.solve(theta - beta, -3.0).output_speed
            assert np.allclose(backwards, -3.0 * ratio, rtol=1e-14, atol=0.0)


class TestTheorem3:
    """The paper's Theorem 3 on the rates of the cross, checked on the pin geometry."""

    STEP = 3e-5
    JOINTS = ((0.4, 0.0), (1.0, 0.9), (1.35, -2.0))

    def reference_rates(self, a, beta, angle, speed, t):
        """Return Omega, Omega' (central differences) and gamma of the pin reference at t."""
        def rate(time):
            return pin_frames(angle(time) + beta, a, speed(time))['body_rate']
        return rate(t), central_difference(rate, t, self.STEP), pin_frames(angle(t) + beta,
                                                                           a)['roll']

    def test_holds_at_constant_input_speed(self):
        """Omega3' + Omega1 Omega2 = 0 and Omega2' - Omega3 Omega1 = 0 at epsilon1 = 0."""
        t = np.linspace(0.0, 2.0, 500)
        for a, beta in self.JOINTS:
            rate, acceleration, _ = self.reference_rates(
                a, beta, lambda time: 5.0 * time, lambda time: 5.0 + 0.0 * time, t)
            scale = np.max(np.abs(acceleration))
            assert np.max(np.abs(acceleration[:, 2] + rate[:, 0] * rate[:, 1])) < 1e-9 * scale
            assert np.max(np.abs(acceleration[:, 1] - rate[:, 2] * rate[:, 0])) < 1e-9 * scale
            # And the model's own Omega, Omega' satisfy it.
            model = CardanJoint(a, beta).solve(5.0 * t, 5.0, 0.0)
            o, do = model.body_rate, model.body_acceleration
            assert np.max(np.abs(do[:, 2] + o[:, 0] * o[:, 1])) < 1e-12 * scale
            assert np.max(np.abs(do[:, 1] - o[:, 2] * o[:, 0])) < 1e-12 * scale

    def test_fails_by_the_input_acceleration_terms(self):
        """With epsilon1 != 0 the residuals are epsilon1 cos gamma and epsilon1 sin gamma."""
        t = np.random.default_rng(14).uniform(0.0, DURATION, 300)
        epsilon1 = input_acceleration(t)
        for a, beta in self.JOINTS:
            rate, acceleration, roll = self.reference_rates(a, beta, input_angle, input_speed, t)
            third = acceleration[:, 2] + rate[:, 0] * rate[:, 1]
            second = acceleration[:, 1] - rate[:, 2] * rate[:, 0]
            assert np.max(np.abs(third)) > 0.5 and np.max(np.abs(second)) > 0.5
            scale = np.max(np.abs(acceleration))
            assert np.max(np.abs(third - epsilon1 * np.cos(roll))) < 1e-9 * scale
            assert np.max(np.abs(second - epsilon1 * np.sin(roll))) < 1e-9 * scale
            # The model's Omega' carries the same terms.
            solution = solve_along(CardanJoint(a, beta), t)
            assert np.max(np.abs(solution.body_acceleration - acceleration)) < 1e-9 * scale


class TestDoubleCardan:
    """Two joints with equal bends, the middle shaft's yokes in line, give constant velocity."""

    ANGLES = (0.2, 0.7, 1.2)

    @staticmethod
    def chain(a, second_phase, t):
        first = CardanJoint(a, 0.0)
        second = CardanJoint(a, second_phase)
        middle = solve_along(first, t)
        end = second.solve(middle.output_angle, middle.output_speed, middle.output_acceleration)
        return middle, end

    def test_end_shaft_follows_the_input(self):
        """Joint 2 at beta = pi/2: end angle = phi1, end speed = omega1 (1e-12 relative)."""
        t = np.linspace(0.0, DURATION, 5001)
        for a in self.ANGLES:
            middle, end = self.chain(a, 0.5 * math.pi, t)
            phi1, omega1, epsilon1 = input_angle(t), input_speed(t), input_acceleration(t)
            assert np.max(np.abs(end.output_angle - phi1)) < 1e-12 * np.max(np.abs(phi1))
            assert np.max(np.abs(end.output_speed - omega1)) < 1e-12 * np.max(np.abs(omega1))
            assert np.max(np.abs(end.output_acceleration - epsilon1)) < 1e-10 * np.max(
                np.abs(middle.output_acceleration))

    def test_middle_shaft_fluctuates_by_the_single_joint_bounds(self):
        """At constant input speed the middle shaft's speed spans 1/cos a - cos a."""
        phi1 = np.linspace(0.0, 2.0 * math.pi, 40001)
        for a in self.ANGLES:
            middle = CardanJoint(a, 0.0).solve(phi1, 1.0)
            end = CardanJoint(a, 0.5 * math.pi).solve(
                middle.output_angle, middle.output_speed, middle.output_acceleration)
            spread = np.ptp(middle.output_speed)
            assert abs(spread - (1.0 / math.cos(a) - math.cos(a))) < 1e-12
            assert np.ptp(end.output_speed) < 1e-14

    def test_in_phase_yokes_double_the_fluctuation(self):
        """Joint 2 at beta = 0: the end spans 1/cos^2 a - cos^2 a, about twice the middle."""
        phi1 = np.linspace(0.0, 2.0 * math.pi, 40001)
        for a in self.ANGLES:
            middle = CardanJoint(a, 0.0).solve(phi1, 1.0)
            end = CardanJoint(a, 0.0).solve(
                middle.output_angle, middle.output_speed, middle.output_acceleration)
            c = math.cos(a)
            assert abs(np.ptp(end.output_speed) - (1.0 / c ** 2 - c ** 2)) < 1e-12
            ratio = np.ptp(end.output_speed) / np.ptp(middle.output_speed)
            # (1/c^2 - c^2) / (1/c - c) = c + 1/c = 2 + (1 - c)^2 / c: 2.0004 at a = 0.2.
            assert abs(ratio - (c + 1.0 / c)) < 1e-9
            assert 2.0 <= ratio < 2.0 + a * a
