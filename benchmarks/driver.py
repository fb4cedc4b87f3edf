# SPDX-License-Identifier: Apache-2.0
"""
Drive a subject (the live node or the bare relay) over DDS and measure it from one process.

The driver publishes pre-serialized ``sensor_msgs/JointState`` bytes (one joint, with velocity
and effort, so the node computes every output) on ``input_joint_states`` and receives
``output_joint_states``. Each input carries a unique stamp; the subject copies it into its
output, so the driver matches them by stamp and takes the send and receipt times of each from
one clock, ``time.monotonic_ns()`` of this process. A second thread spins the executor that
receives; the main thread sends.

Phases, in order:

1. ``warmup``: a few hundred inputs at 1 kHz, until the first outputs arrive.
2. ``cpu``: 1 kHz for ``--cpu-duration`` s, split into ``--windows`` equal windows; for each,
   the subject's CPU time (psutil ``cpu_times()``, user + system) over the wall time, and the
   latency from each input's publication to its output's receipt (p50, p99, max).
3. ``rate``: inputs at each rate of ``--rates`` for ``--step-duration`` s; after each step the
   driver waits for the outputs to drain and counts the inputs whose output never came
   (``--stop-at-loss`` ends the steps at the first loss).
4. ``flood``: ``--flood-count`` inputs published back to back: the driver's own top publish
   rate (the outputs are counted but the subject may drop them: keep-last queues overflow).

Writes one JSON object to ``--json`` (or stdout). Progress goes to stderr.
"""

import argparse
from array import array
import json
import os
import struct
import sys
import threading
import time

import numpy as np
import psutil
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ujoint_ros import cdr
from ujoint_ros.listener import Listener

_unpack_stamp = struct.Struct('<iI').unpack_from
#: Speed (rad/s) and effort (N*m) of every input: a shaft turning at constant speed under load.
INPUT_SPEED = 10.0
INPUT_EFFORT = 1.5
_NS = 1_000_000_000


def progress(text):
    """Print one progress line on stderr."""
    print(f'[driver] {text}', file=sys.stderr, flush=True)


class Phase:
    """A run of inputs sent at one rate: indices ``start`` .. ``start + count`` of the plan."""

    def __init__(self, name, rate, count, start):
        self.name, self.rate, self.count, self.start = name, rate, count, start
        self.stop = start + count
        self.send_seconds = None


def make_plan(args):
    """Return the phases to send, in order, and the total number of inputs."""
    phases = []
    start = 0

    def add(name, rate, seconds=None, count=None):
        nonlocal start
        count = int(round(rate * seconds)) if count is None else count
        phases.append(Phase(name, rate, count, start))
        start += count

    add('warmup', 1000.0, seconds=args.warmup)
    window = args.cpu_duration / args.windows
    for index in range(args.windows):
        add(f'cpu{index}', 1000.0, seconds=window)
    for rate in args.rates:
        add(f'rate{int(rate)}', rate, seconds=args.step_duration)
    add('flood', 0.0, count=args.flood_count)
    return phases, start


def encode_inputs(phases, total, joint):
    """Return the CDR bytes of every input and their stamps (ns), in plan order."""
    stamps = np.empty(total, dtype=np.int64)
    t = time.time_ns() // _NS * _NS   # whole seconds since the epoch, ns
    for phase in phases:
        period = int(_NS / (phase.rate or 10000.0))   # strictly increasing stamps
        stamps[phase.start:phase.stop] = t + period * np.arange(phase.count, dtype=np.int64)
        t += period * phase.count
    seconds = (stamps - stamps[0]) * 1e-9
    position = np.mod(INPUT_SPEED * seconds + np.pi, 2.0 * np.pi) - np.pi
    encoder = cdr.JointStateEncoder('', joint)
    messages = encoder.encode_many(
        stamps // _NS, stamps % _NS, position, np.full(total, INPUT_SPEED),
        np.full(total, INPUT_EFFORT))
    return messages, stamps


class Driver:
    """The driver's rclpy node: a publisher, a raw subscription, receipt bookkeeping."""

    def __init__(self, listener, qos, receive_qos, stamps):
        self.node = listener.node
        self.publisher = listener.publisher(JointState, 'input_joint_states', qos)
        # No message_lost callback (outputs that never come are counted by stamp): in
        # rmw_fastrtps 8.4.3 taking that event while Fast DDS reports a lost sample deadlocks
        # (ros2/rmw_fastrtps#890), as it did here in the flood against the relay with
        # config/fastdds_profile.xml.
        self.subscription = listener.subscribe(
            JointState, 'output_joint_states', self._on_output, receive_qos, raw=True)
        self.index_of = {int(stamp): index for index, stamp in enumerate(stamps)}
        self.sent_ns = array('q', bytes(8 * len(stamps)))
        self.received_ns = array('q', bytes(8 * len(stamps)))
        # How late each send was against its deadline: the machine's own scheduling noise,
        # which bounds what a latency percentile here can show.
        self.late_ns = array('q', bytes(8 * len(stamps)))
        self.received = 0
        self.duplicates = 0
        self.unknown = 0

    def _on_output(self, data):
        now = time.monotonic_ns()
        sec, nanosec = _unpack_stamp(data, 4)
        index = self.index_of.get(sec * _NS + nanosec)
        if index is None:
            self.unknown += 1
        elif self.received_ns[index]:
            self.duplicates += 1
        else:
            self.received_ns[index] = now
            self.received += 1

    def received_in(self, phase):
        """Return how many of ``phase``'s inputs have their output back."""
        return sum(1 for t in self.received_ns[phase.start:phase.stop] if t)


def spin_in_thread(executor, stop):
    """Spin ``executor`` until ``stop`` is set (EventsExecutor needs spin_once in a loop)."""
    def run():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    thread = threading.Thread(target=run, name='driver-executor', daemon=True)
    thread.start()
    return thread


def send(driver, messages, phase):
    """Publish ``phase``'s inputs at its rate (0: back to back); return the seconds it took."""
    publish = driver.publisher.publish
    sent_ns, late_ns = driver.sent_ns, driver.late_ns
    monotonic_ns = time.monotonic_ns
    sleep = time.sleep
    start = monotonic_ns() + 1_000_000
    if phase.rate:
        period_ns = _NS / phase.rate
        for k, index in enumerate(range(phase.start, phase.stop)):
            # Absolute deadlines: a late send is followed by catch-up sends, not a slower rate.
            deadline = start + int(k * period_ns)
            delay = deadline - monotonic_ns()
            if delay > 0:
                sleep(delay * 1e-9)
            sent_ns[index] = now = monotonic_ns()
            late_ns[index] = now - deadline
            publish(messages[index])
    else:
        start = monotonic_ns()
        for index in range(phase.start, phase.stop):
            sent_ns[index] = monotonic_ns()
            publish(messages[index])
    return (monotonic_ns() - start) * 1e-9


def drain(driver, phase, quiet=1.0, timeout=15.0):
    """Wait until all of ``phase``'s outputs arrived or none arrived for ``quiet`` s."""
    deadline = time.monotonic() + timeout
    last, last_change = -1, time.monotonic()
    while time.monotonic() < deadline:
        got = driver.received_in(phase)
        if got == phase.count:
            return got
        if got != last:
            last, last_change = got, time.monotonic()
        elif time.monotonic() - last_change > quiet:
            return got
        time.sleep(0.05)
    return driver.received_in(phase)


def latency_figures(driver, phase):
    """Return latency percentiles (us) of ``phase``'s inputs whose output came back."""
    sent = np.frombuffer(driver.sent_ns, dtype=np.int64)[phase.start:phase.stop]
    received = np.frombuffer(driver.received_ns, dtype=np.int64)[phase.start:phase.stop]
    ok = received > 0
    if not ok.any():
        return {'p50_us': None, 'p99_us': None, 'max_us': None, 'count': 0,
                'over_1500us': None, 'send_late_p99_us': None, 'send_late_max_us': None}
    latency = (received[ok] - sent[ok]) * 1e-3
    late = np.frombuffer(driver.late_ns, dtype=np.int64)[phase.start:phase.stop] * 1e-3
    return {'p50_us': float(np.percentile(latency, 50)),
            'p99_us': float(np.percentile(latency, 99)),
            'max_us': float(latency.max()), 'count': int(ok.sum()),
            'over_1500us': float(np.mean(latency > 1500.0)),
            'send_late_p99_us': float(np.percentile(late, 99)),
            'send_late_max_us': float(late.max())}


def thread_cpu(process):
    """Return {thread name: CPU seconds} of ``process`` (names from /proc, summed by name)."""
    seconds = {}
    for thread in process.threads():
        try:
            with open(f'/proc/{process.pid}/task/{thread.id}/comm', encoding='utf-8') as stream:
                name = stream.read().strip()
        except OSError:
            name = '?'
        if thread.id == process.pid:
            name = 'main (Python)'
        seconds[name] = seconds.get(name, 0.0) + thread.user_time + thread.system_time
    return seconds


def cpu_seconds(process):
    """Return the user + system CPU time (s) of ``process`` and of its threads."""
    times = process.cpu_times()
    return times.user + times.system


def run(args):
    """Run every phase against the subject; return the results as a dict."""
    phases, total = make_plan(args)
    progress(f'encoding {total} inputs')
    messages, stamps = encode_inputs(phases, total, args.joint)
    reliability = (ReliabilityPolicy.BEST_EFFORT if args.best_effort
                   else ReliabilityPolicy.RELIABLE)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=args.depth, reliability=reliability)
    # The driver's own reader is deep, so that a loss is the subject's, not the apparatus's.
    receive_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=args.receive_depth,
                             reliability=reliability)
    # Two threads share the GIL: a short switch interval keeps a receipt from waiting up to
    # the default 5 ms for the sending thread to let go.
    sys.setswitchinterval(0.0002)
    from rclpy.experimental import EventsExecutor
    listener = Listener(args.domain, 'ujoint_bench_driver', EventsExecutor, args=[])
    driver = Driver(listener, qos, receive_qos, stamps)
    stop = threading.Event()
    thread = spin_in_thread(listener.executor, stop)
    subject = psutil.Process(args.pid) if args.pid else None
    me = psutil.Process()
    results = {'subject': args.subject, 'rates': {}, 'windows': []}
    try:
        deadline = time.monotonic() + args.discovery_timeout
        while (driver.publisher.get_subscription_count() < 1
               or driver.subscription.get_publisher_count() < 1):
            if time.monotonic() > deadline:
                raise RuntimeError(f'{args.subject}: no match on input/output topics after '
                                   f'{args.discovery_timeout} s')
            time.sleep(0.05)
        time.sleep(0.5)   # discovery is two-sided: let the other side see us too
        by_name = {phase.name: phase for phase in phases}

        warmup = by_name['warmup']
        progress(f'{args.subject}: warm-up, {warmup.count} inputs at 1 kHz')
        send(driver, messages, warmup)
        got = drain(driver, warmup)
        results['warmup'] = {'sent': warmup.count, 'received': got}
        if got == 0:
            raise RuntimeError(f'{args.subject}: no output for any of the warm-up inputs')

        wall_threads0, threads0 = time.monotonic(), thread_cpu(subject)
        for index in range(args.windows):
            phase = by_name[f'cpu{index}']
            progress(f'{args.subject}: 1 kHz window {index + 1}/{args.windows}, '
                     f'{phase.count / 1000.0:.0f} s')
            wall0, subject0, me0 = time.monotonic(), cpu_seconds(subject), cpu_seconds(me)
            seconds = send(driver, messages, phase)
            wall = time.monotonic() - wall0
            subject_cpu = (cpu_seconds(subject) - subject0) / wall * 100.0
            driver_cpu = (cpu_seconds(me) - me0) / wall * 100.0
            window = {'seconds': seconds, 'sent_rate': phase.count / seconds,
                      'load_average': os.getloadavg()[0],
                      'subject_cpu_percent': subject_cpu, 'driver_cpu_percent': driver_cpu}
            results['windows'].append(window)
        threads1, wall = thread_cpu(subject), time.monotonic() - wall_threads0
        results['subject_threads_cpu_percent'] = {
            name: (threads1.get(name, 0.0) - threads0.get(name, 0.0)) / wall * 100.0
            for name in sorted(threads1, key=lambda n: threads0.get(n, 0.0) - threads1[n])}
        for index in range(args.windows):
            phase = by_name[f'cpu{index}']
            got = drain(driver, phase)
            results['windows'][index].update(
                sent=phase.count, received=got, **latency_figures(driver, phase))

        for rate in args.rates:
            phase = by_name[f'rate{int(rate)}']
            progress(f'{args.subject}: {rate:.0f} inputs/s for {args.step_duration:g} s')
            wall0, subject0 = time.monotonic(), cpu_seconds(subject)
            seconds = send(driver, messages, phase)
            got = drain(driver, phase)
            subject_cpu = (cpu_seconds(subject) - subject0) / (time.monotonic() - wall0) * 100
            step = {'sent': phase.count, 'received': got, 'missing': phase.count - got,
                    'sent_rate': phase.count / seconds, 'load_average': os.getloadavg()[0],
                    'subject_cpu_percent': subject_cpu, **latency_figures(driver, phase)}
            results['rates'][str(int(rate))] = step
            progress(f'{args.subject}: {rate:.0f}/s -> sent at {step["sent_rate"]:.0f}/s, '
                     f'{step["missing"]} of {phase.count} outputs missing')
            if step['missing'] and args.stop_at_loss:
                break

        flood = by_name['flood']
        progress(f'{args.subject}: flood, {flood.count} inputs back to back')
        seconds = send(driver, messages, flood)
        got = drain(driver, flood, quiet=0.5)
        results['flood'] = {'sent': flood.count, 'seconds': seconds,
                            'publish_rate': flood.count / seconds, 'received': got}
        results['duplicates'] = driver.duplicates
        results['unknown_stamps'] = driver.unknown
        if args.save_times:
            np.savez_compressed(args.save_times, sent_ns=np.frombuffer(driver.sent_ns, np.int64),
                                received_ns=np.frombuffer(driver.received_ns, np.int64),
                                phases=json.dumps([vars(p) for p in phases]))
    finally:
        stop.set()
        thread.join(timeout=2.0)
        listener.close(timeout_sec=1.0)
    return results


def main(argv=None):
    """Parse the arguments, run, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--subject', default='subject', help='name used in the results')
    parser.add_argument('--domain', type=int, required=True, help='ROS_DOMAIN_ID (70-79)')
    parser.add_argument('--pid', type=int, default=0, help='process id of the subject')
    parser.add_argument('--joint', default='input_shaft', help='joint name of the inputs')
    parser.add_argument('--depth', type=int, default=100, help='QoS depth (messages)')
    parser.add_argument('--best-effort', action='store_true',
                        help='best-effort QoS (the subject must offer and request it too)')
    parser.add_argument('--receive-depth', type=int, default=10000,
                        help="QoS depth of the driver's own reader (messages)")
    parser.add_argument('--warmup', type=float, default=0.5, help='warm-up (s at 1 kHz)')
    parser.add_argument('--cpu-duration', type=float, default=30.0,
                        help='seconds at 1 kHz for the CPU and latency figures')
    parser.add_argument('--windows', type=int, default=3,
                        help='equal windows the 1 kHz run is split into (median over them)')
    parser.add_argument('--rates', type=float, nargs='+',
                        default=[1000, 2000, 3000, 5000, 7000, 10000], help='inputs/s steps')
    parser.add_argument('--stop-at-loss', action='store_true',
                        help='stop stepping the rate up after the first step with a loss')
    parser.add_argument('--step-duration', type=float, default=3.0, help='seconds per step')
    parser.add_argument('--flood-count', type=int, default=20000, help='inputs in the flood')
    parser.add_argument('--discovery-timeout', type=float, default=20.0, help='seconds')
    parser.add_argument('--save-times', default=None,
                        help='also save every send and receipt time (ns) to this .npz file')
    parser.add_argument('--json', default=None, help='write the results here (else stdout)')
    args = parser.parse_args(argv)
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST':
        parser.error('set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (loopback only)')
    results = run(args)
    text = json.dumps(results, indent=1)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            stream.write(text + '\n')
    else:
        print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
