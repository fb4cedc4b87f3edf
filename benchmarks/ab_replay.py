# SPDX-License-Identifier: Apache-2.0
"""
The replay of two source trees on one bag, alternating: what a change costs the replay.

``python benchmarks/ab_replay.py BEFORE_TREE AFTER_TREE --pairs 5`` writes a bag of 100k 1 kHz
inputs with velocity and effort (``run.write_bag``, once, into a temporary folder), then runs
``python -m ujoint_ros.replay`` from each tree (its own ``PYTHONPATH``) in alternating order
(A then B, then B then A, ...) and prints the median process wall times and the median of the
per-pair throughput ratios after / before. ``git archive COMMIT | tar -x -C /tmp/before``
makes a tree of an earlier commit. ``--after-arg=--compression --after-arg=none`` passes
arguments to the after tree's replay alone (for an option the before tree lacks: outputs
compressed by default since issue 23, uncompressed before).
"""

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
MESSAGES = 100_000


def main(argv=None):
    """Replay the bag with both trees alternately; print one line."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('before')
    parser.add_argument('after')
    parser.add_argument('--pairs', type=int, default=5)
    parser.add_argument('--after-arg', action='append', default=[], metavar='ARG',
                        help="an argument of the after tree's replay alone (repeatable)")
    args = parser.parse_args(argv)
    trees = [str(Path(tree).resolve()) for tree in (args.before, args.after)]
    with tempfile.TemporaryDirectory(prefix='ujoint_ab_replay_') as folder:
        bag = Path(folder) / 'input.mcap'
        subprocess.run([sys.executable, '-c', 'import sys; sys.path.insert(0, sys.argv[1]); '
                        'import run; run.write_bag(sys.argv[2], int(sys.argv[3]))',
                        str(HERE), str(bag), str(MESSAGES)], cwd=HERE.parent, check=True)
        times = ([], [])
        for k in range(args.pairs):
            for side in ((0, 1) if k % 2 == 0 else (1, 0)):
                output = Path(folder) / f'output_{side}.mcap'
                start = time.perf_counter()
                subprocess.run([sys.executable, '-m', 'ujoint_ros.replay', str(bag), '-o',
                                str(output), '--force'] + (args.after_arg if side else []),
                               cwd=trees[side],
                               env=dict(os.environ, PYTHONPATH=trees[side]), check=True,
                               capture_output=True)
                times[side].append(time.perf_counter() - start)
    ratios = [a / b for a, b in zip(*times)]   # throughput after / before
    print(f'replay of {MESSAGES} messages, wall s: before {statistics.median(times[0]):.3f}, '
          f'after {statistics.median(times[1]):.3f}; throughput after / before (median of '
          f'pairs) {statistics.median(ratios):.3f}, pairs {min(ratios):.3f}-{max(ratios):.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
