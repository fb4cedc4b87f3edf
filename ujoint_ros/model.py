# SPDX-License-Identifier: Apache-2.0
"""
Closed-form quaternion model of a Cardan (Hooke, universal) joint.

Pure Python and numpy, no ROS. The node, the offline replay and the benchmarks all call this
module. The model follows Mityushov & Misyura (2020), restated in ``shared/design/model.md``.

Frames (REP 103 units: rad, rad/s, rad/s^2, N*m, kg*m^2)
---------------------------------------------------------
Base frame, fixed, the joint's centre at the origin: ``x3`` along the input shaft (from the input
side through the centre to the output side); ``x1`` normal to the plane of the two shafts (along
the input-yoke pin when the input angle and the yoke phase are zero); ``x2`` completes a
right-handed frame. The output shaft axis is ``d = (0, sin a, cos a)`` with ``a`` the shaft angle.

Cross frame: the base frame turned by ``R = Rz(theta) Rx(gamma)``, ``theta = phi1 + beta``. Its
``x1`` is the input-yoke pin ``pa = R e1``, its ``x3`` the output-yoke pin ``pb = R e3``, its
``x2`` is ``R e2 = -(pa x pb)``. ``gamma`` is the cross's roll about the input-yoke pin.

Kinematics, with ``T = tan a``, ``c = cos theta``, ``s = sin theta``, ``D = 1 + T^2 c^2``
------------------------------------------------------------------------------------------
- Theorem 1 of the paper: ``tan a tan gamma cos theta = 1``; on the continuous branch
  ``gamma = pi/2 - atan(T c)`` in ``(0, pi)``.
- Cross quaternion, scalar first in the paper:
  ``q = (cos th/2 cos g/2, cos th/2 sin g/2, sin th/2 sin g/2, sin th/2 cos g/2)``.
  **This module returns it in geometry_msgs order (x, y, z, w).** It turns cross-frame
  components into base-frame components and changes sign after one full turn (same rotation).
- Output angle, zero at input zero, continuous over any number of turns:
  ``phi2 = phi1 + k(theta) - k(beta)`` with
  ``k(x) = atan2(sin x cos x (cos a - 1), cos^2 x + sin^2 x cos a)``, bounded and periodic, so a
  wrapped ``phi1`` gives a ``phi2`` that wraps at the same samples.
- Speed ratio ``f = cos a / (1 - sin^2 a sin^2 theta)`` in ``[cos a, 1/cos a]``;
  ``omega2 = f omega1``, ``epsilon2 = f epsilon1 + f' omega1^2``,
  ``f' = cos a sin^2 a sin 2theta / (1 - sin^2 a sin^2 theta)^2``.
- Body angular velocity (cross frame) ``Omega = (gamma', omega1 sin gamma, omega1 cos gamma)``,
  ``gamma' = T s omega1 / D``, and its derivative ``Omega'`` with
  ``gamma'' = T [(c omega1^2 + s epsilon1) D + 2 T^2 c s^2 omega1^2] / D^2``. These hold for any
  input acceleration; the paper's Theorem 3 is their ``epsilon1 = 0`` case.

Dynamics
--------
- Euler moment on the cross (cross frame): ``M = I Omega' + Omega x (I Omega)``,
  ``I = diag(I1, I2, I3)``: the total moment the two yokes apply to the cross. The paper's
  Theorem 4 is its ``epsilon1 = 0`` case.
- Output torque by the power balance ``T1 omega1 - T2 omega2 = dK/dt``, ``K = J omega1^2 / 2``:
  ``T2 = (T1 - J epsilon1 - J' omega1^2 / 2) / f``. ``T1`` is the torque the input shaft applies
  to the joint about ``+x3``; ``T2`` the torque the joint applies to the output shaft about ``+d``.
- Yoke moments (base frame, ``Mf = R M``, ``n = pa x pb``): ``MA = x1 pb + x2 n`` (input yoke, no
  moment about its pin), ``MB = y1 pa + y2 n`` (output yoke), ``x1 = Mf.pb``, ``y1 = Mf.pa``,
  ``x2 = (T1 - x1 pb.e3) / (n.e3)``, ``y2 = Mf.n - x2``. The joint applies ``-MA`` to the input
  shaft and ``-MB`` to the output shaft; their components across each shaft are the secondary
  couples that load the shaft supports.

Limits: no shaft inertia, friction or compliance; the joint locks as ``a -> pi/2``.

Every quantity can be a Python float or a numpy array (broadcast together): one call serves one
sample or a million. With float inputs the pure-Python ``math`` path is taken (the node's
one-sample path); vectors come back as tuples then, and as arrays with a trailing axis of length
3 (4 for the quaternion) otherwise.
"""

import math
from typing import NamedTuple

import numpy as np

#: Half of pi; the joint locks when the shaft angle reaches it.
LOCK_ANGLE = 0.5 * math.pi


class JointSolution(NamedTuple):
    """
    Everything the model gives for one or many samples.

    Scalars are floats or arrays of shape ``(...)``; vectors are 3-tuples or arrays of shape
    ``(..., 3)``; the quaternion is a 4-tuple or an array of shape ``(..., 4)`` in
    ``(x, y, z, w)`` order.
    """

    #: cross roll angle gamma (rad), in (0, pi)
    cross_roll: object
    #: orientation of the cross frame in the base frame, (x, y, z, w)
    cross_quaternion: object
    #: output shaft angle phi2 (rad), about +d, zero at input zero
    output_angle: object
    #: output shaft speed omega2 (rad/s)
    output_speed: object
    #: output shaft acceleration epsilon2 (rad/s^2)
    output_acceleration: object
    #: body angular velocity of the cross Omega (rad/s), cross frame
    body_rate: object
    #: body angular acceleration Omega' (rad/s^2), cross frame
    body_acceleration: object
    #: Euler moment M the yokes apply to the cross (N*m), cross frame
    cross_moment: object
    #: kinetic energy of the cross (J)
    kinetic_energy: object
    #: output torque T2 (N*m) about +d, or None without an input torque
    output_torque: object
    #: moment the joint applies to the input shaft (N*m), base frame, or None
    input_shaft_moment: object
    #: moment the joint applies to the output shaft (N*m), base frame, or None
    output_shaft_moment: object


#: A NamedTuple's tuple made without its generated ``__new__``, which costs a third more.
_new_tuple = tuple.__new__
_sin, _cos, _atan2 = math.sin, math.cos, math.atan2


class OutputState(NamedTuple):
    """The output shaft's state alone (:meth:`CardanJoint.output_state`), floats."""

    #: output shaft angle phi2 (rad), about +d, zero at input zero
    output_angle: float
    #: output shaft speed omega2 (rad/s)
    output_speed: float
    #: output torque T2 (N*m) about +d, or None without an input torque
    output_torque: object


def validate_shaft_angle(shaft_angle):
    """Raise ValueError unless every shaft angle is finite and in [0, pi/2) rad."""
    a = np.asarray(shaft_angle, dtype=float)
    bad = ~(np.isfinite(a) & (a >= 0.0) & (a < LOCK_ANGLE))
    if bad.any():
        raise ValueError(
            f'shaft_angle must be in [0, pi/2) rad (the joint locks at pi/2 = {LOCK_ANGLE:.6f});'
            f' got {_first_bad(a, bad)}')


def validate_yoke_phase(yoke_phase):
    """Raise ValueError unless every yoke phase is finite (rad)."""
    b = np.asarray(yoke_phase, dtype=float)
    bad = ~np.isfinite(b)
    if bad.any():
        raise ValueError(f'yoke_phase must be a finite angle in rad; got {_first_bad(b, bad)}')


def validate_inertia(inertia):
    """
    Raise ValueError unless ``inertia`` holds principal inertias a rigid body can have.

    ``inertia`` is ``(I1, I2, I3)`` in kg*m^2 (shape ``(3,)`` or ``(..., 3)``): each finite, not
    negative, and at most the sum of the other two (the triangle inequality of rigid bodies).
    Zeros are allowed: a massless cross.
    """
    i = np.asarray(inertia, dtype=float)
    if i.ndim == 0 or i.shape[-1] != 3:
        raise ValueError('cross_inertia must be three principal inertias [I1, I2, I3] in '
                         f'kg*m^2; got {_short_repr(inertia)}')
    bad = ~np.isfinite(i)
    if bad.any():
        raise ValueError(f'cross_inertia must be finite; got {_first_bad(i, bad)}')
    bad = i < 0.0
    if bad.any():
        raise ValueError(f'cross_inertia must not be negative; got {_first_bad(i, bad)}')
    total = i.sum(axis=-1, keepdims=True)
    # I_k <= I_l + I_m  <=>  2 I_k <= I1 + I2 + I3; a relative slack forgives rounding.
    bad = (2.0 * i > total * (1.0 + 1e-12)).any(axis=-1)
    if bad.any():
        row = np.argwhere(np.atleast_1d(bad))[0]
        values = i[tuple(row)] if i.ndim > 1 else i
        where = f' at index {tuple(int(k) for k in row)}' if i.ndim > 1 else ''
        raise ValueError(
            'cross_inertia is no rigid body: each principal inertia must be at most the sum of '
            f'the other two; got {values.tolist()}{where}')


def _short_repr(value):
    text = repr(value)
    return text if len(text) <= 200 else text[:200] + '...'


def speed_ratio_bounds(shaft_angle):
    """Return ``(cos a, 1 / cos a)``, the extremes of omega2 / omega1 at theta = 0 and pi/2."""
    validate_shaft_angle(shaft_angle)
    c = np.cos(shaft_angle)
    return c, 1.0 / c


class CardanJoint:
    """
    One Cardan joint: its geometry and the cross's inertia, checked once.

    ``shaft_angle`` a (rad) in [0, pi/2), ``yoke_phase`` beta (rad), ``inertia`` (I1, I2, I3)
    (kg*m^2) about the cross's own x1 (input-yoke pin), x2, x3 (output-yoke pin).
    """

    def __init__(self, shaft_angle, yoke_phase=0.0, inertia=(0.0, 0.0, 0.0)):
        validate_shaft_angle(shaft_angle)
        validate_yoke_phase(yoke_phase)
        validate_inertia(inertia)
        self.shaft_angle = float(shaft_angle)
        self.yoke_phase = float(yoke_phase)
        self.inertia = tuple(float(v) for v in inertia)
        a = self.shaft_angle
        self._geometry = g = _Geometry(math.cos(a), math.sin(a), math.tan(a), self.yoke_phase,
                                       _output_correction(math, math.cos(a), self.yoke_phase))
        # output_state's constants, read with one attribute lookup (it runs once per message).
        i1, i2, i3 = self.inertia
        self._state_constants = (g.cos_a, g.cos_a - 1.0, g.sin_a * g.sin_a, g.tan_a,
                                 2.0 * g.tan_a * g.tan_a, g.beta, g.k_beta, i1, i2, i3, i2 - i3)

    def __repr__(self):
        return (f'CardanJoint(shaft_angle={self.shaft_angle!r}, yoke_phase={self.yoke_phase!r},'
                f' inertia={self.inertia!r})')

    def solve(self, phi1, omega1, epsilon1=0.0, torque1=None, check=True, out=None):
        """
        Evaluate the joint at one or many input samples.

        ``phi1`` input angle (rad), ``omega1`` speed (rad/s), ``epsilon1`` acceleration
        (rad/s^2), optionally ``torque1`` input torque (N*m). Floats take the pure-Python path;
        arrays broadcast. ``check=False`` skips the finiteness check of the inputs, for callers
        (the node) that have checked them already.

        ``out``, for arrays only: a :class:`JointSolution` of float64 C-contiguous arrays to
        write the results into, as numpy's ``out=`` (for example what an earlier call with
        inputs of the same shape returned). A million samples need 200 MB of outputs, and
        taking that fresh from the system costs about a third of the whole call; reused
        arrays do not. Its torque fields are not used (and may be None) without ``torque1``.
        Returns a :class:`JointSolution` (of ``out``'s arrays when given).
        """
        scalar = _all_floats(phi1, omega1, epsilon1, torque1)
        if check:
            _check_finite(phi1=phi1, omega1=omega1, epsilon1=epsilon1, torque1=torque1)
        if scalar:
            if out is not None:
                raise ValueError('out= takes arrays for array inputs; these inputs are floats')
            return _solve(math, self._geometry, self.inertia, phi1, omega1, epsilon1, torque1,
                          _tuple)
        phi1 = np.asarray(phi1, dtype=float)
        omega1 = np.asarray(omega1, dtype=float)
        epsilon1 = np.asarray(epsilon1, dtype=float)
        torque1 = None if torque1 is None else np.asarray(torque1, dtype=float)
        if not _in_blocks(phi1, omega1, epsilon1, torque1):
            # Every field gets the shape of all inputs broadcast together, not only the
            # fields that depend on each input.
            phi1 = np.broadcast_to(phi1, _broadcast_shape(phi1, omega1, epsilon1, torque1))
        if out is not None:
            _check_out(out, phi1.shape, torque1 is not None, (phi1, omega1, epsilon1, torque1))
        if _in_blocks(phi1, omega1, epsilon1, torque1):
            return _solve_blocks(self._geometry, self.inertia, phi1, omega1, epsilon1, torque1,
                                 out)
        solution = _solve(np, self._geometry, self.inertia, phi1, omega1, epsilon1, torque1,
                          _stack)
        if out is None:
            return solution
        for target, value in zip(out, solution):
            if value is not None:
                np.copyto(target, value)
        return _solution_of(out, torque1 is not None)

    def output_state(self, phi1, omega1, epsilon1=0.0, torque1=None, check=True):
        """
        Return the output shaft's state alone for one float sample: an :class:`OutputState`.

        The same ``output_angle``, ``output_speed`` and ``output_torque`` as :meth:`solve`
        (to rounding), for the callers that need nothing else: a node whose only subscribed
        output is the output JointState, a chained joint. It skips the cross's orientation,
        rates and moments, a third of the cost of :meth:`solve` here. The torque's ``J`` and
        ``J'`` take ``sin^2 gamma = 1 / D``, ``cos^2 gamma = u^2 / D`` and
        ``sin gamma cos gamma = u / D`` (``u = T cos theta``, ``D = 1 + u^2``), so no square
        root and no ``gamma``. Arguments and units as :meth:`solve`; floats only.
        """
        if check:
            if not _all_floats(phi1, omega1, epsilon1, torque1):
                raise ValueError('output_state takes floats; solve takes arrays')
            _check_finite(phi1=phi1, omega1=omega1, epsilon1=epsilon1, torque1=torque1)
        ca, ca_m1, sa2, ta, two_ta2, beta, k_beta, i1, i2, i3, i23 = self._state_constants
        theta = phi1 + beta
        s = _sin(theta)
        c = _cos(theta)
        phi2 = phi1 + _atan2(s * c * ca_m1, c * c + s * s * ca) - k_beta
        den = 1.0 - sa2 * s * s
        f = ca / den
        if torque1 is None:
            return _new_tuple(OutputState, (phi2, f * omega1, None))
        u = ta * c
        dd = 1.0 + u * u
        g1 = ta * s / dd
        dg1 = ta * c * (dd + two_ta2 * s * s) / (dd * dd)
        j = i1 * g1 * g1 + (i2 + i3 * u * u) / dd
        dj = 2.0 * g1 * (i1 * dg1 + i23 * u / dd)
        return _new_tuple(OutputState, (
            phi2, f * omega1, (torque1 - j * epsilon1 - 0.5 * dj * omega1 * omega1) / f))


def empty_solution(shape, with_torque=True):
    """
    Return a :class:`JointSolution` of new, unset float64 arrays for inputs of ``shape``.

    For :meth:`CardanJoint.solve`'s ``out=``: take the memory once, solve many times into it.
    Without ``with_torque`` the three torque fields are None.
    """
    shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    return _solution_of(JointSolution(*(np.empty(_field_shape(name, shape))
                                        for name in JointSolution._fields)), with_torque)


def solve(shaft_angle, yoke_phase, inertia, phi1, omega1, epsilon1=0.0, torque1=None):
    """
    Evaluate a Cardan joint; every argument a float or an array (all broadcast together).

    ``shaft_angle`` a (rad) in [0, pi/2), ``yoke_phase`` beta (rad), ``inertia`` (I1, I2, I3)
    (kg*m^2, shape ``(3,)`` or ``(..., 3)``), ``phi1`` (rad), ``omega1`` (rad/s), ``epsilon1``
    (rad/s^2), ``torque1`` (N*m) or None. Raises ValueError naming any bad value.
    Returns a :class:`JointSolution`.
    """
    validate_shaft_angle(shaft_angle)
    validate_yoke_phase(yoke_phase)
    validate_inertia(inertia)
    _check_finite(phi1=phi1, omega1=omega1, epsilon1=epsilon1, torque1=torque1)
    a = np.asarray(shaft_angle, dtype=float)
    b = np.asarray(yoke_phase, dtype=float)
    inertia = np.asarray(inertia, dtype=float)
    ca = np.cos(a)
    geometry = _Geometry(ca, np.sin(a), np.tan(a), b, _output_correction(np, ca, b))
    inertia = (inertia[..., 0], inertia[..., 1], inertia[..., 2])
    omega1 = np.asarray(omega1, dtype=float)
    epsilon1 = np.asarray(epsilon1, dtype=float)
    torque1 = None if torque1 is None else np.asarray(torque1, dtype=float)
    phi1 = np.broadcast_to(np.asarray(phi1, dtype=float), _broadcast_shape(
        np.asarray(phi1), omega1, epsilon1, torque1, a, b, *inertia))
    return _solve(np, geometry, inertia, phi1, omega1, epsilon1, torque1, _stack)


def _broadcast_shape(*arrays):
    return np.broadcast_shapes(*(np.shape(v) for v in arrays if v is not None))


class _Geometry(NamedTuple):
    cos_a: object
    sin_a: object
    tan_a: object
    beta: object
    k_beta: object


def _output_correction(xp, cos_a, x):
    """Return k(x), the bounded periodic part of phi2(x) - x (rad)."""
    s = xp.sin(x)
    c = xp.cos(x)
    return xp.atan2(s * c * (cos_a - 1.0), c * c + s * s * cos_a)


def _solve(xp, g, inertia, phi1, w1, e1, t1, pack):
    """
    Evaluate the model with ``xp`` = math (floats) or numpy (arrays).

    Written out component by component, so that one body of formulas serves both backends.
    """
    i1, i2, i3 = inertia
    ca, sa, ta = g.cos_a, g.sin_a, g.tan_a
    theta = phi1 + g.beta
    s = xp.sin(theta)
    c = xp.cos(theta)

    # Theorem 1 on the continuous branch, gamma = pi/2 - atan(u) in (0, pi), u = T cos theta:
    # sin gamma = 1 / sqrt(1 + u^2) and cos gamma = u / sqrt(1 + u^2), without two more trig calls.
    u = ta * c
    dd = 1.0 + u * u
    root = xp.sqrt(dd)
    gamma = 0.5 * math.pi - xp.atan(u)
    sg = 1.0 / root
    cg = u / root

    # Quaternion qz(theta) * qx(gamma), scalar last.
    sh = xp.sin(0.5 * theta)
    ch = xp.cos(0.5 * theta)
    sgh = xp.sin(0.5 * gamma)
    cgh = xp.cos(0.5 * gamma)
    quaternion = pack(ch * sgh, sh * sgh, sh * cgh, ch * cgh)

    # Output angle and its derivatives.
    phi2 = phi1 + xp.atan2(s * c * (ca - 1.0), c * c + s * s * ca) - g.k_beta
    sa2 = sa * sa
    den = 1.0 - sa2 * s * s
    f = ca / den
    df = ca * sa2 * 2.0 * s * c / (den * den)
    w1sq = w1 * w1
    w2 = f * w1
    e2 = f * e1 + df * w1sq

    # Body rate and acceleration of the cross (cross frame), for any input acceleration;
    # D = 1 + T^2 cos^2 theta is dd above.
    g1 = ta * s / dd                       # gamma' / omega1
    dg1 = ta * c * (dd + 2.0 * ta * ta * s * s) / (dd * dd)   # d g1 / d theta
    rate1 = g1 * w1
    rate2 = w1 * sg
    rate3 = w1 * cg
    acc1 = dg1 * w1sq + g1 * e1
    acc2 = e1 * sg + w1 * rate1 * cg
    acc3 = e1 * cg - w1 * rate1 * sg

    # Euler's equations: M = I Omega' + Omega x (I Omega).
    m1 = i1 * acc1 + (i3 - i2) * rate2 * rate3
    m2 = i2 * acc2 + (i1 - i3) * rate3 * rate1
    m3 = i3 * acc3 + (i2 - i1) * rate1 * rate2
    energy = 0.5 * (i1 * rate1 * rate1 + i2 * rate2 * rate2 + i3 * rate3 * rate3)
    rate = pack(rate1, rate2, rate3)
    acceleration = pack(acc1, acc2, acc3)
    moment = pack(m1, m2, m3)
    if t1 is None:
        return JointSolution(gamma, quaternion, phi2, w2, e2, rate, acceleration, moment, energy,
                             None, None, None)

    # Power balance, written without dividing by omega1: J = g.I.g, J' = dJ/dtheta.
    j = i1 * g1 * g1 + i2 * sg * sg + i3 * cg * cg
    dj = 2.0 * g1 * (i1 * dg1 + (i2 - i3) * sg * cg)
    t2 = (t1 - j * e1 - 0.5 * dj * w1sq) / f

    # Yoke moments in the base frame, with the pins pa = R e1 = (c, s, 0),
    # pb = R e3 = (s sg, -c sg, cg) and n = pa x pb = -R e2 = (s cg, -c cg, -sg).
    # Mf = R M = m1 pa + m2 R e2 + m3 pb, so Mf.pb = m3, Mf.pa = m1, Mf.n = -m2; the input yoke
    # applies MA = m3 pb + x2 n (MA.e3 = T1 fixes x2; sin gamma > 0 on the branch), the output
    # yoke MB = m1 pa + y2 n. The joint applies -MA and -MB to the shafts.
    x2 = (m3 * cg - t1) / sg
    y2 = -m2 - x2
    input_moment = pack(-(m3 * s * sg + x2 * s * cg), m3 * c * sg + x2 * c * cg,
                        x2 * sg - m3 * cg)
    output_moment = pack(-(m1 * c + y2 * s * cg), y2 * c * cg - m1 * s, y2 * sg + 0.0 * s)
    return JointSolution(gamma, quaternion, phi2, w2, e2, rate, acceleration, moment, energy, t2,
                         input_moment, output_moment)


#: Samples per block of :func:`_solve_blocks`: its 23 scratch rows and the block's outputs stay
#: in a core's L2 cache (2 MiB here), while numpy's per-call overhead (~0.3-0.5 us for each of
#: ~125 calls) stays small beside the block's arithmetic.
_BLOCK = 8192
_SCRATCH_ROWS = 23


def _in_blocks(phi1, omega1, epsilon1, torque1):
    """
    Return whether :func:`_solve_blocks` serves these arrays.

    It does when ``phi1`` has at least one sample and every other input is a single value or
    has the shape of ``phi1``: then every field of :func:`_solve` has that shape too. Other
    broadcasts take :func:`_solve`, which keeps their (partly unbroadcast) field shapes.
    """
    if phi1.ndim == 0 or phi1.size == 0:
        return False
    shape = phi1.shape
    return all(v is None or v.ndim == 0 or v.shape == shape
               for v in (omega1, epsilon1, torque1))


def _check_out(out, shape, with_torque, inputs):
    """Raise ValueError unless ``out`` can take every field of a solution of ``shape``."""
    if not isinstance(out, JointSolution):
        raise ValueError(f'out must be a JointSolution of arrays; got {type(out).__name__}')
    torque_fields = JointSolution._fields[-3:]
    checked = []
    for name, target in zip(JointSolution._fields, out):
        if name in torque_fields and not with_torque:
            continue
        expected = _field_shape(name, shape)
        if not isinstance(target, np.ndarray):
            raise ValueError(f'out.{name} must be a numpy array; got {type(target).__name__}')
        if (target.shape != expected or target.dtype != np.float64
                or not target.flags.c_contiguous or not target.flags.writeable):
            raise ValueError(
                f'out.{name} must be a writeable C-contiguous float64 array of shape '
                f'{expected}; got {target.dtype} {target.shape}'
                f'{"" if target.flags.c_contiguous else ", not C-contiguous"}'
                f'{"" if target.flags.writeable else ", read-only"}')
        if any(v is not None and np.may_share_memory(target, v) for v in inputs):
            raise ValueError(f'out.{name} shares memory with an input')
        for other_name, other in checked:
            if np.may_share_memory(target, other):
                raise ValueError(f'out.{name} shares memory with out.{other_name}')
        checked.append((name, target))


#: The fields of a JointSolution that are 3-vectors.
_VECTORS = ('body_rate', 'body_acceleration', 'cross_moment', 'input_shaft_moment',
            'output_shaft_moment')


def _field_shape(name, shape):
    """Return the shape of JointSolution field ``name`` for inputs of ``shape``."""
    return shape + ((4,) if name == 'cross_quaternion' else (3,) if name in _VECTORS else ())


def _solution_of(arrays, with_torque):
    """Return ``arrays`` (a JointSolution) as a result: torque fields None without torque."""
    return arrays if with_torque else arrays._replace(
        output_torque=None, input_shaft_moment=None, output_shaft_moment=None)


def _flat_or_single(value):
    return value if value.ndim == 0 else value.reshape(-1)


def _constant(value):
    """Return ``value`` as a read-only 0-d float64 array."""
    array = np.array(value, dtype=np.float64)
    array.flags.writeable = False
    return array


#: Constants of :func:`_solve_blocks`'s ufunc calls as 0-d arrays: numpy takes one faster than a
#: Python float (0.30 us a call against 0.44 us here), and over half of a block's calls have one.
_QUARTER, _HALF, _ONE, _TWO = (_constant(v) for v in (0.25, 0.5, 1.0, 2.0))


def _sin_cos_from_half_tangent(t, sin_out, cos_out, scratch):
    """
    From ``t = tan(x/2)``, write ``sin x`` and ``cos x`` into ``sin_out`` and ``cos_out``.

    ``sin x = 2 t / (1 + t^2)`` (within 1.5 ulp) and ``cos x = 2 / (1 + t^2) - 1`` (within an
    ulp of 1: absolute, not relative, near ``cos x = 0``), arrays of one shape; ``scratch`` is
    overwritten, and ``sin_out`` and ``cos_out`` must be other arrays than ``t``.
    """
    np.multiply(t, t, out=scratch)
    np.add(scratch, _ONE, out=scratch)
    np.divide(_TWO, scratch, out=scratch)
    np.multiply(t, scratch, out=sin_out)
    np.subtract(scratch, _ONE, out=cos_out)


def _solve_blocks(g, inertia, phi1, w1, e1, t1, out=None):
    """
    Evaluate :func:`_solve`'s formulas over arrays, block by block, into preallocated outputs.

    The outputs are ``out``'s arrays (checked by :func:`_check_out`), or new ones.

    A million samples at once make each of the ~125 intermediate arrays 8 MB, so every numpy
    operation streams through main memory; blocks of :data:`_BLOCK` samples keep them in cache.
    The formulas are :func:`_solve`'s, with changes of means that save numpy passes:

    - ``sin theta``, ``cos theta`` and the quaternion's half-angle sines and cosines come from
      the vectorized ``tan`` of ``theta/2`` and ``theta/4`` and their rational identities
      (numpy's float64 ``sin`` and ``cos`` are scalar libm loops, ~18 ns a sample each);
    - the half angles of ``gamma`` come from ``sin gamma`` and ``cos gamma`` (``gamma / 2 =
      pi/4 - psi/2``, ``psi = atan(T cos theta)``), with no third ``tan``;
    - ``1/D = sin^2 gamma`` takes the place of divisions by ``D``, and ``g1 = gamma'/omega1``
      serves the rest: ``g1' = u (1/D + 2 g1^2)`` and ``J = I1 g1^2 + I3 + (I2 - I3)/D``;
    - the body rates go straight into their output, and the products Euler's equations take
      come from ``omega1^2 g1`` and ``omega1^2 u / D``;
    - the kinetic energy is ``J omega1^2 / 2`` with the ``J`` of the power balance;
    - the yoke moments are factored (``-MA = (-s P, c P, -T1)``, ``P = m3 sg + x2 cg``), the
      axial one being ``-T1`` by the choice of ``x2``.

    So the results agree with :func:`_solve` and the float path to rounding (a few 1e-16
    relative), not bit for bit.
    """
    count = phi1.size
    p = phi1.reshape(-1)
    w1, e1 = _flat_or_single(w1), _flat_or_single(e1)
    t1 = None if t1 is None else _flat_or_single(t1)
    w1_block, e1_block, t1_block = (v is not None and v.ndim != 0 for v in (w1, e1, t1))
    if out is None:
        out = empty_solution(phi1.shape, with_torque=t1 is not None)
    # Flat views of out's C-contiguous arrays, written in place.
    gamma, phi2, w2, e2, energy = (
        v.reshape(count) for v in (out.cross_roll, out.output_angle, out.output_speed,
                                   out.output_acceleration, out.kinetic_energy))
    quaternion = out.cross_quaternion.reshape(count, 4)
    rate, acceleration, moment = (
        v.reshape(count, 3) for v in (out.body_rate, out.body_acceleration, out.cross_moment))
    if t1 is not None:
        t2 = out.output_torque.reshape(count)
        input_moment, output_moment = (out.input_shaft_moment.reshape(count, 3),
                                       out.output_shaft_moment.reshape(count, 3))
    scratch = np.empty((_SCRATCH_ROWS, min(_BLOCK, count)))

    i1, i2, i3 = inertia
    ca, sa, ta, beta, k_beta = g
    with_beta, with_k_beta = beta != 0.0, k_beta != 0.0
    sa2 = sa * sa
    (i1, i2, i3, i32, i13, i21, i23, ca, ta, beta, k_beta, sa2, ca_m1, df_scale,
     half_pi) = (_constant(v) for v in (
         i1, i2, i3, i3 - i2, i1 - i3, i2 - i1, i2 - i3, ca, ta, beta, k_beta, sa2, ca - 1.0,
         ca * sa2 * 2.0, 0.5 * math.pi))
    mul, add, sub, div = np.multiply, np.add, np.subtract, np.divide
    full_rows = tuple(scratch)   # every block but a last, shorter one
    for start in range(0, count, _BLOCK):
        stop = min(start + _BLOCK, count)
        n = stop - start
        (th, sh, ch, s, c, ssq, sc, x, y, z, u, sg, cg, inv_d, f, w1sq, g1, g1sq, dg1, scg, a1,
         a2, a3) = full_rows if n == _BLOCK else (row[:n] for row in scratch)
        pb = p[start:stop]
        wb = w1[start:stop] if w1_block else w1
        eb = e1[start:stop] if e1_block else e1

        # sin and cos of theta / 2 (sh, ch) from tan(theta/4), and of theta from tan(theta/2),
        # within 1.5 ulp (see _sin_cos_from_half_tangent). numpy's float64 tan is vectorized
        # and its sin and cos are not: this costs 3 ns a sample instead of 35. (sin theta =
        # 2 sh ch would save a tan, but with three times the error, and none of sin theta's
        # relative precision near its zeros.)
        theta = add(pb, beta, out=th) if with_beta else pb
        mul(theta, _QUARTER, out=x)
        np.tan(x, out=x)
        _sin_cos_from_half_tangent(x, sh, ch, y)
        mul(theta, _HALF, out=x)
        np.tan(x, out=x)
        _sin_cos_from_half_tangent(x, s, c, y)
        mul(s, s, out=ssq)
        mul(s, c, out=sc)
        # Theorem 1 on the continuous branch, as in _solve, and inv_d = 1 / D = sin^2 gamma.
        mul(c, ta, out=u)
        mul(u, u, out=x)
        add(x, _ONE, out=x)
        np.sqrt(x, out=x)
        div(_ONE, x, out=sg)
        mul(u, sg, out=cg)
        mul(sg, sg, out=inv_d)
        np.arctan(u, out=y)
        sub(half_pi, y, out=gamma[start:stop])

        # Quaternion. gamma / 2 = pi/4 - psi/2 with psi = atan(u) in (-pi/2, pi/2), so
        # cos(gamma/2), sin(gamma/2) = (C +- S) / sqrt(2) with C = cos(psi/2) =
        # sqrt((1 + sin gamma) / 2) and S = sin(psi/2) = cos gamma / (2 C): x = C / sqrt(2),
        # y = S / sqrt(2) = cos gamma / (4 x).
        mul(sg, _QUARTER, out=x)
        add(x, _QUARTER, out=x)
        np.sqrt(x, out=x)
        mul(cg, _QUARTER, out=y)
        div(y, x, out=y)
        sub(x, y, out=z)                      # sin(gamma / 2)
        add(x, y, out=x)                      # cos(gamma / 2)
        q = quaternion[start:stop]
        mul(ch, z, out=q[:, 0])
        mul(sh, z, out=q[:, 1])
        mul(sh, x, out=q[:, 2])
        mul(ch, x, out=q[:, 3])

        # Output angle and its derivatives; x = den = 1 - sin^2 a sin^2 theta, then f'.
        mul(sc, ca_m1, out=x)
        mul(c, c, out=y)
        mul(ssq, ca, out=z)
        add(y, z, out=y)
        np.arctan2(x, y, out=x)
        if with_k_beta:
            add(pb, x, out=x)
            sub(x, k_beta, out=phi2[start:stop])
        else:
            add(pb, x, out=phi2[start:stop])
        mul(ssq, sa2, out=x)
        sub(_ONE, x, out=x)
        div(ca, x, out=f)
        mul(sc, df_scale, out=y)
        mul(x, x, out=x)
        div(y, x, out=x)
        mul(wb, wb, out=w1sq)
        mul(f, wb, out=w2[start:stop])
        mul(f, eb, out=y)
        mul(x, w1sq, out=x)
        add(y, x, out=e2[start:stop])

        # Body rate and acceleration of the cross: g1 = T s / D and its derivative
        # g1' = T c (D + 2 T^2 s^2) / D^2 = u (1/D + 2 g1^2); scg = sin gamma cos gamma = u / D.
        # The rates go straight into the output: their products, which Euler's equations and
        # the accelerations take, come from z = omega1 rate1 = omega1^2 g1 instead.
        mul(s, ta, out=g1)
        mul(g1, inv_d, out=g1)
        mul(g1, g1, out=g1sq)
        add(g1sq, g1sq, out=dg1)
        add(dg1, inv_d, out=dg1)
        mul(dg1, u, out=dg1)
        mul(u, inv_d, out=scg)
        block_rate = rate[start:stop]
        mul(g1, wb, out=block_rate[:, 0])
        mul(wb, sg, out=block_rate[:, 1])
        mul(wb, cg, out=block_rate[:, 2])
        p23, p31, p12 = th, sh, ch            # rate2 rate3, rate3 rate1, rate1 rate2
        mul(w1sq, g1, out=z)
        mul(w1sq, scg, out=p23)
        mul(z, cg, out=p31)
        mul(z, sg, out=p12)
        mul(dg1, w1sq, out=a1)
        mul(g1, eb, out=x)
        add(a1, x, out=a1)
        mul(eb, sg, out=a2)
        add(a2, p31, out=a2)
        mul(eb, cg, out=a3)
        sub(a3, p12, out=a3)
        block_acceleration = acceleration[start:stop]
        block_acceleration[:, 0], block_acceleration[:, 1], block_acceleration[:, 2] = (
            a1, a2, a3)

        # Euler's equations, each moment in place of its acceleration (a row of its own: numpy
        # loops over a column of the (n, 3) output without SIMD); then x = J = g.I.g =
        # I1 g1^2 + I2 / D + I3 u^2 / D = I1 g1^2 + I3 + (I2 - I3) / D, the inertia about the
        # input axis, and the kinetic energy J omega1^2 / 2 (= Omega.I.Omega / 2, as
        # Omega = omega1 g).
        for acc, inertia_k, difference, product in (
                (a1, i1, i32, p23), (a2, i2, i13, p31), (a3, i3, i21, p12)):
            mul(acc, inertia_k, out=acc)
            mul(product, difference, out=x)
            add(acc, x, out=acc)
        m1, m2, m3 = a1, a2, a3
        block_moment = moment[start:stop]
        block_moment[:, 0], block_moment[:, 1], block_moment[:, 2] = m1, m2, m3
        mul(g1sq, i1, out=x)
        mul(inv_d, i23, out=y)
        add(x, y, out=x)
        add(x, i3, out=x)
        mul(x, w1sq, out=y)
        mul(y, _HALF, out=energy[start:stop])
        if t1 is None:
            continue

        # Power balance with z = J'/2 = g1 (I1 g1' + (I2 - I3) sin gamma cos gamma).
        tb = t1[start:stop] if t1_block else t1
        mul(scg, i23, out=y)
        mul(dg1, i1, out=z)
        add(z, y, out=z)
        mul(z, g1, out=z)
        mul(x, eb, out=x)
        sub(tb, x, out=x)
        mul(z, w1sq, out=z)
        sub(x, z, out=x)
        div(x, f, out=t2[start:stop])

        # Yoke moments, as in _solve; x = x2, z = P = m3 sg + x2 cg, so that
        # -MA = -(m3 pb + x2 n) = (-s P, c P, -T1); then y = y2 and z = y2 cg, so that
        # -MB = -(m1 pa + y2 n) = (-(m1 c + s y2 cg), c y2 cg - m1 s, y2 sg).
        mul(m3, cg, out=x)
        sub(x, tb, out=x)
        div(x, sg, out=x)
        mul(m3, sg, out=z)
        mul(x, cg, out=f)
        add(z, f, out=z)
        block_input = input_moment[start:stop]
        mul(s, z, out=f)
        np.negative(f, out=block_input[:, 0])
        mul(c, z, out=block_input[:, 1])
        np.negative(tb, out=block_input[:, 2])
        add(m2, x, out=y)
        np.negative(y, out=y)
        mul(y, cg, out=z)
        block_output = output_moment[start:stop]
        mul(m1, c, out=f)
        mul(z, s, out=x)
        add(f, x, out=f)
        np.negative(f, out=block_output[:, 0])
        mul(z, c, out=f)
        mul(m1, s, out=x)
        sub(f, x, out=block_output[:, 1])
        mul(y, sg, out=block_output[:, 2])

    return _solution_of(out, t1 is not None)


def _tuple(*components):
    return components


def _stack(*components):
    return np.stack(np.broadcast_arrays(*components), axis=-1)


def _all_floats(*values):
    return all(v is None or type(v) is float or type(v) is int for v in values)


def _check_finite(**values):
    for name, value in values.items():
        if value is None:
            continue
        if type(value) is float or type(value) is int:
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite; got {value!r}')
            continue
        v = np.asarray(value, dtype=float)
        bad = ~np.isfinite(v)
        if bad.any():
            raise ValueError(f'{name} must be finite; got {_first_bad(v, bad)}')


def _first_bad(values, bad):
    if values.ndim == 0:
        return repr(float(values))
    index = tuple(int(k) for k in np.argwhere(bad)[0])
    where = index[0] if len(index) == 1 else index
    return f'{float(values[index])!r} at index {where}'
