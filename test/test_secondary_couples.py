# SPDX-License-Identifier: Apache-2.0
"""
The massless secondary couples as doc/model.md states them, against the model's shaft moments.

On the input shaft ``|T1| tan a |cos theta|``, on the output shaft ``|T2| tan a |sin psi|``
with ``psi = atan2(cos a sin theta, cos theta)`` the output-yoke pin's angle from the shafts'
plane (written here from ``tan psi = cos a tan theta``, not from the model's code), and the
published output position ``phi2 = psi(theta) - psi(beta)``, which is ``psi`` only at beta = 0.
"""

import math

import numpy as np
import pytest
from ujoint_ros.model import CardanJoint

A = 0.6


def output_yoke_angle(theta, a=A):
    """Return psi (rad): tan psi = cos a tan theta, in the quadrant of theta."""
    return np.arctan2(math.cos(a) * np.sin(theta), np.cos(theta))


def couples(beta, count=3000, seed=5):
    """Return (theta, solution, input couple, output couple) of a massless joint at ``beta``."""
    rng = np.random.default_rng(seed)
    phi1 = rng.uniform(-9.0, 9.0, count)
    torque1 = rng.uniform(-3.0, 3.0, count)
    solution = CardanJoint(A, beta).solve(phi1, 2.5, 0.0, torque1)
    d = np.array([0.0, math.sin(A), math.cos(A)])
    moment_in, moment_out = solution.input_shaft_moment, solution.output_shaft_moment
    across_in = np.hypot(moment_in[:, 0], moment_in[:, 1])
    across_out = np.linalg.norm(moment_out - np.outer(moment_out @ d, d), axis=1)
    return phi1 + beta, torque1, solution, across_in, across_out


@pytest.mark.parametrize('beta', [0.0, 0.4, math.pi / 2, -1.1])
def test_the_couples_are_t_tan_a_times_the_yoke_angles(beta):
    theta, torque1, solution, across_in, across_out = couples(beta)
    scale = math.tan(A) * np.abs(torque1).max()
    np.testing.assert_allclose(across_in, np.abs(torque1) * math.tan(A) * np.abs(np.cos(theta)),
                               rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(
        across_out, np.abs(solution.output_torque) * math.tan(A)
        * np.abs(np.sin(output_yoke_angle(theta))), rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize('beta', [0.4, math.pi / 2, -1.1])
def test_the_published_position_is_psi_less_its_value_at_beta(beta):
    theta, _, solution, _, across_out = couples(beta)
    offset = solution.output_angle - (output_yoke_angle(theta) - output_yoke_angle(beta))
    assert np.abs(np.angle(np.exp(1j * offset))).max() < 1e-12
    # So with a yoke phase, |sin phi2| of the published position is not the couple's factor.
    with_published = np.abs(solution.output_torque) * math.tan(A) * np.abs(
        np.sin(solution.output_angle))
    assert np.abs(across_out - with_published).max() > 0.1
