# SPDX-License-Identifier: Apache-2.0
"""
The inverse model, ``CardanJoint.solve_input``: round trips and references of its own.

The references share no code with the model: the output angle from the yokes' geometry with
scipy Rotation (the output-yoke pin is normal to the input-yoke pin and to the output shaft),
inverted by root finding; speeds and accelerations by finite differences of that angle; the
input torque from the power balance ``T1 omega1 - T2 omega2 = dK/dt``, with the cross's kinetic
energy from its orientation (scipy Rotation) differenced in time.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation
from ujoint_ros.model import CardanJoint

INERTIA = (2.0e-4, 3.8e-4, 2.6e-4)
RNG_SEED = 29


def _pins(phi1, beta, alpha):
    """Return the input-yoke pin, the output-yoke pin and the output axis, base frame."""
    pa = Rotation.from_rotvec([0.0, 0.0, phi1 + beta]).apply([1.0, 0.0, 0.0])
    d = Rotation.from_rotvec([-alpha, 0.0, 0.0]).apply([0.0, 0.0, 1.0])
    pb = np.cross(pa, d)
    return pa, pb / np.linalg.norm(pb), d


def _housing_angle(phi1, beta, alpha):
    """Return the output-yoke pin's angle about the output axis in the housing, wrapped."""
    _, pb, _ = _pins(phi1, beta, alpha)
    x, y, _ = Rotation.from_rotvec([-alpha, 0.0, 0.0]).inv().apply(pb)
    return math.atan2(y, x)


def reference_output_angle(phi1, beta, alpha, nominal):
    """Return the output angle by geometry alone, zero at input zero at the nominal bend."""
    # Unwrap along a path from phi1 = 0 (at the nominal bend) to phi1 (at alpha).
    steps = max(8, int(abs(phi1) / 0.2) + 8)
    path = [_housing_angle(0.0, beta, nominal + (alpha - nominal) * k / 8) for k in range(9)]
    path += [_housing_angle(phi1 * k / steps, beta, alpha) for k in range(1, steps + 1)]
    return float(np.unwrap(path)[-1] - path[0])


def reference_input_angle(phi2, beta, alpha, nominal):
    """Invert :func:`reference_output_angle` by root finding (phi1 within pi/2 of phi2)."""
    return brentq(lambda p: reference_output_angle(p, beta, alpha, nominal) - phi2,
                  phi2 - 0.5 * math.pi, phi2 + 0.5 * math.pi, xtol=1e-14, rtol=1e-15)


def test_solve_input_round_trips_floats_through_solve_to_1e12():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(300):
        joint = CardanJoint(rng.uniform(0.0, 1.45), rng.uniform(-10.0, 10.0), INERTIA)
        phi2, omega2, epsilon2, torque2 = (float(v) for v in rng.normal(0.0, 20.0, 4))
        state = joint.solve_input(phi2, omega2, epsilon2, torque2)
        assert all(type(v) is float for v in state)
        forward = joint.solve(*state)
        assert forward.output_angle == pytest.approx(phi2, abs=1e-12)
        assert forward.output_speed == pytest.approx(omega2, abs=1e-12 * max(1.0, abs(omega2)))
        assert forward.output_acceleration == pytest.approx(epsilon2, abs=1e-12 * max(
            1.0, abs(epsilon2), omega2 ** 2))
        assert forward.output_torque == pytest.approx(torque2, abs=1e-12 * max(1.0, abs(
            torque2)))


def test_solve_input_round_trips_arrays_with_a_moving_bend_and_any_yoke_phase():
    rng = np.random.default_rng(RNG_SEED + 1)
    n = 20000
    phi2 = rng.uniform(-300.0, 300.0, n)           # many turns either way
    omega2, epsilon2, torque2 = rng.normal(0.0, 5.0, (3, n))
    alpha = rng.uniform(0.0, 1.3, n)
    rate, acceleration = rng.normal(0.0, 2.0, (2, n))
    for beta in (0.0, 0.5 * math.pi, -2.7, 11.0):
        joint = CardanJoint(0.4, beta, INERTIA)
        bend = {'shaft_angle': alpha, 'shaft_angle_rate': rate,
                'shaft_angle_acceleration': acceleration}
        state = joint.solve_input(phi2, omega2, epsilon2, torque2, **bend)
        forward = joint.solve(*state, **bend)
        for got, wanted in ((forward.output_angle, phi2), (forward.output_speed, omega2),
                            (forward.output_acceleration, epsilon2),
                            (forward.output_torque, torque2)):
            scale = np.maximum(1.0, np.abs(wanted))
            assert np.max(np.abs(got - wanted) / scale) < 1e-12
        # The array path and the float path agree.
        for k in (0, 17, n - 1):
            one = joint.solve_input(float(phi2[k]), float(omega2[k]), float(epsilon2[k]),
                                    float(torque2[k]), shaft_angle=float(alpha[k]),
                                    shaft_angle_rate=float(rate[k]),
                                    shaft_angle_acceleration=float(acceleration[k]))
            np.testing.assert_allclose(one, [v[k] for v in state], rtol=1e-13, atol=1e-13)


def test_solve_input_is_zero_at_zero_unwrapped_and_keeps_whole_turns():
    joint = CardanJoint(0.6, 0.9)
    assert joint.solve_input(0.0, 0.0).input_angle == 0.0
    phi2 = np.linspace(-40.0, 40.0, 100001)
    phi1 = joint.solve_input(phi2, 1.0).input_angle
    assert np.all(np.diff(phi1) > 0.0)   # continuous and increasing, never wrapped
    shifted = joint.solve_input(phi2 + 2.0 * math.pi * 5, 1.0).input_angle
    np.testing.assert_allclose(shifted - phi1, 2.0 * math.pi * 5, atol=1e-12)


def test_solve_input_without_torque_gives_none_and_broadcasts():
    joint = CardanJoint(0.3)
    state = joint.solve_input(np.zeros((2, 3)), 1.0)
    assert state.input_torque is None
    assert state.input_angle.shape == state.input_speed.shape == (2, 3)
    assert state.input_acceleration.shape == (2, 3)


@pytest.mark.parametrize('bad', [
    {'phi2': math.nan}, {'omega2': math.inf}, {'torque2': -math.inf},
    {'shaft_angle': 0.5 * math.pi}, {'shaft_angle_rate': math.nan}])
def test_solve_input_refuses_values_that_are_not_finite_or_a_locked_bend(bad):
    arguments = {'phi2': 0.1, 'omega2': 1.0, 'epsilon2': 0.0, 'torque2': None}
    arguments.update(bad)
    with pytest.raises(ValueError, match=next(iter(bad))):
        CardanJoint(0.5).solve_input(**arguments)


@pytest.mark.parametrize('alpha', [0.3, 0.55])
def test_input_angle_and_rates_match_the_geometric_reference(alpha):
    nominal, beta = 0.4, 1.1
    joint = CardanJoint(nominal, beta, INERTIA)
    rng = np.random.default_rng(RNG_SEED + 2)
    for phi2 in rng.uniform(-15.0, 15.0, 12):
        omega2, epsilon2 = rng.normal(0.0, 3.0, 2)
        state = joint.solve_input(float(phi2), float(omega2), float(epsilon2),
                                  shaft_angle=alpha)
        phi1 = reference_input_angle(phi2, beta, alpha, nominal)
        assert state.input_angle == pytest.approx(phi1, abs=1e-10)
        # phi2 = g(phi1): omega2 = g' omega1, epsilon2 = g'' omega1^2 + g' epsilon1.
        h = 1e-4
        g = [reference_output_angle(phi1 + k * h, beta, alpha, nominal) for k in (-1, 0, 1)]
        slope, curvature = (g[2] - g[0]) / (2.0 * h), (g[2] - 2.0 * g[1] + g[0]) / h ** 2
        assert state.input_speed == pytest.approx(omega2 / slope, rel=1e-7, abs=1e-9)
        expected = (epsilon2 - curvature * state.input_speed ** 2) / slope
        assert state.input_acceleration == pytest.approx(expected, rel=1e-5, abs=1e-5)


def _kinetic_energy(phi1, beta, alpha, inertia, t, h=1e-6):
    """Return the cross's kinetic energy (J) at time t of the motion phi1(t), by scipy."""
    def orientation(time):
        pa, pb, _ = _pins(phi1(time), beta, alpha)
        return Rotation.from_matrix(np.column_stack([pa, np.cross(pb, pa), pb]))
    # Angular velocity in the base frame from the rotation between t - h and t + h.
    turn = orientation(t + h) * orientation(t - h).inv()
    omega_base = turn.as_rotvec() / (2.0 * h)
    omega_body = orientation(t).inv().apply(omega_base)
    return 0.5 * float(np.dot(inertia, omega_body ** 2))


@pytest.mark.parametrize('beta', [0.0, 0.8, 0.5 * math.pi])
def test_input_torque_satisfies_the_power_balance_with_the_crosss_kinetic_energy(beta):
    alpha = math.radians(30.0)
    joint = CardanJoint(alpha, beta, INERTIA)
    rng = np.random.default_rng(RNG_SEED + 3)
    for _ in range(8):
        phi2 = float(rng.uniform(-6.0, 6.0))
        omega2 = float(rng.choice([-1.0, 1.0]) * rng.uniform(20.0, 60.0))
        epsilon2 = float(rng.normal(0.0, 300.0))
        torque2 = float(rng.normal(0.0, 2.0))
        state = joint.solve_input(phi2, omega2, epsilon2, torque2)
        phi1, omega1, epsilon1 = state.input_angle, state.input_speed, state.input_acceleration

        def motion(t):
            return phi1 + omega1 * t + 0.5 * epsilon1 * t * t
        # dK/dt by the fourth-order central difference.
        dt = 1e-4
        k_m2, k_m1, k_p1, k_p2 = (_kinetic_energy(motion, beta, alpha, INERTIA, k * dt)
                                  for k in (-2, -1, 1, 2))
        k_dot = (8.0 * (k_p1 - k_m1) - (k_p2 - k_m2)) / (12.0 * dt)
        power = state.input_torque * omega1 - torque2 * omega2
        assert power == pytest.approx(k_dot, rel=1e-6, abs=1e-8 * abs(torque2 * omega2))
        # A massless cross passes the power through: T1 omega1 = T2 omega2.
        massless = CardanJoint(alpha, beta).solve_input(phi2, omega2, epsilon2, torque2)
        assert massless.input_torque * massless.input_speed == pytest.approx(
            torque2 * omega2, rel=1e-12)
