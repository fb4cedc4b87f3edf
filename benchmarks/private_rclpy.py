# SPDX-License-Identifier: Apache-2.0
"""
rclpy's private publish against its public one, in one process, interleaved.

``ujoint_ros.rclpy_private`` keeps a private rclpy call only where it is measurably faster than
the public one. For the publish of serialized bytes that is measured here: one publisher of
``output_joint_states`` with a matched best-effort reader in a second context of the same
process (so that each write reaches a reader, as the node's do), and the same node output's
CDR bytes published ``--count`` times through ``Publisher.publish(bytes)`` (public) and through
``Publisher.handle.publish_raw`` (private), alternately (``benchmarks.pairing``). Prints one
JSON object: per-call microseconds of each, the median per-round ratio public / private.

The wait (the input thread's private wait set against the executor) is a whole-process
figure: ``benchmarks.paired`` runs the relay twice on one stream, one with
``UJOINT_RCLPY_PUBLIC=wait``::

    python -m benchmarks.private_rclpy --domain 120
    python -m benchmarks.paired --domain 121 --a relay --b relay --b-env UJOINT_RCLPY_PUBLIC=wait
"""

import argparse
import json
import os
import sys
import time

from benchmarks.pairing import alternate, compare
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from ujoint_ros import cdr
from ujoint_ros.listener import Listener


def per_call_us(publish, data, count):
    """Return the microseconds per call of ``publish(data)`` over ``count`` calls."""
    start = time.perf_counter()
    for _ in range(count):
        publish(data)
    return (time.perf_counter() - start) / count * 1e6


def main(argv=None):
    """Time both publish paths alternately; print JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--domain', type=int, required=True, help='ROS_DOMAIN_ID')
    parser.add_argument('--count', type=int, default=5000, help='publishes per run')
    parser.add_argument('--rounds', type=int, default=20, help='rounds of both paths')
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    data = cdr.encode_joint_state(1_700_000_000, 0, '', ['output_shaft'], [0.5], [10.0], [1.5])
    with Listener(args.domain, 'bench_publisher', args=[]) as writer, \
            Listener(args.domain, 'bench_reader', args=[]) as reader:
        # Best effort, depth 1: the reader is never spun, and a reliable writer would block.
        best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        publisher = writer.publisher(JointState, 'output_joint_states', best_effort)
        subscription = reader.subscribe(JointState, 'output_joint_states', lambda _: None,
                                        best_effort, raw=True)
        if not writer.wait_for_match([(publisher, 1)], timeout=20.0):
            raise SystemExit('private_rclpy: the reader did not match within 20 s')
        if not reader.wait_for_match(subscriptions=[(subscription, 1)], timeout=20.0):
            raise SystemExit('private_rclpy: the writer did not match within 20 s')
        paths = {'public': publisher.publish, 'private': publisher.handle.publish_raw}
        with publisher.handle:   # as the input thread holds the handles it publishes through
            times = alternate(lambda key, run: per_call_us(paths[key], data, args.count),
                              args.rounds, ('private', 'public'))
    pair = compare(times['private'], times['public'])
    print(json.dumps({
        'count': args.count, 'rounds': args.rounds, 'private_us': pair['baseline'],
        'public_us': pair['subject'], 'public_over_private': pair['ratio'],
        'public_over_private_range': pair['ratio_range'],
        'public_over_private_fastest': pair['best_ratio'], 'runs_us': times}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
