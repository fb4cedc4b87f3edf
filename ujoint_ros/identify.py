# SPDX-License-Identifier: Apache-2.0
"""
Identify a Cardan joint's bend angle and yoke phase from the positions of its two shafts.

Pure numpy and scipy, no ROS: ``ujoint_identify`` (offline) and the node's live
identification both call :func:`identify`. The law is the model's exact output angle
(``ujoint_ros.model``, ``shared/design/model.md``), with ``theta = phi1 + beta``:

    phi2 = phi1 + k(theta) - k(beta),   tan(phi1 + beta + k) = cos a tan(phi1 + beta).

Written with complex numbers, ``k(theta) = -arg(1 + q exp(2 i theta))``, ``q = tan^2(a/2)``
(from ``cos th + i cos a sin th = (1 + cos a)/2 e^{i th} (1 + q e^{-2 i th})``). So with one
complex parameter ``z = q exp(2 i beta)`` the measured output is

    y = s (phi1 - arg(1 + z exp(2 i phi1))) + c,

``s = +-1`` the output encoder's counting direction and ``c`` a constant (rad). This is the
model's law exactly, reparameterised: it is smooth in ``z`` also at ``a = 0``, where ``beta``
is undefined, and it shows what the data cannot tell apart. ``z`` holds ``cos a`` only
(``a`` and ``-a`` give one law: only ``|a|`` is known) and ``2 beta`` only (``beta`` and
``beta + pi`` give one law: ``beta`` is known modulo pi, the fluctuation repeats every half
turn). ``a = 2 atan(sqrt|z|)``, ``beta = arg(z) / 2``; the output encoder's zero offset
(its reading at input zero) is ``c + s k(beta) = c - s arg(1 + z)``.

Fit: ``scipy.optimize.least_squares`` on ``(Re z, Im z, c)`` with the analytic Jacobian; the
position residual is wrapped into ``[-pi, pi)``, so wrapped or multi-turn encoders, gaps and
reversals need no unwrapping. The start is linear: ``phi2 - s phi1 - c ~ -Re(z e^{2 i phi1})``
to first order in ``q``. Where both speeds are given, the speed law
``omega2 = s f omega1``, ``f = 1 - 2 Re(z e / (1 + z e))``, ``e = exp(2 i phi1)``, adds a
second block of residuals, each block weighted by the inverse of its own RMS residual from a
positions-only fit; speeds are never needed. The 1-sigma uncertainties are the covariance
``(J^T J)^-1 * chi^2 / (m - 3)`` at the solution, carried to ``a``, ``beta`` and the offset to
first order. Quantization errors are not white, so take them as a scale, not a guarantee.

Refusals (:class:`IdentifyError`, one line): too few samples, shafts standing still, less
than one input turn, an output that does not follow the input, and a bend too small for the
encoders: when the output's fluctuation ``2 asin(q)`` peak to peak is under one count, or
``q`` under three of its sigmas, ``beta`` is unobservable and the error gives an upper bound
on ``a`` instead.
"""

import math
from typing import Any, Callable, NamedTuple, Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

#: Fewest samples :func:`identify` accepts (three unknowns, and a turn to cover).
MIN_SAMPLES = 50

_TWO_PI = 2.0 * math.pi
#: Tolerance (in steps) within which positions count as exact multiples of a step.
_STEP_TOLERANCE = 1e-3


class IdentifyError(ValueError):
    """The data cannot identify the joint; the message says why, on one line."""


class Identification(NamedTuple):
    """What :func:`identify` found; angles in rad, sigmas are 1-sigma."""

    #: bend angle |a| (rad), in [0, pi/2)
    shaft_angle: float
    shaft_angle_sigma: float
    #: yoke phase beta (rad), modulo pi, reported in [-pi/2, pi/2)
    yoke_phase: float
    yoke_phase_sigma: float
    #: output encoder's reading at input zero (rad, in [-pi, pi)), in its own direction
    output_offset: float
    output_offset_sigma: float
    #: +1 if the output encoder counts about +d as the model does, -1 if the other way
    output_sign: int
    #: RMS of the position residual (rad)
    residual_rms: float
    #: encoder resolution (rad per count), 0 when unknown (unquantized data)
    resolution: float
    #: samples fitted
    samples: int
    #: the input's range of travel (rad)
    input_travel: float
    #: whether the speeds entered the fit
    used_velocity: bool

    def report(self) -> str:
        """Return the result as a few lines of text, in degrees."""
        lines = [
            f'shaft_angle  a    = {math.degrees(self.shaft_angle):.4f} deg '
            f'+- {math.degrees(self.shaft_angle_sigma):.4f} (1 sigma; only |a| is observable)',
            f'yoke_phase   beta = {math.degrees(self.yoke_phase):.4f} deg '
            f'+- {math.degrees(self.yoke_phase_sigma):.4f} (modulo 180 deg: beta + 180 deg '
            'gives the same motion)',
            f'output zero offset = {math.degrees(self.output_offset):.4f} deg '
            f'+- {math.degrees(self.output_offset_sigma):.4f}',
        ]
        if self.output_sign < 0:
            lines.append('output encoder counts the other way (about -d): its sign was '
                         'flipped for the fit')
        if self.resolution > 0.0:
            expected = math.sqrt(2.0 / 12.0)
            lines.append(
                f'residual RMS {math.degrees(self.residual_rms):.5f} deg = '
                f'{self.residual_rms / self.resolution:.3f} counts of '
                f'{_TWO_PI / self.resolution:.0f} per turn (two rounding encoders alone: '
                f'{expected:.3f})')
        else:
            lines.append(f'residual RMS {math.degrees(self.residual_rms):.6f} deg '
                         '(encoder resolution unknown: positions are not whole counts)')
        lines.append(f'{self.samples} samples, input travel '
                     f'{self.input_travel / _TWO_PI:.1f} turns'
                     + (', speeds used' if self.used_velocity else ', positions only'))
        return '\n'.join(lines)


def output_angle(phi1: ArrayLike, shaft_angle: float, yoke_phase: float = 0.0
                 ) -> NDArray[np.float64]:
    """
    Return the model's output angle phi2 (rad) for input angle(s) ``phi1`` (rad).

    The law this module fits, in its complex form: ``phi1 + k(phi1 + beta) - k(beta)``, zero
    at ``phi1 = 0``, continuous over turns. Arrays broadcast.
    """
    phi1 = np.asarray(phi1, dtype=float)
    z = _z_of(shaft_angle, yoke_phase)
    return phi1 - np.angle(1.0 + z * np.exp(2j * phi1)) + np.angle(1.0 + z)


def _z_of(shaft_angle: float, yoke_phase: float) -> complex:
    return math.tan(0.5 * shaft_angle) ** 2 * complex(math.cos(2.0 * yoke_phase),
                                                      math.sin(2.0 * yoke_phase))


def wrap(angle: ArrayLike) -> NDArray[np.float64]:
    """Return ``angle`` (rad, array) wrapped into ``[-pi, pi)``."""
    return np.mod(np.asarray(angle, dtype=float) + math.pi, _TWO_PI) - math.pi


def encoder_resolution(positions: ArrayLike, max_divisor: int = 64) -> float:
    """
    Return the step (rad) that every position is a whole multiple of, else 0.

    The step is ``2 pi / n`` for a whole count ``n`` per turn: the smallest change between two
    samples is some whole number ``k`` of steps, so ``n`` is tried as the whole number nearest
    to ``2 pi k`` over that change for ``k = 1, 2, ...`` up to ``max_divisor``, and the first
    ``n`` of which every position (wrapped or not) is a multiple, within 1e-3 of a step, wins.
    Unquantized data give 0.
    """
    x = np.asarray(positions, dtype=float)
    steps = np.abs(np.diff(x))
    steps = steps[steps > 1e-12]
    if steps.size == 0:
        return 0.0
    smallest = float(steps.min())
    for divisor in range(1, max_divisor + 1):
        counts = round(_TWO_PI * divisor / smallest)
        if counts < 2:
            continue
        step = _TWO_PI / counts
        if abs(smallest / step - round(smallest / step)) > _STEP_TOLERANCE:
            continue
        ratio = x / step
        if np.max(np.abs(ratio - np.round(ratio))) <= _STEP_TOLERANCE:
            return step
    return 0.0


def _fluctuation_bound(q_bound: float) -> float:
    """Return the bend angle (rad) whose q = tan^2(a/2) is ``q_bound``."""
    return 2.0 * math.atan(math.sqrt(min(max(q_bound, 0.0), 1.0)))


def identify(phi1: ArrayLike, phi2: ArrayLike, omega1: Optional[ArrayLike] = None,
             omega2: Optional[ArrayLike] = None,
             resolution: Optional[float] = None) -> 'Identification':
    """
    Fit the bend angle, yoke phase and output zero offset to two encoders' samples.

    ``phi1``, ``phi2`` input and output positions (rad, shape ``(n,)``; wrapped or
    multi-turn, gaps allowed), ``omega1``, ``omega2`` their speeds (rad/s, optional; used
    only when both are given). ``resolution`` (rad per count) of the coarser encoder; None
    finds it from the data (:func:`encoder_resolution`), 0 says the data are not quantized.
    Returns an :class:`Identification`; raises :class:`IdentifyError` (one line) when the data
    cannot identify the joint.
    """
    phi1 = np.asarray(phi1, dtype=float).ravel()
    phi2 = np.asarray(phi2, dtype=float).ravel()
    if phi1.shape != phi2.shape:
        raise ValueError(f'phi1 and phi2 differ in length: {phi1.size} and {phi2.size}')
    finite: NDArray[np.bool_] = np.isfinite(phi1) & np.isfinite(phi2)
    use_velocity = omega1 is not None and omega2 is not None
    if use_velocity:
        omega1 = np.asarray(omega1, dtype=float).ravel()
        omega2 = np.asarray(omega2, dtype=float).ravel()
        if omega1.shape != phi1.shape or omega2.shape != phi1.shape:
            raise ValueError('omega1 and omega2 must have the length of phi1')
        finite &= np.isfinite(omega1) & np.isfinite(omega2)
        omega1, omega2 = omega1[finite], omega2[finite]
    phi1, phi2 = phi1[finite], phi2[finite]
    n = phi1.size
    if n < MIN_SAMPLES:
        raise IdentifyError(f"too few samples: {n} with both shafts' positions, need at least "
                            f'{MIN_SAMPLES}')
    if resolution is None:
        resolution = max(encoder_resolution(phi1), encoder_resolution(phi2))
    resolution = float(resolution)
    travel = float(np.ptp(np.unwrap(phi1)))
    still = max(resolution, 1e-9) * 2.0
    if travel <= still:
        raise IdentifyError(f'the shafts stand still: the input moved {math.degrees(travel):.3g}'
                            ' deg in all; the fit needs at least one input turn')
    if travel < _TWO_PI:
        raise IdentifyError(f'less than one input turn: the input covered '
                            f'{math.degrees(travel):.1f} deg of the 360 the fit needs')

    # The output's direction: with the right sign phi2 - s phi1 stays near a constant.
    resultants = {s: np.mean(np.exp(1j * (phi2 - s * phi1))) for s in (1, -1)}
    sign = max(resultants, key=lambda s: abs(resultants[s]))
    if abs(resultants[sign]) < 0.5:
        raise IdentifyError('the output does not follow the input: output minus (or plus) '
                            'input is not near a constant, in either direction')
    c0 = float(np.angle(resultants[sign]))
    difference = wrap(phi2 - sign * phi1 - c0)
    e = np.exp(2j * phi1)
    basis = np.column_stack([np.ones(n), e.real, e.imag])
    (c1, re_z, im_z), *_ = np.linalg.lstsq(basis, difference, rcond=None)
    z0 = complex(-re_z, im_z)
    if abs(z0) > 0.9:
        z0 *= 0.9 / abs(z0)
    start = np.array([z0.real, z0.imag, c0 + c1])

    def position_residual(p: NDArray[np.float64]) -> NDArray[np.float64]:
        w = 1.0 + complex(p[0], p[1]) * e
        return wrap(phi2 - sign * (phi1 - np.angle(w)) - p[2])

    def position_jacobian(p: NDArray[np.float64]) -> NDArray[np.float64]:
        w = 1.0 + complex(p[0], p[1]) * e
        ratio = e / w
        return np.column_stack([sign * ratio.imag, sign * ratio.real, -np.ones(n)])

    # The speed residuals run only with use_velocity, when omega1 and omega2 are arrays.
    def speed_residual(p: NDArray[np.float64]) -> NDArray[np.float64]:
        z = complex(p[0], p[1])
        f = 1.0 - 2.0 * (z * e / (1.0 + z * e)).real
        return omega2 - sign * f * omega1  # type: ignore[operator,return-value]

    def speed_jacobian(p: NDArray[np.float64]) -> NDArray[np.float64]:
        w = 1.0 + complex(p[0], p[1]) * e
        ratio = e / (w * w)
        gain = 2.0 * sign * omega1  # type: ignore[operator]
        return np.column_stack([gain * ratio.real, -gain * ratio.imag, np.zeros(n)])

    fit = _solve(position_residual, position_jacobian, start)
    position_rms = _rms(position_residual(fit.x))
    if use_velocity:
        speed_rms = _rms(speed_residual(fit.x))
        if position_rms > 0.0 and speed_rms > 0.0:
            wp, wv = 1.0 / position_rms, 1.0 / speed_rms

            def residual(p: NDArray[np.float64]) -> NDArray[np.float64]:
                return np.concatenate([wp * position_residual(p), wv * speed_residual(p)])

            def jacobian(p: NDArray[np.float64]) -> NDArray[np.float64]:
                return np.vstack([wp * position_jacobian(p), wv * speed_jacobian(p)])

            fit = _solve(residual, jacobian, fit.x)
            position_rms = _rms(position_residual(fit.x))
        else:
            use_velocity = False
    p = fit.x
    z = complex(p[0], p[1])
    if not abs(z) < 1.0:
        raise IdentifyError(f'the fit did not converge (|z| = {abs(z):.3g} would put the bend '
                            'at or past 90 deg)')
    jac = fit.jac
    dof = max(jac.shape[0] - 3, 1)
    chi2 = float(fit.fun @ fit.fun)
    try:
        covariance = np.linalg.inv(jac.T @ jac) * (chi2 / dof)
    except np.linalg.LinAlgError:
        raise IdentifyError('the fit is singular: the samples do not sweep the input angle'
                            ) from None
    q = abs(z)
    cov_z = covariance[:2, :2]
    if q > 0.0:
        grad_q = np.array([z.real, z.imag]) / q
        sigma_q = math.sqrt(max(grad_q @ cov_z @ grad_q, 0.0))
    else:
        sigma_q = math.sqrt(max(np.trace(cov_z) / 2.0, 0.0))
    # For the test of observability only, sigma of q is never taken below what a residual at
    # the noise floor (a quantized encoder's, or 1e-12 rad for float data) would give.
    rms = math.sqrt(chi2 / dof) if not use_velocity else position_rms
    floor = max(resolution / math.sqrt(12.0), 1e-12)
    test_sigma = sigma_q * max(1.0, floor / rms) if rms > 0.0 else sigma_q + floor
    peak_to_peak = 2.0 * math.asin(min(q, 1.0))
    if q < 3.0 * test_sigma or (resolution > 0.0 and peak_to_peak < resolution):
        bound = _fluctuation_bound(max(q + 3.0 * test_sigma, math.sin(0.5 * resolution)))
        what = (f'{peak_to_peak / resolution:.2f} counts peak to peak'
                if resolution > 0.0 else f'{math.degrees(peak_to_peak):.2g} deg peak to peak')
        raise IdentifyError(
            f"the bend is below what the encoders resolve: the output's fluctuation is {what},"
            f' so beta is unobservable; a < {math.degrees(bound):.2f} deg (3 sigma)')
    a = 2.0 * math.atan(math.sqrt(q))
    grad_arg = np.array([-z.imag, z.real]) / (q * q)
    # offset = c - s arg(1 + z); d arg(1 + z) / d Re z = Im(1 / (1 + z)), / d Im z = Re(...).
    inverse = 1.0 / (1.0 + z)
    offset_grad = np.array([-sign * inverse.imag, -sign * inverse.real, 1.0])
    offset = p[2] - sign * math.atan2(z.imag, 1.0 + z.real)
    return Identification(
        shaft_angle=a,
        shaft_angle_sigma=sigma_q / (math.sqrt(q) * (1.0 + q)),
        yoke_phase=0.5 * float(wrap(math.atan2(z.imag, z.real))),
        yoke_phase_sigma=0.5 * math.sqrt(max(grad_arg @ cov_z @ grad_arg, 0.0)),
        output_offset=float(wrap(offset)),
        output_offset_sigma=math.sqrt(max(offset_grad @ covariance @ offset_grad, 0.0)),
        output_sign=sign,
        residual_rms=position_rms,
        resolution=resolution,
        samples=n,
        input_travel=travel,
        used_velocity=use_velocity)


def _solve(residual: Callable[[NDArray[np.float64]], NDArray[np.float64]],
           jacobian: Callable[[NDArray[np.float64]], NDArray[np.float64]],
           start: NDArray[np.float64]) -> Any:
    return least_squares(residual, start, jac=jacobian, method='lm', xtol=1e-12, ftol=1e-12,
                         gtol=1e-12)


def _rms(values: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(values * values)))
