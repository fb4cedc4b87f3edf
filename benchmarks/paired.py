# SPDX-License-Identifier: Apache-2.0
"""
Two subjects side by side on one input stream: their CPU over the same seconds.

Run one after the other, a subject and its baseline see different moments of a shared machine,
and on a busy one every CPU figure moves by a factor of two or three. Run together, on the same
1 kHz stream, both see the same moments: the ratio of their CPU in each window is what the
difference between them costs, whatever the machine does meanwhile.

Each subject runs in its own process in a namespace of its own (``/first``, ``/second``), its
``input_joint_states`` remapped to the one ``/input_joint_states`` this driver publishes (CDR
inputs with velocity and effort, reliable, depth 1000), and this driver subscribes to each
``/<ns>/output_joint_states`` (so lazy publishing serves that output). CPU: psutil
``cpu_times()`` of each process per window; the first window is left out (start-up).

Two alike subjects do not cost alike: of two nodes, the one started (and matched, and served)
first, or in other setups the second, took more, a bias as large as the differences measured
(figures in benchmarks/NOTES.md). So the pair runs twice, ``a`` first and then ``b`` first, and
``b_over_a`` is the geometric mean of the two passes' ratios (each the median over its
windows), in which the order's factor cancels.

Run as ``python -m benchmarks.paired --domain 78 --a node --b node --b-param pin_to_cpu:=1``
(``node`` is ``python -m ujoint_ros.node``, ``relay`` is ``benchmarks/relay.py``,
``relay_events`` the same relay on rclpy's ``EventsExecutor``); prints one JSON object.
"""

import argparse
import json
import os
import statistics
import sys
import time

from benchmarks.hotpath import inputs
from benchmarks.pairing import both_orders, geometric_mean
# The subjects' command lines and the QoS depth of the DDS benchmark, so both run the same ones.
from benchmarks.run import node_command, QOS_DEPTH, relay_command, REPO
import psutil
from ujoint_ros.child_process import child_environment, ChildProcess

#: The relays by subject name; ``node`` is run.node_command's.
RELAY_COMMANDS = {'relay': relay_command(), 'relay_events': relay_command('events')}
SUBJECTS = ('node', *RELAY_COMMANDS)


def subject_command(kind, namespace, parameters):
    """Return the command line of subject ``kind`` in ``namespace`` with ``parameters``."""
    remaps = ['-r', f'__ns:=/{namespace}', '-r', 'input_joint_states:=/input_joint_states']
    if kind == 'node':
        return node_command(parameters) + remaps
    command = RELAY_COMMANDS[kind] + ['--ros-args'] + remaps
    for parameter in parameters:
        command += ['-p', parameter]
    return command


def run(args):
    """Measure the pair in both orders; return both passes and their geometric mean."""
    passes = both_orders(lambda order: run_pass(args, order))
    return {
        'a': {'kind': args.a, 'parameters': args.a_param,
              'cpu_percent': statistics.median(p['a']['cpu_percent'] for p in passes)},
        'b': {'kind': args.b, 'parameters': args.b_param,
              'cpu_percent': statistics.median(p['b']['cpu_percent'] for p in passes)},
        'b_over_a': geometric_mean(p['b_over_a'] for p in passes),
        'passes': passes,
    }


def run_pass(args, order):
    """Start the subjects in ``order`` (keys 'a', 'b'), drive them, stop them; return results."""
    env = child_environment(args.domain, source_tree=REPO)   # relay.py imports ujoint_ros
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    roles = {'a': (args.a, args.a_param), 'b': (args.b, args.b_param)}
    extra_env = {'a': getattr(args, 'a_env', []), 'b': getattr(args, 'b_env', [])}
    namespaces = dict(zip(order, ('first', 'second')))
    subjects = {}
    try:
        for key in order:
            kind, parameters = roles[key]
            subject_env = dict(env, **dict(item.split('=', 1) for item in extra_env[key]))
            subjects[key] = ChildProcess(subject_command(kind, namespaces[key], parameters),
                                         subject_env, cwd=REPO, name=f'subject {key} ({kind})')
        for subject in subjects.values():
            subject.wait_for_output('ready:', 30.0)
        rclpy.init(args=[])   # not sys.argv: its NAME:=VALUE would be taken as remaps
        node = rclpy.create_node('ujoint_bench_paired')
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        received = dict.fromkeys(subjects, 0)

        def counter(key):
            def count(_):
                received[key] += 1
            return count
        for key in subjects:
            node.create_subscription(JointState, f'/{namespaces[key]}/output_joint_states',
                                     counter(key), qos, raw=True)
        publisher = node.create_publisher(JointState, '/input_joint_states', qos)
        deadline = time.monotonic() + 30.0
        while (publisher.get_subscription_count() < 2 or any(
                node.count_publishers(f'/{namespaces[key]}/output_joint_states') < 1
                for key in subjects)):
            if time.monotonic() > deadline:
                raise RuntimeError('the subjects did not match within 30 s')
            rclpy.spin_once(node, timeout_sec=0.05)
        for _ in range(20):   # discovery settles both ways
            rclpy.spin_once(node, timeout_sec=0.05)

        processes = {key: psutil.Process(s.process.pid) for key, s in subjects.items()}
        count = int(args.duration * 1000)
        window = int(args.window * 1000)
        marks = []
        start = time.monotonic()
        for k, message in enumerate(inputs(count, 1_700_000_000)):
            if k % window == 0:
                marks.append((time.monotonic(), {key: sum(p.cpu_times()[:2])
                                                 for key, p in processes.items()}))
            publisher.publish(message)
            while True:   # take outputs while waiting for the next send time
                rclpy.spin_once(node, timeout_sec=0)
                late = time.monotonic() - (start + (k + 1) * 1e-3)
                if late >= 0:
                    break
                time.sleep(min(-late, 2e-4))
        marks.append((time.monotonic(), {key: sum(p.cpu_times()[:2])
                                         for key, p in processes.items()}))
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
        node.destroy_node()
        rclpy.try_shutdown()
    finally:
        for subject in subjects.values():
            subject.interrupt(10.0)
            subject.close()

    cpu = {key: [] for key in subjects}
    for (t0, c0), (t1, c1) in zip(marks[1:-1], marks[2:]):   # the first window is start-up
        for key in subjects:
            cpu[key].append(100.0 * (c1[key] - c0[key]) / (t1 - t0))
    ratios = [b / a for a, b in zip(cpu['a'], cpu['b'])]
    return {
        'a': {'kind': args.a, 'parameters': args.a_param, 'cpu_percent_windows': cpu['a'],
              'cpu_percent': statistics.median(cpu['a'])},
        'b': {'kind': args.b, 'parameters': args.b_param, 'cpu_percent_windows': cpu['b'],
              'cpu_percent': statistics.median(cpu['b'])},
        'b_over_a_windows': ratios, 'b_over_a': statistics.median(ratios),
        'first': order[0], 'sent': count, 'received': received,
    }


def main(argv=None):
    """Parse the arguments, run, print JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--domain', type=int, required=True, help='ROS_DOMAIN_ID (70-79)')
    parser.add_argument('--a', choices=SUBJECTS, required=True, help='the baseline')
    parser.add_argument('--b', choices=SUBJECTS, required=True, help='the subject')
    parser.add_argument('--a-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a parameter of a (repeatable)')
    parser.add_argument('--b-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a parameter of b (repeatable)')
    parser.add_argument('--a-env', action='append', default=[], metavar='NAME=VALUE',
                        help='an environment variable of a alone (repeatable)')
    parser.add_argument('--b-env', action='append', default=[], metavar='NAME=VALUE',
                        help='an environment variable of b alone (repeatable)')
    parser.add_argument('--duration', type=float, default=24.0, help='s of 1 kHz input')
    parser.add_argument('--window', type=float, default=3.0, help='s per CPU window')
    args = parser.parse_args(argv)
    print(json.dumps(run(args)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
