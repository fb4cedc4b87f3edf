# SPDX-License-Identifier: Apache-2.0
"""
Causal estimate of the input shaft's speed and acceleration from its JointState samples.

sensor_msgs/JointState carries no acceleration and often no velocity, yet the model needs the
input speed ``omega1`` (rad/s) and acceleration ``epsilon1`` (rad/s^2). The node and the offline
replay feed every accepted sample to :class:`InputEstimator`; it is pure Python (no numpy, no
rclpy), costs a few microseconds per sample and is deterministic: the same samples give the same
numbers, bit for bit, so the replay matches the live node.

Filters
-------
Without a velocity, a critically damped g-h-k (alpha-beta-gamma) filter on the position, with a
constant-acceleration model, predicts over the actual sample interval ``dt`` and corrects with the
residual ``r = z - x_pred``::

    x += g r        v += h r / dt        a += k r / dt^2
    g = 1 - th^3    h = 1.5 (1 - th)^2 (1 + th)    k = (1 - th)^3    th = exp(-w dt)

These gains put all three poles of the error dynamics at ``z = th`` (the fading-memory
polynomial filter of Morrison), so the filter samples a continuous-time observer whose three
poles sit at ``s = -w``, ``w = 2 pi bandwidth_hz``, whatever the sample rate: the same setting
behaves the same at 1 kHz and at 100 Hz, and a jittered ``dt`` only moves ``th`` step by step.
With a velocity, the speed is the message's velocity, exactly, and a critically damped g-h filter
on the velocity (``g = 1 - th^2``, ``h = (1 - th)^2``, both poles at ``th``) gives the
acceleration.

What the design implies (continuous-time limit, ``w dt << 1``; ``x = W / w`` for a motion at
angular frequency ``W``):

- A constant acceleration (a speed ramp) is followed with no steady-state error and no lag in
  ``omega`` or ``epsilon``: the filter is exact on parabolas (type 3).
- A constant jerk ``j`` (rad/s^3) leaves steady errors ``omega - omega_true = -3 j / w^2`` and
  ``epsilon - epsilon_true = -3 j / w``: the acceleration estimate lags by ``3 / w`` s. With a
  velocity, ``epsilon - epsilon_true = -2 j / w``.
- ``omega / omega_true = (3 w^2 s + w^3) / (s + w)^3``: gain about ``1 + 3 x^2``, delay about
  ``8 x^2 / w`` (0.6 ms at 2 Hz with the default 20 Hz); ``epsilon / epsilon_true =
  w^3 / (s + w)^3``: gain about ``1 - 1.5 x^2``, delay about ``3 / w`` (24 ms at 20 Hz). With a
  velocity, ``epsilon / epsilon_true = w^2 / (s + w)^2``, delay about ``2 / w``.
- White position noise of standard deviation ``sigma`` (rad), one value per ``dt``, gives speed
  noise ``sigma sqrt(1.75 w^3 dt)`` rad/s and acceleration noise ``sigma sqrt(0.1875 w^5 dt)``
  rad/s^2 (the integrals of ``|H|^2`` of the two transfer functions above); white velocity noise
  ``sigma_v`` gives acceleration noise ``sigma_v sqrt(0.25 w^3 dt)``. A 4096-count/rev encoder
  has ``sigma = 2 pi / 4096 / sqrt(12)`` rad: 0.026 rad/s and 1.1 rad/s^2 at 1 kHz and 20 Hz.

At larger ``w dt`` the sampled filter departs from these figures by a factor ``1 + O(w dt)``
(the jerk errors are 0.94 and 0.98 of them at 1 kHz and 20 Hz, 0.74 and 0.92 at 100 Hz).

Warm-up and start-up
--------------------
Without a velocity the first sample gives no speed (``update`` returns None); the second gives
the two-point difference with ``epsilon = 0``; the third the parabola through three points. From
then on the gains are the expanding-memory (least-squares) gains of the sample count until they
fall to the fading-memory ones, so the estimate settles in a few time constants ``1 / w`` with no
start-up transient. With a velocity, ``epsilon`` is 0 on the first velocity sample, the two-point
difference on the second, then filtered the same way.

Positions may be wrapped (e.g. into [-pi, pi)): a step of more than pi between two samples is
taken as a wrap. The filter keeps its position relative to the last sample, so wrapped and
unwrapped inputs give the same estimates (up to rounding) and hours of turning lose no precision.
"""

import math
from typing import NamedTuple, Optional, Tuple

_TWO_PI = 2.0 * math.pi


class EstimatorSettings(NamedTuple):
    """
    Settings of :class:`InputEstimator`; each field backs one node parameter.

    ``validate`` raises ValueError with a message that starts with the bad field's name, so the
    node can put its own parameter name in its place.

    The default bandwidth, 20 Hz, was chosen on a 10 +- 3 rad/s, 2 Hz speed profile with a
    4096-count/rev encoder (``tools/estimator_accuracy.py`` prints the sweep): sampled at 100 Hz
    (a joint_state_broadcaster stream) it gives the least RMS speed error and an acceleration
    error within 10 % of the least; at 1 kHz the speed error is within 30 % of the least (at
    25 Hz). It keeps ``w dt = 1.26`` at 100 Hz (``th = 0.28``): above it the 100 Hz filter tends
    to a three-point differentiator whose noise grows faster than its lag shrinks. A slower
    motion or a noisier input calls for less; a 1 kHz encoder alone can take 25-30 Hz.
    """

    #: frequency of the filter's three poles, Hz: higher follows faster, lower smooths more
    bandwidth_hz: float = 20.0
    #: longest interval between two samples, s, above which the estimator starts again; it
    #: must exceed the sample interval (0.01 s at 100 Hz) with room for the stream's jitter
    max_gap: float = 0.25
    #: report epsilon1 = 0 always (the paper's constant input speed); omega1 is unchanged
    assume_constant_speed: bool = False

    def validate(self) -> None:
        """Raise ValueError naming the first field that cannot be used."""
        for name in ('bandwidth_hz', 'max_gap'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{name} must be a number; got {value!r}')
            if not (math.isfinite(value) and value > 0.0):
                unit = 'Hz' if name == 'bandwidth_hz' else 's'
                raise ValueError(f'{name} must be finite and > 0 {unit}; got {value!r}')
        if not isinstance(self.assume_constant_speed, bool):
            raise ValueError(
                f'assume_constant_speed must be a bool; got {self.assume_constant_speed!r}')


class Estimate(NamedTuple):
    """Speed and acceleration of the input shaft at the sample's stamp."""

    #: input speed omega1, rad/s
    omega: float
    #: input acceleration epsilon1, rad/s^2
    epsilon: float


class InputEstimator:
    """
    Causal estimator of the input shaft's speed (rad/s) and acceleration (rad/s^2).

    Feed it every accepted sample, in stamp order, with :meth:`update`. After each call
    ``last_reset_reason`` is ``'backwards'`` or ``'gap'`` when that sample made the estimator
    start again, else None.
    """

    def __init__(self, settings: EstimatorSettings = EstimatorSettings()) -> None:
        """Check ``settings`` (ValueError naming the bad field) and start empty."""
        settings.validate()
        self.settings = settings
        self._omega_c = _TWO_PI * float(settings.bandwidth_hz)
        self._max_gap = float(settings.max_gap)
        self._zero_epsilon = settings.assume_constant_speed
        self.reset()

    def reset(self) -> None:
        """Forget every sample: the next one starts the warm-up again."""
        self.last_reset_reason: Optional[str] = None
        self._last_t: Optional[float] = None
        # Position filter: sample count, last position (as given), last interval (s), the
        # filtered position minus the last position (rad), speed (rad/s), acceleration (rad/s^2).
        self._count = 0
        self._last_position = 0.0
        self._last_dt = 0.0
        self._offset = 0.0
        self._speed = 0.0
        self._acceleration = 0.0
        self._fading = False
        # Velocity filter, on the samples that carry a velocity.
        self._velocity_count = 0
        self._velocity_t = 0.0
        self._velocity = 0.0
        self._velocity_acceleration = 0.0
        self._velocity_fading = False

    def update(self, t: float, position: float,
               velocity: Optional[float] = None) -> Optional[Estimate]:
        """
        Take one sample and return the estimate at its stamp, or None during warm-up.

        ``t`` is the stamp in s, ``position`` the input angle in rad (wrapped or not),
        ``velocity`` the message's velocity in rad/s, or None when it has none. Raises
        ValueError, changing nothing, on a non-finite argument or a repeated stamp (dt == 0):
        the caller drops such a sample. A stamp earlier than the last one, or later by more than
        ``max_gap``, starts the estimator again from this sample.
        """
        if not (math.isfinite(t) and math.isfinite(position)):
            raise ValueError(f'stamp and position must be finite; got t={t!r}, '
                             f'position={position!r}')
        if velocity is not None and not math.isfinite(velocity):
            raise ValueError(f'velocity must be finite or None; got {velocity!r}')
        estimate = self.step(t, position, velocity)
        return None if estimate is None else Estimate(*estimate)

    def step(self, t: float, position: float,
             velocity: Optional[float] = None) -> Optional[Tuple[float, float]]:
        """
        Take one sample as :meth:`update` does, for a caller that has checked it is finite.

        Returns ``(omega, epsilon)`` as a plain tuple, or None during warm-up; raises
        ValueError, changing nothing, on a repeated stamp.
        """
        last_t = self._last_t
        reset_reason = None
        if last_t is not None:
            dt = t - last_t
            if dt == 0.0:
                raise ValueError(f'repeated stamp t={t!r} s (dt == 0)')
            if dt < 0.0:
                reset_reason = 'backwards'
            elif dt > self._max_gap:
                reset_reason = 'gap'
            if reset_reason is not None:
                self.reset()
        self.last_reset_reason = reset_reason
        speed_known = self._update_position(t, position)
        self._last_t = t
        if velocity is not None:
            epsilon = self._update_velocity(t, velocity)
            return velocity, 0.0 if self._zero_epsilon else epsilon
        if not speed_known:
            return None
        return self._speed, 0.0 if self._zero_epsilon else self._acceleration

    def _update_position(self, t: float, position: float) -> bool:
        """Run the g-h-k filter on one position; return whether it has a speed yet."""
        count = self._count
        self._count = count + 1
        if count == 0:
            self._last_position = position
            return False
        dt = t - self._last_t  # type: ignore[operator]  # set by step after the first sample
        # The step since the last sample, taken into [-pi, pi]: a longer one is a wrap.
        difference = position - self._last_position
        if not math.isfinite(difference):
            # Two huge positions of opposite signs: their difference overflows, their angles not.
            difference = (math.remainder(position, _TWO_PI)
                          - math.remainder(self._last_position, _TWO_PI))
        step = math.remainder(difference, _TWO_PI)
        self._last_position = position
        if count == 1:
            # Two samples: the chord.
            self._speed = step / dt
            self._acceleration = 0.0
        elif count == 2:
            # Three samples: the parabola through them, at the newest.
            chord_speed = step / dt
            acceleration = 2.0 * (chord_speed - self._speed) / (dt + self._last_dt)
            self._speed = chord_speed + 0.5 * acceleration * dt
            self._acceleration = acceleration
        else:
            acceleration = self._acceleration
            speed_predicted = self._speed + acceleration * dt
            # z - x_predicted, with x kept as its offset from the last position.
            residual = step - self._offset - dt * (self._speed + 0.5 * acceleration * dt)
            theta = math.exp(-self._omega_c * dt)
            one_minus = 1.0 - theta
            g = 1.0 - theta * theta * theta
            h = 1.5 * one_minus * one_minus * (1.0 + theta)
            k = one_minus * one_minus * one_minus
            if not self._fading:
                # Expanding memory (the least-squares parabola through all samples so far)
                # until its gains fall to the fading-memory ones.
                n = count
                scale = 1.0 / ((n + 1) * (n + 2) * (n + 3))
                g_growing = 3.0 * (3 * n * n + 3 * n + 2) * scale
                if g_growing > g:
                    g = g_growing
                    h = 18.0 * (2 * n + 1) * scale
                    k = 60.0 * scale
                else:
                    self._fading = True
            self._offset = (g - 1.0) * residual
            self._speed = speed_predicted + h * residual / dt
            self._acceleration = acceleration + k * residual / (dt * dt)
        self._last_dt = dt
        return True

    def _update_velocity(self, t: float, velocity: float) -> float:
        """Run the g-h filter on one velocity; return the acceleration estimate (rad/s^2)."""
        count = self._velocity_count
        dt = t - self._velocity_t
        if count and dt > self._max_gap:
            # Samples without a velocity came in between for too long: start again.
            count = 0
            self._velocity_fading = False
        self._velocity_count = count + 1
        self._velocity_t = t
        if count == 0:
            self._velocity = velocity
            self._velocity_acceleration = 0.0
        elif count == 1:
            self._velocity_acceleration = (velocity - self._velocity) / dt
            self._velocity = velocity
        else:
            velocity_predicted = self._velocity + self._velocity_acceleration * dt
            residual = velocity - velocity_predicted
            theta = math.exp(-self._omega_c * dt)
            g = 1.0 - theta * theta
            h = (1.0 - theta) * (1.0 - theta)
            if not self._velocity_fading:
                n = count
                scale = 1.0 / ((n + 1) * (n + 2))
                g_growing = 2.0 * (2 * n + 1) * scale
                if g_growing > g:
                    g = g_growing
                    h = 6.0 * scale
                else:
                    self._velocity_fading = True
            self._velocity = velocity_predicted + g * residual
            self._velocity_acceleration += h * residual / dt
        return self._velocity_acceleration
