# SPDX-License-Identifier: Apache-2.0
"""
Closed-form quaternion model of a Cardan (Hooke, universal) joint.

Pure Python and numpy, no ROS. The node, the offline replay and the benchmarks all call this
module. The model follows Mityushov & Misyura (2020), restated in ``doc/model.md``.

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

A moving bend (``shaft_angle``, ``shaft_angle_rate``, ``shaft_angle_acceleration`` of
:meth:`CardanJoint.solve`)
--------------------------------------------------------------------------------------------
The output shaft's housing turns about the base ``x1`` by alpha(t), ``d = (0, sin alpha,
cos alpha)``. The output angle psi is relative to the housing (``tan psi = cos alpha tan theta``,
its zero the fixed joint's at the nominal shaft angle), so ``omega2 = f omega1 + psi_a
alpha-dot`` with ``psi_a = -sin alpha sin theta cos theta / (1 - sin^2 alpha sin^2 theta)``;
``gamma(theta, alpha)`` gains ``gamma_a alpha-dot`` in its rate and the second-order terms in its
acceleration (written out in :func:`_solve` and ``doc/model.md``); ``T2 = -MB.d``, which the
power balance gives only at ``alpha-dot = 0``.

Limits: no shaft inertia, friction or compliance; the joint locks as ``a -> pi/2``.

Every quantity can be a Python float or a numpy array (broadcast together): one call serves one
sample or a million. With float inputs the pure-Python ``math`` path is taken (the node's
one-sample path); vectors come back as tuples then, and as arrays with a trailing axis of length
3 (4 for the quaternion) otherwise.
"""

import math
from types import ModuleType
from typing import Any, Callable, NamedTuple, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: An array of float64, the model's array results.
FloatArray = NDArray[np.float64]
#: A float, or an array of floats (float64 from the model; any float dtype in): each scalar
#: input and result, arrays broadcast together.
FloatOrArray = Union[float, NDArray[np.floating[Any]]]
_Floats = NDArray[np.floating[Any]]
#: A 3-vector (4 for the quaternion): a tuple of floats, or an array of shape ``(..., 3)``.
VectorOrArray = Union[tuple[float, ...], FloatArray]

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
    cross_roll: FloatOrArray
    #: orientation of the cross frame in the base frame, (x, y, z, w)
    cross_quaternion: VectorOrArray
    #: output shaft angle phi2 (rad), about +d, zero at input zero
    output_angle: FloatOrArray
    #: output shaft speed omega2 (rad/s)
    output_speed: FloatOrArray
    #: output shaft acceleration epsilon2 (rad/s^2)
    output_acceleration: FloatOrArray
    #: body angular velocity of the cross Omega (rad/s), cross frame
    body_rate: VectorOrArray
    #: body angular acceleration Omega' (rad/s^2), cross frame
    body_acceleration: VectorOrArray
    #: Euler moment M the yokes apply to the cross (N*m), cross frame
    cross_moment: VectorOrArray
    #: kinetic energy of the cross (J)
    kinetic_energy: FloatOrArray
    #: output torque T2 (N*m) about +d, or None without an input torque
    output_torque: Optional[FloatOrArray]
    #: moment the joint applies to the input shaft (N*m), base frame, or None
    input_shaft_moment: Optional[VectorOrArray]
    #: moment the joint applies to the output shaft (N*m), base frame, or None
    output_shaft_moment: Optional[VectorOrArray]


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
    output_torque: Optional[float]


class InputState(NamedTuple):
    """
    The input shaft's state that gives a wanted output state (:meth:`CardanJoint.solve_input`).

    Floats, or arrays of the inputs' broadcast shape.
    """

    #: input shaft angle phi1 (rad), about +x3, zero at output zero, unwrapped as phi2 is
    input_angle: FloatOrArray
    #: input shaft speed omega1 (rad/s)
    input_speed: FloatOrArray
    #: input shaft acceleration epsilon1 (rad/s^2)
    input_acceleration: FloatOrArray
    #: input torque T1 (N*m): the input shaft's on the joint about +x3, or None without torque2
    input_torque: Optional[FloatOrArray]


def validate_shaft_angle(shaft_angle: ArrayLike) -> None:
    """Raise ValueError unless every shaft angle is finite and in [0, pi/2) rad."""
    a = np.asarray(shaft_angle, dtype=float)
    bad = ~(np.isfinite(a) & (a >= 0.0) & (a < LOCK_ANGLE))
    if bad.any():
        raise ValueError(
            f'shaft_angle must be in [0, pi/2) rad (the joint locks at pi/2 = {LOCK_ANGLE:.6f});'
            f' got {_first_bad(a, bad)}')


def validate_yoke_phase(yoke_phase: ArrayLike) -> None:
    """Raise ValueError unless every yoke phase is finite (rad)."""
    b = np.asarray(yoke_phase, dtype=float)
    bad = ~np.isfinite(b)
    if bad.any():
        raise ValueError(f'yoke_phase must be a finite angle in rad; got {_first_bad(b, bad)}')


def validate_inertia(inertia: ArrayLike) -> None:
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


def _short_repr(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 200 else text[:200] + '...'


def speed_ratio_bounds(shaft_angle: ArrayLike) -> tuple[Any, Any]:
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

    def __init__(self, shaft_angle: float, yoke_phase: float = 0.0,
                 inertia: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        validate_shaft_angle(shaft_angle)
        validate_yoke_phase(yoke_phase)
        validate_inertia(inertia)
        self.shaft_angle = float(shaft_angle)
        self.yoke_phase = float(yoke_phase)
        self.inertia = tuple(float(v) for v in inertia)
        a = self.shaft_angle
        self._geometry = _geometry(math, math.cos(a), math.sin(a), math.tan(a), self.yoke_phase)

    def __repr__(self) -> str:
        return (f'CardanJoint(shaft_angle={self.shaft_angle!r}, yoke_phase={self.yoke_phase!r},'
                f' inertia={self.inertia!r})')

    def solve(self, phi1: FloatOrArray, omega1: FloatOrArray, epsilon1: FloatOrArray = 0.0,
              torque1: Optional[FloatOrArray] = None, check: bool = True,
              out: Optional['JointSolution'] = None, *,
              shaft_angle: Optional[FloatOrArray] = None,
              shaft_angle_rate: Optional[FloatOrArray] = None,
              shaft_angle_acceleration: Optional[FloatOrArray] = None) -> JointSolution:
        """
        Evaluate the joint at one or many input samples.

        ``phi1`` input angle (rad), ``omega1`` speed (rad/s), ``epsilon1`` acceleration
        (rad/s^2), optionally ``torque1`` input torque (N*m). Floats take the pure-Python path;
        arrays broadcast. ``check=False`` skips the checks of the inputs, for callers (the
        node) that have checked them already.

        A moving bend: ``shaft_angle`` alpha (rad, in [0, pi/2)), ``shaft_angle_rate``
        alpha-dot (rad/s) and ``shaft_angle_acceleration`` alpha-double-dot (rad/s^2), each
        optional and broadcast like the others (alpha defaults to the joint's shaft angle, its
        rates to 0). The output shaft's housing then turns about the base ``x1`` by alpha; the
        output angle, speed and acceleration are relative to the housing, zero-offset so that
        at alpha = the joint's shaft angle the angle is the fixed joint's (see
        :func:`_solve`). With none of the three given, the fixed joint's results, bit for bit.

        ``out``, for arrays only: a :class:`JointSolution` of float64 C-contiguous arrays to
        write the results into, as numpy's ``out=`` (for example what an earlier call with
        inputs of the same shape returned): memory taken once serves many calls. Its torque
        fields are not used (and may be None) without ``torque1``.
        Returns a :class:`JointSolution` (of ``out``'s arrays when given).
        """
        moving = not (shaft_angle is None and shaft_angle_rate is None
                      and shaft_angle_acceleration is None)
        if moving:
            alpha, rate, acceleration = self._bend(shaft_angle, shaft_angle_rate,
                                                   shaft_angle_acceleration, check)
            scalar = _all_floats(phi1, omega1, epsilon1, torque1, alpha, rate, acceleration)
        else:
            scalar = _all_floats(phi1, omega1, epsilon1, torque1)
        if check:
            _check_finite(phi1=phi1, omega1=omega1, epsilon1=epsilon1, torque1=torque1)
        if scalar:
            if out is not None:
                raise ValueError('out= takes arrays for array inputs; these inputs are floats')
            if moving:
                return _new_tuple(JointSolution, _solve(
                    math, self._moved(math, alpha), self.inertia, phi1, omega1, epsilon1,
                    torque1, _tuple, False, (rate, acceleration)))
            return _new_tuple(JointSolution, _solve(
                math, self._geometry, self.inertia, phi1, omega1, epsilon1, torque1, _tuple))
        phi1 = np.asarray(phi1, dtype=float)
        omega1 = np.asarray(omega1, dtype=float)
        epsilon1 = np.asarray(epsilon1, dtype=float)
        torque1 = None if torque1 is None else np.asarray(torque1, dtype=float)
        inputs: tuple[Any, ...] = (phi1, omega1, epsilon1, torque1)
        if moving:
            alpha, rate, acceleration = (np.asarray(v, dtype=float)
                                         for v in (alpha, rate, acceleration))
            inputs += (alpha, rate, acceleration)
        if not _in_blocks(*inputs):
            # Every field gets the shape of all inputs broadcast together, not only the
            # fields that depend on each input.
            phi1 = np.broadcast_to(phi1, _broadcast_shape(*inputs))
        if out is not None:
            _check_out(out, phi1.shape, torque1 is not None, inputs)
        if _in_blocks(phi1, *inputs[1:]):
            # inputs holds 4 or 7 arrays, which mypy cannot count against out=.
            return _solve_in_blocks(self, phi1, *inputs[1:], out=out)  # type: ignore[misc]
        if moving:
            solution = JointSolution(*_solve(np, self._moved(np, alpha), self.inertia, phi1,
                                             omega1, epsilon1, torque1, _stack, False,
                                             (rate, acceleration)))
        else:
            solution = JointSolution(*_solve(np, self._geometry, self.inertia, phi1, omega1,
                                             epsilon1, torque1, _stack))
        if out is None:
            return solution
        for target, value in zip(out, solution):
            if value is not None:
                np.copyto(target, value)  # type: ignore[arg-type]  # _check_out: arrays
        return _solution_of(out, torque1 is not None)

    def output_state(self, phi1: float, omega1: float, epsilon1: float = 0.0,
                     torque1: Optional[float] = None, check: bool = True, *,
                     shaft_angle: Optional[float] = None,
                     shaft_angle_rate: Optional[float] = None,
                     shaft_angle_acceleration: Optional[float] = None) -> OutputState:
        """
        Return the output shaft's state alone for one float sample: an :class:`OutputState`.

        The same ``output_angle``, ``output_speed`` and ``output_torque`` as :meth:`solve`
        (to rounding; the same formulas, :func:`_solve` with ``state_only``), for the callers
        that need nothing else: a node whose only subscribed output is the output JointState,
        a chained joint. For a fixed bend it skips the cross's orientation, rates and moments
        (a moving bend's torque needs them). Arguments and units as :meth:`solve`; floats only.
        """
        if shaft_angle is None and shaft_angle_rate is None and shaft_angle_acceleration is None:
            if check:
                if not _all_floats(phi1, omega1, epsilon1, torque1):
                    raise ValueError('output_state takes floats; solve takes arrays')
                _check_finite(phi1=phi1, omega1=omega1, epsilon1=epsilon1, torque1=torque1)
            return _solve(  # type: ignore[no-any-return]  # state_only: an OutputState
                math, self._geometry, self.inertia, phi1, omega1, epsilon1, torque1, _tuple,
                True)
        alpha, rate, acceleration = self._bend(shaft_angle, shaft_angle_rate,
                                               shaft_angle_acceleration, check)
        if check:
            if not _all_floats(phi1, omega1, epsilon1, torque1, alpha, rate, acceleration):
                raise ValueError('output_state takes floats; solve takes arrays')
            _check_finite(phi1=phi1, omega1=omega1, epsilon1=epsilon1, torque1=torque1)
        return _solve(  # type: ignore[no-any-return]  # state_only: an OutputState
            math, self._moved(math, alpha), self.inertia, phi1, omega1, epsilon1, torque1,
            _tuple, True, (rate, acceleration))

    def solve_input(self, phi2: FloatOrArray, omega2: FloatOrArray,
                    epsilon2: FloatOrArray = 0.0,
                    torque2: Optional[FloatOrArray] = None, *,
                    shaft_angle: Optional[FloatOrArray] = None,
                    shaft_angle_rate: Optional[FloatOrArray] = None,
                    shaft_angle_acceleration: Optional[FloatOrArray] = None) -> InputState:
        """
        Return the input shaft's state that gives this output state: the inverse of :meth:`solve`.

        ``phi2`` output angle (rad), ``omega2`` speed (rad/s), ``epsilon2`` acceleration
        (rad/s^2), optionally ``torque2`` (N*m, the joint's torque on the output shaft about
        ``+d``); a moving bend's ``shaft_angle``, ``shaft_angle_rate`` and
        ``shaft_angle_acceleration`` as :meth:`solve` takes them (the output angle relative to
        the housing, the same zero). Floats give floats, arrays broadcast.

        With ``theta = phi1 + beta`` and ``psi(theta) = theta + k(theta)`` (``tan psi = cos a
        tan theta``), :meth:`solve` gives ``phi2 = psi(theta) - psi(beta)``. So
        ``x = phi2 + beta + k(beta)`` is ``psi(theta)``, and ``theta = x + kinv(x)`` with
        ``kinv(x) = atan2(sin x cos x (1 - cos a), cos a cos^2 x + sin^2 x)`` (``tan theta =
        tan x / cos a``), bounded and periodic: an unwrapped ``phi2`` gives an unwrapped
        ``phi1``, zero at zero. Then ``omega1 = (omega2 - psi_a alpha-dot) / f`` and
        ``epsilon1 = (epsilon2 - f' omega1^2 - 2 f_a omega1 alpha-dot - psi_aa alpha-dot^2 -
        psi_a alpha-double-dot) / f``, the terms of :meth:`solve` (``psi_a`` and the rest are
        zero at a fixed bend). ``T2`` is affine in ``T1`` with slope ``1 / f`` (at a fixed bend
        the power balance ``T2 = (T1 - J epsilon1 - J' omega1^2 / 2) / f``; at a moving one
        ``-MB.d``, whose ``T1`` terms sum to ``T1 / f`` too), so ``T1 = f (T2 - T2|T1=0)``,
        ``T2|T1=0`` the output torque :meth:`solve` gives with no input torque. Raises
        ValueError for a value that is not finite, or a bend outside [0, pi/2).
        """
        moving = not (shaft_angle is None and shaft_angle_rate is None
                      and shaft_angle_acceleration is None)
        alpha, rate, acceleration = self._bend(shaft_angle, shaft_angle_rate,
                                               shaft_angle_acceleration, True)
        _check_finite(phi2=phi2, omega2=omega2, epsilon2=epsilon2, torque2=torque2)
        scalar = _all_floats(phi2, omega2, epsilon2, torque2, alpha, rate, acceleration)
        xp = math if scalar else np
        if not scalar:
            phi2, omega2, epsilon2, alpha, rate, acceleration = (
                np.asarray(v, dtype=float)
                for v in (phi2, omega2, epsilon2, alpha, rate, acceleration))
        beta, k_beta = self.yoke_phase, self._geometry.k_beta
        ca, sa = xp.cos(alpha), xp.sin(alpha)
        x = phi2 + beta + k_beta
        sx, cx = xp.sin(x), xp.cos(x)
        theta = x + xp.atan2(sx * cx * (1.0 - ca), ca * cx * cx + sx * sx)
        phi1 = theta - beta
        # The rates at the theta that solve() will form from this float phi1: a large phi1's
        # rounding then moves the output angle by an ulp, and leaves the rates consistent.
        theta = phi1 + beta
        s, c = xp.sin(theta), xp.cos(theta)
        sa2 = sa * sa
        den = 1.0 - sa2 * s * s
        f = ca / den
        df = ca * sa2 * 2.0 * s * c / (den * den)
        psi_a = -sa * s * c / den
        omega1 = (omega2 - psi_a * rate) / f
        bend_terms = 0.0
        if moving:
            den2 = den * den
            f_a = sa * (ca * ca * s * s - c * c) / den2
            psi_aa = -s * c * ca * (1.0 + sa2 * s * s) / den2
            bend_terms = (2.0 * f_a * omega1 * rate + psi_aa * rate * rate
                          + psi_a * acceleration)
        epsilon1 = (epsilon2 - df * omega1 * omega1 - bend_terms) / f
        if not scalar:
            shape = _broadcast_shape(phi2, omega2, epsilon2, torque2, alpha, rate,
                                     acceleration)
            phi1, omega1, epsilon1, f = (np.broadcast_to(v, shape).copy()
                                         for v in (phi1, omega1, epsilon1, f))
        torque1 = None
        unloaded: Any   # the output torque with torque1 = 0: never None here
        if torque2 is not None:
            bend = {'shaft_angle': alpha, 'shaft_angle_rate': rate,
                    'shaft_angle_acceleration': acceleration} if moving else {}
            if scalar:
                unloaded = self.output_state(phi1, omega1, epsilon1, 0.0, False,
                                             **bend).output_torque
            else:
                unloaded = self.solve(phi1, omega1, epsilon1, np.zeros_like(phi1), False,
                                      **bend).output_torque
            torque1 = f * (torque2 - unloaded)
        return _new_tuple(InputState, (phi1, omega1, epsilon1, torque1))

    def _bend(self, alpha: Optional[ArrayLike], rate: Optional[ArrayLike],
              acceleration: Optional[ArrayLike], check: bool) -> tuple[Any, Any, Any]:
        """Return a moving bend's (alpha, alpha-dot, alpha-double-dot), defaults filled in."""
        alpha = self.shaft_angle if alpha is None else alpha
        rate = 0.0 if rate is None else rate
        acceleration = 0.0 if acceleration is None else acceleration
        if check:
            validate_shaft_angle(alpha)
            _check_finite(shaft_angle_rate=rate, shaft_angle_acceleration=acceleration)
        return alpha, rate, acceleration

    def _moved(self, xp: ModuleType, alpha: Any) -> tuple[Any, ...]:
        """Return the geometry at bend angle(s) alpha, the output angle's zero kept."""
        # A plain tuple of _Geometry's fields: _solve unpacks it, and it is made per sample.
        cos_a, sin_a, tan_a = xp.cos(alpha), xp.sin(alpha), xp.tan(alpha)
        return (cos_a, sin_a, tan_a, self.yoke_phase, self._geometry.k_beta,
                *_derived(cos_a, sin_a, tan_a))


def empty_solution(shape: Union[int, Sequence[int]], with_torque: bool = True) -> JointSolution:
    """
    Return a :class:`JointSolution` of new, unset float64 arrays for inputs of ``shape``.

    For :meth:`CardanJoint.solve`'s ``out=``: take the memory once, solve many times into it.
    Without ``with_torque`` the three torque fields are None.
    """
    shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    return _solution_of(JointSolution(*(np.empty(_field_shape(name, shape))
                                        for name in JointSolution._fields)), with_torque)


def solve(shaft_angle: ArrayLike, yoke_phase: ArrayLike, inertia: ArrayLike, phi1: ArrayLike,
          omega1: ArrayLike, epsilon1: ArrayLike = 0.0,
          torque1: Optional[ArrayLike] = None) -> JointSolution:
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
    geometry = _geometry(np, np.cos(a), np.sin(a), np.tan(a), b)
    inertia = (inertia[..., 0], inertia[..., 1], inertia[..., 2])
    omega1 = np.asarray(omega1, dtype=float)
    epsilon1 = np.asarray(epsilon1, dtype=float)
    torque1 = None if torque1 is None else np.asarray(torque1, dtype=float)
    phi1 = np.broadcast_to(np.asarray(phi1, dtype=float), _broadcast_shape(
        np.asarray(phi1), omega1, epsilon1, torque1, a, b, *inertia))
    return JointSolution(*_solve(np, geometry, inertia, phi1, omega1, epsilon1, torque1,
                                 _stack))


def _broadcast_shape(*arrays: Any) -> tuple[int, ...]:
    return np.broadcast_shapes(*(np.shape(v) for v in arrays if v is not None))


class _Geometry(NamedTuple):
    # Floats or arrays, as _solve's backend (math or numpy) makes them.
    cos_a: Any
    sin_a: Any
    tan_a: Any
    beta: Any
    k_beta: Any
    #: sin^2 a, cos a - 1 and 2 tan^2 a, which :func:`_solve` takes every sample
    sin2_a: Any
    cos_a_minus_1: Any
    two_tan2_a: Any


def _derived(cos_a: Any, sin_a: Any, tan_a: Any) -> tuple[Any, Any, Any]:
    """Return _Geometry's last three fields, each as :func:`_solve` would compute it."""
    return sin_a * sin_a, cos_a - 1.0, 2.0 * tan_a * tan_a


def _geometry(xp: ModuleType, cos_a: Any, sin_a: Any, tan_a: Any, beta: Any) -> _Geometry:
    """
    Return the :class:`_Geometry` of a shaft angle and a yoke phase (floats or arrays).

    ``k_beta`` = k(beta), the output angle :func:`_solve` gives at phi1 = 0 before it is taken
    off, so that the output reads exactly zero at input zero.
    """
    zero = _Geometry(cos_a, sin_a, tan_a, beta, 0.0, *_derived(cos_a, sin_a, tan_a))
    return zero._replace(k_beta=_solve(xp, zero, (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, None, _tuple,
                                       True)[0])


def _solve(xp: ModuleType, g: Sequence[Any], inertia: Sequence[Any], phi1: Any, w1: Any,
           e1: Any, t1: Any, pack: Callable[..., Any], state_only: bool = False,
           bend: Optional[tuple[Any, Any]] = None) -> Any:
    """
    Evaluate the model with ``xp`` = math (floats) or numpy (arrays): its one set of formulas.

    Written out component by component, so that one body of formulas serves both backends;
    ``pack`` makes a vector of its components (a tuple, or a stacked array). Returns the
    fields of a :class:`JointSolution` as a tuple, or with ``state_only`` an
    :class:`OutputState` (the torque's ``J`` and ``J'`` then take ``sin^2 gamma = 1 / D``,
    ``cos^2 gamma = u^2 / D`` and ``sin gamma cos gamma = u / D``, with no square root).
    """
    ca, sa, ta, beta, k_beta, sa2, ca_m1, two_ta2 = g
    theta = phi1 + beta
    s = xp.sin(theta)
    c = xp.cos(theta)

    # Output angle and speed: phi2 = phi1 + k(theta) - k(beta), omega2 = f omega1.
    phi2 = phi1 + xp.atan2(s * c * ca_m1, c * c + s * s * ca) - k_beta
    den = 1.0 - sa2 * s * s
    f = ca / den
    w2 = f * w1
    w1sq = w1 * w1
    if bend is not None:
        # A moving bend: psi_a = dpsi/dalpha, and omega2 = f omega1 + psi_a alpha-dot.
        ad, add = bend
        psi_a = -sa * s * c / den
        w2 = w2 + psi_a * ad

    # Theorem 1 on the continuous branch, gamma = pi/2 - atan(u) in (0, pi), u = T cos theta,
    # and the roll rate per input speed g1 = gamma' / omega1 = T s / D, D = 1 + u^2, with its
    # derivative dg1 = d g1 / d theta.
    u = ta * c
    dd = 1.0 + u * u
    g1 = ta * s / dd
    dg1 = ta * c * (dd + two_ta2 * s * s) / (dd * dd)
    if state_only and (bend is None or t1 is None):
        if t1 is None:
            return _new_tuple(OutputState, (phi2, w2, None))
        # sin^2 gamma = 1 / D, cos^2 gamma = u^2 / D, sin gamma cos gamma = u / D.
        inv_d = 1.0 / dd
        sg2, cg2, sgcg = inv_d, u * u * inv_d, u * inv_d
    else:
        # sin gamma = 1 / sqrt(1 + u^2), cos gamma = u / sqrt(1 + u^2), without two trig calls.
        root = xp.sqrt(dd)
        sg = 1.0 / root
        cg = u / root
        if not state_only:   # a moving bend's output state needs the moments, not these
            gamma = 0.5 * math.pi - xp.atan(u)

            # Quaternion qz(theta) * qx(gamma), scalar last.
            sh = xp.sin(0.5 * theta)
            ch = xp.cos(0.5 * theta)
            sgh = xp.sin(0.5 * gamma)
            cgh = xp.cos(0.5 * gamma)
            quaternion = pack(ch * sgh, sh * sgh, sh * cgh, ch * cgh)

            # Output acceleration, epsilon2 = f epsilon1 + f' omega1^2.
            df = ca * sa2 * 2.0 * s * c / (den * den)
            e2 = f * e1 + df * w1sq
            if bend is not None:
                # + 2 f_a omega1 alpha-dot + psi_aa alpha-dot^2 + psi_a alpha-double-dot, with
                # f_a = d^2 psi / dtheta dalpha and psi_aa = d^2 psi / dalpha^2.
                den2 = den * den
                f_a = sa * (ca * ca * s * s - c * c) / den2
                psi_aa = -s * c * ca * (1.0 + sa2 * s * s) / den2
                e2 = e2 + (2.0 * f_a * w1 * ad + psi_aa * ad * ad + psi_a * add)

        # Body rate and acceleration of the cross (cross frame), for any input acceleration.
        rate1 = g1 * w1
        rate2 = w1 * sg
        rate3 = w1 * cg
        acc1 = dg1 * w1sq + g1 * e1
        if bend is not None:
            # gamma' = g1 omega1 + g_a alpha-dot and gamma'' gain, with h = sec^2 alpha,
            # g_a = dgamma/dalpha = -h c / D, g_ta = d^2 gamma / dtheta dalpha =
            # h s (1 - u^2) / D^2 and g_aa = d^2 gamma / dalpha^2 = -2 T h c s^2 / D^2:
            # gamma'' += g_a alpha-double-dot + 2 g_ta omega1 alpha-dot + g_aa alpha-dot^2.
            h = 1.0 + ta * ta
            dd2 = dd * dd
            g_a = -h * c / dd
            g_ta = h * s * (1.0 - u * u) / dd2
            g_aa = -2.0 * ta * h * c * s * s / dd2
            rate1 = rate1 + g_a * ad
            acc1 = acc1 + (g_a * add + 2.0 * g_ta * w1 * ad + g_aa * ad * ad)
        acc2 = e1 * sg + w1 * rate1 * cg
        acc3 = e1 * cg - w1 * rate1 * sg

        # Euler's equations: M = I Omega' + Omega x (I Omega).
        i1, i2, i3 = inertia
        m1 = i1 * acc1 + (i3 - i2) * rate2 * rate3
        m2 = i2 * acc2 + (i1 - i3) * rate3 * rate1
        m3 = i3 * acc3 + (i2 - i1) * rate1 * rate2
        if not state_only:
            energy = 0.5 * (i1 * rate1 * rate1 + i2 * rate2 * rate2 + i3 * rate3 * rate3)
            rate = pack(rate1, rate2, rate3)
            acceleration = pack(acc1, acc2, acc3)
            moment = pack(m1, m2, m3)
            if t1 is None:
                return (gamma, quaternion, phi2, w2, e2, rate, acceleration, moment, energy,
                        None, None, None)

        sg2, cg2, sgcg = sg * sg, cg * cg, sg * cg

    if bend is None:
        # Output torque by the power balance T1 omega1 - T2 omega2 = dK/dt, written without
        # dividing by omega1: J = g.I.g = I1 g1^2 + I2 sin^2 gamma + I3 cos^2 gamma is the
        # cross's inertia about the input axis (K = J omega1^2 / 2), J' = dJ/dtheta. It is
        # T2 = -MB.d below at a fixed bend, with no square root.
        i1, i2, i3 = inertia
        j = i1 * g1 * g1 + i2 * sg2 + i3 * cg2
        dj = 2.0 * g1 * (i1 * dg1 + (i2 - i3) * sgcg)
        t2 = (t1 - j * e1 - 0.5 * dj * w1sq) / f
        if state_only:
            return _new_tuple(OutputState, (phi2, w2, t2))

    # Yoke moments in the base frame, with the pins pa = R e1 = (c, s, 0),
    # pb = R e3 = (s sg, -c sg, cg) and n = pa x pb = -R e2 = (s cg, -c cg, -sg).
    # Mf = R M = m1 pa + m2 R e2 + m3 pb, so Mf.pb = m3, Mf.pa = m1, Mf.n = -m2; the input yoke
    # applies MA = m3 pb + x2 n (MA.e3 = T1 fixes x2; sin gamma > 0 on the branch), the output
    # yoke MB = m1 pa + y2 n. The joint applies -MA and -MB to the shafts.
    x2 = (m3 * cg - t1) / sg
    y2 = -m2 - x2
    output_y, output_z = y2 * c * cg - m1 * s, y2 * sg + 0.0 * s
    if bend is not None:
        # A moving bend: T2 = -MB.d, the output shaft moment along d = (0, sin a, cos a).
        t2 = sa * output_y + ca * output_z
        if state_only:
            return _new_tuple(OutputState, (phi2, w2, t2))
    input_moment = pack(-(m3 * s * sg + x2 * s * cg), m3 * c * sg + x2 * c * cg,
                        x2 * sg - m3 * cg)
    output_moment = pack(-(m1 * c + y2 * s * cg), output_y, output_z)
    return (gamma, quaternion, phi2, w2, e2, rate, acceleration, moment, energy, t2,
            input_moment, output_moment)


#: Samples per block of :func:`_solve_in_blocks`: the block's ~100 intermediate arrays stay in
#: a core's cache, while numpy's per-call overhead stays small beside the block's arithmetic
#: (measured in benchmarks/NOTES.md).
_BLOCK = 8192


def _in_blocks(phi1: _Floats, *others: Optional[_Floats]) -> bool:
    """
    Return whether :func:`_solve_in_blocks` serves these arrays.

    It does when ``phi1`` has at least one sample and every other input is a single value or
    has the shape of ``phi1``: then every field of :func:`_solve` has that shape too. Other
    broadcasts take :func:`_solve` whole, which keeps their (partly unbroadcast) field shapes.
    """
    if phi1.ndim == 0 or phi1.size == 0:
        return False
    shape = phi1.shape
    return all(v is None or v.ndim == 0 or v.shape == shape for v in others)


def _check_out(out: JointSolution, shape: tuple[int, ...], with_torque: bool,
               inputs: Sequence[Optional[FloatArray]]) -> None:
    """Raise ValueError unless ``out`` can take every field of a solution of ``shape``."""
    if not isinstance(out, JointSolution):
        raise ValueError(f'out must be a JointSolution of arrays; got {type(out).__name__}')
    torque_fields = JointSolution._fields[-3:]
    checked: list[tuple[str, _Floats]] = []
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


def _field_shape(name: str, shape: tuple[int, ...]) -> tuple[int, ...]:
    """Return the shape of JointSolution field ``name`` for inputs of ``shape``."""
    return shape + ((4,) if name == 'cross_quaternion' else (3,) if name in _VECTORS else ())


def _solution_of(arrays: JointSolution, with_torque: bool) -> JointSolution:
    """Return ``arrays`` (a JointSolution) as a result: torque fields None without torque."""
    return arrays if with_torque else arrays._replace(
        output_torque=None, input_shaft_moment=None, output_shaft_moment=None)


def _solve_in_blocks(joint: CardanJoint, phi1: _Floats, w1: _Floats, e1: _Floats,
                     t1: Optional[_Floats], alpha: Any = None, rate: Any = None,
                     acceleration: Any = None,
                     out: Optional[JointSolution] = None) -> JointSolution:
    """
    Evaluate :func:`_solve` for ``joint`` over arrays block by block, into preallocated outputs.

    The outputs are ``out``'s arrays (checked by :func:`_check_out`), or new ones; ``alpha``,
    ``rate``, ``acceleration`` a moving bend's arrays, or None. A million samples at once would
    make each intermediate array 8 MB, so that every numpy operation streams through main
    memory; blocks of :data:`_BLOCK` samples keep them in cache. The formulas are
    :func:`_solve`'s, applied to each block: the results equal one call on the whole arrays.
    """
    count = phi1.size
    p = phi1.reshape(-1)
    w1, e1 = _flat_or_single(w1), _flat_or_single(e1)
    t1 = None if t1 is None else _flat_or_single(t1)
    moving = alpha is not None
    if moving:
        alpha, rate, acceleration = (_flat_or_single(v) for v in (alpha, rate, acceleration))
    if out is None:
        out = empty_solution(phi1.shape, with_torque=t1 is not None)
    fields = out if t1 is not None else out[:9]
    targets = [v.reshape(count, *v.shape[phi1.ndim:])  # type: ignore[union-attr]  # arrays
               for v in fields]
    geometry: Sequence[Any]
    bend: Optional[tuple[Any, Any]]
    geometry, bend = joint._geometry, None

    for start in range(0, count, _BLOCK):
        block = slice(start, min(start + _BLOCK, count))
        if moving:
            geometry = joint._moved(np, _part(alpha, block))
            bend = (_part(rate, block), _part(acceleration, block))
        values = _solve(np, geometry, joint.inertia, p[block], _part(w1, block),
                        _part(e1, block), None if t1 is None else _part(t1, block), _tuple,
                        False, bend)
        for target, value in zip(targets, values):
            if target.ndim == 1:
                target[block] = value
            else:
                rows = target[block]
                for k, component in enumerate(value):
                    rows[:, k] = component
    return _solution_of(out, t1 is not None)


def _flat_or_single(value: _Floats) -> _Floats:
    return value if value.ndim == 0 else value.reshape(-1)


def _part(value: _Floats, block: slice) -> _Floats:
    return value if value.ndim == 0 else value[block]


def _tuple(*components: Any) -> tuple[Any, ...]:
    return components


def _stack(*components: Any) -> FloatArray:
    return np.stack(np.broadcast_arrays(*components), axis=-1)


def _all_floats(*values: object) -> bool:
    return all(v is None or type(v) is float or type(v) is int for v in values)


def _check_finite(**values: Optional[ArrayLike]) -> None:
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


def _first_bad(values: FloatArray, bad: NDArray[np.bool_]) -> str:
    if values.ndim == 0:
        return repr(float(values))
    index = tuple(int(k) for k in np.argwhere(bad)[0])
    where = index[0] if len(index) == 1 else index
    return f'{float(values[index])!r} at index {where}'
