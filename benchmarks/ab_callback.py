# SPDX-License-Identifier: Apache-2.0
"""
The node's callback from two source trees, in one process, interleaved: what a change saves.

Timed one after the other, two versions of the callback see different moments of a shared
machine, which moves a figure by more than a change does. Here both run in one process, in
alternating runs of ``--count`` calls each (A then B, then B then A, ...), so each pair of runs
sees the same moments; the result is the median of the per-pair ratios B / A.

Each tree's ``ujoint_ros`` package is copied into a temporary folder under another name
(``ujoint_a``, ``ujoint_b``, its imports renamed), so both import side by side; each builds its
own :class:`UJointNode`, called as ``benchmarks/hotpath.py`` calls it (pre-serialized inputs
with velocity and effort, no DDS delivery). ``--subscribed`` picks the outputs taken as
subscribed: ``state`` (``output_joint_states`` alone, as the DDS benchmark runs the node),
``none`` or ``all``.

Run as ``python -m benchmarks.ab_callback BEFORE_TREE AFTER_TREE --domain 76``, for example
``git worktree add /tmp/before HEAD~1`` and ``.`` as the after tree; prints one JSON object.
"""

import argparse
import importlib
import json
import math
import os
from pathlib import Path
import re
import shutil
import sys
import tempfile

from benchmarks.hotpath import inputs, per_call_us
from benchmarks.pairing import alternate, compare

# As many flags as the node has lazy outputs (the first is output_joint_states); the number
# differs between trees.
SUBSCRIBED = {'state': lambda n: (True,) + (False,) * (n - 1), 'none': lambda n: (False,) * n,
              'all': lambda n: (True,) * n}


def stage(tree, name, folder):
    """Copy ``tree``'s ujoint_ros package to ``folder/name``, its imports renamed to ``name``."""
    source = Path(tree) / 'ujoint_ros'
    if not (source / 'node.py').is_file():
        raise SystemExit(f'ab_callback: {tree} has no ujoint_ros/node.py')
    target = Path(folder) / name
    shutil.copytree(source, target, ignore=shutil.ignore_patterns('__pycache__'))
    for path in target.glob('*.py'):
        path.write_text(re.sub(r'\bujoint_ros\b', name, path.read_text()))


def main(argv=None):
    """Stage both trees, time their callbacks alternately, print JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('a', help='the source tree before (the baseline)')
    parser.add_argument('b', help='the source tree after')
    parser.add_argument('--domain', type=int, required=True, help='ROS_DOMAIN_ID (70-79)')
    parser.add_argument('--subscribed', choices=sorted(SUBSCRIBED), default='state',
                        help='outputs taken as subscribed')
    parser.add_argument('--count', type=int, default=3000, help='calls per run')
    parser.add_argument('--pairs', type=int, default=15, help='pairs of runs')
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(args.domain)
    with tempfile.TemporaryDirectory(prefix='ujoint_ab_') as folder:
        for key, tree in (('a', args.a), ('b', args.b)):
            stage(tree, f'ujoint_{key}', folder)
        sys.path.insert(0, folder)
        import rclpy
        rclpy.init(args=['--ros-args', '--log-level', 'warn'])
        try:
            nodes = {}
            for key in ('a', 'b'):
                node = importlib.import_module(f'ujoint_{key}.node').UJointNode(
                    namespace=f'/{key}')
                node._next_subscription_poll = math.inf   # no looking at the matches
                node._set_subscribed(SUBSCRIBED[args.subscribed](len(node._hot_handles)))
                nodes[key] = node
            # Fresh stamps for every run: the estimator sees no repeats.
            times = alternate(lambda key, run: per_call_us(
                nodes[key]._on_input, inputs(args.count, 1_700_000_000 + 100 * (run + 1))),
                args.pairs)
            for node in nodes.values():
                node.destroy_node()
        finally:
            rclpy.try_shutdown()
    pair = compare(times['a'], times['b'])
    print(json.dumps({
        'subscribed': args.subscribed, 'a_us': pair['baseline'], 'b_us': pair['subject'],
        'b_over_a': pair['ratio'], 'b_over_a_range': pair['ratio_range'], 'runs_us': times}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
