# SPDX-License-Identifier: Apache-2.0
"""
The node's callback with a moving bend beside its fixed-bend self, in one process, interleaved.

Two :class:`ujoint_ros.node.UJointNode` in one process, fed the same pre-serialized two-joint
inputs (``shaft`` and ``bend``, 1 ms apart, velocity and effort): one with ``input_joint:=shaft``
alone (a fixed bend; the ``bend`` joint is ignored), one with ``shaft_angle_joint:=bend`` too.
Alternating runs of ``--count`` calls (A then B, then B then A, ...); the result is the median of
the per-pair ratios moving / fixed, for the outputs taken as subscribed (``--subscribed``, as in
``ab_callback.py``). No DDS delivery: the callback is called directly, as ``hotpath.py`` does.

Run as ``python -m benchmarks.moving_bend --domain 8``; prints one JSON object.
"""

import argparse
import json
import math
import os
import sys

from benchmarks.hotpath import per_call_us
from benchmarks.pairing import alternate, compare

SUBSCRIBED = {'state': (True,) + (False,) * 4, 'none': (False,) * 5, 'all': (True,) * 5}


def two_joint_inputs(count, start_s):
    """Return ``count`` serialized JointStates of 'shaft' and a moving 'bend', 1 ms apart."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    messages = []
    for k in range(count):
        message = JointState(name=['shaft', 'bend'],
                             position=[math.remainder(0.01 * k, 2 * math.pi),
                                       0.4 + 0.1 * math.sin(0.004 * k)],
                             velocity=[10.0, 0.4 * math.cos(0.004 * k)], effort=[1.5, 0.0])
        message.header.stamp.sec = start_s + k // 1000
        message.header.stamp.nanosec = (k % 1000) * 1_000_000
        messages.append(serialize_message(message))
    return messages


def main(argv=None):
    """Build both nodes, time their callbacks alternately, print JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--domain', type=int, required=True, help='ROS_DOMAIN_ID')
    parser.add_argument('--subscribed', choices=sorted(SUBSCRIBED), default='all')
    parser.add_argument('--count', type=int, default=3000, help='calls per run')
    parser.add_argument('--pairs', type=int, default=15, help='pairs of runs')
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(args.domain)
    import rclpy
    from rclpy.parameter import Parameter
    from ujoint_ros.node import UJointNode
    rclpy.init(args=['--ros-args', '--log-level', 'warn'])
    try:
        overrides = {
            'fixed': [Parameter('input_joint', value='shaft')],
            'moving': [Parameter('input_joint', value='shaft'),
                       Parameter('shaft_angle_joint', value='bend')]}
        nodes = {}
        for key, parameters in overrides.items():
            node = UJointNode(namespace=f'/{key}', parameter_overrides=parameters)
            node._next_subscription_poll = math.inf
            node._set_subscribed(SUBSCRIBED[args.subscribed])
            nodes[key] = node
        times = alternate(lambda key, run: per_call_us(   # fresh stamps for every run
            nodes[key]._on_input, two_joint_inputs(args.count, 1_700_000_000 + 100 * (run + 1))),
            args.pairs, ('fixed', 'moving'))
        accepted = {key: node.pipeline.accepted for key, node in nodes.items()}
        for node in nodes.values():
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    if accepted['moving'] < args.pairs * args.count - 1:
        raise SystemExit(f'moving_bend: the moving node answered {accepted}, not every input')
    pair = compare(times['fixed'], times['moving'])
    print(json.dumps({
        'subscribed': args.subscribed, 'fixed_us': pair['baseline'], 'moving_us': pair['subject'],
        'moving_over_fixed': pair['ratio'], 'moving_over_fixed_range': pair['ratio_range'],
        'accepted': accepted}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
