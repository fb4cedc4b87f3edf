# SPDX-License-Identifier: Apache-2.0
"""
Soak the live node: a 1 kHz input for minutes, its memory and CPU sampled as it runs.

Run from the repository (10 minutes by default; the node runs from this source tree)::

    .venv/bin/python tools/soak.py --duration 600

The node runs as its own process (``python -m ujoint_ros.node`` with ``config/ujoint.yaml``,
or ``--node-executable``, e.g. a colcon install's ``lib/ujoint_ros/ujoint_node``) on
``--domain`` with discovery on localhost only. This process publishes a one-joint JointState
(position, velocity, effort) at ``--rate`` Hz as pre-serialized bytes (rclpy's serializer once,
then the stamp and values patched in place), reliable QoS of depth ``--depth``, and counts the
answers on ``output_joint_states``. Every ``--interval`` s it samples the node's resident
memory (RSS) and CPU use (percent of one core, psutil). The first ``--warmup`` s are not judged:
imports, DDS discovery and the allocator's first arenas settle there.

At the end it prints the messages sent, the outputs received, the drops (sent minus answered),
the node's own counts, the RSS at the end of the warm-up, at the end and its maximum, the RSS
slope (least squares over the samples after the warm-up, kB/min) and the CPU percent min, median
and max. It exits 1 when any message was not answered, when the node died or did not stop
cleanly, or when the RSS grew by more than the margin: the larger of ``--rss-margin-mb``
(default 5 MiB) and ``--rss-margin-fraction`` (default 10 %) of the RSS after the warm-up. A
leak of 10 bytes per message is 6 MB in 10 minutes at 1 kHz.

``--max-in-flight N`` holds the publisher back while N messages await their answer: the rate
becomes a ceiling, which a busy machine may not reach (``at most ... behind the schedule``
says by how much), and "every message answered" then holds on any machine.
"""

import argparse
import os
from pathlib import Path
import statistics
import struct
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray
import psutil
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from ujoint_ros.child_process import (  # noqa: E402
    child_environment, ChildProcess, keep_discovery_local)
from ujoint_ros.listener import Listener, RELIABLE_DEEP, reliable_qos  # noqa: E402
_POSITION_MARK = 1.2345678901234567e-123
_SEC_MARK = 0x5A5A1234
_pack_stamp = struct.Struct('<iI').pack_into
_pack_float64 = struct.Struct('<d').pack_into
_unpack_stamp = struct.Struct('<iI').unpack_from
#: How many times the rate this process publishes at while it is behind its schedule.
CATCH_UP = 2.0


class JointStateBytes:
    """One-joint JointState bytes (constant speed and effort) with a patched stamp and angle."""

    def __init__(self, joint='shaft', speed=10.0, effort=1.0):
        message = JointState(name=[joint], position=[_POSITION_MARK], velocity=[speed],
                             effort=[effort])
        message.header.stamp.sec = _SEC_MARK
        template = serialize_message(message)
        self._stamp_at = template.find(struct.pack('<i', _SEC_MARK))
        self._position_at = template.find(struct.pack('<d', _POSITION_MARK))
        if self._stamp_at < 0 or self._position_at < 0:
            raise RuntimeError('markers not found in the serialized template')
        self._buffer = bytearray(template)
        self.speed = speed

    def make(self, stamp_ns, t):
        """Return the bytes of the message stamped ``stamp_ns`` (ns) at time ``t`` (s)."""
        buffer = self._buffer
        _pack_stamp(buffer, self._stamp_at, *divmod(stamp_ns, 1_000_000_000))
        _pack_float64(buffer, self._position_at, self.speed * t)
        return bytes(buffer)


def node_command(args):
    """Return the command line that starts the node."""
    params = ['--ros-args', '--params-file', str(args.params_file),
              '-p', f'qos_depth:={args.depth}']
    if args.node_executable:
        return [args.node_executable] + params
    return [sys.executable, '-m', 'ujoint_ros.node'] + params


def slope_per_minute(samples):
    """Return the least-squares slope of (t s, value) samples, per minute (0 if < 2 samples)."""
    if len(samples) < 2:
        return 0.0
    ts = [t for t, _ in samples]
    vs = [v for _, v in samples]
    t_mean, v_mean = statistics.fmean(ts), statistics.fmean(vs)
    denominator = sum((t - t_mean) ** 2 for t in ts)
    if denominator == 0.0:
        return 0.0
    return 60.0 * sum((t - t_mean) * (v - v_mean) for t, v in zip(ts, vs)) / denominator


class Soak(Listener):
    """The publisher, the answer counter and the sampler of one soak run."""

    def __init__(self, args, pid):
        super().__init__(args.domain, 'soak')
        self.args = args
        self.node_process = psutil.Process(pid)
        self.input_publisher = self.publisher(JointState, 'input_joint_states',
                                              reliable_qos(args.depth))
        self.answers = 0
        self.answered = bytearray()        # 1 at the index of each message answered
        self.t0_ns = time.time_ns()
        self.step_ns = round(1e9 / args.rate)
        # A deep queue on the measuring side: a stall of this process must not lose answers.
        self.answer_subscription = self.subscribe(JointState, 'output_joint_states',
                                                  self._on_answer, RELIABLE_DEEP, raw=True)
        self.diagnostics = {}
        self.subscribe(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.samples = []         # (t s since the start of publishing, rss bytes, cpu %)
        self.max_backlog = 0      # most messages this process was behind its schedule

    def _on_answer(self, data):
        self.answers += 1
        sec, nanosec = _unpack_stamp(data, 4)
        index = (sec * 1_000_000_000 + nanosec - self.t0_ns) // self.step_ns
        if 0 <= index < len(self.answered):
            self.answered[index] = 1

    def _on_diagnostics(self, array):
        for status in array.status:
            if status.name == '/ujoint':
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def missing_ranges(self, sent, limit=5):
        """Return up to ``limit`` (first, last) index ranges of messages not answered."""
        ranges, start = [], None
        for index in range(sent + 1):
            missing = index < sent and not self.answered[index]
            if missing and start is None:
                start = index
            elif not missing and start is not None:
                ranges.append((start, index - 1))
                start = None
        return ranges[:limit]

    def wait_for_answers_matched(self, timeout=20.0):
        """Wait until the node's subscription and publisher are matched with ours."""
        if not self.wait_for_match([(self.input_publisher, 1)], [(self.answer_subscription, 1)],
                                   timeout):
            raise RuntimeError('the node did not match the soak publisher and subscription')

    def sample(self, t):
        """Record the node's RSS (bytes) and CPU percent since the last sample at ``t`` s."""
        with self.node_process.oneshot():
            self.samples.append((t, self.node_process.memory_info().rss,
                                 self.node_process.cpu_percent(None)))

    def run(self):
        """Publish at the rate for the duration while sampling; return the count sent."""
        args = self.args
        period = 1.0 / args.rate
        messages = JointStateBytes()
        t0_ns, step_ns = self.t0_ns, self.step_ns
        self.answered = bytearray(int(args.duration * args.rate) + 1)
        publish = self.input_publisher.publish
        spin_once = self.executor.spin_once
        self.node_process.cpu_percent(None)
        sent = 0
        start = time.monotonic()
        next_sample = start + args.interval
        next_allowed = start
        total = int(args.duration * args.rate)
        max_in_flight = args.max_in_flight
        while sent < total:
            now = time.monotonic()
            elapsed = now - start
            due = min(int(elapsed * args.rate) + 1, total)
            self.max_backlog = max(self.max_backlog, due - sent)
            # After a stall of this process, catch up at CATCH_UP times the rate, never in one
            # burst: a whole stall's messages at once could overflow the node's queue (--depth),
            # a loss that the load generator makes, not the node. With --max-in-flight, wait
            # for answers rather than run further ahead of a node that a busy machine slows.
            held = bool(max_in_flight) and sent - self.answers >= max_in_flight
            if sent < due and now >= next_allowed and not held:
                publish(messages.make(t0_ns + sent * step_ns, sent * period))
                sent += 1
                next_allowed = now + period / CATCH_UP
            if now >= next_sample:
                self.sample(elapsed)
                next_sample += args.interval
            wake = start + sent * period
            if sent < due:
                wake = max(wake, next_allowed)
            if held:   # an answer wakes the spin; look again soon in any case
                wake = min(wake, now + 0.01)
            spin_once(timeout_sec=max(0.0, min(wake, next_sample) - time.monotonic()))
        return sent

    def drain(self, sent, timeout=30.0):
        """Spin until every message sent is answered or ``timeout`` s pass."""
        deadline = time.monotonic() + timeout
        while self.answers < sent and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)


def report(args, sent, answers, samples, code_at_stop, log_text, counts, missing, backlog):
    """Print the figures; return the exit code (0 pass, 1 fail)."""
    judged = [(t, rss, cpu) for t, rss, cpu in samples if t >= args.warmup]
    failures = []
    drops = sent - answers
    if drops:
        failures.append(f'{drops} messages not answered')
    if code_at_stop != 0:
        failures.append(f'the node exited with {code_at_stop} after SIGINT')
    if 'Traceback' in log_text:
        failures.append('a traceback in the node log')
    print(f'duration {args.duration:.0f} s at {args.rate:.0f} Hz, sampled every '
          f'{args.interval:g} s after a {args.warmup:g} s warm-up')
    print(f'messages sent     {sent} (at most {backlog} behind the schedule)')
    print(f'outputs received  {answers}')
    print(f'drops             {drops}' + (f' (message index ranges {missing})' if drops else ''))
    node_figures = {k: v for k, v in counts.items()
                    if k in ('received', 'accepted', 'qos.lost_messages')
                    or (k.startswith('dropped.') and v != '0')}
    print(f'node diagnostics  {node_figures}')
    if not judged:
        failures.append('no samples after the warm-up')
    else:
        rss_start, rss_end = judged[0][1], judged[-1][1]
        rss_max = max(rss for _, rss, _ in judged)
        growth = rss_end - rss_start
        margin = max(args.rss_margin_mb * 2 ** 20, args.rss_margin_fraction * rss_start)
        slope = slope_per_minute([(t, rss / 1024.0) for t, rss, _ in judged])
        cpus = [cpu for _, _, cpu in judged[1:]] or [judged[0][2]]
        print(f'rss start         {rss_start / 2 ** 20:.2f} MiB (after the warm-up)')
        print(f'rss end           {rss_end / 2 ** 20:.2f} MiB')
        print(f'rss max           {rss_max / 2 ** 20:.2f} MiB')
        print(f'rss growth        {growth / 2 ** 20:+.2f} MiB (margin {margin / 2 ** 20:.2f} MiB)')
        print(f'rss slope         {slope:+.1f} kB/min')
        print(f'cpu %             min {min(cpus):.1f}  median {statistics.median(cpus):.1f}  '
              f'max {max(cpus):.1f}  (percent of one core, {len(cpus)} samples)')
        if growth > margin:
            failures.append(f'rss grew by {growth / 2 ** 20:.2f} MiB > {margin / 2 ** 20:.2f}')
    print('result            ' + ('PASS' if not failures else 'FAIL: ' + '; '.join(failures)))
    return 1 if failures else 0


def main(argv=None):
    """Run one soak (see the module docstring); return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=600.0, help='s of input (600)')
    parser.add_argument('--interval', type=float, default=5.0, help='s between samples (5)')
    parser.add_argument('--warmup', type=float, default=5.0, help='s not judged (5)')
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate, Hz (1000)')
    parser.add_argument('--depth', type=int, default=1000,
                        help="QoS depth of the input publisher and the node (the node's default "
                             'qos_depth, 1000)')
    parser.add_argument('--domain', type=int, default=86, help='ROS_DOMAIN_ID (86)')
    parser.add_argument('--max-in-flight', type=int, default=0,
                        help='most messages sent but not yet answered; below --depth, no input '
                             'can be overwritten in the queue however slow the node (0: no '
                             'bound, the rate is kept)')
    parser.add_argument('--node-executable', default=None,
                        help='the node to run (default: python -m ujoint_ros.node)')
    parser.add_argument('--params-file', type=Path, default=REPO_ROOT / 'config' / 'ujoint.yaml')
    parser.add_argument('--rss-margin-mb', type=float, default=5.0,
                        help='allowed RSS growth, MiB, or the fraction below if larger (5)')
    parser.add_argument('--rss-margin-fraction', type=float, default=0.10,
                        help='allowed RSS growth as a fraction of the start RSS (0.10)')
    parser.add_argument('--log', type=Path, default=None, help='file for the node output')
    args = parser.parse_args(argv)
    if args.duration <= args.warmup:
        parser.error('--duration must exceed --warmup')

    keep_discovery_local(os.environ)
    log_path = args.log or Path(tempfile.mkdtemp(prefix='ujoint_soak_')) / 'node.log'
    command = node_command(args)
    print('node: ' + ' '.join(command), flush=True)
    node = ChildProcess(command, child_environment(args.domain, source_tree=REPO_ROOT),
                        log_path, name='the node')
    process = node.process
    soak = None
    try:
        node.wait_for_output('ready:', 30.0)
        soak = Soak(args, process.pid)
        soak.wait_for_answers_matched()
        sent = soak.run()
        soak.drain(sent)
        # One more /diagnostics report, after the last input.
        soak.spin_for(1.2)
        answers, samples = soak.answers, soak.samples
        counts, missing = soak.diagnostics, soak.missing_ranges(sent)
        backlog = soak.max_backlog
        alive = process.poll() is None
        code = node.interrupt(15.0)
        if code is None:
            code = 'none (killed: SIGINT ignored for 15 s)'
        if not alive:
            code = f'{process.returncode} (died during the soak)'
    finally:
        node.close()
        if soak is not None:
            soak.close()
    print(f'node log: {log_path}')
    return report(args, sent, answers, samples, code, node.output(), counts, missing, backlog)


if __name__ == '__main__':
    sys.exit(main())
