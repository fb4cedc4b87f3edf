# SPDX-License-Identifier: Apache-2.0
"""
The node's per-message Python work, in-process, without DDS delivery: what each part costs.

Builds a real :class:`ujoint_ros.node.UJointNode` (its publishers exist, nothing subscribes) and
calls its subscription callback directly with pre-serialized inputs that carry velocity and
effort, with every output taken as subscribed and then with none (lazy publishing skips them
all), then times the callback's parts one by one: decode, pipeline (estimator and model), the
five encodes, the five publishes. The baseline is the relay's callback (one publish of the
received bytes). Medians of ``--repeats`` runs of ``--count`` calls each, in us per message.

With ``--profile`` (needs ``pip install pyinstrument==5.1.3``, not a requirement of the
package) it also prints pyinstrument's call tree of the callback to stderr.

Run as ``python -m benchmarks.hotpath --domain 76``; prints one JSON object.
"""

import argparse
import json
import math
import os
import statistics
import sys
import time

import numpy as np
import rclpy

from ujoint_ros import cdr
from ujoint_ros.node import UJointNode

_NS = 1_000_000_000


def per_call_us(function, arguments):
    """Return the mean wall time (us) of ``function(argument)`` over ``arguments``."""
    start = time.perf_counter()
    for argument in arguments:
        function(argument)
    return (time.perf_counter() - start) / len(arguments) * 1e6


def inputs(count, start_s):
    """Return ``count`` CDR JointState inputs, 1 ms apart, with velocity and effort."""
    index = np.arange(count)
    stamps = start_s * _NS + index * 1_000_000
    return cdr.JointStateEncoder('', 'input_shaft').encode_many(
        stamps // _NS, stamps % _NS, np.mod(0.01 * index, 2 * np.pi) - np.pi,
        np.full(count, 10.0), np.full(count, 1.5))


def measure(node, count, start_s):
    """Time the callback and its parts once each; return {name: us per message}."""
    messages = inputs(count, start_s)
    # The callback with all five outputs subscribed (their publishes still go nowhere), then as
    # the node runs when nothing subscribes: lazy publishing skips every encode and publish.
    node._next_subscription_poll = math.inf
    outputs = len(node._hot_handles)   # the lazy outputs; cross_joint_states is the sixth
    node._set_subscribed((True,) * outputs)
    figures = {'callback': per_call_us(node._on_input, messages)}
    # As in the DDS benchmark, where the driver subscribes to output_joint_states alone.
    node._set_subscribed((True,) + (False,) * (outputs - 1))
    figures['callback, output_joint_states subscribed'] = per_call_us(
        node._on_input, inputs(count, start_s + 25))
    node._next_subscription_poll = -math.inf
    figures['callback, no output subscribed'] = per_call_us(
        node._on_input, inputs(count, start_s + 50))

    # The parts as the node calls them: read_joint_state, then process_read.
    read = [cdr.read_joint_state(m) for m in messages]
    decoded = [cdr.decode_joint_state(m) for m in messages]
    figures['decode'] = per_call_us(cdr.read_joint_state, messages)
    node.pipeline.set_estimator_settings(node.pipeline.estimator.settings)
    clock = node._receive_time_ns
    process = node.pipeline.process_read
    outputs = []

    def pipeline(r):
        outputs.append(process(*r, clock))
    figures['pipeline'] = per_call_us(pipeline, read)
    outputs = [o for o in outputs if o is not None]
    estimator = node.pipeline.estimator
    samples = [(k * 1e-3, m.position[0], m.velocity[0]) for k, m in enumerate(decoded)]
    node.pipeline.set_estimator_settings(estimator.settings)
    update = node.pipeline.estimator.update
    figures['pipeline: estimator'] = per_call_us(lambda s: update(*s), samples)
    solve = node.pipeline.joint.solve
    figures['pipeline: model solve'] = per_call_us(
        lambda o: solve(o.phi1, o.omega1, o.epsilon1, o.torque1, check=False), outputs)

    state, orientation = node._encode_state, node._encode_orientation
    cross, base = node._encode_cross_wrench, node._encode_base_wrench
    zero = (0.0, 0.0, 0.0)
    encoded = []

    def encode(out):
        s = out.solution
        encoded.append((
            state(out.sec, out.nanosec, s.output_angle, s.output_speed, s.output_torque),
            orientation(out.sec, out.nanosec, *s.cross_quaternion),
            cross(out.sec, out.nanosec, *zero, *s.cross_moment),
            base(out.sec, out.nanosec, *zero, *s.input_shaft_moment),
            base(out.sec, out.nanosec, *zero, *s.output_shaft_moment)))
    figures['5 encodes'] = per_call_us(encode, outputs)
    publishes = (node._publish_state, node._publish_orientation, node._publish_cross_wrench,
                 node._publish_input_wrench, node._publish_output_wrench)

    def publish(messages):
        for send, message in zip(publishes, messages):
            send(message)
    figures['5 publishes'] = per_call_us(publish, encoded)
    relay_publish = node._publish_state
    figures['relay callback (baseline)'] = per_call_us(relay_publish, messages)
    return figures


def main(argv=None):
    """Measure, print JSON on stdout; optionally profile."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--domain', type=int, required=True, help='ROS_DOMAIN_ID (70-79)')
    parser.add_argument('--count', type=int, default=5000, help='calls per run')
    parser.add_argument('--repeats', type=int, default=5, help='runs; the median is kept')
    parser.add_argument('--profile', action='store_true', help='pyinstrument call tree')
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(args.domain)
    rclpy.init(args=['--ros-args', '--log-level', 'warn'])
    try:
        node = UJointNode()
        runs = [measure(node, args.count, 1_700_000_000 + 100 * k) for k in range(args.repeats)]
        result = {name: statistics.median(run[name] for run in runs) for name in runs[0]}
        result['runs'] = runs
        if args.profile:
            from pyinstrument import Profiler
            messages = inputs(args.count * 4, 1_800_000_000)
            profiler = Profiler(interval=0.0001)
            profiler.start()
            for message in messages:
                node._on_input(message)
            profiler.stop()
            print(profiler.output_text(unicode=False, color=False), file=sys.stderr)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
