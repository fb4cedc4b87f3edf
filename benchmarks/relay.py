# SPDX-License-Identifier: Apache-2.0
"""
A bare rclpy relay: the baseline that the live node's CPU, latency and top rate are set beside.

It subscribes to ``input_joint_states`` (raw CDR bytes) and publishes the same bytes on
``output_joint_states``: one message out per message in, nothing computed. Everything else is
the node's: the same QoS (reliable, keep last, depth 1000 as the node's default ``qos_depth``)
and, by default, the same input loop (:class:`ujoint_ros.input_thread.InputThread`, the input
taken on a thread of its own beside a ``SingleThreadedExecutor``) and the same publish (the
bytes through the publisher's handle). What the node costs beyond this relay is what its own
work (decode, pipeline, model, five encodes and publishes) costs. ``--loop executor`` hands the
subscription to the ``SingleThreadedExecutor`` instead and publishes with
``Publisher.publish``, as a plain rclpy node does: the cost the node's input loop avoids.
``--loop events`` hands it to rclpy's ``EventsExecutor``, rclpy's cheapest executor (its wait
and dispatch in C++, woken by the subscription's new-message callback), and publishes the bytes
through the publisher's handle: whether the node's own input loop is as cheap as the best that
rclpy offers.

Run as ``python -m benchmarks.relay [--depth N] [--best-effort] [--loop own|executor|events]``;
prints ``ready:`` once its topics exist and stops on SIGINT.
"""

import argparse
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from ujoint_ros import rclpy_private
from ujoint_ros.input_thread import InputThread, spin as spin_with_input_thread, SPIN_BACKSTOP


class Relay(Node):
    """Publish every ``input_joint_states`` message, unchanged, on ``output_joint_states``."""

    def __init__(self, qos, loop):
        super().__init__('ujoint_bench_relay')
        self.relayed = 0
        self._publisher = self.create_publisher(JointState, 'output_joint_states', qos)
        self.input = None
        if loop == 'own':
            # As the node: bytes out through the publisher's handle, held by the input thread
            # (each the private rclpy path unless UJOINT_RCLPY_PUBLIC says otherwise).
            self._publish = rclpy_private.bytes_publisher(self._publisher)
            self.input = InputThread(self, JointState, 'input_joint_states', self._on_input, qos,
                                     raw=True, keep_in_use=[self._publisher.handle])
        else:
            self._publish = (rclpy_private.bytes_publisher(self._publisher) if loop == 'events'
                             else self._publisher.publish)
            self.create_subscription(JointState, 'input_joint_states', self._on_input, qos,
                                     raw=True)

    def _on_input(self, data):
        self.relayed += 1
        self._publish(data)


def main(argv=None):
    """Run the relay until SIGINT."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--depth', type=int, default=1000, help='QoS history depth (messages)')
    parser.add_argument('--best-effort', action='store_true', help='best-effort QoS')
    parser.add_argument('--loop', choices=('own', 'executor', 'events'), default='own',
                        help="own: the node's input thread (default); executor: the "
                             'subscription on the SingleThreadedExecutor; events: on the '
                             'EventsExecutor')
    args, ros_args = parser.parse_known_args(argv)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=args.depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if args.best_effort
        else ReliabilityPolicy.RELIABLE)
    rclpy.init(args=ros_args)
    node = None
    try:
        # The EventsExecutor of this rclpy dispatches only from spin_once, not from spin.
        executor = EventsExecutor() if args.loop == 'events' else SingleThreadedExecutor()
        node = Relay(qos, args.loop)
        executor.add_node(node)
        print(f'ready: relay on input_joint_states -> output_joint_states ({args.loop} loop)',
              flush=True)
        if node.input is not None:
            spin_with_input_thread(executor, node.input)   # as the node spins
        else:
            while rclpy.ok():
                executor.spin_once(timeout_sec=SPIN_BACKSTOP)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if node.input is not None:
                node.input.stop()
            print(f'relayed {node.relayed} messages', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
