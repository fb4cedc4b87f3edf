# SPDX-License-Identifier: Apache-2.0
"""
The node's CPU at 1 kHz over DDS, paired: a moving bend over a fixed one, or today over a tree.

Both use ``benchmarks/paired.py`` (two node processes on one input stream, both orders, the
geometric mean of the median window ratios b / a):

- ``moving``: both nodes get the same two-joint JointStates (``shaft`` and a moving ``bend``,
  ``moving_bend.two_joint_inputs``); a has ``input_joint:=shaft`` alone (fixed bend, the
  ``bend`` joint ignored), b has ``shaft_angle_joint:=bend`` too. Issue 19's target: b / a at
  most 1.15.
- ``tree BEFORE``: a is the node of the source tree ``BEFORE`` (``git archive COMMIT | tar -x
  -C /tmp/before``, its ``ujoint_ros`` first on ``sys.path``), b today's, both at a fixed bend
  on paired.py's usual one-joint inputs. Issue 19's target: b / a at most 1.05.

Run inside ``/tmp/isolated``: ``python -m benchmarks.paired_bend --domain 41 moving`` or
``python -m benchmarks.paired_bend --domain 42 tree /tmp/before``; prints one JSON object.
"""

import argparse
import json
from pathlib import Path
import sys

from benchmarks import moving_bend, paired

#: A pseudo-parameter that names the source tree a subject's node runs from.
TREE = 'source_tree:='


def tree_aware(subject_command):
    """Wrap paired's ``subject_command``: ``source_tree:=PATH`` runs that tree's node."""
    def command(kind, namespace, parameters):
        trees = [p[len(TREE):] for p in parameters if p.startswith(TREE)]
        line = subject_command(kind, namespace, [p for p in parameters if not p.startswith(TREE)])
        if not trees:
            return line
        module = line.index('-m')   # [python, -m, ujoint_ros.node, --ros-args, ...]
        bootstrap = ('import runpy, sys; sys.path.insert(0, sys.argv.pop(1)); '
                     "runpy.run_module('ujoint_ros.node', run_name='__main__')")
        return line[:module] + ['-c', bootstrap, trees[0]] + line[module + 2:]
    return command


def main(argv=None):
    """Run the chosen pair; print paired.run's JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--domain', type=int, required=True, help='ROS_DOMAIN_ID (40-49)')
    parser.add_argument('--duration', type=float, default=24.0, help='s of 1 kHz input')
    parser.add_argument('--window', type=float, default=3.0, help='s per CPU window')
    parser.add_argument('mode', choices=('moving', 'tree'))
    parser.add_argument('before', nargs='?', help='the baseline source tree (mode tree)')
    args = parser.parse_args(argv)
    if args.mode == 'moving':
        paired.inputs = moving_bend.two_joint_inputs
        a_param = ['input_joint:=shaft']
        b_param = a_param + ['shaft_angle_joint:=bend']
    else:
        if not args.before or not (Path(args.before) / 'ujoint_ros' / 'node.py').is_file():
            parser.error('mode tree needs a source tree with ujoint_ros/node.py')
        paired.subject_command = tree_aware(paired.subject_command)
        a_param = [TREE + str(Path(args.before).resolve())]
        b_param = []
    result = paired.run(argparse.Namespace(
        domain=args.domain, a='node', b='node', a_param=a_param, b_param=b_param,
        duration=args.duration, window=args.window))
    result['mode'] = args.mode
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
