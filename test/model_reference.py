# SPDX-License-Identifier: Apache-2.0
"""
Independent geometric reference for a Cardan joint (test_model_reference.py checks it).

Nothing here imports ``ujoint_ros``: the reference shares none of the model's code or formulas.
The cross is known only through its two pins. The input-yoke pin turns with the input shaft,
``pa = Rz(theta) e1``; the output-yoke pin ``pb`` is normal to ``pa`` and to the output shaft
``d = (0, sin a, cos a)``. The cross frame has ``x1 = pa``, ``x3 = pb``, ``x2 = pb x pa``.
Two references follow from that:

- ``brute_force_cross_frames``: the orientation found by a numerical solver (scipy
  ``least_squares``) from the pin residuals alone, continued in small steps from the assembly
  position, which picks the continuous branch;
- ``pin_frames``: the same orientation written with a cross product, ``pb = pa x d / |pa x d|``,
  with exact time derivatives by the chain rule on the pin vectors.

test_model_reference.py checks the second against the first and its derivatives against
central differences, so that the ``test_model_*`` files may use ``pin_frames`` as ground truth.
"""

import math

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation


E1 = np.array([1.0, 0.0, 0.0])
E3 = np.array([0.0, 0.0, 1.0])


def output_axis(shaft_angle):
    """Return the output shaft axis d = (0, sin a, cos a) for shaft angle(s) a (rad)."""
    a = np.asarray(shaft_angle, dtype=float)
    return np.stack(np.broadcast_arrays(0.0 * a, np.sin(a), np.cos(a)), axis=-1)


def assembly_frame(shaft_angle):
    """
    Return the cross frame at theta = 0 as a 3x3 matrix whose columns are the cross axes.

    The input-yoke pin lies along x1 (normal to the shafts' plane); the output-yoke pin is then
    in the shafts' plane, normal to d, at ``b0 = e1 x d = (0, -cos a, sin a)``: the position
    from which the output angle is measured. The other branch (``-b0``) is the same cross
    turned half a turn about ``pa``; this choice fixes which one the references follow.
    """
    d = output_axis(shaft_angle)
    b0 = np.cross(E1, d)
    return np.column_stack([E1, np.cross(b0, E1), b0])


def pin_residuals(matrix, theta, shaft_angle):
    """Return the pin constraint residuals of a cross frame at input angle theta (rad)."""
    pa_target = np.array([math.cos(theta), math.sin(theta), 0.0])
    d = output_axis(shaft_angle)
    return np.concatenate([matrix[:, 0] - pa_target, [matrix[:, 2] @ d]])


def brute_force_cross_frames(thetas, shaft_angle):
    """
    Solve the cross frame numerically from the pin constraints, for a sweep of theta (rad).

    ``thetas`` must start at 0 and move in steps small enough to follow one branch (a few
    degrees). Each frame is the previous one turned by an unknown rotation vector, which
    ``least_squares`` finds from the residuals of :func:`pin_residuals` alone.
    Returns an array of shape ``(len(thetas), 3, 3)``.
    """
    thetas = np.asarray(thetas, dtype=float)
    assert thetas[0] == 0.0
    frame = assembly_frame(shaft_angle)
    frames = [frame]
    for theta in thetas[1:]:
        previous = frame

        def residuals(rotvec, previous=previous, theta=theta):
            matrix = previous @ Rotation.from_rotvec(rotvec).as_matrix()
            return pin_residuals(matrix, theta, shaft_angle)

        fit = least_squares(residuals, np.zeros(3), method='lm', xtol=1e-15, ftol=1e-15,
                            gtol=1e-15)
        frame = previous @ Rotation.from_rotvec(fit.x).as_matrix()
        frames.append(frame)
    return np.array(frames)


def pin_frames(theta, shaft_angle, theta_rate=1.0):
    """
    Return the cross pins, frame and their exact time derivatives at input angle(s) theta.

    ``theta`` (rad) = input angle + yoke phase, ``shaft_angle`` a (rad), ``theta_rate`` the input
    speed (rad/s); all broadcast. Returns a dict of arrays: ``pa``, ``pb``, ``d`` (..., 3);
    ``pa_dot``, ``pb_dot`` (..., 3, per s); ``frame`` R and ``frame_dot`` dR/dt (..., 3, 3),
    columns ``pa, pb x pa, pb``; ``body_rate`` Omega (rad/s, cross frame, from
    skew(Omega) = R^T dR/dt); ``output_speed`` (rad/s, the rate of pb about d); ``roll``
    (rad), the cross's turn about ``pa`` from the frame ``Rz(theta)``, defined by
    ``pb = cos(roll) e3 + sin(roll) (pa x e3)``.
    """
    theta, shaft_angle, theta_rate = np.broadcast_arrays(
        np.asarray(theta, dtype=float), np.asarray(shaft_angle, dtype=float),
        np.asarray(theta_rate, dtype=float))
    zero = 0.0 * theta
    pa = np.stack([np.cos(theta), np.sin(theta), zero], axis=-1)
    pa_dot = theta_rate[..., None] * np.stack([-np.sin(theta), np.cos(theta), zero], axis=-1)
    d = output_axis(shaft_angle)
    u = np.cross(pa, d)
    u_norm = np.linalg.norm(u, axis=-1, keepdims=True)
    pb = u / u_norm
    u_dot = np.cross(pa_dot, d)
    pb_dot = (u_dot - pb * np.sum(pb * u_dot, axis=-1, keepdims=True)) / u_norm
    x2 = np.cross(pb, pa)
    x2_dot = np.cross(pb_dot, pa) + np.cross(pb, pa_dot)
    frame = np.stack([pa, x2, pb], axis=-1)
    frame_dot = np.stack([pa_dot, x2_dot, pb_dot], axis=-1)
    skew = np.swapaxes(frame, -1, -2) @ frame_dot
    body_rate = np.stack([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]], axis=-1)
    output_speed = np.sum(np.cross(d, pb) * pb_dot, axis=-1)
    side = np.cross(pa, E3)
    roll = np.arctan2(np.sum(pb * side, axis=-1), pb[..., 2])
    return {'pa': pa, 'pb': pb, 'd': d, 'pa_dot': pa_dot, 'pb_dot': pb_dot, 'frame': frame,
            'frame_dot': frame_dot, 'body_rate': body_rate, 'output_speed': output_speed,
            'roll': roll}


def pin_rates(theta, shaft_angle, theta_rate):
    """
    Return ``(Omega, omega2)`` of :func:`pin_frames` for one sample, in plain Python floats.

    The same chain rule on the pin vectors, written with ``math`` for speed inside an ODE
    right-hand side: Omega (rad/s, cross frame, a 3-tuple) and the output speed (rad/s).
    """
    def cross(u, v):
        return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])

    def dot(u, v):
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    pa = (math.cos(theta), math.sin(theta), 0.0)
    pa_dot = (-theta_rate * pa[1], theta_rate * pa[0], 0.0)
    d = (0.0, math.sin(shaft_angle), math.cos(shaft_angle))
    u = cross(pa, d)
    u_norm = math.sqrt(dot(u, u))
    pb = tuple(k / u_norm for k in u)
    u_dot = cross(pa_dot, d)
    along = dot(pb, u_dot)
    pb_dot = tuple((u_dot[k] - pb[k] * along) / u_norm for k in range(3))
    x2 = cross(pb, pa)
    # skew(Omega) = R^T dR/dt with R = [pa, x2, pb], an antisymmetric matrix:
    # Omega1 = pb . x2' = -x2 . pb', Omega2 = pa . pb', Omega3 = x2 . pa'.
    body_rate = (-dot(x2, pb_dot), dot(pa, pb_dot), dot(x2, pa_dot))
    return body_rate, dot(cross(d, pb), pb_dot)


def signed_angle_about(axis, start, end):
    """Return the angle (rad, in (-pi, pi]) turning unit vector ``start`` to ``end`` about axis."""
    return np.arctan2(np.sum(np.cross(start, end) * axis, axis=-1), np.sum(start * end, axis=-1))


def output_angle_sweep(thetas, shaft_angle):
    """
    Measure the output yoke angle (rad) about +d over a dense sweep of theta from 0.

    The angle of ``pb`` about ``d`` from its assembly position ``b0``, unwrapped along the
    sweep (steps must stay well below pi). This is the output angle before the yoke phase's
    offset is taken off.
    """
    thetas = np.asarray(thetas, dtype=float)
    assert thetas[0] == 0.0
    pins = pin_frames(thetas, shaft_angle)
    b0 = assembly_frame(shaft_angle)[:, 2]
    return np.unwrap(signed_angle_about(pins['d'], b0, pins['pb']))


def central_difference(function, t, step):
    """
    Return the fourth-order central difference of ``function`` at times ``t`` (s).

    ``function(t)`` returns an array with time along the first axis.
    """
    t = np.asarray(t, dtype=float)
    return (function(t - 2.0 * step) - 8.0 * function(t - step) + 8.0 * function(t + step)
            - function(t + 2.0 * step)) / (12.0 * step)


def random_rigid_inertia(rng, size=None):
    """
    Return random principal inertias (kg*m^2) of a rigid body, shape ``(3,)`` or ``size + (3,)``.

    From second moments ``s_k >= 0`` of a mass distribution, ``I1 = s2 + s3`` etc., so the
    triangle inequality holds by construction.
    """
    shape = (3,) if size is None else tuple(np.atleast_1d(size)) + (3,)
    s = rng.uniform(0.01, 1.0, shape)
    return np.stack([s[..., 1] + s[..., 2], s[..., 0] + s[..., 2], s[..., 0] + s[..., 1]],
                    axis=-1)
