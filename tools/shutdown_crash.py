#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
r"""
Stop ``ujoint_node`` with SIGINT many times, at varying moments; count the exits that are not 0.

Each try starts the node (``python -m ujoint_ros.node`` from this tree, the tests' config), waits
for its ``ready:`` line, then, by ``--moment``:

- ``ready``: SIGINT 0-50 ms after ``ready:`` (start-up: tuning, the input thread starting);
- ``stream``: feed JointStates at ``--rate`` Hz (0: a flood, as fast as this process can) with
  two outputs subscribed, SIGINT after 0.2-2 s while they flow;
- ``param``: as ``stream``, and ``set_parameters`` requests back to back, SIGINT while one is
  in flight;
- ``mixed``: one of the three at random.

The node runs with ``PYTHONFAULTHANDLER=1`` (a SIGSEGV or SIGABRT prints every Python thread's
stack) and may dump core in its own directory (``RLIMIT_CORE`` unlimited; ``core_pattern`` must
be a relative ``core``). A bad exit keeps the node's log and core in ``--keep``. Run it inside
``/tmp/isolated``, and under ``tools/busy.py`` for a loaded machine::

    /tmp/isolated .venv/bin/python tools/busy.py --seconds 900 -- \\
        .venv/bin/python tools/shutdown_crash.py --tries 100 --moment mixed

Prints one line per try and a summary of exit codes; exits 1 if any exit was not 0.
"""

import argparse
import collections
import os
from pathlib import Path
import random
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from ujoint_ros.child_process import child_environment  # noqa: E402
from ujoint_ros.parameters import NODE_NAME  # noqa: E402

DOMAIN_ID = 172
MOMENTS = ('ready', 'stream', 'param')
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE)


class Feeder:
    """The probe: publishes inputs on a thread, subscribes two outputs, sets parameters."""

    def __init__(self):
        self.node = rclpy.create_node('shutdown_crash_probe')
        self.publisher = self.node.create_publisher(JointState, 'input_joint_states', QOS)
        self.received = 0
        for topic in ('output_joint_states', 'cross_joint_states'):
            self.node.create_subscription(JointState, topic, self._count, QOS)
        self.parameters = AsyncParameterClient(self.node, NODE_NAME)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._feeding = threading.Event()
        self._rate = 1000.0
        self._stop = threading.Event()
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._publisher_thread = threading.Thread(target=self._publish, daemon=True)
        self._spinner.start()
        self._publisher_thread.start()

    def _count(self, message):
        self.received += 1

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _publish(self):
        message = JointState(name=['input_shaft'], position=[0.0], velocity=[10.0])
        t = 0
        next_at = time.monotonic()
        while not self._stop.is_set():
            if not self._feeding.wait(0.05):
                continue
            t += 1_000_000
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(t, 1_000_000_000)
            message.position[0] = 1e-2 * (t / 1e6)
            self.publisher.publish(message)
            if self._rate > 0:
                next_at += 1.0 / self._rate
                delay = next_at - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_at = time.monotonic()

    def feed(self, rate):
        """Start publishing at ``rate`` Hz (0: as fast as possible)."""
        self._rate = rate
        self._feeding.set()

    def pause(self):
        self._feeding.clear()

    def set_parameter_in_flight(self, value):
        """Send a set_parameters request; return its future (not waited for)."""
        return self.parameters.set_parameters([Parameter('shaft_angle', value=value)])

    def close(self):
        self._stop.set()
        self._spinner.join()
        self._publisher_thread.join()
        self.node.destroy_node()


def _unlimited_core():
    resource.setrlimit(resource.RLIMIT_CORE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))


def start_node(command, env, workdir):
    log = open(workdir / 'node.log', 'w+b')
    process = subprocess.Popen(command, env=env, cwd=workdir, stdout=log,
                               stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                               preexec_fn=_unlimited_core)
    return process, log


def read(path):
    return path.read_bytes().decode(errors='replace')


def one_try(index, moment, arguments, feeder, env, keep):
    workdir = Path(tempfile.mkdtemp(prefix=f'try{index}-', dir=arguments.workdir))
    process, log = start_node(arguments.command, env, workdir)
    deadline = time.monotonic() + 60.0
    while 'ready:' not in read(workdir / 'node.log'):
        if process.poll() is not None or time.monotonic() > deadline:
            break
        time.sleep(0.01)
    futures = []
    received = feeder.received
    if moment == 'ready':
        time.sleep(random.uniform(0.0, 0.05))
    else:
        feeder.feed(arguments.rate)
        end = time.monotonic() + random.uniform(0.2, 2.0)
        value = 0.5
        while time.monotonic() < end:
            if moment == 'param' and (not futures or futures[-1].done()):
                value = 0.5 if value != 0.5 else 0.52
                futures.append(feeder.set_parameter_in_flight(value))
            time.sleep(0.002)
    if process.poll() is None:
        process.send_signal(2)
    try:
        code = process.wait(30.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        code = 'hung'
    feeder.pause()
    log.close()
    output = read(workdir / 'node.log')
    bad = code != 0 or 'Traceback' in output or 'Fatal Python error' in output
    cores = list(workdir.glob('core*'))
    if bad:
        target = keep / f'try{index}-{moment}-exit{code}'
        shutil.move(str(workdir), str(target))
        where = f' -> {target}' + (' (core)' if cores else '')
    else:
        shutil.rmtree(workdir, ignore_errors=True)
        where = ''
    print(f'try {index:4d} {moment:6s} exit {code} ({feeder.received - received} outputs heard, '
          f'{len(futures)} parameter requests){where}', flush=True)
    return code if code != 0 or not bad else 'traceback'


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tries', type=int, default=50)
    parser.add_argument('--moment', choices=MOMENTS + ('mixed',), default='mixed')
    parser.add_argument('--rate', type=float, default=1000.0,
                        help='inputs per second while streaming; 0 = a flood')
    parser.add_argument('--keep', type=Path, default=Path('/tmp/shutdown_crash'),
                        help='where the logs and cores of bad exits go')
    parser.add_argument('--seed', type=int, default=None)
    parser.add_argument('--python', default=sys.executable)
    parser.add_argument('--source', type=Path, default=REPO,
                        help='the tree whose ujoint_ros the node runs (default: this one), '
                        'e.g. an export of main for the "before" counts')
    arguments = parser.parse_args(argv)
    random.seed(arguments.seed)
    arguments.keep.mkdir(parents=True, exist_ok=True)
    arguments.workdir = Path(tempfile.mkdtemp(prefix='shutdown_crash-'))
    arguments.command = [arguments.python, '-m', 'ujoint_ros.node', '--ros-args',
                         '--params-file', str(arguments.source / 'config' / 'ujoint.yaml')]
    env = child_environment(DOMAIN_ID, source_tree=arguments.source.resolve())
    env['PYTHONFAULTHANDLER'] = '1'
    os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    feeder = Feeder()
    codes = collections.Counter()
    try:
        for index in range(arguments.tries):
            moment = random.choice(MOMENTS) if arguments.moment == 'mixed' else arguments.moment
            codes[(moment, one_try(index, moment, arguments, feeder, env, arguments.keep))] += 1
    finally:
        feeder.close()
        rclpy.try_shutdown()
        shutil.rmtree(arguments.workdir, ignore_errors=True)
    bad = sum(n for (moment, code), n in codes.items() if code != 0)
    print(f'summary: {bad} bad exits out of {sum(codes.values())}; by (moment, exit): '
          f'{dict(sorted(codes.items(), key=str))}')
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
