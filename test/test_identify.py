# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_ros.identify`` recovers the bend angle and the yoke phase from two encoders.

The input shaft moves by the package's own drive profiles (``ujoint_ros.drive``), measured by
its encoder model; the true output angle comes from the pin-geometry references of
``test_model_reference`` (no model code): the cross solved numerically from the pin
constraints (``brute_force_cross_frames``) and, for long runs, its cross-product form
``pin_frames`` that those tests check against it. Noise, quantization, reversal, gaps, a
wrong output sign and a = 0 are covered, and every refusal by its message.
"""

import math

from identify_signals import COUNTS, drive_input, encoders, STEP, true_output
from model_reference import (assembly_frame, brute_force_cross_frames, output_axis,
                             signed_angle_about)
import numpy as np
import pytest
from ujoint_ros.drive import measured_position
from ujoint_ros.identify import encoder_resolution, identify, IdentifyError, output_angle
from ujoint_ros.model import CardanJoint


def beta_error(estimate, truth):
    """Return estimate - truth (rad) modulo pi, in [-pi/2, pi/2)."""
    return (estimate - truth + 0.5 * math.pi) % math.pi - 0.5 * math.pi


def test_law_is_the_models_output_angle_and_the_pin_geometry():
    """The fitted law equals the model's output angle and the pin reference over 10 turns."""
    phi1 = np.linspace(0.0, 20.0 * math.pi, 20001)
    for a, beta in ((0.0, 0.4), (0.3, 0.0), (0.9, 1.2), (1.3, -2.6)):
        law = output_angle(phi1, a, beta)
        assert np.max(np.abs(law - CardanJoint(a, beta).solve(phi1, 1.0).output_angle)) < 1e-12
        assert np.max(np.abs(law - true_output(phi1, a, beta))) < 1e-11


def test_pin_constraints_solved_numerically_give_back_their_geometry():
    """Output angles of crosses solved from the pin constraints alone are fitted exactly."""
    a, beta = math.radians(35.0), 0.8
    lead_in = np.linspace(0.0, beta, 12)
    phi1 = np.linspace(0.0, 4.0 * math.pi, 241)
    frames = brute_force_cross_frames(np.concatenate([lead_in, beta + phi1[1:]]), a)
    pb = frames[lead_in.size - 1:, :, 2]
    b0 = assembly_frame(a)[:, 2]
    sweep = np.unwrap(signed_angle_about(output_axis(a), b0, pb))
    phi2 = sweep - sweep[0]
    assert np.max(np.abs(output_angle(phi1, a, beta) - phi2)) < 1e-10
    result = identify(phi1, phi2 - 0.4)
    assert abs(result.shaft_angle - a) < 1e-9
    assert abs(beta_error(result.yoke_phase, beta)) < 1e-9
    assert abs(result.output_offset + 0.4) < 1e-9


@pytest.mark.parametrize('a_deg, beta', [(5.0, 0.3), (25.0, -1.1), (60.0, 2.0)])
def test_exact_positions_give_the_geometry_to_rounding(a_deg, beta):
    """Unquantized positions of the pin geometry give a, beta (mod pi) and the offset."""
    a = math.radians(a_deg)
    _, phi1, _ = drive_input(duration=2.0, rate=500.0)
    x, y = encoders(phi1, true_output(phi1, a, beta), counts=0, offset=0.7)
    result = identify(x, y)
    assert abs(result.shaft_angle - a) < 1e-9
    assert abs(beta_error(result.yoke_phase, beta)) < 1e-8
    assert -0.5 * math.pi <= result.yoke_phase < 0.5 * math.pi
    assert abs(result.output_offset - 0.7) < 1e-9
    assert result.output_sign == 1
    assert result.resolution == 0.0


@pytest.mark.parametrize('a_deg', [5.0, 10.0, 30.0, 60.0])
def test_two_4096_count_encoders_give_a_within_the_target(a_deg):
    """Issue 20's case: 10 s at 1 kHz, 2 rev/s +-30 %, no speeds: a within 0.05 deg."""
    a, beta = math.radians(a_deg), 0.8
    _, phi1, _ = drive_input()
    x, y = encoders(phi1, true_output(phi1, a, beta), offset=-2.0)
    result = identify(x, y)
    assert result.resolution == pytest.approx(STEP, rel=1e-12)
    assert abs(math.degrees(result.shaft_angle - a)) < 0.05
    if a_deg >= 10.0:
        assert abs(math.degrees(beta_error(result.yoke_phase, beta))) < 0.2
    # Two rounding encoders alone leave sqrt(2/12) = 0.41 counts RMS.
    assert 0.3 < result.residual_rms / STEP < 0.6
    assert not result.used_velocity


def test_beta_and_beta_plus_pi_and_plus_and_minus_a_give_one_result():
    """Beta is known modulo pi and a as |a|: the data of each twin are the same."""
    _, phi1, _ = drive_input(duration=3.0)
    a, beta = 0.4, 0.3
    first = identify(*encoders(phi1, output_angle(phi1, a, beta), counts=0))
    twin = identify(*encoders(phi1, output_angle(phi1, a, beta + math.pi), counts=0))
    assert twin.shaft_angle == pytest.approx(first.shaft_angle, abs=1e-12)
    assert twin.yoke_phase == pytest.approx(first.yoke_phase, abs=1e-9)
    assert first.yoke_phase == pytest.approx(beta, abs=1e-9)
    # cos(-a) = cos(a): the model's law itself cannot tell the sign of a.
    assert np.max(np.abs(output_angle(phi1, -a, beta) - output_angle(phi1, a, beta))) < 1e-12


def test_output_encoder_counting_the_other_way_is_detected():
    """An output encoder about -d gives sign -1 and the same geometry."""
    a, beta = math.radians(20.0), -0.6
    _, phi1, _ = drive_input(duration=4.0)
    x, y = encoders(phi1, true_output(phi1, a, beta), sign=-1, offset=1.0)
    result = identify(x, y)
    assert result.output_sign == -1
    assert abs(math.degrees(result.shaft_angle - a)) < 0.05
    assert abs(math.degrees(beta_error(result.yoke_phase, beta))) < 0.2
    assert 'counts the other way' in result.report()


def test_reversal_and_gaps_in_multi_turn_positions_are_fitted():
    """Back-and-forth motion, with two gaps of 0.4 s, unwrapped encoders: still identified."""
    a, beta = math.radians(35.0), 1.0
    t, phi1, _ = drive_input('reversal', duration=8.0, speed=12.0, reversal_period=4.0)
    x, y = encoders(phi1, true_output(phi1, a, beta), offset=0.2, wrap=False)
    keep = ~(((t > 1.0) & (t < 1.4)) | ((t > 5.0) & (t < 5.4)))
    result = identify(x[keep], y[keep])
    assert abs(math.degrees(result.shaft_angle - a)) < 0.05
    assert abs(math.degrees(beta_error(result.yoke_phase, beta))) < 0.2
    assert result.samples == np.count_nonzero(keep)


def test_speeds_enter_the_fit_when_both_are_given():
    """Exact speeds with coarse positions: the speed block sharpens a, and is reported."""
    a, beta = math.radians(15.0), 0.5
    _, phi1, omega1 = drive_input(duration=4.0)
    solution = CardanJoint(a, beta).solve(phi1, omega1)
    rng = np.random.default_rng(3)
    x = phi1 + rng.normal(0.0, 2e-3, phi1.size)
    y = solution.output_angle + rng.normal(0.0, 2e-3, phi1.size)
    w2 = solution.output_speed + rng.normal(0.0, 1e-4, phi1.size)
    positions_only = identify(x, y)
    with_speeds = identify(x, y, omega1, w2)
    assert with_speeds.used_velocity and not positions_only.used_velocity
    assert with_speeds.shaft_angle_sigma < 0.5 * positions_only.shaft_angle_sigma
    assert abs(with_speeds.shaft_angle - a) < 4.0 * with_speeds.shaft_angle_sigma
    assert abs(beta_error(with_speeds.yoke_phase, beta)) < 4.0 * with_speeds.yoke_phase_sigma


def test_one_sigma_matches_the_scatter_of_noisy_trials():
    """Over 40 trials with white noise, the spread of a and beta is the reported sigma."""
    a, beta = math.radians(8.0), 0.9
    _, phi1, _ = drive_input(duration=2.0)
    truth = output_angle(phi1, a, beta)
    rng = np.random.default_rng(7)
    errors, sigmas = [], []
    for _ in range(40):
        result = identify(phi1 + rng.normal(0.0, 1e-3, phi1.size),
                          truth + rng.normal(0.0, 1e-3, phi1.size), resolution=0.0)
        errors.append((result.shaft_angle - a, beta_error(result.yoke_phase, beta)))
        sigmas.append((result.shaft_angle_sigma, result.yoke_phase_sigma))
    ratio = np.std(errors, axis=0) / np.mean(sigmas, axis=0)
    assert np.all((ratio > 0.6) & (ratio < 1.5)), ratio


def test_resolution_is_found_from_wrapped_counts_and_zero_for_floats():
    """Wrapped 4096-count positions give 2 pi / 4096; float positions give 0."""
    _, phi1, _ = drive_input(duration=1.0)
    assert encoder_resolution(measured_position(phi1, COUNTS, wrap=True)) == pytest.approx(STEP)
    assert encoder_resolution(measured_position(phi1, 1000, wrap=False)) == pytest.approx(
        2.0 * math.pi / 1000)
    assert encoder_resolution(phi1 + 1e-4) == 0.0


def test_refuses_too_few_samples():
    _, phi1, _ = drive_input(duration=0.04)
    with pytest.raises(IdentifyError, match=r'^too few samples: 40 .*at least 50$'):
        identify(phi1, phi1)


def test_refuses_shafts_standing_still():
    x = np.full(500, 0.25)
    with pytest.raises(IdentifyError, match='^the shafts stand still'):
        identify(x, x + 0.1)


def test_refuses_less_than_one_input_turn():
    _, phi1, _ = drive_input(duration=0.4)   # about 0.9 turns
    x, y = encoders(phi1, output_angle(phi1, 0.5, 0.0))
    covered = f'{math.degrees(np.ptp(np.unwrap(x))):.1f}'
    with pytest.raises(IdentifyError, match=rf'^less than one input turn: .* covered {covered} '
                                            'deg of the 360'):
        identify(x, y)


def test_refuses_an_output_that_does_not_follow_the_input():
    _, phi1, _ = drive_input(duration=2.0)
    rng = np.random.default_rng(1)
    with pytest.raises(IdentifyError, match='^the output does not follow the input'):
        identify(phi1, rng.uniform(-math.pi, math.pi, phi1.size))


@pytest.mark.parametrize('a_deg', [0.0, 2.0])
def test_refuses_a_bend_below_the_resolution_and_bounds_a(a_deg):
    """A bend of 0 or 2 deg with 4096 counts: beta is unobservable, and a is bounded."""
    a = math.radians(a_deg)
    _, phi1, _ = drive_input()
    x, y = encoders(phi1, true_output(phi1, a, 0.4))
    with pytest.raises(IdentifyError) as info:
        identify(x, y)
    message = str(info.value)
    assert message.startswith('the bend is below what the encoders resolve')
    assert 'beta is unobservable' in message
    bound = float(message.split('a < ')[1].split(' deg')[0])
    # The bound holds the truth; a fluctuation of one count, 2 asin(tan^2(a/2)), is 3.2 deg.
    assert max(a_deg, 3.1) < bound < 4.5
    assert '\n' not in message


def test_refuses_a_zero_bend_in_float_data_with_noise():
    """Unquantized noisy data at a = 0: refused by the significance test, with a bound."""
    _, phi1, _ = drive_input(duration=3.0)
    rng = np.random.default_rng(5)
    y = phi1 + 0.3 + rng.normal(0.0, 1e-3, phi1.size)
    with pytest.raises(IdentifyError, match=r'beta is unobservable; a < \d\.\d\d deg'):
        identify(phi1, y)
