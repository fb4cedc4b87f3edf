# SPDX-License-Identifier: Apache-2.0
"""
The benchmark suite (``make bench``): the model, the live node and the replay beside baselines.

Every figure is the median of repeated runs, set beside a baseline measured in the same
invocation, because this machine (2 shared cores) is noisy: the ratio to the baseline is the
figure to compare across runs, more than the absolute number.

Sections (``--only`` picks some):

- ``model``: :meth:`ujoint_ros.model.CardanJoint.solve` on one float sample (us per call;
  baseline: a trivial Python function of the same arity) and over 1e6 samples (samples/s;
  baselines: ``numpy.sin`` over 1e6 elements and the model's formulas evaluated on the whole
  arrays at once instead of in blocks). The throughput is reported, not held to a target: the
  replay spends a few percent of its time in the model.
- ``hotpath``: the node's subscription callback in-process, part by part (``hotpath.py``).
- ``dds``: the live node and the bare relay (``relay.py``, on the node's input thread), each in
  its own process, driven over DDS by ``driver.py`` in another: CPU at 1 kHz, latency p50/p99
  at 1 kHz, the highest input rate without a lost output, the driver's own top publish rate.
  A second relay, its subscription on rclpy's ``SingleThreadedExecutor`` as in a plain rclpy
  node, shows what the input thread saves (1 kHz only), and the node runs once more with
  ``pin_to_cpu:=1`` (1 kHz only). The node and the relay run once more
  with the package's optional Fast DDS profile (``config/fastdds_profile.xml``; the relay at
  1 kHz only).
- ``paired``: two subjects side by side on one 1 kHz input stream (``paired.py``), their CPU
  over the same seconds, which a busy machine slows alike: the node beside the relay, and the
  node with ``pin_to_cpu:=1`` beside the node.
- ``replay``: ``python -m ujoint_ros.replay`` over a generated 200k-message bag (messages/s),
  beside a plain read of the same file with the ``mcap`` reader; skipped while the replay or
  the bag module does not exist.

Prints one table on stdout, progress on stderr; writes ``benchmarks/results.md`` (the table
the README and NOTES.md quote, with every rate step) unless ``--no-write``, and the raw results
of every run to ``--json PATH`` when asked (not kept in the repository: 2,200 lines a run).
"""

import argparse
import datetime
import importlib.metadata
import importlib.util
import json
import math
import os
from pathlib import Path
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
import timeit

from benchmarks.pairing import alternate
import numpy as np
from ujoint_ros import model
from ujoint_ros.child_process import child_environment, ChildProcess

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

#: ROS domains of this suite (70-79): one per subject, so a leftover never crosses a run.
DOMAINS = {'relay': 71, 'node': 72, 'relay_executor': 73, 'relay_profile': 74,
           'node_profile': 75, 'hotpath': 76, 'node_pinned': 77, 'paired': 78,
           'relay_events': 79}
#: Subjects driven at every rate step; the others at the first rate (1 kHz) only.
FULL_RATE_SUBJECTS = ('relay', 'node', 'node_profile')
#: The package's optional Fast DDS profile, which the ``*_profile`` subjects load.
DDS_PROFILE = REPO / 'config' / 'fastdds_profile.xml'
#: QoS history depth of the node (its default qos_depth), the relays and the driver's publisher.
QOS_DEPTH = 1000
#: Parameters the node runs with: a 30 degree joint with the default cross (velocity and
#: effort in every input make it compute and publish all five outputs).
NODE_PARAMETERS = ('shaft_angle:=0.5235987755982988', f'qos_depth:={QOS_DEPTH}')
TARGETS = {
    'one_sample_us': 5.0,
    'node_cpu_percent': 10.0,
    'node_p99_ms': 1.5,
    'node_rate': 5000.0,
    'replay_ratio': 0.5,
}
#: Above this p99 (ms) of how late the driver's own 1 kHz sends were, a DDS run is called busy:
#: the machine stalled the driver too, and the subject's CPU and latency measure the machine as
#: much as the subject. The threshold lies between what quiet and busy runs gave (figures in
#: benchmarks/NOTES.md).
BUSY_SEND_LATE_MS = 0.5
_started = time.monotonic()


def progress(text):
    """Print one progress line on stderr, with the seconds since the start."""
    print(f'[bench {time.monotonic() - _started:6.1f} s] {text}', file=sys.stderr, flush=True)


def machine():
    """Return what the figures were measured on."""
    model_name = platform.processor()
    try:
        lscpu = subprocess.run(['lscpu'], capture_output=True, text=True, check=False).stdout
        for line in lscpu.splitlines():
            if line.startswith('Model name'):
                model_name = line.split(':', 1)[1].strip()
    except OSError:
        pass
    versions = {}
    for distribution in ('numpy', 'mcap', 'ros-jazzy-rclpy'):
        try:
            versions[distribution] = importlib.metadata.version(distribution)
        except importlib.metadata.PackageNotFoundError:
            versions[distribution] = None
    return {
        'nproc': os.cpu_count(),
        'cpu': model_name,
        'python': platform.python_version(),
        'numpy': np.__version__,
        'platform': platform.platform(),
        'versions': versions,
    }


def environment():
    """Return the environment for a child process: this repository importable, unbuffered."""
    return child_environment(source_tree=REPO)


def median_rate(function, count, repeats):
    """Return the median of ``count / seconds`` over ``repeats`` calls, and all the rates."""
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        rates.append(count / (time.perf_counter() - start))
    return statistics.median(rates), rates


# --------------------------------------------------------------------------------------------
# Model


def trivial(phi1, omega1, epsilon1=0.0, torque1=None, check=True):
    """Do nothing with the arguments of CardanJoint.solve: the cost of a call alone."""
    return phi1


def bench_model(args):
    """Measure the model's one-sample and vectorized paths; return rows and raw figures."""
    joint = model.CardanJoint(0.5235987755982988, 0.0, (2.0e-4, 3.8e-4, 2.0e-4))
    solve = joint.solve
    raw = {'one_sample_us': {}, 'vector': {}}
    cases = {
        'no torque, check=False': lambda: solve(0.3, 10.0, 0.1, None, check=False),
        'torque, check=False (node)': lambda: solve(0.3, 10.0, 0.1, 1.5, check=False),
        'torque, check=True': lambda: solve(0.3, 10.0, 0.1, 1.5),
        'baseline: trivial call': lambda: trivial(0.3, 10.0, 0.1, 1.5, check=False),
    }
    number = 20000
    progress(f'model: one-sample path, {len(cases)} cases x {args.repeats} runs of {number}')
    # Interleaved (benchmarks.pairing), so that a noisy moment hits every case.
    raw['one_sample_us'] = alternate(
        lambda name, run: timeit.timeit(cases[name], number=number) / number * 1e6,
        args.repeats, tuple(cases))
    one = {name: statistics.median(v) for name, v in raw['one_sample_us'].items()}

    count = args.samples
    rng = np.random.default_rng(20240601)
    phi1 = rng.uniform(-50.0, 50.0, count)
    omega1 = rng.uniform(-20.0, 20.0, count)
    epsilon1 = rng.uniform(-200.0, 200.0, count)
    torque1 = rng.uniform(-10.0, 10.0, count)
    geometry, inertia = joint._geometry, joint.inertia

    def whole_array(t1):
        # The same formulas on the whole arrays at once: every intermediate holds 1e6 values.
        return model.JointSolution(*model._solve(np, geometry, inertia, phi1, omega1, epsilon1,
                                                 t1, model._stack))

    # The same formulas block by block: equal results (the largest difference of any field,
    # relative to that field's largest magnitude, reported).
    new, old = solve(phi1, omega1, epsilon1, torque1), whole_array(torque1)
    difference = {f: float(np.max(np.abs(getattr(new, f) - getattr(old, f)))
                           / max(np.max(np.abs(getattr(old, f))), 1e-300))
                  for f in model.JointSolution._fields}
    del new, old
    reused = model.empty_solution(count)   # what out= writes into, again and again
    vector_cases = {
        'torque': lambda: solve(phi1, omega1, epsilon1, torque1, check=False),
        'torque, into reused outputs (out=)': lambda: solve(
            phi1, omega1, epsilon1, torque1, check=False, out=reused),
        'no torque': lambda: solve(phi1, omega1, epsilon1, None, check=False),
        'torque, check=True': lambda: solve(phi1, omega1, epsilon1, torque1),
        'before (whole arrays), torque': lambda: whole_array(torque1),
        'baseline: numpy.sin': lambda: np.sin(phi1),
        # The outputs alone: 25 float64 per sample (every field of a JointSolution) written
        # into fresh memory, as solve does.
        'floor: write 25 fresh doubles': lambda: np.ones((count, 25)),
    }
    progress(f'model: vectorized over {count:.0e} samples, {len(vector_cases)} cases x '
             f'{args.repeats} runs')

    def rate(name, run):
        start = time.perf_counter()
        vector_cases[name]()
        return count / (time.perf_counter() - start)

    raw['vector'] = alternate(rate, args.repeats, tuple(vector_cases))
    # The same work on one block of samples solved again and again into the same outputs:
    # inputs and outputs stay in cache and no memory is taken, so this is the arithmetic alone.
    block = slice(0, model._BLOCK)
    in_cache = (phi1[block], omega1[block], epsilon1[block], torque1[block])
    in_cache_out = model.empty_solution(model._BLOCK)
    repeat_count = 50
    for _ in range(args.repeats):
        seconds = timeit.timeit(lambda: solve(*in_cache, check=False, out=in_cache_out),
                                number=repeat_count)
        raw['vector'].setdefault('torque, one block in cache', []).append(
            model._BLOCK * repeat_count / seconds)
    vector = {name: statistics.median(v) for name, v in raw['vector'].items()}
    raw['relative_difference_to_before'] = difference

    trivial_us = one['baseline: trivial call']
    rows = []
    for name in ('no torque, check=False', 'torque, check=False (node)', 'torque, check=True'):
        rows.append(row('model', f'solve, one float sample, {name}', one[name], 'us',
                        'trivial call', trivial_us, TARGETS['one_sample_us'], lower=True))
    sin = vector['baseline: numpy.sin']
    before = vector['before (whole arrays), torque']
    for name in ('torque', 'torque, into reused outputs (out=)', 'no torque',
                 'torque, check=True'):
        rows.append(row('model', f'solve, {count:.0e} samples, {name}', vector[name] / 1e6,
                        'M samples/s', 'numpy.sin', sin / 1e6, None, lower=False))
    rows.append(row('model', f'solve, {model._BLOCK} samples in cache again and again, torque '
                    '(the arithmetic alone)', vector['torque, one block in cache'] / 1e6,
                    'M samples/s', 'numpy.sin', sin / 1e6, None, lower=False))
    rows.append(row('model', 'floor: write 25 fresh float64 per sample (the outputs)',
                    vector['floor: write 25 fresh doubles'] / 1e6, 'M samples/s', 'numpy.sin',
                    sin / 1e6, None, lower=False))
    rows.append(row('model', f'solve, {count:.0e} samples, torque: after / before',
                    vector['torque'] / before, 'x', 'before (M samples/s)', before / 1e6,
                    None, lower=False, ratio=False))
    return rows, raw


# --------------------------------------------------------------------------------------------
# The node's callback in-process


def bench_hotpath(args):
    """Run hotpath.py in a child process; return rows and its raw figures."""
    progress('hotpath: the node callback in-process, part by part')
    env = environment()
    env['ROS_DOMAIN_ID'] = str(DOMAINS['hotpath'])
    completed = subprocess.run(
        [*module_command('hotpath'), '--domain', str(DOMAINS['hotpath']),
         '--repeats', str(args.repeats)],
        env=env, cwd=REPO, capture_output=True, text=True, timeout=300, check=False)
    if completed.returncode != 0:
        raise RuntimeError(f'hotpath.py failed:\n{completed.stderr[-3000:]}')
    raw = json.loads(completed.stdout.strip().splitlines()[-1])
    relay = raw['relay callback (baseline)']
    rows = [row('hotpath', f'callback part: {name}', raw[name], 'us', 'relay callback', relay,
                None, lower=True)
            for name in ('callback', 'callback, output_joint_states subscribed',
                         'callback, no output subscribed', 'decode', 'pipeline',
                         'pipeline: estimator', 'pipeline: model solve', '5 encodes',
                         '5 publishes')]
    return rows, raw


# --------------------------------------------------------------------------------------------
# The live node over DDS


def module_command(name):
    """Return the command line that runs ``benchmarks/<name>.py`` (from the repository root)."""
    return [sys.executable, '-m', f'benchmarks.{name}']


def node_command(parameters=()):
    """Return the command line of the node as the suite runs it, with extra ``NAME:=VALUE``."""
    command = [sys.executable, '-m', 'ujoint_ros.node', '--ros-args']
    for parameter in NODE_PARAMETERS + tuple(parameters):
        command += ['-p', parameter]
    return command


def relay_command(loop='own', best_effort=False):
    """Return the command line of ``benchmarks.relay`` on input ``loop``, at the suite's QoS."""
    return [*module_command('relay'), '--loop', loop, '--depth', str(QOS_DEPTH)] + (
        ['--best-effort'] if best_effort else [])


def drive(name, args, workdir, rates):
    """Start subject ``name``, drive it, stop it; return the driver's results."""
    env = environment()
    domain = DOMAINS[name]
    env['ROS_DOMAIN_ID'] = str(domain)
    subject_env = dict(env)
    if name.endswith('_profile'):
        subject_env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(DDS_PROFILE)
    best_effort = args.qos == 'best_effort'
    if name.startswith('node'):
        command = node_command((f'qos_reliability:={args.qos}',) + (
            ('pin_to_cpu:=1',) if name == 'node_pinned' else ()))
    else:
        loop = {'relay_executor': 'executor', 'relay_events': 'events'}.get(name, 'own')
        command = relay_command(loop, best_effort)
    progress(f'dds: starting the {name} (ROS_DOMAIN_ID={domain})')
    subject = ChildProcess(command, subject_env, workdir / f'{name}.log', cwd=REPO,
                           name=f'the {name}')
    subject.wait_for_output('ready:', 30.0)
    result_path = workdir / f'{name}.json'
    try:
        driver = [*module_command('driver'), '--subject', name,
                  '--domain', str(domain), '--pid', str(subject.process.pid),
                  '--depth', str(QOS_DEPTH), '--cpu-duration', str(args.cpu_duration),
                  '--step-duration', str(args.step_duration), '--json', str(result_path),
                  '--rates', *[str(r) for r in rates]] + (
                      ['--best-effort'] if best_effort else [])
        completed = subprocess.run(driver, env=env, cwd=REPO, timeout=args.cpu_duration + 600,
                                   check=False)
        if completed.returncode != 0:
            raise RuntimeError(f'driver.py failed for the {name} (exit {completed.returncode})')
    finally:
        subject.interrupt(10.0)
        subject.close()
    output = subject.output()
    if 'XMLPARSER' in output:   # printed at start-up, so look at all of it, not the tail
        raise RuntimeError(f'the {name} could not load {DDS_PROFILE}:\n{output}')
    results = json.loads(result_path.read_text())
    results['log_tail'] = output[-2000:]
    return results


def sustained_rate(results):
    """
    Return the highest step rate (inputs/s) up to which no step lost an output.

    A step counts only if the driver really sent at its rate (within 3 %).
    """
    best = 0.0
    for rate, step in sorted(results['rates'].items(), key=lambda item: float(item[0])):
        if step['missing'] or step['sent_rate'] < 0.97 * float(rate):
            break
        best = float(rate)
    return best


def step_table(raw):
    """Return a Markdown table of every rate step of every subject."""
    lines = ['| subject | rate (inputs/s) | sent at | outputs missing | latency p50 / p99 (ms) '
             '| subject CPU (% of a core) |',
             '| --- | ---: | ---: | ---: | ---: | ---: |']
    for name, results in raw.items():
        for rate, step in results['rates'].items():
            p50 = '-' if step['p50_us'] is None else f'{step["p50_us"] / 1e3:.2f}'
            p99 = '-' if step['p99_us'] is None else f'{step["p99_us"] / 1e3:.1f}'
            lines.append(f'| {name} | {rate} | {step["sent_rate"]:.0f} | {step["missing"]} of '
                         f'{step["sent"]} | {p50} / {p99} | {step["subject_cpu_percent"]:.0f} |')
    return '\n'.join(lines)


def bench_dds(args):
    """Drive every subject of :data:`DOMAINS` but the hotpath; return rows and raw results."""
    raw = {}
    with tempfile.TemporaryDirectory(prefix='ujoint-bench-') as directory:
        for name in ('relay', 'node', 'relay_executor', 'relay_events', 'relay_profile',
                     'node_profile', 'node_pinned'):
            raw[name] = drive(name, args, Path(directory),
                              rates=args.rates if name in FULL_RATE_SUBJECTS else args.rates[:1])

    def window_median(name, key):
        return windows_median(raw[name], key)

    cpu = {name: window_median(name, 'subject_cpu_percent') for name in raw}
    busy = {name: window_median(name, 'send_late_p99_us') / 1e3 > BUSY_SEND_LATE_MS
            for name in raw}
    for name, results in raw.items():
        results['busy'] = busy[name]

    def event_thread(name):
        # Fast DDS names its event thread dds.ev.<n>: the thread the profile spares.
        return sum(v for k, v in raw[name]['subject_threads_cpu_percent'].items()
                   if k.startswith('dds.ev'))

    rows = [
        row('dds', 'node CPU at 1 kHz', cpu['node'], '% of a core', 'relay', cpu['relay'],
            TARGETS['node_cpu_percent'], lower=True, busy=busy['node']),
        row('dds', 'relay on the rclpy executor: CPU at 1 kHz', cpu['relay_executor'],
            '% of a core', 'relay', cpu['relay'], None, lower=True),
        row('dds', "relay on rclpy's EventsExecutor: CPU at 1 kHz", cpu['relay_events'],
            '% of a core', 'relay', cpu['relay'], None, lower=True),
        row('dds', 'latency p50 at 1 kHz', window_median('node', 'p50_us') / 1e3, 'ms',
            'relay', window_median('relay', 'p50_us') / 1e3, None, lower=True),
        row('dds', 'latency p99 at 1 kHz', window_median('node', 'p99_us') / 1e3, 'ms',
            'relay', window_median('relay', 'p99_us') / 1e3, TARGETS['node_p99_ms'],
            lower=True, busy=busy['node']),
        row('dds', 'highest rate without a lost output', sustained_rate(raw['node']),
            'inputs/s', 'relay', sustained_rate(raw['relay']), TARGETS['node_rate'],
            lower=False, busy=busy['node']),
        row('dds', 'share of outputs later than 1.5 ms at 1 kHz',
            window_median('node', 'over_1500us') * 100, '%', 'relay',
            window_median('relay', 'over_1500us') * 100, None, lower=True),
        row('dds', 'machine noise: driver send lateness p99 at 1 kHz',
            window_median('node', 'send_late_p99_us') / 1e3, 'ms', 'during the relay',
            window_median('relay', 'send_late_p99_us') / 1e3, None, lower=True),
        row('dds', 'driver: top publish rate (flood)', raw['node']['flood']['publish_rate'],
            'inputs/s', 'with the relay', raw['relay']['flood']['publish_rate'], None,
            lower=False),
        row('dds', 'driver CPU at 1 kHz', window_median('node', 'driver_cpu_percent'),
            '% of a core', 'with the relay', window_median('relay', 'driver_cpu_percent'),
            None, lower=True),
        row('dds', 'with pin_to_cpu:=1 (every thread on one core): node CPU at 1 kHz',
            cpu['node_pinned'], '% of a core', 'node unpinned', cpu['node'],
            TARGETS['node_cpu_percent'], lower=True, busy=busy['node_pinned']),
        row('dds', 'with pin_to_cpu:=1: latency p99 at 1 kHz',
            window_median('node_pinned', 'p99_us') / 1e3, 'ms', 'node unpinned',
            window_median('node', 'p99_us') / 1e3, TARGETS['node_p99_ms'], lower=True,
            busy=busy['node_pinned']),
        row('dds', 'with the Fast DDS profile: node CPU at 1 kHz', cpu['node_profile'],
            '% of a core', 'relay with the profile', cpu['relay_profile'],
            TARGETS['node_cpu_percent'], lower=True, busy=busy['node_profile']),
        row('dds', 'with the Fast DDS profile: node CPU at 1 kHz / without',
            cpu['node_profile'] / cpu['node'], 'x', 'relay, with / without',
            cpu['relay_profile'] / cpu['relay'], None, lower=True, ratio=False),
        row('dds', 'with the Fast DDS profile: node event thread (dds.ev) at 1 kHz',
            event_thread('node_profile'), '% of a core', 'without the profile',
            event_thread('node'), None, lower=True),
        row('dds', 'with the Fast DDS profile: latency p99 at 1 kHz',
            window_median('node_profile', 'p99_us') / 1e3, 'ms', 'relay with the profile',
            window_median('relay_profile', 'p99_us') / 1e3, TARGETS['node_p99_ms'],
            lower=True, busy=busy['node_profile']),
        row('dds', 'with the Fast DDS profile: highest rate without a lost output',
            sustained_rate(raw['node_profile']), 'inputs/s', 'node without the profile',
            sustained_rate(raw['node']), TARGETS['node_rate'], lower=False,
            busy=busy['node_profile']),
    ]
    return rows, raw


# --------------------------------------------------------------------------------------------
# Replay


def write_bag(path, count):
    """Write a bag of ``count`` 1 kHz JointState inputs with velocity and effort."""
    from ujoint_ros import cdr
    from ujoint_ros.bag import BagWriter
    index = np.arange(count)
    stamps = 1_700_000_000 * 10**9 + index * 1_000_000
    messages = cdr.JointStateEncoder('', 'input_shaft').encode_many(
        stamps // 10**9, stamps % 10**9, np.mod(0.01 * index, 2 * np.pi) - np.pi,
        np.full(count, 10.0), np.full(count, 1.5))
    with BagWriter(path) as bag:
        channel = bag.add_topic('/input_joint_states', 'sensor_msgs/msg/JointState')
        for stamp, message in zip(stamps.tolist(), messages):
            bag.write(channel, message, stamp)


PLAIN_READ = """
import sys
from mcap.reader import make_reader
count = 0
with open(sys.argv[1], 'rb') as stream:
    for _schema, _channel, message in make_reader(stream).iter_messages():
        count += 1
print(count)
"""


PAIRS = {
    # name: (baseline a, its parameters, subject b, its parameters)
    'node beside the relay': ('relay', [], 'node', []),
    "relay on rclpy's EventsExecutor beside the relay": ('relay', [], 'relay_events', []),
    'node with pin_to_cpu:=1 beside the node': ('node', [], 'node', ['pin_to_cpu:=1']),
    'node (event thread under SCHED_BATCH, the default) beside the node with '
    'event_thread_batch:=false': ('node', ['event_thread_batch:=false'], 'node', []),
}


def bench_paired(args):
    """Run paired.py for every pair of :data:`PAIRS`; return rows and raw results."""
    env = environment()
    raw, rows = {}, []
    for name, (a, a_parameters, b, b_parameters) in PAIRS.items():
        progress(f'paired: {name}, {args.cpu_duration:g} s at 1 kHz')
        command = [*module_command('paired'), '--domain',
                   str(DOMAINS['paired']), '--a', a, '--b', b,
                   '--duration', str(args.cpu_duration)]
        for parameter in a_parameters:
            command += ['--a-param', parameter]
        for parameter in b_parameters:
            command += ['--b-param', parameter]
        completed = subprocess.run(command, env=env, cwd=REPO, capture_output=True, text=True,
                                   timeout=args.cpu_duration + 300, check=False)
        if completed.returncode != 0:
            raise RuntimeError(f'paired.py failed for {name}:\n{completed.stderr[-3000:]}')
        raw[name] = result = json.loads(completed.stdout.strip().splitlines()[-1])
        rows.append(row('paired', f'{name}: CPU at 1 kHz over the same seconds, b / a '
                        f'(b {result["b"]["cpu_percent"]:.1f} % of a core)',
                        result['b_over_a'], 'x', f'{a} CPU (% of a core)',
                        result['a']['cpu_percent'], None, lower=True, ratio=False))
    return rows, raw


def bench_replay(args):
    """Time the replay and a plain mcap read of the same bag; return rows and raw figures."""
    missing = [m for m in ('ujoint_ros.replay', 'ujoint_ros.bag')
               if importlib.util.find_spec(m) is None]
    if missing:
        message = f'skipped: {", ".join(missing)} does not exist yet'
        progress(f'replay: {message}')
        return [row('replay', 'replay', None, 'messages/s', 'plain mcap read', None,
                    None, lower=False, note=message)], {'skipped': message}
    env = environment()
    raw = {'messages': args.replay_messages, 'replay_s': [], 'plain_read_s': []}
    with tempfile.TemporaryDirectory(prefix='ujoint-bench-replay-') as directory:
        bag_path = Path(directory) / 'input.mcap'
        progress(f'replay: writing a bag of {args.replay_messages} messages')
        start = time.perf_counter()
        write_bag(bag_path, args.replay_messages)
        raw['write_s'] = time.perf_counter() - start
        raw['bag_bytes'] = bag_path.stat().st_size
        output = Path(directory) / 'output.mcap'
        replay = [sys.executable, '-m', 'ujoint_ros.replay', str(bag_path), '-o', str(output),
                  '--force', *shlex.split(args.replay_args)]
        plain = [sys.executable, '-c', PLAIN_READ, str(bag_path)]
        startup = [sys.executable, '-c', 'import ujoint_ros.replay']
        raw['command'] = shlex.join(replay)
        raw['startup_s'] = []
        for run in range(args.replay_repeats):
            progress(f'replay: run {run + 1}/{args.replay_repeats} (replay, plain read)')
            for key, command in (('replay_s', replay), ('plain_read_s', plain),
                                 ('startup_s', startup)):
                start = time.perf_counter()
                completed = subprocess.run(command, env=env, cwd=REPO, capture_output=True,
                                           text=True, timeout=1800, check=False)
                raw[key].append(time.perf_counter() - start)
                if completed.returncode != 0:
                    raise RuntimeError(f'{shlex.join(command)} failed '
                                       f'(exit {completed.returncode}):\n'
                                       f'{completed.stderr[-3000:]}')
            if run == 0:
                # A replay that found nothing to do would be fast: check what it wrote.
                from ujoint_ros.bag import BagReader
                with BagReader(output) as bag:
                    raw['output_topics'] = {name: info.message_count
                                            for name, info in bag.topics().items()}
                if max(raw['output_topics'].values(), default=0) < args.replay_messages:
                    raise RuntimeError(f'the replay wrote {raw["output_topics"]}, fewer '
                                       f'messages than the {args.replay_messages} inputs')
    count = args.replay_messages
    replay_rate = count / statistics.median(raw['replay_s'])
    plain_rate = count / statistics.median(raw['plain_read_s'])
    raw['replay_rate'], raw['plain_read_rate'] = replay_rate, plain_rate
    return [row('replay', f'replay of {count} messages (process wall time)', replay_rate,
                'messages/s', 'plain mcap read', plain_rate, TARGETS['replay_ratio'],
                lower=False, target_is_ratio=True)], raw


# --------------------------------------------------------------------------------------------
# Report


def row(section, figure, value, unit, baseline_name, baseline, target, lower, ratio=True,
        target_is_ratio=False, note='', busy=False):
    """
    Return one table row as a dict.

    ``lower``: whether lower is better (for the verdict against ``target``); ``target_is_ratio``:
    the target applies to ``value / baseline`` (the replay), else to ``value``. ``busy``: the
    value was measured while the machine was busy (see :data:`BUSY_SEND_LATE_MS`); a missed
    target then says so.
    """
    result = {'section': section, 'figure': figure, 'value': value, 'unit': unit,
              'baseline_name': baseline_name, 'baseline': baseline, 'target': target,
              'lower_is_better': lower, 'note': note}
    have = value is not None and baseline not in (None, 0) and not (
        isinstance(value, float) and math.isnan(value))
    result['ratio'] = value / baseline if have and ratio else None
    measured = result['ratio'] if target_is_ratio else value
    unknown = measured is None or (isinstance(measured, float) and math.isnan(measured))
    if target is None or unknown:
        result['verdict'] = ''
    else:
        result['verdict'] = 'met' if (measured <= target if lower else measured >= target) \
            else 'MISSED (busy machine)' if busy else 'MISSED'
    result['target_text'] = '' if target is None else (
        f'{"<=" if lower else ">="} {target:g}{" x baseline" if target_is_ratio else ""}')
    return result


def number(value):
    """Format a figure with 3 significant digits."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if abs(value) >= 1000:
        return f'{value:,.0f}'
    return f'{value:.3g}'


def table(rows):
    """Return the rows as a Markdown table."""
    lines = ['| section | figure | value | unit | baseline | ratio | target | verdict |',
             '| --- | --- | ---: | --- | --- | ---: | --- | --- |']
    for r in rows:
        baseline = f'{r["baseline_name"]}: {number(r["baseline"])}' if r['baseline_name'] else ''
        value = number(r['value']) if r['value'] is not None else r['note']
        lines.append(f'| {r["section"]} | {r["figure"]} | {value} | {r["unit"]} | {baseline} '
                     f'| {number(r["ratio"])} | {r["target_text"]} | {r["verdict"]} |')
    return '\n'.join(lines)


def windows_median(results, key):
    """Return the median of ``key`` over a driver result's 1 kHz windows (nan if none has it)."""
    values = [w[key] for w in results['windows'] if w[key] is not None]
    return statistics.median(values) if values else math.nan


def machine_state(busy, subjects, relay_cpu_percent=None):
    """
    Return the sentence of results.md that says which DDS runs the machine made busy.

    ``relay_cpu_percent``: the bare relay's CPU at 1 kHz in this run. A run with no stall can
    still be on a slower host (benchmarks/NOTES.md has the relay's figures on two hosts): the
    relay says how expensive the stack itself was.
    """
    rule = (f"the driver's own 1 kHz sends more than {BUSY_SEND_LATE_MS:g} ms late at p99 "
            '(the "machine noise" row)')
    host = ('' if relay_cpu_percent is None else
            f' The bare relay, which computes nothing, took {relay_cpu_percent:.1f} % of a core '
            f"at 1 kHz (7.7-8.2 % on the quietest host seen): the CPU figures are this host's.")
    if not busy:
        return f'No run of the dds section stalled: none had {rule}.' + host
    which = 'every run' if len(busy) == len(subjects) else 'the runs of ' + ', '.join(busy)
    return (f'The machine was busy in {which} of the dds section: {rule}. Their CPU and '
            'latency figures measure the machine as much as the subject, and a target missed '
            'there says "MISSED (busy machine)"; the ratios to the baselines and the paired '
            'section hold better.' + host)


def markdown(report):
    """Return results.md: machine, command, date, the table, what each figure is."""
    m = report['machine']
    difference = max(report['raw'].get('model', {}).get(
        'relative_difference_to_before', {'none': 0.0}).values())
    lines = [
        '<!-- Written by benchmarks/run.py; run `make bench` to measure again. -->',
        '# Benchmarks',
        '',
        f'- date: {report["date"]}',
        f'- command: `{report["command"]}` ({report["duration_s"]:.0f} s)',
        f'- machine: {m["nproc"]} cores, {m["cpu"]}, Python {m["python"]}, numpy {m["numpy"]}',
        f'- load average (1 min) at start / end: {report["load_average"][0]:.2f} / '
        f'{report["load_average"][1]:.2f} (the cores are shared: figures move between runs; '
        'the ratio to the baseline beside each moves less)',
        '',
        table(report['rows']),
        '',
    ]
    if 'dds' in report['raw']:
        busy = [name for name, results in report['raw']['dds'].items() if results.get('busy')]
        relay = report['raw']['dds'].get('relay')
        relay_cpu = None if relay is None else windows_median(relay, 'subject_cpu_percent')
        lines += [machine_state(busy, list(report['raw']['dds']), relay_cpu), '']
        lines += ['Every rate step (the table above keeps the highest rate up to which no step '
                  'lost an output):', '', step_table(report['raw']['dds']), '']
    lines += [
        '## What the figures are',
        '',
        '- Each value is the median of repeated runs; each baseline was measured in the same '
        'invocation, interleaved with it where possible. "ratio" is value / baseline.',
        '- model: `CardanJoint.solve` on Python floats as the node calls it, timed with '
        '`timeit` (us per call); over 1e6 samples of every input (M samples/s, no target). '
        '"before" is the same formulas on the whole arrays at once instead of in blocks of '
        f'{model._BLOCK} samples; the results agree (largest difference of any '
        f'field {difference:.1e} of its largest value). The floor is what writing the 25 '
        'output values of a sample into fresh memory costs alone; "into reused outputs" '
        'writes into the same arrays each time (`out=`), which takes no fresh memory.',
        "- hotpath: the node's subscription callback called in-process with serialized inputs "
        '(no DDS delivery): "callback" encodes and publishes all five outputs as if each had a '
        'subscriber (and computes the whole solution), "output_joint_states subscribed" is the '
        'node as the DDS benchmark runs it (one encode and publish, the output state alone '
        'from the model), "no output subscribed" is the node when nothing subscribes (lazy '
        'publishing skips every encode and publish, and the model); then its parts one by one.',
        '- dds: the node (`python -m ujoint_ros.node`) and the bare relay (`benchmarks/relay.py`,'
        ' same input thread beside a SingleThreadedExecutor, same QoS: reliable, depth '
        f'{QOS_DEPTH}) '
        'each in its own process, a second relay whose subscription is on the executor '
        "(`--loop executor`, a plain rclpy node) and a third on rclpy's EventsExecutor "
        "(`--loop events`, rclpy's cheapest loop; 1 kHz only), "
        'driven by `benchmarks/driver.py` in a process of its own. CPU: psutil `cpu_times()` '
        'of the subject over the 1 kHz run (split into windows; median). Latency: from each '
        "input's publish to the receipt of its `output_joint_states`, both on the driver's "
        'monotonic clock, '
        'matched by stamp. Rate: steps of a few seconds each, counting inputs whose output never '
        'came. Machine noise: how late the driver itself sent its 1 kHz inputs against their '
        'deadlines (a stall of the whole machine shows there first); when it is as large as '
        'the latency p99, the p99 measures the machine, not the subject. "with pin_to_cpu:=1": '
        'the node with every thread on CPU 1 (1 kHz only). "with the Fast DDS '
        'profile": the node and the relay again, each with `FASTRTPS_DEFAULT_PROFILES_FILE` '
        'set to `config/fastdds_profile.xml` (the relay at 1 kHz only); the event thread row '
        "is the CPU of Fast DDS's `dds.ev` thread of the node over the 1 kHz run.",
        '- paired: `benchmarks/paired.py` runs two subjects at once, each in a namespace of its '
        'own, on the one 1 kHz input stream it publishes, and takes the ratio of their CPU '
        '(psutil `cpu_times()`) in each 3 s window, then the median: both see the same moments '
        'of the machine, so the ratio holds on a busy one, where the figures of the dds section '
        'move two- or threefold. It runs each pair twice, each subject started first once, and '
        'gives the geometric mean of the two ratios: which subject starts first shifts the '
        'ratio by a few percent.',
        '- replay: wall time of `python -m ujoint_ros.replay INPUT -o OUTPUT --force` on a '
        'generated bag, beside a `python -c` that iterates the same file with '
        '`mcap.reader.make_reader(...).iter_messages()` (no decoding).',
    ]
    return '\n'.join(lines) + '\n'


def main(argv=None):
    """Run the selected sections, print the table, write the results."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--only', nargs='+',
                        choices=('model', 'hotpath', 'dds', 'paired', 'replay'),
                        default=['model', 'hotpath', 'dds', 'paired', 'replay'],
                        help='sections to run')
    parser.add_argument('--repeats', type=int, default=5, help='runs per model figure')
    parser.add_argument('--samples', type=int, default=1_000_000, help='vectorized samples')
    parser.add_argument('--cpu-duration', type=float, default=30.0,
                        help='seconds at 1 kHz for the CPU and latency figures')
    parser.add_argument('--step-duration', type=float, default=3.0,
                        help='seconds per input-rate step')
    parser.add_argument('--rates', type=float, nargs='+',
                        default=[1000, 2000, 3000, 5000, 7000, 10000], help='inputs/s steps')
    parser.add_argument('--qos', choices=('reliable', 'best_effort'), default='reliable',
                        help='reliability of the node, the relay and the driver')
    parser.add_argument('--replay-messages', type=int, default=200_000, help='bag size')
    parser.add_argument('--replay-repeats', type=int, default=3, help='replay runs')
    parser.add_argument('--replay-args', default='', help='extra arguments for the replay')
    parser.add_argument('--no-write', action='store_true',
                        help='print only; leave results.md alone')
    parser.add_argument('--json', type=Path, default=None, metavar='PATH',
                        help='also write the raw results of every run here')
    args = parser.parse_args(argv)

    load_start = os.getloadavg()[0]
    date = datetime.datetime.now().astimezone().isoformat(timespec='seconds')
    rows, raw = [], {}
    sections = {'model': bench_model, 'hotpath': bench_hotpath, 'dds': bench_dds,
                'paired': bench_paired, 'replay': bench_replay}
    for name in ('model', 'hotpath', 'dds', 'paired', 'replay'):
        if name in args.only:
            section_rows, raw[name] = sections[name](args)
            rows += section_rows
    report = {
        'date': date,
        'command': shlex.join(['python', '-m', 'benchmarks.run', *(argv or sys.argv[1:])]),
        'duration_s': time.monotonic() - _started,
        'machine': machine(),
        'load_average': [load_start, os.getloadavg()[0]],
        'targets': TARGETS,
        'rows': rows,
        'raw': raw,
    }
    print(table(rows))
    progress(f'done in {report["duration_s"]:.0f} s')
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=1) + '\n')
        progress(f'wrote {args.json}')
    if not args.no_write:
        (HERE / 'results.md').write_text(markdown(report))
        progress(f'wrote {HERE / "results.md"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
