# SPDX-License-Identifier: Apache-2.0
"""The independent geometric reference of model_reference.py checked against itself."""

import math

from model_reference import (brute_force_cross_frames, central_difference, output_angle_sweep,
                             pin_frames, pin_rates, pin_residuals, signed_angle_about)
import numpy as np
from scipy.spatial.transform import Rotation


def test_brute_force_frames_satisfy_the_pin_constraints():
    """The numerical solver drives every pin residual to rounding, over a full turn."""
    thetas = np.linspace(0.0, 2.0 * math.pi, 121)
    for a in (0.5, 1.3):
        frames = brute_force_cross_frames(thetas, a)
        for theta, frame in zip(thetas, frames):
            assert np.max(np.abs(pin_residuals(frame, theta, a))) < 1e-13
            assert np.allclose(frame.T @ frame, np.eye(3), atol=1e-13)
            assert np.linalg.det(frame) > 0.0


def test_pin_frames_follow_the_brute_force_branch():
    """The cross-product frame is the one the solver continues to from the assembly frame."""
    thetas = np.linspace(0.0, 4.0 * math.pi, 241)
    for a in (0.0, 0.9, 1.4):
        frames = brute_force_cross_frames(thetas, a)
        reference = pin_frames(thetas, a)['frame']
        assert np.max(np.abs(frames - reference)) < 1e-12


def test_pin_frame_derivatives_match_central_differences():
    """pb', dR/dt, Omega and the output speed agree with differences of the frames themselves."""
    rng = np.random.default_rng(7)
    theta = rng.uniform(-10.0, 10.0, 200)
    a = rng.uniform(0.0, 1.4, 200)
    rate = rng.uniform(-5.0, 5.0, 200)
    t = np.zeros(200)
    step = 1e-4

    def at(key):
        return lambda time: pin_frames(theta + rate * time, a)[key]

    pins = pin_frames(theta, a, rate)
    for key in ('pb', 'frame'):
        numeric = central_difference(at(key), t, step)
        assert np.max(np.abs(numeric - pins[key + '_dot'])) < 1e-9
    frame_dot = central_difference(at('frame'), t, step)
    skew = np.swapaxes(pins['frame'], -1, -2) @ frame_dot
    assert np.max(np.abs(skew + np.swapaxes(skew, -1, -2))) < 1e-9
    numeric_rate = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
    assert np.max(np.abs(numeric_rate - pins['body_rate'])) < 1e-9

    def angle_of_pb(time):
        moved = pin_frames(theta + rate * time, a)
        return signed_angle_about(moved['d'], pins['pb'], moved['pb'])

    numeric_speed = central_difference(angle_of_pb, t, step)
    assert np.max(np.abs(numeric_speed - pins['output_speed'])) < 1e-9


def test_pin_rates_on_floats_equal_pin_frames():
    """The plain-float rates are those of the array reference."""
    rng = np.random.default_rng(9)
    for theta, a, rate in zip(rng.uniform(-10, 10, 50), rng.uniform(0, 1.4, 50),
                              rng.uniform(-5, 5, 50)):
        body_rate, output_speed = pin_rates(float(theta), float(a), float(rate))
        pins = pin_frames(theta, a, rate)
        assert np.max(np.abs(np.array(body_rate) - pins['body_rate'])) < 1e-13
        assert abs(output_speed - pins['output_speed']) < 1e-13


def test_pin_frame_roll_rebuilds_the_frame():
    """The roll angle is the turn about pa: Rz(theta) Rx(roll) is the pin frame."""
    rng = np.random.default_rng(8)
    theta = rng.uniform(-10.0, 10.0, 300)
    a = rng.uniform(0.0, 1.4, 300)
    pins = pin_frames(theta, a)
    rebuilt = Rotation.from_euler('ZX', np.stack([theta, pins['roll']], axis=-1)).as_matrix()
    assert np.max(np.abs(rebuilt - pins['frame'])) < 1e-13


def test_output_angle_sweep_is_the_input_angle_without_a_bend():
    """At a = 0 the output pin turns with the input shaft, so the measured angle is theta."""
    thetas = np.linspace(0.0, 20.0 * math.pi, 2001)
    assert np.max(np.abs(output_angle_sweep(thetas, 0.0) - thetas)) < 1e-12
