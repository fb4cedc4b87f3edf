# SPDX-License-Identifier: Apache-2.0
"""
``make fixtures``: record the MCAP regression fixtures in ``test/fixtures`` from the live node.

For each scenario below, this:

1. writes the node's parameters file (a complete ``/**: ros__parameters`` file: every declared
   parameter, the scenario's values over the defaults); it becomes ``<name>.yaml`` once the
   recording is complete, together with the bag, so a failed run leaves the old pair alone;
2. starts the node as its own process, ``python -m ujoint_ros.node --ros-args --params-file
   <that file> [remaps]``, on ROS_DOMAIN_ID ``--domain-id`` (default 90) with
   ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, and waits for its ``ready:`` line;
3. from an in-process rclpy node, waits until every endpoint has matched in both directions
   (the node's subscription and the recorder's own one on each input publisher, the node's
   publisher on each output subscription, then half a second for the far sides to accept),
   plays the scripted inputs (rclpy JointState and String messages, reliable, depth 1000, one
   every ``--period`` s), and waits until every input and every output is in (the counts
   must be exact);
4. writes everything it received into ``<name>.mcap`` through :class:`ujoint_ros.bag.BagWriter`
   (zstd chunks): the input topic and any topics beside it, and the node's five outputs
   (``output_joint_states``, ``cross_orientation``, ``cross_wrench``, ``input_shaft_wrench``,
   ``output_shaft_wrench``). Log times are the receive times (rmw ``received_timestamp``, ns);
   publish times equal them (the send times would cost a few KiB per fixture and nothing reads
   them). ``/diagnostics`` is left out: its 1 Hz rates and ages depend on the wall clock, so no
   replay could reproduce it; markers are off.

``manifest.yaml`` lists the fixtures with what a replay needs besides the parameters file: the
namespace, the input topic, the node's ``--ros-args`` and the message counts. The inputs are
synthetic and deterministic (stamps from 1 700 000 000 s on a fixed grid), so recording again
gives the same messages; only the log times change.

Each fixture stays small (tens of KiB, asserted below 100 KiB by the tests): every input
answered costs about 250 to 300 bytes (six messages: 19 full doubles and six receive times,
about 150 to 200 bytes once zstd-compressed, plus 96 bytes of message index, which rosbags'
reader needs), on top of about 13 KiB of schemas and rosbag2 metadata: hence 200 inputs
(60 to 70 KiB) each.

Run ``make fixtures`` (or ``python tools/record_fixtures.py``) from the repository root;
``--only NAME`` records some of them. Tests never record; they replay these files. A developer's
tool, so not installed with the package; it records the node of this source tree.
"""

import argparse
import math
import os
from pathlib import Path
import sys
from typing import Callable, NamedTuple, Tuple

import numpy as np

_REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(_REPO_ROOT))   # the package of this tree, installed or not

from ujoint_ros.bag import BagWriter  # noqa: E402
from ujoint_ros.child_process import (  # noqa: E402
    child_environment, ChildProcess, keep_discovery_local)
from ujoint_ros.listener import Listener, reliable_qos  # noqa: E402
from ujoint_ros.parameters import defaults  # noqa: E402
from ujoint_ros.topics import OUTPUTS  # noqa: E402

#: Output topics of the node, relative to its namespace, with their message types.
OUTPUT_TOPICS = OUTPUTS
JOINT_STATE = 'sensor_msgs/msg/JointState'
STRING = 'std_msgs/msg/String'

#: First input stamp of every scenario (ns): 2023-11-14 22:13:20 UTC.
START_NS = 1_700_000_000 * 1_000_000_000
#: History depth of the recorder's publishers and subscriptions: no sample is ever replaced.
DEPTH = 1000
DEFAULT_DOMAIN_ID = 90
DEFAULT_PERIOD = 0.002
MANIFEST = 'manifest.yaml'
COUNTS_PER_REV = 4096


class Sample(NamedTuple):
    """One scripted message: topic, type, stamp (ns) and fields."""

    topic: str
    msgtype: str
    stamp_ns: int
    #: JointState: (names, positions, velocities, efforts); String: the text
    fields: object


class Scenario(NamedTuple):
    """One fixture: the node's parameters and arguments, and its scripted input."""

    name: str
    description: str
    #: parameter values over the defaults
    parameters: dict
    #: returns the samples in publish order
    samples: Callable[[], list]
    #: the node's namespace ('' or '/ns'); its outputs are published under it
    namespace: str = ''
    #: fully qualified input topic (where the node's input_joint_states is remapped to)
    input_topic: str = '/input_joint_states'
    #: inputs that get no output (the first of a stream without velocity is warm-up)
    warmup: int = 0

    def node_arguments(self) -> Tuple[str, ...]:
        """Return the node's ``--ros-args`` after the parameters file."""
        arguments = []
        if self.namespace:
            arguments += ['-r', f'__ns:={self.namespace}']
        if self.input_topic != self.resolve('input_joint_states'):
            arguments += ['-r', f'input_joint_states:={self.input_topic}']
        return tuple(arguments)

    def resolve(self, relative):
        """Return the fully qualified name of a topic of the node."""
        return f'{self.namespace}/{relative}'


def _stamps(rate_hz, count):
    """Return the stamps (int ns) of ``count`` samples at ``rate_hz`` from START_NS."""
    period_ns = round(1e9 / rate_hz)
    return [START_NS + k * period_ns for k in range(count)]


def _seconds(stamps):
    return (np.asarray(stamps, dtype=np.int64) - START_NS) * 1e-9


def _single_joint(stamps, position, velocity, effort, topic='/input_joint_states'):
    """Return single-joint JointState samples ('shaft'); velocity None leaves it out."""
    out = []
    for k, stamp in enumerate(stamps):
        out.append(Sample(topic, JOINT_STATE, stamp, (
            ['shaft'], [float(position[k])],
            [] if velocity is None else [float(velocity[k])],
            [] if effort is None else [float(effort[k])])))
    return out


def _wrap(angle):
    """Wrap angles (rad) into [-pi, pi), as many encoders report them."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def constant_speed_samples():
    """Return 200 samples at 250 Hz: 2 rev/s (4 pi rad/s), 2 N*m, 1.6 turns."""
    stamps = _stamps(250.0, 200)
    t = _seconds(stamps)
    omega = 4.0 * math.pi
    return _single_joint(stamps, omega * t, np.full_like(t, omega), np.full_like(t, 2.0))


def _smooth_step(t, start, duration):
    """Return (s, ds/dt, integral of s) of a cosine step from 0 at ``start`` to 1 (1/s)."""
    x = np.clip((t - start) / duration, 0.0, 1.0)
    s = 0.5 * (1.0 - np.cos(math.pi * x))
    ds = np.where((x > 0.0) & (x < 1.0), 0.5 * math.pi / duration * np.sin(math.pi * x), 0.0)
    integral = duration * (0.5 * x - np.sin(math.pi * x) / (2.0 * math.pi))
    integral = integral + np.maximum(t - start - duration, 0.0)
    return s, ds, integral


def startup_braking_samples():
    """
    Return 200 samples at 200 Hz: rest, a smooth start to 30 rad/s, a hold, braking, rest.

    Start 0.05-0.45 s, braking 0.6-0.9 s (cosine ramps: the acceleration is continuous, peak
    118 rad/s^2 up and 157 rad/s^2 down); the effort is a 0.8 N*m load plus 0.02 kg*m^2
    times the acceleration, negative while braking.
    """
    stamps = _stamps(200.0, 200)
    t = _seconds(stamps)
    top = 30.0
    up, d_up, i_up = _smooth_step(t, 0.05, 0.4)
    down, d_down, i_down = _smooth_step(t, 0.6, 0.3)
    omega = top * (up - down)
    epsilon = top * (d_up - d_down)
    phi = top * (i_up - i_down)
    return _single_joint(stamps, phi, omega, 0.8 + 0.02 * epsilon)


def reversal_samples():
    """Return 200 samples at 250 Hz: omega = 12 cos(pi t / 0.8 s), through zero at 0.4 s."""
    stamps = _stamps(250.0, 200)
    t = _seconds(stamps)
    period = 0.8
    omega = 12.0 * np.cos(math.pi * t / period)
    phi = 12.0 * period / math.pi * np.sin(math.pi * t / period)
    return _single_joint(stamps, phi, omega, np.full_like(t, 1.5))


def aligned_samples():
    """Return 200 samples at 250 Hz: omega = 8 + 2 sin(4 pi t) rad/s, a varying torque."""
    stamps = _stamps(250.0, 200)
    t = _seconds(stamps)
    w = 4.0 * math.pi
    omega = 8.0 + 2.0 * np.sin(w * t)
    phi = 8.0 * t + 2.0 / w * (1.0 - np.cos(w * t))
    return _single_joint(stamps, phi, omega, 1.0 + 0.3 * np.cos(w * t))


def steep_samples():
    """Return 200 samples at 200 Hz: 1.25 rev/s, 2 N*m, positions wrapped into [-pi, pi)."""
    stamps = _stamps(200.0, 200)
    t = _seconds(stamps)
    omega = 2.5 * math.pi
    return _single_joint(stamps, _wrap(omega * t), np.full_like(t, omega),
                         np.full_like(t, 2.0))


def encoder_samples():
    """
    Return 200 samples at 1 kHz of a 4096-count/rev encoder, no velocity, 1.5 N*m.

    The true speed is 36 + 6 sin(5 pi t) rad/s (1.2 turns); the position is the count below
    the true angle times 2 pi / 4096 (steps of 1.53 mrad, about 23 to 27 counts per sample).
    """
    stamps = _stamps(1000.0, 200)
    t = _seconds(stamps)
    w = 5.0 * math.pi
    phi = 36.0 * t + 6.0 / w * (1.0 - np.cos(w * t))
    step = 2.0 * math.pi / COUNTS_PER_REV
    counts = np.floor(phi / step + 1e-9)
    return _single_joint(stamps, counts * step, None, np.full_like(t, 1.5))


def multi_joint_samples():
    """
    Return /joint_states with three joints at 200 Hz and two topics beside it.

    /joint_states (160 samples): wheel_left, drive_shaft, wheel_right with positions,
    velocities and efforts; the drive shaft turns at 15 + 4 sin(2.5 pi t) rad/s. Beside it:
    /arm/joint_states at 40 Hz, a JointState that also names a ``drive_shaft`` (the node must
    not listen to it), and /chatter (std_msgs/String) at 10 Hz.
    """
    stamps = _stamps(200.0, 160)
    t = _seconds(stamps)
    w = 2.5 * math.pi
    omega = 15.0 + 4.0 * np.sin(w * t)
    phi = 15.0 * t + 4.0 / w * (1.0 - np.cos(w * t))
    wheel = 0.25 * omega
    samples = [Sample('/joint_states', JOINT_STATE, stamp, (
        ['wheel_left', 'drive_shaft', 'wheel_right'],
        [float(0.25 * phi[k]), float(phi[k]), float(-0.25 * phi[k])],
        [float(wheel[k]), float(omega[k]), float(-wheel[k])],
        [0.3, float(1.2 + 0.2 * math.sin(w * t[k])), -0.3])) for k, stamp in enumerate(stamps)]
    arm_stamps = _stamps(40.0, 32)
    samples += [Sample('/arm/joint_states', JOINT_STATE, stamp + 1_000_000, (
        ['drive_shaft', 'elbow'], [0.5 + 0.01 * k, -0.2], [0.5, 0.0], [4.0, 0.1]))
        for k, stamp in enumerate(arm_stamps)]
    samples += [Sample('/chatter', STRING, stamp + 2_000_000, f'arm and axle running, {k}')
                for k, stamp in enumerate(_stamps(10.0, 8))]
    samples.sort(key=lambda sample: sample.stamp_ns)
    return samples


def moving_bend_samples():
    """
    Return 200 samples at 250 Hz of a shaft whose bend moves: 'prop_shaft' and 'bend'.

    The input turns at 4 pi + 2 sin(5 t) rad/s with 1.5 + 0.5 cos(3 t) N*m; the bend is
    25 + 10 sin(2 pi 2.5 t) deg. Both joints carry positions, velocities and efforts, but the
    bend's velocity is NaN in the second half: there the node estimates alpha-dot.
    """
    stamps = _stamps(250.0, 200)
    t = _seconds(stamps)
    omega = 4.0 * math.pi + 2.0 * np.sin(5.0 * t)
    phi = 4.0 * math.pi * t + 0.4 * (1.0 - np.cos(5.0 * t))
    w = 2.0 * math.pi * 2.5
    alpha = math.radians(25.0) + math.radians(10.0) * np.sin(w * t)
    alpha_rate = np.where(np.arange(len(t)) < 100, math.radians(10.0) * w * np.cos(w * t),
                          math.nan)
    torque = 1.5 + 0.5 * np.cos(3.0 * t)
    return [Sample('/input_joint_states', JOINT_STATE, stamp, (
        ['prop_shaft', 'bend'], [float(phi[k]), float(alpha[k])],
        [float(omega[k]), float(alpha_rate[k])], [float(torque[k]), 0.0]))
        for k, stamp in enumerate(stamps)]


SCENARIOS = (
    Scenario('constant_speed_30deg',
             'Constant input speed 4 pi rad/s at a = 30 deg, velocity and effort given.',
             {'shaft_angle': math.radians(30.0)}, constant_speed_samples),
    Scenario('startup_braking_30deg',
             'From rest to 30 rad/s, hold, brake to rest; a = 30 deg; velocity and effort.',
             {'shaft_angle': math.radians(30.0)}, startup_braking_samples),
    Scenario('reversal_40deg',
             'Speed 12 cos(pi t / 0.8 s) rad/s reverses through zero; a = 40 deg.',
             {'shaft_angle': math.radians(40.0)}, reversal_samples),
    Scenario('aligned_0deg',
             'Aligned shafts (a = 0): the output follows the input; varying speed and torque.',
             {'shaft_angle': 0.0}, aligned_samples),
    Scenario('steep_60deg',
             'a = 60 deg, yoke phase 0.25 rad, 1.25 rev/s, positions wrapped into [-pi, pi).',
             {'shaft_angle': math.radians(60.0), 'yoke_phase': 0.25}, steep_samples),
    Scenario('encoder_4096cpr',
             'A 4096-count/rev encoder read at 1 kHz, no velocity field: the estimator gives '
             'speed and acceleration; the first sample is warm-up.',
             {'shaft_angle': math.radians(30.0)}, encoder_samples, warmup=1),
    Scenario('multi_joint_remap',
             'Namespace /rear_axle, input remapped to a three-joint /joint_states '
             '(input_joint drive_shaft) beside /arm/joint_states and /chatter; a = 20 deg.',
             {'shaft_angle': math.radians(20.0), 'input_joint': 'drive_shaft'},
             multi_joint_samples, namespace='/rear_axle', input_topic='/joint_states'),
    Scenario('moving_bend_25deg',
             'A bend that moves, 25 +- 10 deg at 2.5 Hz, from the input joint "bend" '
             '(shaft_angle_joint); its velocity is given, then NaN (estimated).',
             {'shaft_angle': math.radians(25.0), 'input_joint': 'prop_shaft',
              'shaft_angle_joint': 'bend'}, moving_bend_samples),
)


# -- parameters and manifest files -------------------------------------------------------------

def _yaml_scalar(value):
    """Format one parameter value as YAML that rcl and PyYAML read back to the same value."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        # PyYAML (YAML 1.1) reads 1e-05 as a string: give every float a decimal point.
        if 'e' in text and '.' not in text.split('e')[0]:
            mantissa, exponent = text.split('e')
            text = f'{mantissa}.0e{exponent}'
        return text
    if isinstance(value, str):
        return '"' + value.replace('\\', '\\\\').replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_yaml_scalar(float(v)) for v in value) + ']'
    raise TypeError(f'cannot write parameter value {value!r}')


def parameters_text(scenario):
    """Return the complete parameters file of a scenario (every declared parameter)."""
    values = defaults()
    unknown = set(scenario.parameters) - set(values)
    if unknown:
        raise ValueError(f'{scenario.name}: unknown parameters {sorted(unknown)}')
    values.update(scenario.parameters)
    lines = [
        '# SPDX-License-Identifier: Apache-2.0',
        f'# Parameters the fixture {scenario.name}.mcap was recorded with; written by',
        '# `make fixtures` (python tools/record_fixtures.py). Replays must use this file.',
        f'# {scenario.description}',
        '/**:',
        '  ros__parameters:',
    ]
    lines += [f'    {name}: {_yaml_scalar(value)}' for name, value in values.items()]
    return '\n'.join(lines) + '\n'


def manifest_entry(scenario, counts):
    """Return the manifest lines of one recorded fixture; ``counts`` maps topic -> messages."""
    inputs = sum(1 for s in scenario.samples() if s.topic == scenario.input_topic)
    lines = [
        f'  - name: {scenario.name}',
        f'    bag: {scenario.name}.mcap',
        f'    params_file: {scenario.name}.yaml',
        f'    description: {_yaml_scalar(scenario.description)}',
        f'    namespace: {_yaml_scalar(scenario.namespace)}',
        f'    input_topic: {scenario.input_topic}',
        '    node_arguments: [' + ', '.join(_yaml_scalar(a) for a in scenario.node_arguments())
        + ']',
        f'    inputs: {inputs}',
        f'    outputs: {inputs - scenario.warmup}',
        '    message_counts:',
    ]
    lines += [f'      {topic}: {count}' for topic, count in sorted(counts.items())]
    return lines


def write_manifest(directory, entries):
    """Write manifest.yaml from the entries of :func:`manifest_entry`, in scenario order."""
    lines = [
        '# SPDX-License-Identifier: Apache-2.0',
        '# The regression fixtures: how each was recorded from the live node. Written by',
        '# `make fixtures` (python tools/record_fixtures.py); do not edit by hand.',
        '# namespace / node_arguments: the node ran as `python -m ujoint_ros.node --ros-args',
        '# --params-file <params_file> <node_arguments>`; outputs are <namespace>/<topic>.',
        'fixtures:',
    ]
    for name in [s.name for s in SCENARIOS]:
        lines += entries.get(name, [])
    (Path(directory) / MANIFEST).write_text('\n'.join(lines) + '\n', encoding='utf-8')


def _read_manifest_entries(directory):
    """Return {name: manifest lines} of an existing manifest (kept for scenarios not re-run)."""
    path = Path(directory) / MANIFEST
    entries, current = {}, None
    if not path.is_file():
        return entries
    for line in path.read_text(encoding='utf-8').splitlines():
        if line.startswith('  - name: '):
            current = line.split(': ', 1)[1].strip()
            entries[current] = []
        if current is not None and line.startswith('  '):
            entries[current].append(line)
    return entries


# -- the node process ------------------------------------------------------------------------

class RecordingError(Exception):
    """A scenario could not be recorded completely; the message says what was missing."""


# -- recording -------------------------------------------------------------------------------

def _message(msgtype, sample):
    """Build the rclpy message of a :class:`Sample`."""
    if msgtype == STRING:
        from std_msgs.msg import String
        return String(data=sample.fields)
    from sensor_msgs.msg import JointState
    names, position, velocity, effort = sample.fields
    message = JointState(name=list(names), position=list(position), velocity=list(velocity),
                         effort=list(effort))
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(
        sample.stamp_ns, 1_000_000_000)
    return message


def _message_class(msgtype):
    if msgtype == STRING:
        from std_msgs.msg import String
        return String
    if msgtype == JOINT_STATE:
        from sensor_msgs.msg import JointState
        return JointState
    from geometry_msgs.msg import QuaternionStamped, WrenchStamped
    return {'geometry_msgs/msg/QuaternionStamped': QuaternionStamped,
            'geometry_msgs/msg/WrenchStamped': WrenchStamped}[msgtype]


class _Recorder(Listener):
    """
    The in-process rclpy node that plays a scenario's input and keeps everything it receives.

    It subscribes (raw, reliable, depth 1000) to every input topic and every output topic,
    and publishes the inputs with the same QoS; ``received`` collects ``(topic, CDR bytes,
    receive time ns)`` in arrival order.
    """

    def __init__(self, domain_id, input_topics, output_topics):
        super().__init__(domain_id, 'ujoint_fixture_recorder')
        qos = reliable_qos(DEPTH)
        self.received = []
        self.counts = dict.fromkeys([*input_topics, *output_topics], 0)
        self.subscriptions = {
            topic: self.subscribe(_message_class(msgtype), topic, self._keeper(topic), qos,
                                  raw=True)
            for topic, msgtype in [*input_topics.items(), *output_topics.items()]}
        self.publishers = {topic: self.publisher(_message_class(msgtype), topic, qos)
                           for topic, msgtype in input_topics.items()}

    def _keeper(self, topic):
        def keep(data, info):
            self.received.append((topic, data, info['received_timestamp']))
            self.counts[topic] += 1
        return keep

    def wait_for_matches(self, input_topic, timeout=20.0):
        """
        Wait until discovery is complete both ways; raise RecordingError if it is not.

        Each input publisher must be matched by the recorder's own subscription (and by the
        node's on the input topic), each subscription by exactly one publisher; then half a
        second lets the far side of every match accept it too.
        """
        publishers = [(p, 2 if t == input_topic else 1) for t, p in self.publishers.items()]
        subscriptions = [(s, 1) for s in self.subscriptions.values()]
        if not self.wait_for_match(publishers, subscriptions, timeout, settle=0.0):
            raise RecordingError(
                f'discovery incomplete after {timeout} s: '
                + ', '.join(f'{t}: {p.get_subscription_count()} subscribers'
                            for t, p in self.publishers.items()) + '; '
                + ', '.join(f'{t}: {s.get_publisher_count()} publishers'
                            for t, s in self.subscriptions.items()))
        crowded = [t for t, s in self.subscriptions.items() if s.get_publisher_count() > 1]
        if crowded:
            raise RecordingError(f'more than one publisher on {crowded}: another process uses '
                                 'this domain; pick another with --domain-id')
        self.spin_for(0.5)

    def play(self, samples, period):
        """Publish the samples in order, processing callbacks for ``period`` s after each."""
        messages = [(self.publishers[s.topic], _message(s.msgtype, s)) for s in samples]
        for publisher, message in messages:
            publisher.publish(message)
            self.spin_for(period)


def _topics(scenario, samples):
    """Return ({input topic: type}, {output topic: type}, {topic: expected message count})."""
    inputs = {}
    for sample in samples:
        inputs.setdefault(sample.topic, sample.msgtype)
    outputs = {scenario.resolve(name): msgtype for name, msgtype in OUTPUT_TOPICS}
    want = {topic: sum(1 for s in samples if s.topic == topic) for topic in inputs}
    want.update({topic: want[scenario.input_topic] - scenario.warmup for topic in outputs})
    return inputs, outputs, want


def play_and_record(scenario, params_file, domain_id, period=DEFAULT_PERIOD):
    """
    Run the node with ``params_file``, play the scenario, return what was received.

    Returns ``[(topic, CDR bytes, receive time ns)]`` in arrival order. Raises
    :class:`RecordingError` when a message is missing or extra, or the node fails.
    """
    samples = scenario.samples()
    input_topics, outputs, want = _topics(scenario, samples)
    command = [sys.executable, '-m', 'ujoint_ros.node', '--ros-args',
               '--params-file', str(params_file), *scenario.node_arguments()]
    node_process = ChildProcess(
        # The node runs from this source tree, whatever else is installed.
        command, child_environment(domain_id, source_tree=_REPO_ROOT), cwd=_REPO_ROOT,
        name='the node', error=RecordingError)
    recorder = None
    try:
        node_process.wait_for_output('ready:', 30.0)
        recorder = _Recorder(domain_id, input_topics, outputs)
        recorder.wait_for_matches(scenario.input_topic)
        recorder.play(samples, period)
        recorder.spin_until(lambda: all(recorder.counts[t] >= n for t, n in want.items()), 15.0)
        recorder.spin_for(0.3)   # anything extra would show up now
        if recorder.counts != want:
            raise RecordingError(f'received {recorder.counts}, expected {want}:\n'
                                 f'{node_process.output()}')
    finally:
        if recorder is not None:
            recorder.close()
        node_process.interrupt(15.0)   # killed after 15 s: its negative code is reported
        node_process.close()
        output, code = node_process.output(), node_process.process.returncode
    if code != 0 or 'Traceback' in output:
        raise RecordingError(f'the node exited with {code} after SIGINT:\n{output}')
    return recorder.received


def record(scenario, directory, domain_id, period=DEFAULT_PERIOD, log=print):
    """
    Record one scenario into ``directory``: ``<name>.mcap`` and ``<name>.yaml``.

    The parameters go to a hidden file that the node reads; only after a complete recording
    are the bag and the parameters file replaced, so that a failed recording leaves the
    previous pair as it was. Returns {topic: message count}.
    """
    directory = Path(directory)
    pending = directory / f'.{scenario.name}.yaml.recording'
    pending.write_text(parameters_text(scenario), encoding='utf-8')
    try:
        received = play_and_record(scenario, pending, domain_id, period)
        input_topics, outputs, _ = _topics(scenario, scenario.samples())
        bag_path = directory / f'{scenario.name}.mcap'
        node_depth = int(scenario.parameters.get('qos_depth', defaults()['qos_depth']))
        with BagWriter(bag_path, compression='zstd', overwrite=True) as writer:
            channels = {topic: writer.add_topic(topic, msgtype, 'reliable', DEPTH)
                        for topic, msgtype in input_topics.items()}
            channels.update({topic: writer.add_topic(topic, msgtype, 'reliable', node_depth)
                             for topic, msgtype in outputs.items()})
            counts = dict.fromkeys(channels, 0)
            for topic, data, log_time in received:
                writer.write(channels[topic], data, log_time)
                counts[topic] += 1
        os.replace(pending, directory / f'{scenario.name}.yaml')
    finally:
        pending.unlink(missing_ok=True)
    log(f'{bag_path}: {len(received)} messages, {bag_path.stat().st_size / 1024:.1f} KiB')
    return counts


def build_parser():
    """Return the command-line parser of ``python tools/record_fixtures.py``."""
    parser = argparse.ArgumentParser(
        prog='python tools/record_fixtures.py',
        description='Record the MCAP regression fixtures from the live node (make fixtures).')
    parser.add_argument('--output-dir', type=Path, default=_REPO_ROOT / 'test' / 'fixtures',
                        help='where the .mcap, .yaml and manifest.yaml go (default: '
                        '%(default)s)')
    parser.add_argument('--domain-id', type=int, default=DEFAULT_DOMAIN_ID,
                        help='ROS_DOMAIN_ID of the node and the recorder (default: '
                        '%(default)s); discovery stays on localhost')
    parser.add_argument('--period', type=float, default=DEFAULT_PERIOD,
                        help='seconds between two published inputs (default: %(default)s)')
    parser.add_argument('--only', action='append', metavar='NAME',
                        choices=[s.name for s in SCENARIOS],
                        help='record only this scenario (repeatable); the others stay')
    return parser


def main(argv=None):
    """Record every scenario (or those of ``--only``); return the exit code."""
    args = build_parser().parse_args(argv)
    if not 0 <= args.domain_id <= 232:
        print(f'--domain-id must be in [0, 232], got {args.domain_id}', file=sys.stderr)
        return 2
    # Before rclpy starts anything: loopback discovery only.
    keep_discovery_local(os.environ)
    directory = args.output_dir
    directory.mkdir(parents=True, exist_ok=True)
    entries = _read_manifest_entries(directory)
    chosen = [s for s in SCENARIOS if not args.only or s.name in args.only]
    for scenario in chosen:
        try:
            counts = record(scenario, directory, args.domain_id, args.period)
        except RecordingError as error:
            print(f'{scenario.name}: {error}', file=sys.stderr)
            write_manifest(directory, entries)
            return 1
        entries[scenario.name] = manifest_entry(scenario, counts)
    write_manifest(directory, entries)
    return 0


if __name__ == '__main__':
    sys.exit(main())
