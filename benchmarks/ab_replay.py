# SPDX-License-Identifier: Apache-2.0
"""
The replay of two source trees on one bag, alternating: what a change costs the replay.

``python -m benchmarks.ab_replay BEFORE_TREE AFTER_TREE --pairs 5`` writes a bag of 100k 1 kHz
inputs with velocity and effort (``run.write_bag``, once, into a temporary folder), then runs
``python -m ujoint_ros.replay`` from each tree (its own ``PYTHONPATH``) in alternating order
(A then B, then B then A, ...) and prints the median process wall times and the median of the
per-pair throughput ratios after / before. ``git archive COMMIT | tar -x -C /tmp/before``
makes a tree of an earlier commit. ``--after-arg=--compression --after-arg=none`` passes
arguments to the after tree's replay alone (for an option the before tree lacks: outputs
compressed by default since issue 23, uncompressed before); ``--arg=--copy-input`` passes one to
both (``--copy-input`` takes the per-message path instead of the block path).
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

from benchmarks.pairing import alternate, compare

REPO = Path(__file__).resolve().parent.parent
MESSAGES = 100_000


def main(argv=None):
    """Replay the bag with both trees alternately; print one line."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('before')
    parser.add_argument('after')
    parser.add_argument('--pairs', type=int, default=5)
    parser.add_argument('--after-arg', action='append', default=[], metavar='ARG',
                        help="an argument of the after tree's replay alone (repeatable)")
    parser.add_argument('--arg', action='append', default=[], metavar='ARG',
                        help="an argument of both trees' replays (repeatable)")
    args = parser.parse_args(argv)
    trees = [str(Path(tree).resolve()) for tree in (args.before, args.after)]
    with tempfile.TemporaryDirectory(prefix='ujoint_ab_replay_') as folder:
        bag = Path(folder) / 'input.mcap'
        subprocess.run([sys.executable, '-c', 'import sys; from benchmarks.run import write_bag; '
                        'write_bag(sys.argv[1], int(sys.argv[2]))',
                        str(bag), str(MESSAGES)], cwd=REPO, check=True)

        def replay_rate(side, run):
            """Replay with tree ``side`` (0 before, 1 after); return messages per wall s."""
            output = Path(folder) / f'output_{side}.mcap'
            start = time.perf_counter()
            subprocess.run([sys.executable, '-m', 'ujoint_ros.replay', str(bag), '-o',
                            str(output), '--force'] + args.arg + (args.after_arg if side else []),
                           cwd=trees[side],
                           env=dict(os.environ, PYTHONPATH=trees[side]), check=True,
                           capture_output=True)
            return MESSAGES / (time.perf_counter() - start)

        rates = alternate(replay_rate, args.pairs, (0, 1))
    pair = compare(rates[0], rates[1], best=max)
    low, high = pair['ratio_range']
    print(f'replay of {MESSAGES} messages, wall s: before {MESSAGES / pair["baseline"]:.3f}, '
          f'after {MESSAGES / pair["subject"]:.3f}; throughput after / before (median of '
          f'pairs) {pair["ratio"]:.3f}, pairs {low:.3f}-{high:.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
