# SPDX-License-Identifier: Apache-2.0
"""
Fuzzing the live node's message path: drawn JointState messages, random bytes, truncations.

One installed node runs for the whole module (a domain of its own, configured joint ``drive``,
``max_stamp_gap`` 5 s). Each hypothesis example restarts the node's estimator (a parameter
change does that), publishes a batch, then a sentinel message whose answer on every output
topic says that the batch is done. The test then checks that the node is alive, that nothing
it published is non-finite, and that it answered exactly the good messages of the batch, as an
independent restatement of the input rules (below, not imported from the pipeline) decides.

The input rules, restated from ``ujoint_ros/pipeline.py`` (``input_joint`` set):

1. ``name`` and ``position`` non-empty, else dropped (empty).
2. ``len(position) == len(name)``; ``velocity`` and ``effort`` empty or as long as ``name``,
   else dropped (length_mismatch).
3. The configured joint among the names, else dropped (joint_missing); the FIRST occurrence is
   the one used when it appears more than once.
4. Its position finite, else dropped (non_finite_position).
5. A zero stamp (0 s, 0 ns) is replaced by the receive time; a stamp (in ns, sec * 1e9 +
   nanosec) equal to the previous one that got this far is dropped (duplicate_stamp).
6. A non-finite velocity or effort is ignored (the message is still answered); without a
   finite velocity the first sample after an estimator start is warm-up (no answer).
7. A stamp earlier than the previous one, or later by more than ``max_stamp_gap``, starts the
   estimator again (so the next velocity-less sample is warm-up).
8. Not a rule of the pipeline yet (see the report of this test): a finite velocity or effort
   beyond ``HUGE`` overflows the model. Such a message, and every one after such a velocity
   until the estimator starts again, may be answered or dropped; it must never come out as inf
   or nan.

Everything that passes is answered on ``output_joint_states``, ``cross_orientation`` and
``cross_wrench``, and also on the two shaft wrench topics when its effort is finite.
"""

import math
import random
import time

from dds import NodeProcess, Probe, RELIABLE_DEEP, ros_env
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from hypothesis import example, given, HealthCheck, settings, strategies as st
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
import stress

pytestmark = [pytest.mark.dds, pytest.mark.slow]
JOINT = 'drive'
MAX_GAP_NS = 5_000_000_000
BASE_NS = 1_000_000_000 * 1_000_000_000          # 2001-09-09: far from the wall clock
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1
UINT32_MAX = 2 ** 32 - 1
#: Velocity or effort magnitudes from which the model's outputs may overflow (omega1^2 alone
#: overflows above 1.3e154); a message with one may be dropped, not published non-finite.
HUGE = 1e100
SENTINEL_SEC = 1
ANSWERED_TOPICS = ('output_joint_states', 'cross_orientation', 'cross_wrench')
EFFORT_TOPICS = ('input_shaft_wrench', 'output_shaft_wrench')
OUTPUT_TYPES = {'output_joint_states': JointState, 'cross_orientation': QuaternionStamped,
                'cross_wrench': WrenchStamped, 'input_shaft_wrench': WrenchStamped,
                'output_shaft_wrench': WrenchStamped}
NAN, INF = float('nan'), float('inf')


class LiveNode:
    """The installed node and a probe on its domain; restarted if a test example killed it."""

    def __init__(self, colcon_install, domain_id, env, log_dir):
        self.command = [
            str(colcon_install / 'lib' / 'ujoint_ros' / 'ujoint_node'), '--ros-args',
            '--params-file', str(colcon_install / 'share' / 'ujoint_ros' / 'config' /
                                 'ujoint.yaml'),
            '-p', f'input_joint:={JOINT}', '-p', f'max_stamp_gap:={MAX_GAP_NS * 1e-9}']
        self.env = env
        self.log_dir = log_dir
        self.starts = 0
        self.deaths = []
        self.process = None
        self.probe = Probe(domain_id)
        self.outputs = {topic: self.probe.collect(msg_type, topic)
                        for topic, msg_type in OUTPUT_TYPES.items()}
        self.diagnostics = self.probe.collect(DiagnosticArray, '/diagnostics')
        self.publisher = self.probe.publisher(JointState, 'input_joint_states', RELIABLE_DEEP)
        self.sentinels = 0
        self.bandwidth = 20.0
        self.ensure_running()

    def ensure_running(self):
        """Start the node if it is not running (first call, or after it died)."""
        if self.process is not None and self.process.process.poll() is None:
            return
        if self.process is not None:
            self.deaths.append(self.process.output()[-3000:])
            self.process.__exit__()
        self.starts += 1
        self.process = NodeProcess(self.command, self.env,
                                   log_path=self.log_dir / f'node{self.starts}.log')
        self.sent_since_start = 0
        self.probe.wait_for_subscribers(self.publisher)
        self.probe.wait_for_publishers('/output_shaft_wrench')
        for topic in OUTPUT_TYPES:
            self.probe.wait_for_publishers('/' + topic)

    def alive(self):
        """Return whether the node process still runs."""
        return self.process.process.poll() is None

    def restart_estimator(self):
        """Change estimator_bandwidth: the pipeline forgets its stamps and estimator state."""
        self.bandwidth = 41.0 - self.bandwidth
        results = self.probe.set_parameters('/ujoint', {'estimator_bandwidth': self.bandwidth})
        assert results[0].successful, results[0].reason

    def publish(self, message):
        """Publish one message (or raw bytes) and count it."""
        self.publisher.publish(message)
        self.sent_since_start += 1

    def finish_batch(self, timeout=10.0):
        """Publish a sentinel; wait for its answer on every topic; return its (sec, nanosec)."""
        self.sentinels += 1
        # 1 ms apart, so that two sentinels in a row are never a case of their own.
        stamp = divmod(SENTINEL_SEC * 1_000_000_000 + self.sentinels * 1_000_000, 1_000_000_000)
        self.publish(joint_state([JOINT], [0.0], [1.0], [1.0], stamp))

        def answered():
            return all(self.outputs[topic] and key(self.outputs[topic][-1]) == stamp
                       for topic in OUTPUT_TYPES)

        done = self.probe.spin_until(lambda: answered() or not self.alive(), timeout)
        assert self.alive(), f'the node died:\n{self.process.output()[-4000:]}'
        assert done and answered(), f'no answer to the sentinel {stamp} in {timeout} s'
        return stamp

    def counts(self, timeout=5.0):
        """Wait for a /diagnostics report that counts every message sent; return its counts."""
        def report():
            for array in reversed(self.diagnostics):
                for status in array.status:
                    values = {kv.key: kv.value for kv in status.values}
                    if status.name == '/ujoint' and (
                            values.get('received') == str(self.sent_since_start)):
                        return {k: int(v) for k, v in values.items() if v.isdigit()}
            return None

        assert self.probe.spin_until(lambda: report() is not None, timeout), (
            f'no /diagnostics with received == {self.sent_since_start}')
        return report()

    def close(self):
        """Stop the node with SIGINT (exit code 0, no traceback expected) and the probe."""
        try:
            if self.alive():
                code = self.process.interrupt()
                output = self.process.output()
                assert code == 0 and 'Traceback' not in output, output
        finally:
            self.process.__exit__()
            self.probe.close()


@pytest.fixture(scope='module')
def live_node(colcon_install, colcon_install_env, tmp_path_factory, ros_domain_ids):
    """Return the module's :class:`LiveNode`; stop it at the end."""
    domain_id = ros_domain_ids.take()
    node = LiveNode(colcon_install, domain_id, ros_env(domain_id, colcon_install_env),
                    tmp_path_factory.mktemp('fuzz_node'))
    yield node
    node.close()


def key(message):
    """Return a message's header stamp as (sec, nanosec)."""
    return (message.header.stamp.sec, message.header.stamp.nanosec)


def joint_state(names, position, velocity, effort, stamp):
    """Return a JointState with these fields and header stamp (sec, nanosec)."""
    sec, nanosec = stamp
    # rclpy does not check the ranges; the serializer would wrap them.
    assert INT32_MIN <= sec <= INT32_MAX and 0 <= nanosec <= UINT32_MAX, stamp
    message = JointState(name=list(names), position=list(position), velocity=list(velocity),
                         effort=list(effort))
    message.header.stamp.sec, message.header.stamp.nanosec = sec, nanosec
    return message


# -- the rules, restated -----------------------------------------------------------------------

class Answer:
    """One expected answer: its stamp (None: the receive time), effort or not, certain or not."""

    def __init__(self, stamp, has_effort, certain):
        self.stamp = stamp
        self.has_effort = has_effort
        self.certain = certain

    def __repr__(self):
        return f'Answer({self.stamp}, effort={self.has_effort}, certain={self.certain})'


def finite(value):
    """Return whether ``value`` is a finite float."""
    return math.isfinite(value)


def expected_answers(messages, receive_ns):
    """
    Return the :class:`Answer` list for ``messages`` from a freshly restarted estimator.

    ``receive_ns(k)`` stands for the receive time of message k (only its order relative to the
    other stamps matters, and it is far from every drawn stamp).
    """
    answers = []
    last_stamp = None            # the last stamp that passed rule 5
    estimator_count = 0          # samples since the estimator (re)started
    tainted = False              # a huge velocity went into the estimator since its start
    for k, m in enumerate(messages):
        count = len(m.name)
        if count == 0 or len(m.position) == 0:
            continue
        if (len(m.position) != count or (len(m.velocity) and len(m.velocity) != count)
                or (len(m.effort) and len(m.effort) != count)):
            continue
        if JOINT not in m.name:
            continue
        index = list(m.name).index(JOINT)
        if not finite(m.position[index]):
            continue
        sec, nanosec = key(m)
        zero = (sec, nanosec) == (0, 0)
        stamp = receive_ns(k) if zero else sec * 1_000_000_000 + nanosec
        if stamp == last_stamp:
            continue
        restart = last_stamp is not None and not 0 < stamp - last_stamp <= MAX_GAP_NS
        last_stamp = stamp
        velocity = m.velocity[index] if len(m.velocity) else None
        if velocity is not None and not finite(velocity):
            velocity = None
        effort = m.effort[index] if len(m.effort) else None
        if effort is not None and not finite(effort):
            effort = None
        if restart:
            estimator_count, tainted = 0, False
        warm_up = velocity is None and estimator_count == 0
        estimator_count += 1
        tainted = tainted or (velocity is not None and abs(velocity) > HUGE)
        if warm_up:
            continue
        certain = not (tainted or (effort is not None and abs(effort) > HUGE))
        answers.append(Answer(None if zero else (sec, nanosec), effort is not None, certain))
    return answers


def match(outputs, answers, now_s):
    """Match the answers to the state outputs in order; return the answers that matched."""
    matched = []
    index = 0
    for answer in answers:
        if index < len(outputs):
            stamp = key(outputs[index])
            hit = (stamp == answer.stamp if answer.stamp is not None
                   else abs(stamp[0] - now_s) < 86400)
            if hit and len(outputs[index].effort) == int(answer.has_effort):
                matched.append(answer)
                index += 1
                continue
        assert not answer.certain, (
            f'no answer for {answer}; outputs {[key(m) for m in outputs]}')
    assert index == len(outputs), (
        f'outputs that answer no good input: {[key(m) for m in outputs[index:]]}')
    return matched


# -- strategies --------------------------------------------------------------------------------

NAMES = st.one_of(
    st.sampled_from([JOINT, 'other', 'wheel', '', 'dr\u00edve', '\u30c9\u30e9\u30a4\u30d6',
                     JOINT + ' ', JOINT.upper(), 'joint/\u03b1', '\U0001f697']),
    st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
            max_size=6))
VALUES = st.one_of(
    st.floats(-20.0, 20.0), st.floats(-20.0, 20.0),
    st.sampled_from([0.0, -0.0, NAN, INF, -INF, 1e300, -1e300, 5e-324, 2.2e-308,
                     1.7976931348623157e308, -1.7976931348623157e308, 3.0e6, -1e12]))
STAMP_KINDS = ('step',) * 6 + ('repeat', 'back', 'gap', 'zero', 'zero', 'max', 'min',
                               'nanosec_overflow')


@st.composite
def batches(draw):
    """
    Draw a list of 1..12 JointState messages over every field.

    Most messages are well formed (the configured joint present, arrays of consistent
    lengths), so that the answers are many and the stamp and value rules get exercised; the
    others have arrays of any length.
    """
    messages = []
    previous = BASE_NS + draw(st.integers(0, 10 ** 12))
    for _ in range(draw(st.integers(1, 12))):
        names = draw(st.lists(NAMES, max_size=4))
        if draw(st.integers(0, 3)):       # mostly with the configured joint
            names.insert(draw(st.integers(0, len(names))), JOINT)
        consistent = draw(st.integers(0, 3)) > 0

        def array(may_be_empty):
            if consistent:
                size = 0 if may_be_empty and draw(st.booleans()) else len(names)
            else:
                size = draw(st.sampled_from((len(names), 0, draw(st.integers(0, 5)))))
            return draw(st.lists(VALUES, min_size=size, max_size=size))

        position, velocity, effort = array(False), array(True), array(True)
        kind = draw(st.sampled_from(STAMP_KINDS))
        if kind == 'zero':
            stamp = (0, 0)
        elif kind == 'max':
            stamp = (INT32_MAX, draw(st.sampled_from((0, 1, 2, 999_999_999))))
        elif kind == 'min':
            stamp = (INT32_MIN, draw(st.sampled_from((0, 1, 2, 999_999_999))))
        elif kind == 'nanosec_overflow':
            stamp = (min(max(previous // 1_000_000_000, INT32_MIN), INT32_MAX),
                     draw(st.integers(1_000_000_000, UINT32_MAX)))
        else:
            step = {'step': st.one_of(st.sampled_from((1, 1_000, 1_000_000, 10_000_000)),
                                      st.integers(1, 100_000_000)),
                    'repeat': st.just(0),
                    'back': st.integers(-10 ** 10, -1),
                    'gap': st.integers(MAX_GAP_NS + 10 ** 9, 10 ** 12)}[kind]
            ns = min(max(previous + draw(step), INT32_MIN * 1_000_000_000),
                     INT32_MAX * 1_000_000_000)
            stamp = divmod(ns, 1_000_000_000)
        if stamp != (0, 0):
            previous = stamp[0] * 1_000_000_000 + stamp[1]
        messages.append(joint_state(names, position, velocity, effort, stamp))
    return messages


def _good(stamp, position=0.5, velocity=(2.0,), effort=(1.0,)):
    return joint_state([JOINT], [position], velocity, effort, stamp)


@settings(max_examples=60, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(messages=batches())
# Far from the origin of the estimator's time, 1 ns apart: the two stamps must stay distinct.
@example(messages=[_good((1_000_000_000, 0)), _good((INT32_MAX, 0)), _good((INT32_MAX, 1))])
# A velocity whose square overflows: the node may drop the message, never publish inf or nan.
@example(messages=[_good((1_000_000_000, 0)), _good((1_000_000_000, 1_000), velocity=(1e300,)),
                   _good((1_000_000_000, 2_000))])
@example(messages=[_good((1_000_000_000, 0), effort=(1.7976931348623157e308,))])
# Two finite positions whose difference overflows.
@example(messages=[_good((1_000_000_000, 0), position=1.7976931348623157e308, velocity=()),
                   _good((1_000_000_000, 1_000), position=-1.7976931348623157e308, velocity=()),
                   _good((1_000_000_000, 2_000))])
# The configured joint twice: the first occurrence is the one used.
@example(messages=[joint_state([JOINT, JOINT], [0.1, NAN], [1.0, 1.0], [], (1_000_000_000, 0)),
                   joint_state([JOINT, JOINT], [NAN, 0.1], [1.0, 1.0], [], (1_000_000_000, 5))])
def test_node_answers_exactly_the_good_messages_and_publishes_only_finite_values(
        live_node, messages):
    """Any batch: the node lives, publishes only finite values, answers every good message."""
    node = live_node
    node.ensure_running()
    node.restart_estimator()
    starts = {topic: len(received) for topic, received in node.outputs.items()}
    receive_ns = {}
    for k, message in enumerate(messages):
        receive_ns[k] = time.time_ns()
        node.publish(message)
        node.probe.spin_for(0.001)
    node.finish_batch()

    outputs = {topic: received[starts[topic]:-1] for topic, received in node.outputs.items()}
    bad = [(topic, key(m), field) for topic, received in outputs.items() for m in received
           for field in stress.non_finite_fields(m)]
    assert not bad, f'non-finite outputs: {bad}'
    states = outputs['output_joint_states']
    assert all(list(m.name) == ['output_shaft'] and len(m.position) == 1
               and len(m.velocity) == 1 for m in states)
    answers = match(states, expected_answers(messages, receive_ns.__getitem__), time.time())
    stamps = [key(m) for m in states]
    for topic in ANSWERED_TOPICS:
        assert [key(m) for m in outputs[topic]] == stamps, topic
    with_effort = [key(m) for m in states if len(m.effort)]
    for topic in EFFORT_TOPICS:
        assert [key(m) for m in outputs[topic]] == with_effort, topic
    assert len(answers) == len(states)


def serialized_size(frame_id, names, sizes):
    """
    Return the CDR size (bytes, 4-byte header included) of a JointState, computed by hand.

    Alignment counts from the byte after the header; a float64 array is 8-aligned before its
    first element only. ``sizes`` are the lengths of position, velocity, effort.
    """
    offset = 8                                        # stamp: int32 sec, uint32 nanosec
    for text in [frame_id, None, *names]:
        offset = (offset + 3) // 4 * 4
        if text is None:                              # the name count
            offset += 4
        else:
            offset += 4 + len(text.encode()) + 1
    for size in sizes:
        offset = (offset + 3) // 4 * 4 + 4
        if size:
            offset = (offset + 7) // 8 * 8 + 8 * size
    return 4 + offset


def test_malformed_cdr_is_counted_and_the_node_goes_on(live_node):
    """Random bytes, random bodies behind a CDR header, truncated messages: counted, survived."""
    node = live_node
    node.ensure_running()
    node.finish_batch()
    before = node.counts()
    starts = {topic: len(received) for topic, received in node.outputs.items()}
    rng = random.Random(20240611)

    def random_bytes(size):
        return bytes(rng.randrange(256) for _ in range(size))

    random_buffers = [random_bytes(rng.choice((1, 3, 15, 35, 200))) for _ in range(60)]
    # A buffer that starts with neither CDR header (00 00 big, 00 01 little endian) or is
    # shorter than the smallest JointState (36 bytes) can decode as nothing.
    certainly_bad = sum(1 for data in random_buffers
                        if len(data) < 36 or data[:2] not in (b'\x00\x00', b'\x00\x01'))
    behind_header = [b'\x00\x01\x00\x00' + random_bytes(rng.randrange(8, 160))
                     for _ in range(60)]
    names = [JOINT, 'x\u00e9']
    whole = serialize_message(joint_state(names, [0.3, 0.4], [1.0, 2.0], [3.0, 4.0], (5, 6)))
    size = serialized_size('', names, (2, 2, 2))
    assert len(whole) >= size
    truncated = [whole[:cut] for cut in range(1, size)]

    for data in random_buffers + behind_header + truncated:
        node.publish(data)
        node.probe.spin_for(0.002)
    node.restart_estimator()
    stamp = node.finish_batch()
    after = node.counts()

    delta = {k: after[k] - before.get(k, 0) for k in after
             if k.startswith(('dropped.', 'accepted'))}
    published = len(random_buffers) + len(behind_header) + len(truncated) + 1   # + sentinel
    assert after['received'] - before['received'] == published
    assert sum(delta.values()) == published, delta
    assert delta['dropped.malformed'] >= certainly_bad + len(truncated), delta
    assert node.alive() and stamp is not None
    bad = [(topic, key(m), field) for topic, received in node.outputs.items()
           for m in received[starts[topic]:] for field in stress.non_finite_fields(m)]
    assert not bad, bad
