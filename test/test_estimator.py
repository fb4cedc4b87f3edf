# SPDX-License-Identifier: Apache-2.0
"""
Tests of the input speed and acceleration estimator.

The references share no code with ``ujoint_ros.estimator``: the exact responses of the sampled
filters come from gains placed here by Ackermann's formula (numpy) from the design alone (every
pole of the error dynamics at ``exp(-w dt)``, a constant-acceleration model), and the
continuous-time figures from the transfer functions the module's docstring states.
"""

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from ujoint_ros.estimator import Estimate, EstimatorSettings, InputEstimator

BANDWIDTH_HZ = EstimatorSettings().bandwidth_hz
W_C = 2.0 * math.pi * BANDWIDTH_HZ
COUNT_STEP = 2.0 * math.pi / 4096.0


# ------------------------------------------------------------------------------------------------
# Independent references


def _transition(dt, order):
    """Polynomial-motion transition matrix over dt, states (x, x', x'')[:order]."""
    full = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    return full[:order, :order]


def _placed_gains(dt, order):
    """Gains K of x = F x + K (z - c F x) with every pole at exp(-w dt), by Ackermann."""
    theta = math.exp(-W_C * dt)
    f = _transition(dt, order)
    c_f = np.eye(order)[:1] @ f
    observability = np.vstack([c_f @ np.linalg.matrix_power(f, i) for i in range(order)])
    poly = np.poly([theta] * order)
    p_of_f = sum(a * np.linalg.matrix_power(f, order - i) for i, a in enumerate(poly))
    gains = p_of_f @ np.linalg.solve(observability, np.eye(order)[:, -1])
    closed_loop = (np.eye(order) - np.outer(gains, np.eye(order)[0])) @ f
    assert np.allclose(np.linalg.eigvals(closed_loop), theta, atol=1e-4)
    return gains, closed_loop


def _frequency_response(dt, order, angular_frequency):
    """Complex gains from a measured sinusoid to each filtered state (steady state)."""
    gains, closed_loop = _placed_gains(dt, order)
    zeta = np.exp(1j * angular_frequency * dt)
    return np.linalg.solve(zeta * np.eye(order) - closed_loop, zeta * gains)


def _steady_error_under_constant_jerk(dt, order, jerk):
    """Steady estimate minus truth of (x, x', x'')[:order] when the measured x has a jerk."""
    gains, closed_loop = _placed_gains(dt, order)
    correct = np.eye(order) - np.outer(gains, np.eye(order)[0])
    increment = jerk * np.array([dt ** 3 / 6.0, dt * dt / 2.0, dt])[3 - order:]
    return -np.linalg.solve(np.eye(order) - closed_loop, correct @ increment)


def _noise_std(dt, order, measurement_std):
    """Stationary standard deviations of the filtered states for white measurement noise."""
    gains, closed_loop = _placed_gains(dt, order)
    noise_input = measurement_std ** 2 * np.outer(gains, gains)
    covariance = solve_discrete_lyapunov(closed_loop, noise_input)
    return np.sqrt(np.diag(covariance))


def _run(estimator, stamps, positions, velocities=None):
    """Feed every sample; return (omega, epsilon) arrays, NaN where update returned None."""
    omega = np.full(len(stamps), np.nan)
    epsilon = np.full(len(stamps), np.nan)
    for i, (t, z) in enumerate(zip(stamps, positions)):
        v = None if velocities is None else float(velocities[i])
        estimate = estimator.update(float(t), float(z), v)
        if estimate is not None:
            omega[i], epsilon[i] = estimate
    return omega, epsilon


def _sine_fit(stamps, values, angular_frequency):
    """Complex amplitude c with values ~ Im(c exp(j W t)) by least squares."""
    phase = angular_frequency * stamps
    basis = np.column_stack([np.sin(phase), np.cos(phase)])
    (a, b), *_ = np.linalg.lstsq(basis, values, rcond=None)
    return complex(a, b)


def _wrap(angle):
    """Angle in [-pi, pi) rad."""
    return np.remainder(np.asarray(angle) + math.pi, 2.0 * math.pi) - math.pi


# Ramping and oscillating speed: omega = 8 + t + 3 sin(W t) rad/s, W = 2 pi 2 Hz.
PROFILE_W = 2.0 * math.pi * 2.0


def _profile(stamps):
    """Angle (rad), speed (rad/s) and acceleration (rad/s^2) of the test profile."""
    t = np.asarray(stamps)
    angle = 8.0 * t + 0.5 * t * t - 3.0 / PROFILE_W * (np.cos(PROFILE_W * t) - 1.0)
    speed = 8.0 + t + 3.0 * np.sin(PROFILE_W * t)
    acceleration = 1.0 + 3.0 * PROFILE_W * np.cos(PROFILE_W * t)
    return angle, speed, acceleration


# ------------------------------------------------------------------------------------------------
# Clean inputs: the design's steady-state behaviour


@pytest.mark.parametrize('rate_hz', [1000.0, 100.0])
def test_speed_ramp_is_followed_without_lag(rate_hz):
    # A constant acceleration: the type-3 filter is exact on parabolas, so after its start-up
    # both errors vanish to rounding (the ramp lag the design implies is zero).
    stamps = np.arange(int(2.0 * rate_hz)) / rate_hz
    angle = 0.3 + 7.0 * stamps + 0.5 * 4.0 * stamps ** 2
    omega, epsilon = _run(InputEstimator(), stamps, _wrap(angle))
    settled = stamps > 0.5
    assert np.abs(omega[settled] - (7.0 + 4.0 * stamps[settled])).max() < 1e-8
    assert np.abs(epsilon[settled] - 4.0).max() < 1e-5


@pytest.mark.parametrize('rate_hz', [1000.0, 100.0])
def test_constant_jerk_leaves_the_designed_steady_errors(rate_hz):
    jerk = 30.0
    dt = 1.0 / rate_hz
    stamps = np.arange(int(2.0 * rate_hz)) * dt
    angle = 2.0 * stamps + 0.5 * stamps ** 2 + jerk * stamps ** 3 / 6.0
    omega, epsilon = _run(InputEstimator(), stamps, angle)
    speed_error = omega[-1] - (2.0 + stamps[-1] + 0.5 * jerk * stamps[-1] ** 2)
    acceleration_error = epsilon[-1] - (1.0 + jerk * stamps[-1])
    expected = _steady_error_under_constant_jerk(dt, 3, jerk)
    assert speed_error == pytest.approx(expected[1], rel=1e-6)
    assert acceleration_error == pytest.approx(expected[2], rel=1e-6)
    # Continuous-time limit -3 j / w^2 and -3 j / w: within 7 % at 1 kHz (w dt = 0.13); at
    # 100 Hz (w dt = 1.26) the sampled filter lags less (0.74 and 0.92 of them).
    low, high = (0.93, 1.0) if rate_hz == 1000.0 else (0.7, 1.0)
    assert low <= speed_error / (-3.0 * jerk / W_C ** 2) <= high
    assert low <= acceleration_error / (-3.0 * jerk / W_C) <= high


@pytest.mark.parametrize('rate_hz', [1000.0, 100.0])
def test_sine_response_matches_the_designed_frequency_response(rate_hz):
    dt = 1.0 / rate_hz
    stamps = np.arange(int(3.0 * rate_hz)) * dt
    w = PROFILE_W
    omega, epsilon = _run(InputEstimator(), stamps, _wrap(np.sin(w * stamps)))
    settled = stamps > 1.0
    response = _frequency_response(dt, 3, w)
    assert _sine_fit(stamps[settled], omega[settled], w) == pytest.approx(response[1], rel=1e-6)
    assert _sine_fit(stamps[settled], epsilon[settled], w) == pytest.approx(response[2], rel=1e-6)
    if rate_hz == 1000.0:
        # The continuous-time design: omega / omega_true = (3 w^2 s + w^3) / (s + w)^3 and
        # epsilon / epsilon_true = w^3 / (s + w)^3, at s = j W.
        s = 1j * w
        speed_ratio = (3.0 * W_C ** 2 * s + W_C ** 3) / (s + W_C) ** 3
        acceleration_ratio = W_C ** 3 / (s + W_C) ** 3
        assert abs(response[1] / s / speed_ratio - 1.0) < 0.01
        assert abs(response[2] / s ** 2 / acceleration_ratio - 1.0) < 0.01


@pytest.mark.parametrize('rate_hz', [1000.0, 100.0])
def test_ramping_and_oscillating_speed_is_tracked_within_the_designed_error(rate_hz):
    stamps = np.arange(int(4.0 * rate_hz)) / rate_hz
    angle, speed, acceleration = _profile(stamps)
    omega, epsilon = _run(InputEstimator(), stamps, _wrap(angle))
    settled = stamps > 0.5
    # The ramp part costs nothing (type 3); the oscillation's error is |H - 1| of its amplitude.
    response = _frequency_response(1.0 / rate_hz, 3, PROFILE_W)
    s = 1j * PROFILE_W
    speed_bound = 3.0 * abs(response[1] / s - 1.0)
    acceleration_bound = 3.0 * PROFILE_W * abs(response[2] / s ** 2 - 1.0)
    assert np.abs(omega[settled] - speed[settled]).max() < 1.05 * speed_bound
    assert np.abs(epsilon[settled] - acceleration[settled]).max() < 1.05 * acceleration_bound
    # And in absolute terms, at the default 20 Hz: about 0.1 rad/s and 11 rad/s^2 peak
    # on a 37.7 rad/s^2 oscillation of the acceleration.
    assert speed_bound < 0.12 and acceleration_bound < 12.0


def test_wrapped_positions_give_the_same_estimates_as_unwrapped():
    stamps = np.arange(3000) / 1000.0
    angle, _, _ = _profile(stamps)
    assert angle[-1] > 8.0 * math.pi  # four turns and more
    unwrapped = _run(InputEstimator(), stamps, angle)
    wrapped = _run(InputEstimator(), stamps, _wrap(angle))
    negative = _run(InputEstimator(), stamps, _wrap(angle) - 8.0 * math.pi)
    for other in (wrapped, negative):
        np.testing.assert_allclose(other[0], unwrapped[0], rtol=0, atol=1e-8)
        np.testing.assert_allclose(other[1], unwrapped[1], rtol=0, atol=1e-5)


def test_results_are_identical_for_identical_inputs():
    rng = np.random.default_rng(7)
    stamps = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 2000))
    angle, speed, _ = _profile(stamps)
    first = _run(InputEstimator(), stamps, _wrap(angle))
    second = _run(InputEstimator(), stamps, _wrap(angle))
    assert np.array_equal(first[0], second[0], equal_nan=True)
    assert np.array_equal(first[1], second[1], equal_nan=True)


def test_epoch_stamps_lose_no_useful_precision():
    # Header stamps as float seconds since 1970 resolve 0.24 us: a timing noise far below a
    # 4096-count encoder's (10 rad/s * 0.12 us = 1.2e-6 rad against 4.4e-4 rad).
    stamps = np.arange(3000) / 1000.0
    angle, _, _ = _profile(stamps)
    near_zero = _run(InputEstimator(), stamps, _wrap(angle))
    epoch = _run(InputEstimator(), stamps + 1.7e9, _wrap(angle))
    settled = stamps > 0.5
    assert np.abs(epoch[0] - near_zero[0])[settled].max() < 1e-3
    assert np.abs(epoch[1] - near_zero[1])[settled].max() < 0.05


# ------------------------------------------------------------------------------------------------
# Velocity given


def test_given_velocity_is_the_speed_exactly():
    rng = np.random.default_rng(3)
    stamps = np.arange(500) / 1000.0
    velocities = rng.normal(10.0, 2.0, len(stamps))
    estimator = InputEstimator()
    for t, v in zip(stamps, velocities):
        estimate = estimator.update(float(t), 0.1 * float(t), float(v))
        assert estimate.omega == float(v)


def test_acceleration_from_velocity_follows_a_ramp_exactly_and_a_sine_as_designed():
    rate_hz = 1000.0
    dt = 1.0 / rate_hz
    stamps = np.arange(3000) * dt
    angle, speed, acceleration = _profile(stamps)
    omega, epsilon = _run(InputEstimator(), stamps, _wrap(angle), speed)
    assert np.array_equal(omega, speed)
    # epsilon = (response to 8 + t) + (response to the sine): exact on the ramp, the g-h
    # filter's frequency response on the sine.
    settled = stamps > 0.5
    response = _frequency_response(dt, 2, PROFILE_W)[1]
    predicted = 1.0 + (response * 3.0 * np.exp(1j * PROFILE_W * stamps)).imag
    np.testing.assert_allclose(epsilon[settled], predicted[settled], rtol=0, atol=1e-6)
    # Continuous limit w^2 / (s + w)^2 (delay 2 / w): within 1 %.
    s = 1j * PROFILE_W
    assert abs(response / s / (W_C ** 2 / (s + W_C) ** 2) - 1.0) < 0.01
    assert np.abs(epsilon[settled] - acceleration[settled]).max() < 8.0


def test_estimates_continue_from_positions_when_the_velocity_stops():
    stamps = np.arange(2000) / 1000.0
    angle, speed, _ = _profile(stamps)
    with_velocity = stamps < 1.0
    estimator = InputEstimator()
    reference = InputEstimator()
    for t, z, v, given in zip(stamps, _wrap(angle), speed, with_velocity):
        estimate = estimator.update(float(t), float(z), float(v) if given else None)
        from_positions = reference.update(float(t), float(z))
        if given:
            assert estimate.omega == float(v)
        elif from_positions is not None:
            assert estimate == from_positions


# ------------------------------------------------------------------------------------------------
# Warm-up, resets, bad samples


def test_warm_up_gives_none_then_the_chord_then_the_parabola():
    stamps = [10.0, 10.002, 10.003]
    angle = [0.5 + 3.0 * (t - 10.0) + 0.5 * 40.0 * (t - 10.0) ** 2 for t in stamps]
    estimator = InputEstimator()
    assert estimator.update(stamps[0], angle[0]) is None
    chord = (angle[1] - angle[0]) / (stamps[1] - stamps[0])
    assert estimator.update(stamps[1], angle[1]) == pytest.approx(Estimate(chord, 0.0))
    # Three samples of a parabola with unequal intervals: its speed and acceleration exactly.
    omega, epsilon = estimator.update(stamps[2], angle[2])
    assert omega == pytest.approx(3.0 + 40.0 * 0.003, rel=1e-6)
    assert epsilon == pytest.approx(40.0, rel=1e-5)


def test_warm_up_with_a_velocity_reports_zero_acceleration_first():
    estimator = InputEstimator()
    assert estimator.update(1.0, 0.0, 5.0) == Estimate(5.0, 0.0)
    assert estimator.update(1.01, 0.05, 5.2) == pytest.approx(Estimate(5.2, 20.0))


def test_time_going_backwards_resets_and_restarts_from_that_sample():
    estimator = InputEstimator()
    for i in range(100):
        estimator.update(5.0 + i * 1e-3, 2.0 * i * 1e-3)
        assert estimator.last_reset_reason is None
    assert estimator.update(1.0, 0.3) is None
    assert estimator.last_reset_reason == 'backwards'
    # The next sample sees only the restart sample: the chord from it, not the old history.
    assert estimator.update(1.001, 0.305).omega == pytest.approx(5.0)
    assert estimator.last_reset_reason is None


def test_gap_longer_than_max_gap_resets_and_shorter_does_not():
    settings = EstimatorSettings(max_gap=0.05)
    estimator = InputEstimator(settings)
    estimator.update(0.0, 0.0)
    estimator.update(0.001, 0.002)
    estimator.update(0.05, 0.1)
    assert estimator.last_reset_reason is None
    assert estimator.update(0.2, 0.4) is None
    assert estimator.last_reset_reason == 'gap'
    with pytest.raises(ValueError):
        estimator.update(0.2, 0.4)
    assert estimator.last_reset_reason == 'gap'
    assert estimator.update(0.201, 0.403).omega == pytest.approx(3.0)
    # With a velocity a restarted sample still has a speed, and a zero acceleration.
    assert estimator.update(0.5, 0.0, 4.0) == Estimate(4.0, 0.0)
    assert estimator.last_reset_reason == 'gap'


def test_step_gives_what_update_gives_as_a_plain_tuple():
    """The pipeline calls step, after its own checks: update without the wrapping."""
    rng = np.random.default_rng(7)
    stamps = np.cumsum(rng.choice([1e-3, 2e-3, 0.3, -0.01], size=600, p=[0.9, 0.06, 0.02, 0.02]))
    by_update, by_step = InputEstimator(), InputEstimator()
    resets = set()
    for t, z, v, given in zip(stamps, rng.normal(size=600), rng.normal(size=600),
                              rng.random(600) < 0.5):
        velocity = float(v) if given else None
        expected = by_update.update(float(t), float(z), velocity)
        got = by_step.step(float(t), float(z), velocity)
        assert got == (None if expected is None else tuple(expected))
        assert got is None or type(got) is tuple
        assert by_step.last_reset_reason == by_update.last_reset_reason
        resets.add(by_update.last_reset_reason)
    assert resets == {None, 'gap', 'backwards'}   # the stream took every branch
    with pytest.raises(ValueError, match='dt == 0'):
        by_step.step(float(stamps[-1]), 0.0)


def test_reset_forgets_every_sample():
    estimator = InputEstimator()
    estimator.update(0.0, 0.0)
    estimator.update(0.001, 0.01)
    estimator.reset()
    assert estimator.update(0.002, 0.02) is None


def test_repeated_stamp_raises_and_changes_nothing():
    stamps = np.arange(50) / 1000.0
    angle = 3.0 * stamps
    estimator = InputEstimator()
    reference = InputEstimator()
    for t, z in zip(stamps, angle):
        expected = reference.update(float(t), float(z))
        assert estimator.update(float(t), float(z)) == expected
        with pytest.raises(ValueError, match='dt == 0'):
            estimator.update(float(t), float(z) + 1.0)


@pytest.mark.parametrize('sample', [
    (math.nan, 0.0, None), (math.inf, 0.0, None), (0.01, math.nan, None),
    (0.01, 0.0, math.nan), (0.01, 0.0, -math.inf)])
def test_non_finite_sample_raises_and_changes_nothing(sample):
    estimator = InputEstimator()
    reference = InputEstimator()
    estimator.update(0.0, 0.0)
    reference.update(0.0, 0.0)
    with pytest.raises(ValueError):
        estimator.update(*sample)
    assert estimator.update(0.002, 0.01) == reference.update(0.002, 0.01)


def test_assume_constant_speed_reports_zero_acceleration_and_the_same_speed():
    stamps = np.arange(1000) / 1000.0
    angle, speed, _ = _profile(stamps)
    omega, epsilon = _run(InputEstimator(), stamps, _wrap(angle))
    constant = InputEstimator(EstimatorSettings(assume_constant_speed=True))
    omega_c, epsilon_c = _run(constant, stamps, _wrap(angle))
    assert np.array_equal(omega_c, omega, equal_nan=True)
    assert np.all(epsilon_c[1:] == 0.0)
    _, epsilon_v = _run(constant, stamps + 10.0, _wrap(angle), speed)
    assert np.all(epsilon_v == 0.0)


# ------------------------------------------------------------------------------------------------
# Quantized encoder, jittered stamps


def test_quantized_encoder_errors_match_the_noise_the_design_implies():
    # 4096 counts/rev at 1 kHz, no velocity, a constant acceleration so that every error is
    # quantization: uniform, sigma = step / sqrt(12), about white at 6 counts per sample.
    dt = 1e-3
    stamps = np.arange(6000) * dt
    angle = 6.0 * stamps + 0.5 * 1.5 * stamps ** 2
    counts = np.floor(angle / COUNT_STEP)
    omega, epsilon = _run(InputEstimator(), stamps, _wrap(counts * COUNT_STEP))
    settled = stamps > 0.5
    speed_error = omega[settled] - (6.0 + 1.5 * stamps[settled])
    acceleration_error = epsilon[settled] - 1.5
    sigma = COUNT_STEP / math.sqrt(12.0)
    _, speed_std, acceleration_std = _noise_std(dt, 3, sigma)
    assert 0.8 < np.sqrt(np.mean(speed_error ** 2)) / speed_std < 1.25
    assert 0.8 < np.sqrt(np.mean(acceleration_error ** 2)) / acceleration_std < 1.25
    assert np.abs(speed_error).max() < 5.0 * speed_std
    assert np.abs(acceleration_error).max() < 5.0 * acceleration_std
    # The docstring's continuous-time figures: 0.026 rad/s and 1.1 rad/s^2, within 15 %.
    assert speed_std == pytest.approx(sigma * math.sqrt(1.75 * W_C ** 3 * dt), rel=0.15)
    assert acceleration_std == pytest.approx(sigma * math.sqrt(0.1875 * W_C ** 5 * dt), rel=0.15)
    assert speed_std < 0.03 and acceleration_std < 1.3


@pytest.mark.parametrize('rate_hz', [1000.0, 100.0])
def test_jittered_stamps_are_tracked_like_regular_ones(rate_hz):
    # Samples taken at the stamps, the intervals uniform in [0.6, 1.4] of nominal.
    rng = np.random.default_rng(11)
    nominal = 1.0 / rate_hz
    regular = np.arange(int(4.0 * rate_hz)) * nominal
    jittered = np.cumsum(rng.uniform(0.6 * nominal, 1.4 * nominal, len(regular)))
    errors = []
    for stamps in (regular, jittered):
        angle, speed, acceleration = _profile(stamps)
        omega, epsilon = _run(InputEstimator(), stamps, _wrap(angle))
        settled = stamps > 0.5
        errors.append((np.abs(omega[settled] - speed[settled]).max(),
                       np.abs(epsilon[settled] - acceleration[settled]).max()))
    (speed_regular, acceleration_regular), (speed_jittered, acceleration_jittered) = errors
    assert speed_jittered < 1.3 * speed_regular
    assert acceleration_jittered < 1.3 * acceleration_regular


# ------------------------------------------------------------------------------------------------
# Settings


def test_default_settings_are_valid():
    EstimatorSettings().validate()
    assert EstimatorSettings().bandwidth_hz > 0.0 and EstimatorSettings().max_gap > 0.0


@pytest.mark.parametrize('field, value', [
    ('bandwidth_hz', 0.0), ('bandwidth_hz', -5.0), ('bandwidth_hz', math.nan),
    ('bandwidth_hz', math.inf), ('bandwidth_hz', '20'), ('bandwidth_hz', True),
    ('max_gap', 0.0), ('max_gap', -0.1), ('max_gap', math.nan), ('max_gap', None),
    ('assume_constant_speed', 1), ('assume_constant_speed', 'false')])
def test_validate_rejects_a_bad_setting_naming_it(field, value):
    settings = EstimatorSettings()._replace(**{field: value})
    # The message starts with the field's name: the node swaps in its parameter's name.
    with pytest.raises(ValueError, match=f'^{field} '):
        settings.validate()
    with pytest.raises(ValueError, match=f'^{field} '):
        InputEstimator(settings)
