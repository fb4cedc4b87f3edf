# SPDX-License-Identifier: Apache-2.0
"""
An independent 3-D pin computation of a driveline, for the tests (no code of ujoint_ros).

Each shaft is a rigid body turning about its fixed axis; each cross is two pins held
orthogonal. At input angle 0 the pins are laid down as the issue states them: the input yoke's
pin across the input shaft; a cross's second pin normal to its first and to the next shaft; an
intermediate shaft's second yoke's pin its first turned about the shaft by the phasing. For a
given input angle, each next shaft's angle is found by root finding (scipy ``brentq``) on the
one constraint that the cross's two pins, each carried round with its shaft (scipy
``Rotation``), stay orthogonal, continued from angle 0 in small steps so that the branch is
the one that starts at 0. Pins are lines: signs never matter here.
"""

import numpy as np
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

#: Largest step (rad) of the input angle between two solved configurations.
STEP = 0.05


def _normalized(v):
    return np.asarray(v, dtype=float) / np.linalg.norm(v)


def _turn(axis, angle, vector):
    return Rotation.from_rotvec(np.asarray(axis) * angle).apply(vector)


class PinChain:
    """The driveline of ``points``, ``input_yoke``, ``phasing`` as rotating pins."""

    def __init__(self, points, input_yoke, phasing):
        points = np.asarray(points, dtype=float)
        self.axes = [_normalized(b - a) for a, b in zip(points[:-1], points[1:])]
        u0 = self.axes[0]
        yoke = np.asarray(input_yoke, dtype=float)
        # first[k]: shaft k's pin towards joint k-1 (none for the input shaft);
        # second[k]: shaft k's pin towards joint k; all at input angle 0, world frame.
        self.second = [_normalized(yoke - yoke.dot(u0) * u0)]
        self.first = [None]
        for k in range(1, len(self.axes)):
            pin = _normalized(np.cross(self.second[k - 1], self.axes[k]))
            self.first.append(pin)
            if k < len(self.axes) - 1:
                self.second.append(_turn(self.axes[k], phasing[k - 1], pin))

    def angles(self, phi1):
        """Return every shaft's angle (rad) at input angle ``phi1``, input shaft first."""
        steps = max(1, int(np.ceil(abs(phi1) / STEP)))
        current = np.zeros(len(self.axes))
        for phi in np.linspace(0.0, phi1, steps + 1)[1:]:
            current = self._solve(phi, current)
        return current

    def _solve(self, phi1, guess):
        angles = [phi1]
        for k in range(1, len(self.axes)):
            held = _turn(self.axes[k - 1], angles[k - 1], self.second[k - 1])

            def orthogonality(psi, k=k, held=held):
                return float(np.dot(_turn(self.axes[k], psi, self.first[k]), held))

            # Roots come every pi; within +-1 rad of the last one there is exactly one.
            angles.append(brentq(orthogonality, guess[k] - 1.0, guess[k] + 1.0,
                                 xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200))
        return np.array(angles)

    def cross_pins(self, angles):
        """Return each cross's two pins (world) at the shafts' ``angles``: orthogonal lines."""
        return [(_turn(self.axes[i], angles[i], self.second[i]),
                 _turn(self.axes[i + 1], angles[i + 1], self.first[i + 1]))
                for i in range(len(self.axes) - 1)]


def random_driveline(rng, joints=3, max_bend=np.radians(35.0)):
    """Return (points, input_yoke, phasing) of a random non-planar driveline of ``joints``."""
    direction = _normalized(rng.normal(size=3))
    points = [rng.uniform(-1.0, 1.0, 3)]
    points.append(points[0] + rng.uniform(0.2, 1.0) * direction)
    for _ in range(joints):
        # Bend the next shaft by up to max_bend about a random axis across the current one.
        across = _normalized(np.cross(direction, rng.normal(size=3)))
        direction = _turn(across, rng.uniform(np.radians(2.0), max_bend), direction)
        points.append(points[-1] + rng.uniform(0.2, 1.0) * direction)
    yoke = rng.normal(size=3)
    phasing = rng.uniform(-np.pi, np.pi, joints - 1)
    return np.array(points), yoke, phasing
