# SPDX-License-Identifier: Apache-2.0
"""
A bare rclpy relay: the baseline that the live node's CPU, latency and top rate are set beside.

It subscribes to ``input_joint_states`` (raw CDR bytes) and publishes the same bytes on
``output_joint_states``: one message out per message in, nothing computed. Everything else is
the node's: the same QoS (reliable, keep last, depth 100), the same
``rclpy.experimental.EventsExecutor`` spun with ``spin_once`` in a ``rclpy.ok()`` loop. What the
node costs beyond this relay is what its own work (decode, pipeline, model, five encodes and
publishes) costs.

Run as ``python benchmarks/relay.py [--depth N] [--best-effort]``; prints ``ready:`` once its
topics exist and stops on SIGINT.
"""

import argparse
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState


class Relay(Node):
    """Publish every ``input_joint_states`` message, unchanged, on ``output_joint_states``."""

    def __init__(self, qos):
        super().__init__('ujoint_bench_relay')
        self.relayed = 0
        self._publisher = self.create_publisher(JointState, 'output_joint_states', qos)
        self._publish = self._publisher.publish
        self.create_subscription(JointState, 'input_joint_states', self._on_input, qos, raw=True)

    def _on_input(self, data):
        self.relayed += 1
        self._publish(data)


def main(argv=None):
    """Run the relay until SIGINT."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--depth', type=int, default=100, help='QoS history depth (messages)')
    parser.add_argument('--best-effort', action='store_true', help='best-effort QoS')
    parser.add_argument('--executor', choices=('single_threaded', 'events'),
                        default='single_threaded', help='the executor, as the node parameter')
    args, ros_args = parser.parse_known_args(argv)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=args.depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if args.best_effort
        else ReliabilityPolicy.RELIABLE)
    rclpy.init(args=ros_args)
    node = None
    try:
        if args.executor == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        node = Relay(qos)
        executor.add_node(node)
        print('ready: relay on input_joint_states -> output_joint_states', flush=True)
        # As ujoint_ros.node.spin: EventsExecutor.spin() never dispatches in the PyPI wheel.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            print(f'relayed {node.relayed} messages', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
