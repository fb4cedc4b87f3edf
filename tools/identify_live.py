# SPDX-License-Identifier: Apache-2.0
"""
Measure the node's live identification: time to converge, a moving bend, and its CPU cost.

Run from the repository: ``.venv/bin/python tools/identify_live.py`` (tables 1 and 2, about
a minute), and ``/tmp/isolated .venv/bin/python tools/identify_live.py --cpu --domain 16``
for table 3 (two nodes over DDS, about three minutes). Prints Markdown tables.

1. Convergence: :class:`ujoint_ros.live_identify.LiveIdentifier` with the node's defaults
   (window 4 s, a fit every 0.5 s, converged when both 1-sigma are <= 0.1 deg), fed two
   4096-count encoders at 1 kHz from standstill: the drive's ``ramp`` profile to 2 rev/s in
   0.5 s. Time of the first fit that reports converged, counted from the start of motion,
   for a few bends and random yoke phases (stamp time, as the node's fits see it; the node
   fits on wall time at the same rate, so it adds at most one fit period's phase).
2. A moving bend: a = 25 + 5 sin(2 pi 0.2 t) deg, the output read from the housing
   (``tan psi = cos a(t) tan theta``, ``shared/design/model.md``), 2 rev/s +-30 %, 20 s, a fit
   every 0.25 s. The error of each estimate against a at the moment it is reported (the
   window's end: what a user of /diagnostics sees) and against a at the window's middle.
3. CPU: ``benchmarks/paired.py``'s paired run (both orders, geometric mean of the median
   window ratios) of ``ujoint_node`` with identification off and on, on one 1 kHz stream of
   two-joint JointStates (motor and wheel, 4096 counts, a = 25 deg).
"""

import argparse
import math
from pathlib import Path
import sys

import numpy as np

try:
    from ujoint_ros import cdr
except ImportError:  # run from a source tree where the package is not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from ujoint_ros import cdr
from ujoint_ros.drive import measured_position, profile_state, ProfileSettings
from ujoint_ros.live_identify import LiveIdentifier
from ujoint_ros.model import CardanJoint
from ujoint_ros.parameters import SPEC_BY_NAME

COUNTS = 4096
RATE_HZ = 1000.0
MEAN_SPEED = 4.0 * math.pi   # rad/s, 2 rev/s


def defaults(name):
    return SPEC_BY_NAME[name].default


def encoder(angle):
    return measured_position(angle, COUNTS, wrap=True)


def convergence_table(rng, trials):
    """Print the time from the start of motion to the first converged fit."""
    window = defaults('identify_window')
    period = 1.0 / defaults('identify_rate')
    sigma = defaults('identify_converged_sigma')
    t = np.arange(int(8.0 * RATE_HZ)) / RATE_HZ
    phi1, omega1, _ = profile_state('ramp', t, ProfileSettings(speed=MEAN_SPEED, ramp_time=0.5))
    print(f'Convergence from standstill (ramp to 2 rev/s in 0.5 s), window {window:g} s, a fit '
          f'every {period:g} s, converged at 1-sigma <= {math.degrees(sigma):g} deg, {trials} '
          'random beta each:')
    print()
    print('| a (deg) | converged after (s), median | worst | a error then (deg), worst | '
          'beta error then (deg), worst |')
    print('| ---: | ---: | ---: | ---: | ---: |')
    step = int(round(period * RATE_HZ))
    for a_deg in (5.0, 10.0, 25.0, 45.0):
        a = math.radians(a_deg)
        times, a_errors, beta_errors = [], [], []
        for _ in range(trials):
            beta = rng.uniform(-0.5 * math.pi, 0.5 * math.pi)
            x = encoder(phi1)
            y = encoder(CardanJoint(a, beta).solve(phi1, omega1).output_angle
                        + rng.uniform(-math.pi, math.pi))
            identifier = LiveIdentifier('motor', 'wheel', window, sigma)
            found = math.inf
            for end in range(step, t.size + 1, step):
                for k in range(end - step, end):
                    identifier.record(int(t[k] * 1e9), float(x[k]), float(y[k]))
                estimate = identifier.update()
                if estimate.converged:
                    found = t[end - 1]
                    result = estimate.result
                    a_errors.append(abs(result.shaft_angle - a))
                    beta_errors.append(abs((result.yoke_phase - beta + 0.5 * math.pi) % math.pi
                                           - 0.5 * math.pi))
                    break
            times.append(found)
        worst_a = f'{math.degrees(max(a_errors)):.4f}' if a_errors else 'n/a'
        worst_b = f'{math.degrees(max(beta_errors)):.3f}' if beta_errors else 'n/a'
        print(f'| {a_deg:g} | {np.median(times):.2f} | {max(times):.2f} | {worst_a} | '
              f'{worst_b} |')
    print()


def moving_bend_table(windows):
    """Print how well a bend of 25 +- 5 deg at 0.2 Hz is followed, for several windows."""
    t = np.arange(int(20.0 * RATE_HZ)) / RATE_HZ
    phi1, _, _ = profile_state('sine', t, ProfileSettings(
        speed=MEAN_SPEED, amplitude=0.3 * MEAN_SPEED, frequency=0.37))
    beta = 0.5
    bend = math.radians(25.0) + math.radians(5.0) * np.sin(2.0 * math.pi * 0.2 * t)
    theta = phi1 + beta
    psi = theta - np.angle(1.0 + np.tan(0.5 * bend) ** 2 * np.exp(2j * theta))
    x, y = encoder(phi1), encoder(psi + 0.3)
    print('A moving bend, a = 25 + 5 sin(2 pi 0.2 t) deg, 2 rev/s +-30 %, 4096 counts, a fit '
          'every 0.25 s over 20 s:')
    print()
    print('| window (s) | error vs a now, RMS (deg) | max | error vs a mid-window, RMS | max | '
          'fits refused |')
    print('| ---: | ---: | ---: | ---: | ---: | ---: |')
    step = 250
    for window in windows:
        identifier = LiveIdentifier('motor', 'wheel', window, 1.0)
        now, middle, refused = [], [], 0
        for end in range(step, t.size + 1, step):
            for k in range(end - step, end):
                identifier.record(int(t[k] * 1e9), float(x[k]), float(y[k]))
            estimate = identifier.update()
            if t[end - 1] < window:
                continue
            if estimate.result is None:
                refused += 1
                continue
            a = estimate.result.shaft_angle
            now.append(a - bend[end - 1])
            middle.append(a - bend[end - 1 - int(window * RATE_HZ / 2)])
        now, middle = np.degrees(now), np.degrees(middle)
        print(f'| {window:g} | {np.sqrt(np.mean(now ** 2)):.3f} | {np.max(np.abs(now)):.3f} | '
              f'{np.sqrt(np.mean(middle ** 2)):.3f} | {np.max(np.abs(middle)):.3f} | '
              f'{refused} of {refused + now.size} |')
    print()


def two_joint_inputs(count, start_s):
    """Return ``count`` CDR JointStates of motor and wheel, 1 ms apart, a = 25 deg."""
    t = np.arange(count) / RATE_HZ
    phi1 = MEAN_SPEED * t
    phi2 = CardanJoint(math.radians(25.0), 0.4).solve(phi1, MEAN_SPEED).output_angle
    x, y = encoder(phi1), encoder(phi2 + 1.0)
    stamps = start_s * 1_000_000_000 + np.arange(count) * 1_000_000
    return [cdr.encode_joint_state(int(s // 1_000_000_000), int(s % 1_000_000_000), '',
                                   ['motor', 'wheel'], [float(x[k]), float(y[k])], [], [])
            for k, s in enumerate(stamps.tolist())]


def cpu_table(domain, duration):
    """Print the paired CPU ratio of the node with identification on over off."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks: not installed
    from benchmarks import paired

    paired.inputs = two_joint_inputs   # the same driver, on two-joint messages
    args = argparse.Namespace(
        domain=domain, a='node', b='node', a_param=['input_joint:=motor'],
        b_param=['input_joint:=motor', 'identify_output_joint:=wheel'], duration=duration,
        window=3.0)
    result = paired.run(args)
    print(f'Node CPU at 1 kHz, identification on over off (paired, both orders, {duration:g} s '
          'each):')
    print()
    print('| subject | CPU (% of a core), median |')
    print('| --- | ---: |')
    print(f"| identification off | {result['a']['cpu_percent']:.1f} |")
    print(f"| identification on (window 4 s, 2 fits/s) | {result['b']['cpu_percent']:.1f} |")
    print(f"| ratio on / off | {result['b_over_a']:.3f} |")
    print()
    for one in result['passes']:
        print(f"pass with {one['first']} first: ratio {one['b_over_a']:.3f} over windows "
              f"{[round(r, 3) for r in one['b_over_a_windows']]}, received {one['received']}")


def main(argv=None):
    """Print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--trials', type=int, default=10)
    parser.add_argument('--seed', type=int, default=20)
    parser.add_argument('--cpu', action='store_true', help='only the paired CPU run (DDS)')
    parser.add_argument('--domain', type=int, default=16)
    parser.add_argument('--duration', type=float, default=24.0)
    args = parser.parse_args(argv)
    if args.cpu:
        cpu_table(args.domain, args.duration)
        return
    rng = np.random.default_rng(args.seed)
    convergence_table(rng, args.trials)
    moving_bend_table((0.5, 0.75, 1.0, 2.0, 4.0))


if __name__ == '__main__':
    main()
