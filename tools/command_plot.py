# SPDX-License-Identifier: Apache-2.0
"""
Plot the output shaft's speed with the motor turning uniformly, and with the converted command.

The model alone (no simulation): a uniform output speed is asked of
``ujoint_ros.command.input_trajectory``; the converted input trajectory, as
joint_trajectory_controller interpolates it, goes forward through the joint
(``CardanJoint.solve``), beside the motor turning at the same mean speed.

``python tools/command_plot.py -o doc/command_speed.png`` (``--help`` for the joint).
"""

import argparse
import math
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ujoint_ros.command import evaluate, input_trajectory, trajectory  # noqa: E402
from ujoint_ros.model import CardanJoint  # noqa: E402


def speeds(joint, speed, duration, tolerance, samples=4001):
    """Return (t, omega2 of a uniform motor, omega2 of the converted command, points)."""
    times = np.linspace(0.0, duration, int(duration * 4) + 1)
    output = trajectory(times, speed * times, np.full_like(times, speed), np.zeros_like(times))
    plan, offset, _ = input_trajectory(joint, output, tolerance)
    t = np.linspace(0.0, duration, samples)
    uniform = joint.solve(speed * t, np.full_like(t, speed)).output_speed
    phi1, omega1, epsilon1 = evaluate(plan, t)
    converted = joint.solve(phi1 - offset, omega1, epsilon1).output_speed
    return t, uniform, converted, plan.times.size


def main(argv=None):
    """Draw the figure."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('-o', '--output', type=Path, required=True, help='the PNG to write')
    parser.add_argument('--shaft-angle', type=float, default=30.0, help='a in deg (30)')
    parser.add_argument('--yoke-phase', type=float, default=0.0, help='beta in deg (0)')
    parser.add_argument('--speed', type=float, default=2.0 * math.pi,
                        help='output speed in rad/s (one turn a second)')
    parser.add_argument('--duration', type=float, default=2.0, help='seconds (2)')
    parser.add_argument('--tolerance', type=float, default=1e-4,
                        help='trajectory_tolerance in rad (1e-4)')
    args = parser.parse_args(argv)
    joint = CardanJoint(math.radians(args.shaft_angle), math.radians(args.yoke_phase))
    t, uniform, converted, points = speeds(joint, args.speed, args.duration, args.tolerance)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figure, axis = plt.subplots(figsize=(9, 4))
    for values, label in ((uniform, 'motor turning uniformly'),
                          (converted, f'converted trajectory ({points} points, quintic)')):
        swing = (values.max() - values.min()) / values.mean()
        axis.plot(t, values / args.speed, label=f'{label}: {100 * swing:.3g} % p-p')
    axis.set_xlabel('t (s)')
    axis.set_ylabel('omega2 / omega2 wanted')
    axis.set_title(f'output speed through a Cardan joint at a = {args.shaft_angle:g} deg')
    axis.grid(True, alpha=0.3)
    axis.legend(loc='upper right')
    figure.tight_layout()
    figure.savefig(args.output, dpi=80)
    swings = [100 * (v.max() - v.min()) / v.mean() for v in (uniform, converted)]
    print(f'wrote {args.output}: uniform motor {swings[0]:.4g} % p-p, converted '
          f'{swings[1]:.4g} % p-p')
    return 0


if __name__ == '__main__':
    sys.exit(main())
