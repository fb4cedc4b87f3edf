# SPDX-License-Identifier: Apache-2.0
"""
Geometry of the joint model: the cross orientation and the output angle.

Expected values come from scipy's ``Rotation``, from the pin constraints solved numerically and
from the pin geometry of ``test_model_reference``; none from the model's own formulas.
"""

import math

from model_reference import (assembly_frame, brute_force_cross_frames, E3, output_axis, pin_frames,
                             signed_angle_about)
import numpy as np
from scipy.spatial.transform import Rotation

from ujoint_ros.model import CardanJoint, solve


NO_INERTIA = (0.0, 0.0, 0.0)


def rot_z(angle):
    """Return the matrix turning by ``angle`` (rad) about z, for each angle: shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1),
                     np.stack([zero, zero, one], -1)], -2)


def rot_x(angle):
    """Return the matrix turning by ``angle`` (rad) about x, for each angle: shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([one, zero, zero], -1), np.stack([zero, c, -s], -1),
                     np.stack([zero, s, c], -1)], -2)


def quaternion_distance(q, p):
    """Return the distance between unit quaternions q and p, treating q and -q as equal."""
    return np.minimum(np.linalg.norm(q - p, axis=-1), np.linalg.norm(q + p, axis=-1))


def random_samples(seed, count=500):
    """Return seeded random shaft angles, yoke phases and input angles (rad)."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(0.0, 1.4, count), rng.uniform(-math.pi, math.pi, count),
            rng.uniform(-30.0, 30.0, count))


def model_frames(solution):
    """Return the cross frames (..., 3, 3) that the model's quaternions (x, y, z, w) describe."""
    return Rotation.from_quat(np.reshape(solution.cross_quaternion, (-1, 4))).as_matrix()


def test_quaternion_is_rz_theta_times_rx_gamma():
    """The quaternion scipy gives Rz(phi1 + beta) Rx(gamma) is the model's, up to sign."""
    a, beta, phi1 = random_samples(1)
    solution = solve(a, beta, NO_INERTIA, phi1, 1.0)
    matrices = rot_z(phi1 + beta) @ rot_x(solution.cross_roll)
    expected = Rotation.from_matrix(matrices).as_quat()
    assert np.max(quaternion_distance(solution.cross_quaternion, expected)) < 1e-14


def test_quaternion_follows_the_pin_constraints_solved_numerically():
    """Over two turns, the model's frame is the one a solver continues to from assembly."""
    for a, beta in ((0.0, 0.0), (0.8, 1.1), (1.35, -2.5), (1.0, math.pi / 2)):
        lead_in = np.linspace(0.0, beta, max(2, int(abs(beta) / 0.08) + 1))
        phi1 = np.linspace(0.0, 4.0 * math.pi, 161)
        frames = brute_force_cross_frames(np.concatenate([lead_in, beta + phi1[1:]]), a)
        frames = frames[len(lead_in) - 1:]
        solution = CardanJoint(a, beta).solve(phi1, 1.0)
        assert np.max(np.abs(model_frames(solution) - frames)) < 1e-12


def test_quaternion_is_unit_and_sign_continuous_over_many_turns():
    """|q| = 1 and consecutive quaternions of a dense sweep stay on one sheet of the cover."""
    phi1 = np.linspace(-20.0 * math.pi, 20.0 * math.pi, 40001)
    for a in (0.0, 0.7, 1.4):
        q = CardanJoint(a, 0.3).solve(phi1, 1.0).cross_quaternion
        assert np.max(np.abs(np.linalg.norm(q, axis=-1) - 1.0)) < 1e-15
        assert np.min(np.sum(q[1:] * q[:-1], axis=-1)) > 0.99
        # One full input turn is the same rotation but the other quaternion: the double cover.
        turn = 2000
        assert np.max(np.abs(q[turn:] + q[:-turn])) < 1e-12


def test_random_samples_satisfy_the_pin_constraints():
    """Over random geometry the input pin is Rz(theta) e1 and the output pin is normal to d."""
    a, beta, phi1 = random_samples(2)
    solution = solve(a, beta, NO_INERTIA, phi1, 1.0)
    frames = model_frames(solution)
    pa, pb = frames[:, :, 0], frames[:, :, 2]
    theta = phi1 + beta
    assert np.max(np.abs(np.linalg.norm(solution.cross_quaternion, axis=-1) - 1.0)) < 1e-15
    assert np.max(np.abs(np.sum(pb * output_axis(a), axis=-1))) < 1e-14
    assert np.max(np.abs(pa @ E3)) < 1e-14
    assert np.max(np.abs(pa - np.stack([np.cos(theta), np.sin(theta), 0 * theta], -1))) < 1e-14
    assert np.max(np.abs(np.sum(pa * pb, axis=-1))) < 1e-14


def test_random_samples_match_the_pin_geometry():
    """Frame and roll equal the reference built from pb = pa x d / |pa x d| for random samples."""
    a, beta, phi1 = random_samples(3)
    solution = solve(a, beta, NO_INERTIA, phi1, 1.0)
    reference = pin_frames(phi1 + beta, a)
    assert np.max(np.abs(model_frames(solution) - reference['frame'])) < 1e-14
    assert np.max(np.abs(solution.cross_roll - reference['roll'])) < 1e-13
    assert np.all((solution.cross_roll > 0.0) & (solution.cross_roll < math.pi))


def test_theorem_1_residual_vanishes():
    """The paper's Theorem 1: tan a tan gamma cos theta = 1 wherever cos theta is not ~0."""
    a, beta, phi1 = random_samples(4, 2000)
    theta = phi1 + beta
    keep = (np.abs(np.cos(theta)) > 0.05) & (a > 0.02)
    solution = solve(a[keep], beta[keep], NO_INERTIA, phi1[keep], 1.0)
    residual = np.tan(a[keep]) * np.tan(solution.cross_roll) * np.cos(theta[keep]) - 1.0
    assert keep.sum() > 1500
    assert np.max(np.abs(residual)) < 1e-12


def measured_output_angles(frames, shaft_angle):
    """Return the unwrapped angle (rad) of each frame's output pin about d from the first one."""
    pb = frames[..., 2]
    d = output_axis(shaft_angle)
    return np.unwrap(signed_angle_about(d, pb[0], pb))


def test_output_angle_is_the_angle_of_the_output_pin_about_d():
    """phi2 is the turn of the output pin about +d from its place at phi1 = 0, over 10 turns."""
    phi1 = np.linspace(0.0, 20.0 * math.pi, 20001)
    for a, beta in ((0.0, 0.7), (0.5, 0.0), (0.9, math.pi / 2), (1.4, -2.0), (1.2, 3.0)):
        solution = CardanJoint(a, beta).solve(phi1, 1.0)
        from_reference = measured_output_angles(pin_frames(phi1 + beta, a)['frame'], a)
        from_model = measured_output_angles(model_frames(solution), a)
        assert np.max(np.abs(solution.output_angle - from_reference)) < 1e-12
        assert np.max(np.abs(solution.output_angle - from_model)) < 1e-12


def test_output_angle_is_continuous_and_makes_the_same_turns():
    """No jumps over 10 turns: each step at most 1/cos a of the input step; 10 turns out."""
    phi1 = np.linspace(0.0, 20.0 * math.pi, 20001)
    step = phi1[1] - phi1[0]
    for a in (0.3, 1.0, 1.4):
        for beta in (-1.0, 0.0, 2.5):
            phi2 = CardanJoint(a, beta).solve(phi1, 1.0).output_angle
            steps = np.diff(phi2)
            assert np.all(steps > 0.0)
            assert np.max(steps) <= step / math.cos(a) * (1.0 + 1e-6)
            assert abs(phi2[-1] - 20.0 * math.pi) < 1e-12


def test_output_angle_is_zero_at_zero_input_for_every_yoke_phase():
    """phi2(phi1 = 0) = 0 whatever beta, on the float path and the array path."""
    betas = np.concatenate([np.linspace(-10.0, 10.0, 201),
                            [math.pi / 2, -math.pi / 2, math.pi, -math.pi, 2 * math.pi]])
    for a in (0.0, 0.6, 1.4):
        for beta in betas:
            assert abs(CardanJoint(a, float(beta)).solve(0.0, 1.0).output_angle) < 1e-15
        phi2 = solve(a, betas, NO_INERTIA, np.zeros_like(betas), 1.0).output_angle
        assert np.max(np.abs(phi2)) < 1e-15


def test_wrapped_input_gives_an_output_wrapped_at_the_same_samples():
    """phi1 kept in [-pi, pi) gives phi2 that jumps by exactly 2 pi where phi1 does."""
    rng = np.random.default_rng(5)
    phi1 = np.linspace(-10.0 * math.pi, 10.0 * math.pi, 10007) + 0.123
    wrapped = (phi1 + math.pi) % (2.0 * math.pi) - math.pi
    turns = np.round((wrapped - phi1) / (2.0 * math.pi))
    jumps = np.flatnonzero(np.abs(np.diff(wrapped)) > math.pi)
    assert len(jumps) == 10
    for a, beta in zip(rng.uniform(0.0, 1.4, 6), rng.uniform(-math.pi, math.pi, 6)):
        joint = CardanJoint(a, beta)
        phi2 = joint.solve(phi1, 1.0).output_angle
        phi2_wrapped = joint.solve(wrapped, 1.0).output_angle
        assert np.max(np.abs(phi2_wrapped - phi2 - 2.0 * math.pi * turns)) < 1e-12
        assert np.array_equal(np.flatnonzero(np.abs(np.diff(phi2_wrapped)) > math.pi), jumps)
        step_change = np.diff(phi2_wrapped) - np.diff(phi2)
        assert np.max(np.abs(step_change[jumps] + 2.0 * math.pi)) < 1e-12
        assert np.max(np.abs(np.delete(step_change, jumps))) < 1e-12


def test_assembly_position_of_the_output_pin_is_in_the_shafts_plane():
    """At theta = 0 the model's output pin is b0 = (0, -cos a, sin a), where phi2 starts."""
    for a in (0.0, 0.4, 1.3):
        frame = model_frames(CardanJoint(a).solve(0.0, 1.0))[0]
        assert np.max(np.abs(frame - assembly_frame(a))) < 1e-15
