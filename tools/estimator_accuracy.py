# SPDX-License-Identifier: Apache-2.0
"""
Measure the input estimator's lag, accuracy and cost, and print them as Markdown tables.

Run from the repository: ``.venv/bin/python tools/estimator_accuracy.py`` (a few seconds).

The speed profile ramps and oscillates, ``omega = 8 + t + 3 sin(2 pi 2 t)`` rad/s over 5 s (10 +-
3 rad/s at 2 Hz on average, with a 1 rad/s^2 ramp); errors count after the first second. The
delay of an estimate is the shift ``tau`` that best aligns it with the truth (least squares of
``estimate(t) - truth(t - tau)``, the continuous form of the cross-correlation peak); the errors
are those of the unshifted estimate, as the node would publish it.
"""

import math
from pathlib import Path
import sys
import time

import numpy as np
from scipy.optimize import minimize_scalar

try:
    from ujoint_ros.estimator import EstimatorSettings, InputEstimator
except ImportError:  # run from a source tree where the package is not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from ujoint_ros.estimator import EstimatorSettings, InputEstimator

#: angular frequency of the speed oscillation, rad/s (2 Hz)
OSCILLATION = 2.0 * math.pi * 2.0
#: one count of a 4096-count/rev encoder, rad
COUNT_STEP = 2.0 * math.pi / 4096.0
DURATION = 5.0
SETTLE = 1.0


def truth(t):
    """Angle (rad), speed (rad/s) and acceleration (rad/s^2) of the profile at t (s)."""
    angle = 8.0 * t + 0.5 * t * t - 3.0 / OSCILLATION * (np.cos(OSCILLATION * t) - 1.0)
    speed = 8.0 + t + 3.0 * np.sin(OSCILLATION * t)
    acceleration = 1.0 + 3.0 * OSCILLATION * np.cos(OSCILLATION * t)
    return angle, speed, acceleration


def estimate(settings, rate_hz, quantized, velocity_given):
    """Run the estimator over the profile; return stamps and estimated speed, acceleration."""
    stamps = np.arange(int(DURATION * rate_hz)) / rate_hz
    angle, speed, _ = truth(stamps)
    if quantized:
        angle = np.floor(angle / COUNT_STEP) * COUNT_STEP
    wrapped = np.remainder(angle + math.pi, 2.0 * math.pi) - math.pi
    estimator = InputEstimator(settings)
    omega = np.full(len(stamps), np.nan)
    epsilon = np.full(len(stamps), np.nan)
    for i, t in enumerate(stamps.tolist()):
        velocity = float(speed[i]) if velocity_given else None
        result = estimator.update(t, float(wrapped[i]), velocity)
        if result is not None:
            omega[i], epsilon[i] = result
    return stamps, omega, epsilon


def delay(stamps, estimated, true_of_t):
    """Shift tau (s) that minimises the RMS of estimated(t) - true(t - tau)."""
    def cost(tau):
        return float(np.mean((estimated - true_of_t(stamps - tau)) ** 2))
    return minimize_scalar(cost, bounds=(-0.02, 0.1), method='bounded',
                           options={'xatol': 1e-7}).x


def accuracy(settings, rate_hz, quantized, velocity_given):
    """Delays (s) and RMS and max errors of omega and epsilon after settling."""
    stamps, omega, epsilon = estimate(settings, rate_hz, quantized, velocity_given)
    settled = stamps >= SETTLE
    stamps, omega, epsilon = stamps[settled], omega[settled], epsilon[settled]
    _, speed, acceleration = truth(stamps)
    speed_error = omega - speed
    acceleration_error = epsilon - acceleration
    return {
        'omega_delay': delay(stamps, omega, lambda t: truth(t)[1]),
        'omega_rms': float(np.sqrt(np.mean(speed_error ** 2))),
        'omega_max': float(np.abs(speed_error).max()),
        'epsilon_delay': delay(stamps, epsilon, lambda t: truth(t)[2]),
        'epsilon_rms': float(np.sqrt(np.mean(acceleration_error ** 2))),
        'epsilon_max': float(np.abs(acceleration_error).max()),
    }


def ramp_lag(settings, rate_hz):
    """Largest speed error over acceleration (s) on a pure speed ramp, after settling."""
    stamps = np.arange(int(2.0 * rate_hz)) / rate_hz
    acceleration = 10.0
    estimator = InputEstimator(settings)
    worst = 0.0
    for t in stamps.tolist():
        result = estimator.update(t, math.remainder(2.0 * t + 0.5 * acceleration * t * t,
                                                    2.0 * math.pi))
        if result is not None and t >= 0.5:
            worst = max(worst, abs(result.omega - (2.0 + acceleration * t)) / acceleration)
    return worst


def cost_per_update(settings, velocity_given, samples=20000, repeats=5):
    """Best-of-repeats wall time of one update (s), 1 kHz samples, wrapped positions."""
    stamps = [i * 1e-3 for i in range(samples)]
    positions = [math.remainder(10.0 * t, 2.0 * math.pi) for t in stamps]
    velocities = [10.0] * samples if velocity_given else [None] * samples
    best = math.inf
    for _ in range(repeats):
        update = InputEstimator(settings).update
        start = time.perf_counter()
        for t, z, v in zip(stamps, positions, velocities):
            update(t, z, v)
        best = min(best, (time.perf_counter() - start) / samples)
    return best


CASES = (
    ('(1) clean, 1 kHz, no velocity', 1000.0, False, False),
    ('(2) 4096 counts/rev, 1 kHz, no velocity', 1000.0, True, False),
    ('(3) velocity given, 1 kHz', 1000.0, False, True),
    ('(4) 4096 counts/rev, 100 Hz, no velocity', 100.0, True, False),
    ('(5) velocity given, 100 Hz', 100.0, False, True),
)


def main():
    """Print the accuracy table, the ramp lag, the cost and the bandwidth sweep."""
    settings = EstimatorSettings()
    print(f'Estimator accuracy, default settings (bandwidth_hz = {settings.bandwidth_hz:g}), '
          f'omega = 8 + t + 3 sin(2 pi 2 t) rad/s, errors after {SETTLE:g} s of {DURATION:g} s')
    print()
    print('| input | omega delay (ms) | omega RMS (rad/s) | omega max (rad/s) '
          '| epsilon delay (ms) | epsilon RMS (rad/s^2) | epsilon max (rad/s^2) |')
    print('| --- | ---: | ---: | ---: | ---: | ---: | ---: |')
    for name, rate_hz, quantized, velocity_given in CASES:
        r = accuracy(settings, rate_hz, quantized, velocity_given)
        print(f"| {name} | {1e3 * r['omega_delay']:.2f} | {r['omega_rms']:.4f} "
              f"| {r['omega_max']:.4f} | {1e3 * r['epsilon_delay']:.1f} "
              f"| {r['epsilon_rms']:.2f} | {r['epsilon_max']:.2f} |")
    print()
    w = 2.0 * math.pi * settings.bandwidth_hz
    x = OSCILLATION / w
    print(f'Design (continuous-time limit, w = 2 pi bandwidth_hz = {w:.1f} rad/s): omega delay '
          f'8 x^2 / w = {8e3 * x * x / w:.2f} ms at 2 Hz, epsilon delay 3 / w = {3e3 / w:.1f} ms '
          f'(2 / w = {2e3 / w:.1f} ms with a velocity).')
    lags = ', '.join(f'{rate:g} Hz: {1e3 * ramp_lag(settings, rate):.1e} ms'
                     for rate in (1000.0, 100.0))
    print(f'Speed-ramp lag (10 rad/s^2, largest omega error / acceleration): {lags}')
    print(f'Cost per update (1 kHz, wrapped positions, best of 5 x 20000): '
          f'{1e6 * cost_per_update(settings, False):.2f} us without velocity, '
          f'{1e6 * cost_per_update(settings, True):.2f} us with velocity')
    print()
    print('Bandwidth sweep (RMS errors, omega rad/s / epsilon rad/s^2; default marked *)')
    print()
    print('| bandwidth_hz | 4096 counts, 1 kHz | 4096 counts, 100 Hz | velocity, 100 Hz |')
    print('| ---: | ---: | ---: | ---: |')
    for bandwidth in (5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0):
        swept = settings._replace(bandwidth_hz=bandwidth)
        cells = []
        for rate_hz, quantized, velocity_given in ((1000.0, True, False), (100.0, True, False),
                                                   (100.0, False, True)):
            r = accuracy(swept, rate_hz, quantized, velocity_given)
            cells.append(f"{r['omega_rms']:.4f} / {r['epsilon_rms']:.2f}")
        mark = '*' if bandwidth == settings.bandwidth_hz else ''
        print(f'| {bandwidth:g}{mark} | ' + ' | '.join(cells) + ' |')


if __name__ == '__main__':
    main()
