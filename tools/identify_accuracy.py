# SPDX-License-Identifier: Apache-2.0
"""
Measure how well ``ujoint_identify`` recovers the bend angle and yoke phase, and how fast.

Run from the repository: ``.venv/bin/python tools/identify_accuracy.py`` (about a minute).
Prints Markdown tables.

Issue 20's case: two 4096-count encoders (rounding to the nearest count, positions wrapped
into [-pi, pi)), 1 kHz, 10 s at 2 rev/s mean with a +-30 % speed variation (the drive's
``sine`` profile, amplitude 0.3 x the mean, at a frequency drawn from 0.2-0.5 Hz and a random
starting phase of the input), no speeds in the messages. For each bend angle, ``TRIALS`` runs
with the yoke phase drawn uniformly from [-90, 90) deg and the output's zero offset from
[-180, 180) deg; the truth is the model's output angle. The table gives the largest and the
RMS error over the trials and the mean reported 1-sigma.

Speed: ``ujoint_identify`` on a 10 s, 1 kHz MCAP log (both joints in one JointState), timed
in this process (read, decode, fit) and as a fresh ``python -m ujoint_ros.identify_cli``
process (which adds the interpreter, numpy and scipy start-up), the median of a few runs.
"""

import argparse
import contextlib
import io
import math
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

try:
    from ujoint_ros import cdr
except ImportError:  # run from a source tree where the package is not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from ujoint_ros import cdr
from ujoint_ros.bag import BagWriter
from ujoint_ros.drive import measured_position, profile_state, ProfileSettings
from ujoint_ros.identify import identify
from ujoint_ros.identify_cli import main as identify_main
from ujoint_ros.model import CardanJoint

COUNTS = 4096
RATE_HZ = 1000.0
DURATION_S = 10.0
MEAN_SPEED = 2.0 * 2.0 * math.pi   # rad/s, 2 rev/s
BEND_ANGLES_DEG = (5.0, 10.0, 20.0, 30.0, 45.0, 60.0)
TRIALS = 20
T0 = 1_717_000_000_000_000_000


def run_samples(rng, a, beta, offset, duration=DURATION_S):
    """Return ``(t, x, y)``: the drive's sine profile through the model, two encoders."""
    t = np.arange(int(round(duration * RATE_HZ))) / RATE_HZ
    settings = ProfileSettings(speed=MEAN_SPEED, amplitude=0.3 * MEAN_SPEED,
                               frequency=rng.uniform(0.2, 0.5))
    phi1, omega1, _ = profile_state('sine', t, settings)
    phi1 = phi1 + rng.uniform(-math.pi, math.pi)
    phi2 = CardanJoint(a, beta).solve(phi1, omega1).output_angle
    return (t, measured_position(phi1, COUNTS, wrap=True),
            measured_position(phi2 + offset, COUNTS, wrap=True))


def accuracy_table(rng, trials):
    """Print the accuracy of a and beta for each bend angle."""
    print(f'Two {COUNTS}-count encoders, {RATE_HZ:g} Hz, {DURATION_S:g} s at 2 rev/s +-30 %, '
          f'no speeds, {trials} trials per bend (beta and offset random):')
    print()
    print('| a (deg) | a max err (deg) | a RMS err | a 1-sigma | beta max err (deg) | '
          'beta RMS err | beta 1-sigma | residual (counts RMS) |')
    print('| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |')
    for a_deg in BEND_ANGLES_DEG:
        a = math.radians(a_deg)
        errors, sigmas, residuals = [], [], []
        for _ in range(trials):
            beta = rng.uniform(-0.5 * math.pi, 0.5 * math.pi)
            t, x, y = run_samples(rng, a, beta, rng.uniform(-math.pi, math.pi))
            result = identify(x, y)
            beta_error = (result.yoke_phase - beta + 0.5 * math.pi) % math.pi - 0.5 * math.pi
            errors.append((result.shaft_angle - a, beta_error))
            sigmas.append((result.shaft_angle_sigma, result.yoke_phase_sigma))
            residuals.append(result.residual_rms / result.resolution)
        errors = np.degrees(np.array(errors))
        sigmas = np.degrees(np.array(sigmas))
        worst = np.max(np.abs(errors), axis=0)
        rms = np.sqrt(np.mean(errors ** 2, axis=0))
        sigma = np.mean(sigmas, axis=0)
        print(f'| {a_deg:g} | {worst[0]:.4f} | {rms[0]:.4f} | {sigma[0]:.4f} | {worst[1]:.3f} | '
              f'{rms[1]:.3f} | {sigma[1]:.3f} | {np.mean(residuals):.3f} |')
    print()


def write_log(path, t, x, y):
    """Write both joints in one JointState per sample to an MCAP log."""
    with BagWriter(path) as bag:
        channel = bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        for k in range(t.size):
            stamp = T0 + int(round(t[k] * 1e9))
            bag.write(channel, cdr.encode_joint_state(
                stamp // 1_000_000_000, stamp % 1_000_000_000, '', ['motor', 'wheel'],
                [float(x[k]), float(y[k])], [], []), stamp)


def speed_table(rng, repeats):
    """Print the time ujoint_identify takes on a 10 s, 1 kHz log."""
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / 'run.mcap'
        write_log(path, *run_samples(rng, math.radians(30.0), 0.4, 1.0))
        args = [str(path), '--input-topic', '/joint_states', '--input-joint', 'motor',
                '--output-joint', 'wheel']
        in_process, fresh = [], []
        for _ in range(repeats):
            started = time.perf_counter()
            with contextlib.redirect_stdout(io.StringIO()):
                code = identify_main(args)
            in_process.append(time.perf_counter() - started)
            assert code == 0
            started = time.perf_counter()
            subprocess.run([sys.executable, '-m', 'ujoint_ros.identify_cli', *args], check=True,
                           capture_output=True, cwd=Path(__file__).resolve().parents[1])
            fresh.append(time.perf_counter() - started)
    print(f'ujoint_identify on {DURATION_S:g} s at {RATE_HZ:g} Hz ({int(DURATION_S * RATE_HZ)} '
          f'messages), median of {repeats}:')
    print()
    print('| how | time (s) |')
    print('| --- | ---: |')
    print(f'| in process (read, decode, fit) | {statistics.median(in_process):.2f} |')
    print(f'| fresh process (python -m ujoint_ros.identify_cli) | '
          f'{statistics.median(fresh):.2f} |')
    print()


def main(argv=None):
    """Print the accuracy and speed tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--trials', type=int, default=TRIALS)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--seed', type=int, default=20)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    accuracy_table(rng, args.trials)
    speed_table(rng, args.repeats)


if __name__ == '__main__':
    main()
