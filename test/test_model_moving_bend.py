# SPDX-License-Identifier: Apache-2.0
"""
A moving bend angle alpha(t): the model against references that share none of its code.

The output shaft's housing turns about the base ``x1`` by alpha(t), so the output axis is
``d(t) = (0, sin alpha, cos alpha)``. References:

- the pin geometry of ``test_model_reference`` (``pin_frames``, checked there against a
  numerical solver, and here once more against that solver along a moving alpha), evaluated at
  ``(theta(t), alpha(t))`` and differentiated in time by central differences: the output angle
  relative to the housing (the angle of ``pb`` about ``d`` from the housing's
  ``b0 = (0, -cos alpha, sin alpha)``), its rates, the cross's Omega and Omega';
- the quaternion kinematic equation ``q' = q (x) (0, Omega) / 2`` integrated by scipy
  ``solve_ivp`` with the model's Omega, against the reference's orientation;
- the power balance with the housing's term, ``T1 w1 - T2 psi' - alpha' (MB.x1) = dK/dt``,
  ``K`` from the reference's Omega;
- a double Cardan shaft, two joints chained through their housings;
- the fixed-bend outputs recorded from the model before the moving bend existed
  (``test/fixtures/model_fixed_bend.npz``, ``tools/record_model_golden.py``), bit for bit.
"""

import importlib.util
import math
from pathlib import Path

from model_reference import (assembly_frame, central_difference, pin_frames, pin_residuals,
                             random_rigid_inertia, signed_angle_about)
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ujoint_ros.model import CardanJoint, JointSolution

HERE = Path(__file__).resolve().parent
#: Time step (s) of the central differences.
STEP = 1e-4
#: (nominal shaft angle, yoke phase) of the joints tried.
JOINTS = ((0.45, 0.0), (0.9, 1.3), (0.3, -2.4))


def input_angle(t):
    """Return phi1(t) (rad): a variable-speed input."""
    return 2.0 * math.pi * t + 0.5 * np.sin(3.0 * t) + 0.1 * np.cos(7.0 * t)


def input_speed(t):
    """Return omega1(t) (rad/s), the exact derivative of :func:`input_angle`."""
    return 2.0 * math.pi + 1.5 * np.cos(3.0 * t) - 0.7 * np.sin(7.0 * t)


def input_acceleration(t):
    """Return epsilon1(t) (rad/s^2), the exact derivative of :func:`input_speed`."""
    return -4.5 * np.sin(3.0 * t) - 4.9 * np.cos(7.0 * t)


def input_torque(t):
    """Return T1(t) (N*m)."""
    return 3.0 + 2.0 * np.sin(2.0 * t) - 1.0 * np.cos(5.0 * t)


def bend(nominal, t):
    """Return alpha(t), alpha-dot(t), alpha-double-dot(t): nominal + 0.2 sin 4.4t + 0.05 cos 9t."""
    return (nominal + 0.2 * np.sin(4.4 * t) + 0.05 * np.cos(9.0 * t),
            0.88 * np.cos(4.4 * t) - 0.45 * np.sin(9.0 * t),
            -3.872 * np.sin(4.4 * t) - 4.05 * np.cos(9.0 * t))


def solve_along(joint, t, torque=True, nominal=None):
    """Return the model along the input and the bend about ``nominal`` at times ``t`` (s)."""
    alpha, rate, acceleration = bend(joint.shaft_angle if nominal is None else nominal, t)
    return joint.solve(input_angle(t), input_speed(t), input_acceleration(t),
                       input_torque(t) if torque else None, shaft_angle=alpha,
                       shaft_angle_rate=rate, shaft_angle_acceleration=acceleration)


def reference_frame(joint, t):
    """Return the pin reference's cross frame (columns pa, pb x pa, pb) at times t."""
    alpha, _, _ = bend(joint.shaft_angle, t)
    return pin_frames(input_angle(t) + joint.yoke_phase, alpha)['frame']


def reference_body_rate(joint, t):
    """Return Omega (rad/s, cross frame) from central differences of the reference frame."""
    frame = reference_frame(joint, t)
    frame_dot = central_difference(lambda time: reference_frame(joint, time), t, STEP)
    skew = np.swapaxes(frame, -1, -2) @ frame_dot
    return np.stack([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]], axis=-1)


def reference_output_angle(joint, t):
    """
    Return the angle (rad, wrapped) of ``pb`` about ``d(t)`` from the housing's ``b0``.

    The yoke angle an encoder on the housing reads, before the joint's zero is taken off.
    """
    alpha, _, _ = bend(joint.shaft_angle, t)
    pins = pin_frames(input_angle(t) + joint.yoke_phase, alpha)
    b0 = np.stack([0.0 * alpha, -np.cos(alpha), np.sin(alpha)], axis=-1)
    return signed_angle_about(pins['d'], b0, pins['pb'])


def wrap(angle):
    """Return ``angle`` wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def angle_derivatives(angle, t, step=STEP, second_step=1e-3):
    """Return the first and second time derivatives of a wrapped ``angle(t)``, 4th order."""
    centre = angle(t)

    def offsets(h):
        return {k: wrap(angle(t + k * h) - centre) for k in (-2, -1, 1, 2)}

    near, far = offsets(step), offsets(second_step)
    first = (near[-2] - 8.0 * near[-1] + 8.0 * near[1] - near[2]) / (12.0 * step)
    second = (-far[-2] + 16.0 * far[-1] + 16.0 * far[1] - far[2]) / (
        12.0 * second_step * second_step)
    return first, second


def relative_error(actual, expected):
    """Return max |actual - expected| over max |expected| (the scale of a trajectory)."""
    return np.max(np.abs(np.asarray(actual) - expected)) / np.max(np.abs(expected))


def sample_times(seed, count=200):
    """Return seeded random times (s) over four input turns."""
    return np.random.default_rng(seed).uniform(0.0, 4.0, count)


def test_pin_reference_follows_the_solver_along_a_moving_bend():
    """pin_frames at (theta(t), alpha(t)) is the branch a numerical solver follows."""
    joint = CardanJoint(0.45, 0.0)
    t = np.linspace(0.0, 1.5, 151)
    alpha, _, _ = bend(joint.shaft_angle, t)
    theta = input_angle(t) - input_angle(0.0)     # from 0, where the assembly frame is known
    frame = assembly_frame(alpha[0])
    frames = [frame]
    for k in range(1, len(t)):
        previous = frame

        def residuals(rotvec, previous=previous, k=k):
            matrix = previous @ Rotation.from_rotvec(rotvec).as_matrix()
            return pin_residuals(matrix, theta[k], alpha[k])

        fit = least_squares(residuals, np.zeros(3), method='lm', xtol=1e-15, ftol=1e-15,
                            gtol=1e-15)
        frame = previous @ Rotation.from_rotvec(fit.x).as_matrix()
        frames.append(frame)
    assert np.max(np.abs(np.array(frames) - pin_frames(theta, alpha)['frame'])) < 1e-9


@pytest.mark.parametrize('nominal, beta', JOINTS)
def test_orientation_and_output_angle_follow_the_pin_geometry(nominal, beta):
    """The quaternion is the reference's frame; the output angle is the housing's encoder's."""
    joint = CardanJoint(nominal, beta)
    t = sample_times(1)
    solution = solve_along(joint, t, torque=False)
    frame = Rotation.from_quat(solution.cross_quaternion).as_matrix()
    assert np.max(np.abs(frame - reference_frame(joint, t))) < 1e-12
    # The joint's zero: the reference's angle at phi1 = 0 and alpha = the nominal angle.
    zero = signed_angle_about(
        pin_frames(beta, nominal)['d'], np.array([0.0, -math.cos(nominal), math.sin(nominal)]),
        pin_frames(beta, nominal)['pb'])
    difference = wrap(solution.output_angle + zero - reference_output_angle(joint, t))
    assert np.max(np.abs(difference)) < 1e-12


@pytest.mark.parametrize('nominal, beta', JOINTS)
def test_output_speed_and_acceleration_are_rates_of_the_housing_angle(nominal, beta):
    """omega2 and epsilon2 are the central differences of the reference's housing angle."""
    joint = CardanJoint(nominal, beta)
    t = sample_times(2)
    solution = solve_along(joint, t, torque=False)
    speed, acceleration = angle_derivatives(lambda time: reference_output_angle(joint, time),
                                            t)
    assert relative_error(solution.output_speed, speed) < 1e-9
    assert relative_error(solution.output_acceleration, acceleration) < 1e-7
    # The bend's terms matter: the fixed-angle formulas at alpha(t) are off by far more.
    alpha, _, _ = bend(nominal, t)
    frozen = joint.solve(input_angle(t), input_speed(t), input_acceleration(t),
                         shaft_angle=alpha)
    assert relative_error(frozen.output_speed, speed) > 1e-3


@pytest.mark.parametrize('nominal, beta', JOINTS)
def test_body_rate_and_acceleration_are_those_of_the_pin_geometry(nominal, beta):
    """Omega and Omega' equal the central differences of the reference's frame."""
    joint = CardanJoint(nominal, beta)
    t = sample_times(3)
    solution = solve_along(joint, t, torque=False)
    rate = reference_body_rate(joint, t)
    acceleration = central_difference(lambda time: reference_body_rate(joint, time), t, 2e-4)
    assert relative_error(solution.body_rate, rate) < 1e-9
    assert relative_error(solution.body_acceleration, acceleration) < 1e-6


def test_quaternion_ode_with_the_bend_terms_reproduces_the_orientation():
    """The quaternion ODE with the model's Omega (bend terms in it) gives the reference frame."""
    joint = CardanJoint(0.45, 0.7, (1.0, 1.5, 2.0))

    def rates(time, q):
        alpha, rate, acceleration = bend(joint.shaft_angle, time)
        ox, oy, oz = joint.solve(float(input_angle(time)), float(input_speed(time)), 0.0,
                                 shaft_angle=float(alpha), shaft_angle_rate=float(rate),
                                 shaft_angle_acceleration=float(acceleration)).body_rate
        x, y, z, w = q
        return (0.5 * (w * ox + y * oz - z * oy), 0.5 * (w * oy + z * ox - x * oz),
                0.5 * (w * oz + x * oy - y * ox), -0.5 * (x * ox + y * oy + z * oz))

    start = Rotation.from_matrix(reference_frame(joint, np.array([0.0]))[0]).as_quat()
    times = np.linspace(0.0, 4.0, 81)
    result = solve_ivp(rates, (0.0, 4.0), start, method='DOP853', t_eval=times, rtol=1e-12,
                       atol=1e-12)
    assert result.success
    integrated = Rotation.from_quat(result.y.T).as_matrix()
    assert np.max(np.abs(integrated - reference_frame(joint, times))) < 1e-8


@pytest.mark.parametrize('nominal, beta', JOINTS)
def test_power_balance_has_the_housing_term(nominal, beta):
    """T1 w1 - T2 psi' - alpha' (MB.x1) = dK/dt; without the housing term it fails."""
    rng = np.random.default_rng(4)
    joint = CardanJoint(nominal, beta, random_rigid_inertia(rng))
    inertia = np.array(joint.inertia)
    t = sample_times(5)
    solution = solve_along(joint, t)
    _, alpha_rate, _ = bend(nominal, t)

    def energy(time):
        rate = reference_body_rate(joint, time)
        return 0.5 * np.sum(rate * inertia * rate, axis=-1)

    energy_rate = central_difference(energy, t, 2e-4)
    # The joint applies -MB to the output shaft: MB.x1 = -output_shaft_moment[0].
    housing = -alpha_rate * (-solution.output_shaft_moment[:, 0])
    flow = (input_torque(t) * input_speed(t) - solution.output_torque * solution.output_speed
            + housing)
    scale = np.max(np.abs(energy_rate))
    assert scale > 1.0
    assert np.max(np.abs(flow - energy_rate)) < 1e-7 * scale
    assert np.max(np.abs(housing)) > 1e-2 * scale
    # The Euler moment is the reference's, and T2 is the moment along d(t).
    rate = reference_body_rate(joint, t)
    rate_dot = central_difference(lambda time: reference_body_rate(joint, time), t, 2e-4)
    euler = inertia * rate_dot + np.cross(rate, inertia * rate)
    assert relative_error(solution.cross_moment, euler) < 1e-6
    alpha, _, _ = bend(nominal, t)
    d = np.stack([0.0 * alpha, np.sin(alpha), np.cos(alpha)], axis=-1)
    torque = np.sum(solution.output_shaft_moment * d, axis=-1)
    assert np.max(np.abs(torque - solution.output_torque)) < 1e-12 * np.max(np.abs(torque))


def test_shaft_moments_balance_the_cross_and_leave_the_pins_free():
    """-MA - MB = R M; no moment about a pin; the input moment along x3 is -T1."""
    rng = np.random.default_rng(6)
    joint = CardanJoint(0.9, 1.3, random_rigid_inertia(rng))
    t = sample_times(7)
    solution = solve_along(joint, t)
    alpha, _, _ = bend(joint.shaft_angle, t)
    pins = pin_frames(input_angle(t) + joint.yoke_phase, alpha)
    on_input, on_output = solution.input_shaft_moment, solution.output_shaft_moment
    frame = Rotation.from_quat(solution.cross_quaternion).as_matrix()
    in_base = np.einsum('nij,nj->ni', frame, solution.cross_moment)
    scale = np.max(np.abs(on_input)) + np.max(np.abs(on_output))
    assert np.max(np.abs(on_input + on_output + in_base)) < 1e-12 * scale
    assert np.max(np.abs(np.sum(on_input * pins['pa'], axis=-1))) < 1e-12 * scale
    assert np.max(np.abs(np.sum(on_output * pins['pb'], axis=-1))) < 1e-12 * scale
    assert np.max(np.abs(on_input[:, 2] + input_torque(t))) < 1e-12 * scale


def test_massless_cross_gives_t2_as_t1_over_the_angle_ratio():
    """With I = 0, T2 = T1 / (dpsi/dtheta), dpsi/dtheta by differences at a frozen alpha."""
    joint = CardanJoint(0.6, 0.4)
    t = sample_times(8)
    solution = solve_along(joint, t)
    alpha, _, _ = bend(joint.shaft_angle, t)
    theta = input_angle(t) + joint.yoke_phase

    def angle(shift):
        pins = pin_frames(theta + shift, alpha)
        b0 = np.stack([0.0 * alpha, -np.cos(alpha), np.sin(alpha)], axis=-1)
        return signed_angle_about(pins['d'], b0, pins['pb'])

    step = 1e-4
    ratio = (wrap(angle(-2 * step) - angle(0.0)) - 8.0 * wrap(angle(-step) - angle(0.0))
             + 8.0 * wrap(angle(step) - angle(0.0)) - wrap(angle(2 * step) - angle(0.0))) / (
        12.0 * step)
    expected = input_torque(t) / ratio
    assert relative_error(solution.output_torque, expected) < 1e-9
    # ... and not T1 omega1 / omega2, the fixed joint's power balance.
    assert relative_error(input_torque(t) * input_speed(t) / solution.output_speed,
                          expected) > 1e-3


def test_a_still_bend_at_the_nominal_angle_is_the_fixed_joint():
    """A bend still at the shaft angle gives the fixed joint's results, to rounding."""
    rng = np.random.default_rng(9)
    joint = CardanJoint(0.7, 0.5, random_rigid_inertia(rng))
    t = sample_times(10)
    fixed = joint.solve(input_angle(t), input_speed(t), input_acceleration(t), input_torque(t))
    still = joint.solve(input_angle(t), input_speed(t), input_acceleration(t), input_torque(t),
                        shaft_angle=0.7, shaft_angle_rate=0.0)
    for field in JointSolution._fields:
        expected = getattr(fixed, field)
        assert np.max(np.abs(getattr(still, field) - expected)) <= 1e-13 * max(
            1.0, np.max(np.abs(expected))), field
    assert np.array_equal(still.output_angle, fixed.output_angle)


def test_float_array_and_state_paths_agree_with_a_moving_bend():
    """One sample on floats, arrays in blocks, broadcast arrays and output_state agree."""
    rng = np.random.default_rng(11)
    joint = CardanJoint(0.5, 0.9, random_rigid_inertia(rng))
    count = 20000    # more than one block
    inputs = (rng.uniform(-30, 30, count), rng.uniform(-20, 20, count),
              rng.uniform(-90, 90, count), rng.uniform(-9, 9, count))
    bend_inputs = {'shaft_angle': rng.uniform(0.0, 1.4, count),
                   'shaft_angle_rate': rng.uniform(-5, 5, count),
                   'shaft_angle_acceleration': rng.uniform(-50, 50, count)}
    arrays = joint.solve(*inputs, **bend_inputs)
    whole = joint.solve(*(v[:, None] for v in inputs),
                        **{k: v[:, None] for k, v in bend_inputs.items()})
    for n in range(0, count, 997):
        one = joint.solve(*(float(v[n]) for v in inputs),
                          **{k: float(v[n]) for k, v in bend_inputs.items()})
        state = joint.output_state(*(float(v[n]) for v in inputs),
                                   **{k: float(v[n]) for k, v in bend_inputs.items()})
        for field in JointSolution._fields:
            expected = np.asarray(getattr(one, field))
            scale = max(1.0, np.max(np.abs(expected)))
            assert np.max(np.abs(getattr(arrays, field)[n] - expected)) <= 1e-13 * scale
            assert np.max(np.abs(getattr(whole, field)[n, 0] - expected)) <= 1e-13 * scale
        assert state == (one.output_angle, one.output_speed, one.output_torque)


def test_bad_bend_values_are_refused():
    """A bend angle outside [0, pi/2) or a non-finite rate: a ValueError naming it."""
    joint = CardanJoint(0.5)
    with pytest.raises(ValueError, match='shaft_angle'):
        joint.solve(0.1, 1.0, shaft_angle=math.pi / 2)
    with pytest.raises(ValueError, match='shaft_angle'):
        joint.solve(np.zeros(3), 1.0, shaft_angle=np.array([0.1, -0.1, 0.2]))
    with pytest.raises(ValueError, match='shaft_angle_rate'):
        joint.output_state(0.1, 1.0, shaft_angle_rate=math.nan)
    with pytest.raises(ValueError, match='shaft_angle_acceleration'):
        joint.solve(0.1, 1.0, shaft_angle_acceleration=math.inf)


def _load_golden():
    spec = importlib.util.spec_from_file_location(
        'record_model_golden', HERE.parent / 'tools' / 'record_model_golden.py')
    recorder = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recorder)
    return recorder, dict(np.load(HERE / 'fixtures' / 'model_fixed_bend.npz'))


def test_no_bend_given_is_bit_for_bit_the_model_before_the_moving_bend():
    """Every field, float, array and output_state paths: exactly the recorded numbers."""
    recorder, recorded = _load_golden()
    today = recorder.record(__import__('ujoint_ros.model', fromlist=['model']))
    assert sorted(today) == sorted(recorded)
    for name, values in recorded.items():
        assert today[name].shape == values.shape, name
        assert np.array_equal(today[name], values), name


class TestDoubleCardan:
    """
    Two joints chained through the middle shaft's housing; each bend moves.

    Joint 1 (yoke phase 0) bends the middle shaft by alpha1(t) from the input; joint 2 (yoke
    phase pi/2), whose base is the middle shaft's housing, bends the output by alpha2(t) from
    the middle shaft. Joint 2's input angle, speed and acceleration are joint 1's outputs
    (relative to that housing).
    """

    @staticmethod
    def chain(alpha1, alpha2, t):
        first = CardanJoint(0.4, 0.0)
        second = CardanJoint(0.4, 0.5 * math.pi)
        a1, a1_rate, a1_acc = alpha1
        a2, a2_rate, a2_acc = alpha2
        middle = first.solve(input_angle(t), input_speed(t), input_acceleration(t),
                             shaft_angle=a1, shaft_angle_rate=a1_rate,
                             shaft_angle_acceleration=a1_acc)
        end = second.solve(middle.output_angle, middle.output_speed, middle.output_acceleration,
                           shaft_angle=a2, shaft_angle_rate=a2_rate,
                           shaft_angle_acceleration=a2_acc)
        return middle, end

    def test_equal_moving_bends_stay_constant_velocity(self):
        """alpha1 = alpha2 = alpha(t): the end shaft turns exactly with the input."""
        t = sample_times(12, 500)
        alpha = bend(0.4, t)
        middle, end = self.chain(alpha, alpha, t)
        assert relative_error(middle.output_speed, input_speed(t)) > 1e-2
        assert relative_error(end.output_speed, input_speed(t)) < 1e-13
        assert relative_error(end.output_acceleration, input_acceleration(t)) < 1e-12
        assert np.max(np.abs(wrap(end.output_angle - input_angle(t)))) < 1e-13

    def test_different_bends_break_constant_velocity_as_the_reference_does(self):
        """alpha2 != alpha1: the end shaft's speed is the chained pin geometry's."""
        t = sample_times(13, 300)
        alpha1 = bend(0.4, t)
        alpha2 = tuple(v * 0.7 for v in bend(0.4, 1.3 * t))
        alpha2 = (alpha2[0], alpha2[1] * 1.3, alpha2[2] * 1.69)   # d/dt of alpha2(1.3 t)
        _, end = self.chain(alpha1, alpha2, t)

        def end_angle(time):
            # Joint 1's housing angle by the pin geometry, then joint 2's on it.
            a1 = bend(0.4, time)[0]
            a2 = 0.7 * bend(0.4, 1.3 * time)[0]
            pins = pin_frames(input_angle(time), a1)
            b0 = np.stack([0.0 * a1, -np.cos(a1), np.sin(a1)], axis=-1)
            middle = signed_angle_about(pins['d'], b0, pins['pb'])
            pins = pin_frames(middle + 0.5 * math.pi, a2)
            b0 = np.stack([0.0 * a2, -np.cos(a2), np.sin(a2)], axis=-1)
            return signed_angle_about(pins['d'], b0, pins['pb'])

        speed, _ = angle_derivatives(end_angle, t)
        assert relative_error(end.output_speed, speed) < 1e-9
        assert relative_error(end.output_speed, input_speed(t)) > 1e-2
