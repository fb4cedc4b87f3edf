# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay`` gives, offline, what the live node publishes for the same input.

Input bags are made in ``tmp_path`` with BagWriter and ``cdr.encode_joint_state``. The reference
decodes the input with rosbags (not ``ujoint_ros.cdr``) and feeds it message by message through
:class:`JointPipeline` with its float model: the node's own path. Every bag the replay writes is
opened with rosbags ``AnyReader`` (it reads a bare ``.mcap``), with the mcap library's reader
with CRC validation and with Foxglove's ``mcap-ros2-support`` decoder, and compared by decoded
fields, never by bytes.
"""

import dataclasses
import math
import os
from pathlib import Path
import re

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import get_typestore, Stores
from ujoint_ros import cdr, replay, replay_engine
from ujoint_ros.bag import BagWriter
from ujoint_ros.parameters import check_parameters, config_path, load_params_file
from ujoint_ros.pipeline import DROP_MALFORMED, JointPipeline
from ujoint_ros.urdf_joints import CrossJointState, joint_names
import yaml

T0 = 1_717_000_000_000_000_000   # ns, a log time in 2024
PERIOD = 1_000_000               # ns, 1 kHz
JOINT_STATE = 'sensor_msgs/msg/JointState'
OUTPUTS = ('/output_joint_states', '/cross_orientation', '/cross_wrench',
           '/input_shaft_wrench', '/output_shaft_wrench', '/cross_joint_states')
#: Tolerances of the vectorized model against the node's float path (rad, rad/s, unit
#: quaternion; torques relative to the peak torque of the run).
ANGLE_TOLERANCE = 1e-12
TORQUE_TOLERANCE = 1e-9
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


# -- making input bags ----------------------------------------------------------------------------

def joint_state(t_ns, names, position, velocity=(), effort=(), frame_id=''):
    """Return the CDR bytes of a JointState stamped ``t_ns`` (int ns)."""
    sec, nanosec = divmod(t_ns, 1_000_000_000)
    return cdr.encode_joint_state(sec, nanosec, frame_id, list(names), list(position),
                                  list(velocity), list(effort))


def shaft_motion(count, rng, speed=10.0, wobble=3.0):
    """Return (t_ns, phi1, omega1, torque1) of a shaft at ``speed`` +- ``wobble`` rad/s, 1 kHz."""
    t = np.arange(count) * 1e-3
    phase = rng.uniform(0.0, 2.0 * math.pi)
    phi = speed * t + wobble / (2.0 * math.pi * 2.0) * np.sin(2.0 * math.pi * 2.0 * t + phase)
    omega = speed + wobble * np.cos(2.0 * math.pi * 2.0 * t + phase)
    torque = 2.0 + 0.5 * np.sin(2.0 * math.pi * 0.7 * t) + rng.normal(0.0, 0.01, count)
    stamps = T0 + np.arange(count, dtype=np.int64) * PERIOD
    return stamps.tolist(), phi.tolist(), omega.tolist(), torque.tolist()


def write_bag(path, messages, topics=None, **writer_options):
    """
    Write ``messages`` [(topic, data, log_time ns[, publish_time ns])] with BagWriter.

    ``topics`` maps topic -> message type (default: every topic a JointState).
    """
    topics = dict(topics or {})
    with BagWriter(path, **writer_options) as writer:
        channels = {}
        for message in messages:
            topic = message[0]
            if topic not in channels:
                channels[topic] = writer.add_topic(topic, topics.get(topic, JOINT_STATE))
            writer.write(channels[topic], *message[1:])
        for topic, msgtype in topics.items():
            if topic not in channels:
                writer.add_topic(topic, msgtype)
    return path


def single_joint_bag(path, count, rng, velocity=True, effort=True, topic='/joint_states',
                     **writer_options):
    """Write a bag of ``count`` one-joint inputs; log times 0.2 ms after the stamps."""
    stamps, phi, omega, torque = shaft_motion(count, rng)
    messages = [(topic, joint_state(t, ['input_shaft'], [p], [w] if velocity else [],
                                    [m] if effort else []), t + 200_000)
                for t, p, w, m in zip(stamps, phi, omega, torque)]
    return write_bag(path, messages, **writer_options)


def params_file(path, **overrides):
    """Write a ros__parameters file: the package's config with ``overrides`` under /**."""
    document = yaml.safe_load(config_path().read_text())
    document['/**']['ros__parameters'].update(overrides)
    path.write_text(yaml.safe_dump(document))
    return path


# -- running the replay -------------------------------------------------------------------------

def run_replay(capsys, *argv):
    """Run ``ujoint_replay`` in-process; return (exit code, stdout, stderr)."""
    code = replay.main([str(arg) for arg in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def summary_counts(text, label):
    """Return {reason: count} of the summary line ``label`` ('dropped' or 'repaired')."""
    match = re.search(rf'^  {label} +(\d+)(?:: (.*))?$', text, re.MULTILINE)
    assert match, f'no {label} line in:\n{text}'
    counts = {}
    for item in (match.group(2) or '').split(', '):
        if item:
            reason, count = item.rsplit(' ', 1)
            counts[reason] = int(count)
    assert sum(counts.values()) == int(match.group(1))
    return counts


def summary_number(text, pattern):
    """Return the integer the regular expression ``pattern`` captures in the summary."""
    match = re.search(pattern, text, re.MULTILINE)
    assert match, f'{pattern!r} not in:\n{text}'
    return int(match.group(1))


# -- the reference: the node's float path -------------------------------------------------------

def reference(input_path, topic, values):
    """
    Return (expected outputs by topic, pipeline) for the inputs on ``topic``.

    Inputs are decoded by rosbags and fed one by one to JointPipeline with the float model, with
    the log time as the receive time, as the node does. Expected outputs are tuples
    ``(log_time, sec, nanosec, frame_id, payload)`` in input order.
    """
    joint, settings = check_parameters(values)
    pipeline = JointPipeline(joint, settings, values['input_joint'])
    expected = {name: [] for name in OUTPUTS}
    base, cross = values['base_frame'], values['cross_frame']
    cross_joints = CrossJointState(joint.shaft_angle, joint.yoke_phase)
    with AnyReader([Path(input_path)]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        for connection, log_time, raw in reader.messages(connections=connections):
            try:
                message = reader.deserialize(raw, connection.msgtype)
            except AnyReaderError:
                pipeline.drop(DROP_MALFORMED)
                continue
            stamp = message.header.stamp
            out = pipeline.process(stamp.sec, stamp.nanosec, list(message.name),
                                   message.position.tolist(), message.velocity.tolist(),
                                   message.effort.tolist(), log_time)
            if out is None:
                continue
            s = out.solution
            head = (log_time, out.sec, out.nanosec)
            effort = [] if s.output_torque is None else [s.output_torque]
            expected['/output_joint_states'].append(
                head + ('', ([values['output_joint']], [s.output_angle], [s.output_speed],
                             effort)))
            expected['/cross_orientation'].append(head + (base, tuple(s.cross_quaternion)))
            expected['/cross_wrench'].append(head + (cross, ((0.0,) * 3, s.cross_moment)))
            if s.output_torque is not None:
                expected['/input_shaft_wrench'].append(
                    head + (base, ((0.0,) * 3, s.input_shaft_moment)))
                expected['/output_shaft_wrench'].append(
                    head + (base, ((0.0,) * 3, s.output_shaft_moment)))
            position, velocity = cross_joints.of(out.phi1, s)
            expected['/cross_joint_states'].append(head + ('', (
                list(joint_names(values['urdf_prefix'])), list(position), list(velocity), [])))
    return expected, pipeline


def decoded_payload(msgtype, message):
    """Return the fields of a rosbags-decoded output as the reference lays them out."""
    if msgtype == JOINT_STATE:
        return (list(message.name), message.position.tolist(), message.velocity.tolist(),
                message.effort.tolist())
    if msgtype == 'geometry_msgs/msg/QuaternionStamped':
        q = message.quaternion
        return (q.x, q.y, q.z, q.w)
    force, torque = message.wrench.force, message.wrench.torque
    return ((force.x, force.y, force.z), (torque.x, torque.y, torque.z))


def read_with_anyreader(path):
    """Return {topic: [(log_time, sec, nanosec, frame_id, payload)]}, {topic: connection}."""
    found, connections = {}, {}
    with AnyReader([Path(path)]) as reader:
        for connection in reader.connections:
            connections[connection.topic] = connection
            found.setdefault(connection.topic, [])
        for connection, log_time, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp if hasattr(message, 'header') else None
            found[connection.topic].append(
                (log_time, stamp.sec if stamp else None, stamp.nanosec if stamp else None,
                 message.header.frame_id if stamp else None,
                 decoded_payload(connection.msgtype, message) if stamp else message))
    return found, connections


def read_with_mcap(path):
    """
    Read every message with the mcap library, checking every CRC; return them in file order.

    Returns [(topic, schema name, log_time, publish_time, rosbags-decoded message)] and the
    file's channels by topic.
    """
    messages, channels = [], {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        for channel in summary.channels.values():
            channels[channel.topic] = (channel, summary.schemas[channel.schema_id])
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            messages.append((channel.topic, schema.name, message.log_time, message.publish_time,
                             TYPESTORE.deserialize_cdr(message.data, schema.name)))
    return messages, channels


def plain_fields(value):
    """Return a decoded message (rosbags or mcap-ros2-support) as nested dicts and lists."""
    if dataclasses.is_dataclass(value):
        return {f.name: plain_fields(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not f.name.startswith('__')}   # rosbags' __msgtype__ is no field of ROS
    slots = getattr(type(value), '__slots__', None)
    if slots and not isinstance(value, (str, bytes)):
        return {name: plain_fields(getattr(value, name)) for name in slots}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain_fields(item) for item in value]
    return value


def read_with_mcap_ros2(path):
    """Return [(topic, log_time, publish_time, fields)] as mcap-ros2-support decodes them."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        return [(channel.topic, message.log_time, message.publish_time, plain_fields(decoded))
                for _, channel, message, decoded in
                reader.iter_decoded_messages(log_time_order=False)]


def assert_three_decoders_agree(path):
    """Foxglove's mcap-ros2-support decodes every message to rosbags' fields, in file order."""
    by_rosbags, _ = read_with_mcap(path)
    by_mcap_ros2 = read_with_mcap_ros2(path)
    assert len(by_mcap_ros2) == len(by_rosbags)
    for ours, theirs in zip(by_mcap_ros2, by_rosbags):
        assert ours[:3] == (theirs[0], theirs[2], theirs[3])
        assert ours[3] == plain_fields(theirs[4]), theirs[0]


def assert_outputs_match(output_path, expected, topics=OUTPUTS):
    """Compare the replay's outputs, read both ways, with the reference, field by field."""
    found, _ = read_with_anyreader(output_path)
    peak = max([abs(v) for rows in expected.values() for row in rows
                for v in _torques(row[4])] + [1e-300])
    for topic, reference_topic in zip(topics, OUTPUTS):
        rows, want = found.get(topic), expected[reference_topic]
        assert rows is not None, f'{topic} missing from {output_path}'
        assert len(rows) == len(want), f'{topic}: {len(rows)} messages, expected {len(want)}'
        for row, reference_row in zip(rows, want):
            assert row[:4] == reference_row[:4], (topic, row[:4], reference_row[:4])
            _assert_payload(topic, row[4], reference_row[4], peak)
    # The mcap library reads the same messages, CRCs checked, in log-time order in the file.
    messages, _ = read_with_mcap(output_path)
    log_times = [m[2] for m in messages]
    assert log_times == sorted(log_times)
    assert all(m[2] == m[3] for m in messages if m[0] in topics)
    by_topic = {}
    for topic, msgtype, log_time, _, message in messages:
        by_topic.setdefault(topic, []).append((log_time, msgtype, message))
    for topic in topics:
        rows = by_topic.get(topic, [])
        assert [r[0] for r in rows] == [r[0] for r in found[topic]]
        for (_, msgtype, message), anyreader_row in zip(rows, found[topic]):
            assert decoded_payload(msgtype, message) == anyreader_row[4]
    assert_three_decoders_agree(output_path)


def open_both_ways(path):
    """Read a bag the replay wrote with the mcap reader (CRCs checked) and with AnyReader."""
    messages, channels = read_with_mcap(path)
    found, connections = read_with_anyreader(path)
    assert set(channels) == set(connections)
    assert sum(len(rows) for rows in found.values()) == len(messages)
    return found


def _torques(payload):
    if len(payload) == 4 and isinstance(payload[0], list):   # JointState: the effort
        return payload[3]
    if len(payload) == 2:                                     # Wrench: the torque
        return payload[1]
    return ()


def _assert_payload(topic, actual, wanted, peak_torque):
    if topic.endswith('joint_states'):   # output_joint_states, cross_joint_states
        assert actual[0] == wanted[0]
        np.testing.assert_allclose(actual[1], wanted[1], rtol=0, atol=ANGLE_TOLERANCE)
        np.testing.assert_allclose(actual[2], wanted[2], rtol=0, atol=ANGLE_TOLERANCE)
        assert len(actual[3]) == len(wanted[3])
        np.testing.assert_allclose(actual[3], wanted[3], rtol=0,
                                   atol=TORQUE_TOLERANCE * peak_torque)
    elif topic.endswith('cross_orientation'):
        np.testing.assert_allclose(actual, wanted, rtol=0, atol=ANGLE_TOLERANCE)
    else:
        assert actual[0] == (0.0, 0.0, 0.0)
        np.testing.assert_allclose(actual[1], wanted[1], rtol=0,
                                   atol=TORQUE_TOLERANCE * peak_torque)


def default_values(**overrides):
    """Return the package config's parameter values with ``overrides``."""
    values = load_params_file(config_path())
    values.update(overrides)
    return values


# -- tests --------------------------------------------------------------------------------------

def test_replay_with_velocity_matches_the_node_path(tmp_path, capsys):
    rng = np.random.default_rng(11)
    bag = single_joint_bag(tmp_path / 'run.mcap', 1500, rng)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out)
    assert code == 0, stderr
    assert stderr == ''
    expected, pipeline = reference(bag, '/joint_states', default_values())
    assert pipeline.accepted == 1500   # a measured speed needs no warm-up
    assert_outputs_match(out, expected)
    assert summary_number(stdout, r'answered +(\d+) inputs') == 1500
    assert summary_number(stdout, r'wrote (\d+) outputs') == 6 * 1500
    assert summary_counts(stdout, 'dropped') == {}


def test_replay_of_positions_only_runs_the_estimator(tmp_path, capsys):
    rng = np.random.default_rng(12)
    bag = single_joint_bag(tmp_path / 'run.mcap', 1200, rng, velocity=False, effort=False)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out)
    assert code == 0, stderr
    expected, pipeline = reference(bag, '/joint_states', default_values())
    assert pipeline.drops['warmup'] == 1
    assert expected['/input_shaft_wrench'] == []   # no effort in, no shaft wrenches out
    assert_outputs_match(out, expected)
    found, _ = read_with_anyreader(out)
    assert found['/input_shaft_wrench'] == [] and found['/output_shaft_wrench'] == []
    assert all(row[4][3] == [] for row in found['/output_joint_states'])
    assert summary_counts(stdout, 'dropped') == {'warmup': 1}
    # omega2 / omega1 stays within [cos a, 1/cos a], and the summary says so.
    ratio = re.search(r'omega2/omega1 in \[([0-9.]+), ([0-9.]+)\]; cos a = ([0-9.]+), '
                      r'1/cos a = ([0-9.]+)', stdout)
    low, high, cos_a, inverse = (float(v) for v in ratio.groups())
    assert cos_a - 1e-6 <= low < high <= inverse + 1e-6
    assert cos_a == pytest.approx(math.cos(math.radians(30.0)), abs=1e-6)


def test_replay_picks_one_joint_of_many_beside_other_topics(tmp_path, capsys):
    rng = np.random.default_rng(13)
    stamps, phi, omega, torque = shaft_motion(900, rng)
    names = ['front_wheel', 'drive_shaft', 'steering']
    encode_orientation = cdr.QuaternionStampedEncoder('imu').encode
    string_type = TYPESTORE.types['std_msgs/msg/String']
    messages = []
    for k, (t, p, w, m) in enumerate(zip(stamps, phi, omega, torque)):
        messages.append(('/joint_states', joint_state(
            t, names, [0.1 * k, p, -0.2], [1.0, w, 0.0], [0.0, m, 0.5], frame_id='base'),
            t + 300_000))
        if k % 10 == 0:
            messages.append(('/imu/orientation', encode_orientation(
                *divmod(t, 1_000_000_000), 0.0, 0.0, math.sin(k), math.cos(k)), t + 100_000))
        if k % 100 == 0:
            status = TYPESTORE.serialize_cdr(string_type(data=f'lap {k}'),
                                             'std_msgs/msg/String')
            messages.append(('/status', bytes(status), t + 150_000))
    messages.sort(key=lambda message: message[2])
    bag = write_bag(tmp_path / 'robot.mcap', messages, {
        '/imu/orientation': 'geometry_msgs/msg/QuaternionStamped',
        '/status': 'std_msgs/msg/String'})
    params = params_file(tmp_path / 'params.yaml', input_joint='drive_shaft',
                         output_joint='propeller_shaft', base_frame='chassis',
                         cross_frame='spider', shaft_angle=0.4, yoke_phase=0.3)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out, '--params-file', params)
    assert code == 0, stderr
    values = default_values(input_joint='drive_shaft', output_joint='propeller_shaft',
                            base_frame='chassis', cross_frame='spider', shaft_angle=0.4,
                            yoke_phase=0.3)
    expected, pipeline = reference(bag, '/joint_states', values)
    assert pipeline.accepted == 900
    assert_outputs_match(out, expected)
    found, _ = read_with_anyreader(out)
    assert set(found) == set(OUTPUTS)   # outputs only: nothing of the input copied
    assert found['/output_joint_states'][0][4][0] == ['propeller_shaft']
    assert {row[3] for row in found['/cross_wrench']} == {'spider'}
    assert '900 inputs on /joint_states' in stdout


def test_replay_drops_and_repairs_bad_inputs_as_the_node_counts_them(tmp_path, capsys):
    rng = np.random.default_rng(14)
    stamps, phi, omega, torque = shaft_motion(400, rng)
    good = [joint_state(t, ['input_shaft'], [p], [w], [m])
            for t, p, w, m in zip(stamps, phi, omega, torque)]
    nan, inf = float('nan'), float('inf')
    t = stamps[150]
    bad = {
        100: joint_state(t + 1, ['input_shaft'], [1.0])[:20],              # malformed
        110: joint_state(t + 2, [], []),                                   # empty
        120: joint_state(t + 3, ['input_shaft'], [1.0, 2.0]),              # length mismatch
        130: joint_state(t + 4, ['a', 'b'], [1.0, 2.0]),                   # not single joint
        140: joint_state(t + 5, ['input_shaft'], [nan], [1.0]),            # non-finite position
        160: joint_state(stamps[159], ['input_shaft'], [phi[159]], [omega[159]]),  # duplicate
        170: joint_state(0, ['input_shaft'], [phi[170]], [omega[170]], [1.0]),     # zero stamp
        180: joint_state(stamps[180], ['input_shaft'], [phi[180]], [nan], [1.0]),  # NaN speed
        190: joint_state(stamps[190], ['input_shaft'], [phi[190]], [omega[190]], [inf]),
        200: joint_state(stamps[100], ['input_shaft'], [phi[200]], [omega[200]]),  # backwards
        300: joint_state(stamps[300] + 2_000_000_000, ['input_shaft'], [phi[300]]),  # gap
    }
    messages = []
    for k, data in enumerate(good):
        if k in bad:
            messages.append(('/joint_states', bad[k], stamps[k] + 500_000))
        messages.append(('/joint_states', data, stamps[k] + 600_000))
    bag = write_bag(tmp_path / 'bad_inputs.mcap', messages)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out)
    assert code == 0, stderr
    expected, pipeline = reference(bag, '/joint_states', default_values())
    assert_outputs_match(out, expected)
    # Every rule fired at least once, so the comparison below is not vacuous.
    assert set(pipeline.drops) >= {'malformed', 'empty', 'length_mismatch', 'not_single_joint',
                                   'non_finite_position', 'duplicate_stamp'}
    assert set(pipeline.repairs) >= {'zero_stamp', 'non_finite_velocity', 'non_finite_effort',
                                     'stamp_backwards', 'gap'}
    assert summary_counts(stdout, 'dropped') == dict(pipeline.drops)
    assert summary_counts(stdout, 'repaired') == dict(pipeline.repairs)
    assert summary_number(stdout, r'read +(\d+) messages') == len(messages)
    assert summary_number(stdout, r'answered +(\d+) inputs') == pipeline.accepted
    # The zero-stamped input is answered with its log time as the stamp.
    zero_log_time = stamps[170] + 500_000
    state_rows = read_with_anyreader(out)[0]['/output_joint_states']
    row = next(r for r in state_rows if r[0] == zero_log_time)
    assert (row[1], row[2]) == divmod(zero_log_time, 1_000_000_000)
    # The input with an infinite effort has no torque: no shaft wrench, no effort.
    log_time = stamps[190] + 500_000
    assert log_time not in [r[0] for r in read_with_anyreader(out)[0]['/input_shaft_wrench']]


def test_replay_streams_in_blocks_with_the_same_result(tmp_path, capsys, monkeypatch):
    rng = np.random.default_rng(15)
    stamps, phi, omega, torque = shaft_motion(1000, rng)
    # Efforts on some inputs only, so that blocks mix both kinds of JointState output.
    messages = [('/joint_states', joint_state(t, ['input_shaft'], [p], [],
                                              [m] if k % 7 else []), t + 1000)
                for k, (t, p, m) in enumerate(zip(stamps, phi, torque))]
    bag = write_bag(tmp_path / 'run.mcap', messages, chunk_size=4096)
    monkeypatch.setattr(replay_engine, 'BLOCK_SIZE', 97)
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out)
    assert code == 0, stderr
    expected, _ = reference(bag, '/joint_states', default_values())
    assert_outputs_match(out, expected)


def test_copy_input_copies_every_topic_unchanged(tmp_path, capsys):
    rng = np.random.default_rng(16)
    stamps, phi, omega, torque = shaft_motion(500, rng)
    encode_wrench = cdr.WrenchStampedEncoder('load_cell').encode
    messages = []
    for k, (t, p, w, m) in enumerate(zip(stamps, phi, omega, torque)):
        messages.append(('/joint_states', joint_state(t, ['input_shaft'], [p], [w], [m]),
                         t + 400_000, t + 100_000))
        if k % 5 == 0:
            messages.append(('/load', encode_wrench(*divmod(t, 1_000_000_000), 1.0, 2.0, 3.0,
                                                    float(k), 0.0, -1.0),
                             t + 400_000, t + 50_000))   # the same log time as an input
    bag = tmp_path / 'copy.mcap'
    with BagWriter(bag) as writer:
        joint_channel = writer.add_topic('/joint_states', JOINT_STATE, 'best_effort', 7)
        load_channel = writer.add_topic('/load', 'geometry_msgs/msg/WrenchStamped')
        writer.add_topic('/never_published', 'std_msgs/msg/String', depth=3)
        for topic, data, log_time, publish_time in messages:
            writer.write(joint_channel if topic == '/joint_states' else load_channel, data,
                         log_time, publish_time)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out, '--copy-input')
    assert code == 0, stderr
    expected, _ = reference(bag, '/joint_states', default_values())
    assert_outputs_match(out, expected)

    inputs, input_channels = read_with_mcap(bag)
    outputs, output_channels = read_with_mcap(out)
    copied = [m for m in outputs if m[0] not in OUTPUTS]
    assert [m[:4] for m in copied] == [m[:4] for m in inputs]   # topics, types and both times
    for (_, _, _, _, got), (_, _, _, _, want) in zip(copied, inputs):
        assert repr(got) == repr(want)   # every decoded field, arrays included
    for topic in ('/joint_states', '/load', '/never_published'):
        channel, schema = output_channels[topic]
        input_channel, input_schema = input_channels[topic]
        assert (schema.name, schema.encoding, schema.data) == (
            input_schema.name, input_schema.encoding, input_schema.data)
        assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == yaml.safe_load(
            input_channel.metadata['offered_qos_profiles'])
    # Each input comes before its outputs, with the same log time.
    order = [m[0] for m in outputs if m[2] == messages[0][2]]
    assert order == ['/joint_states', *OUTPUTS, '/load']
    assert f'copied {len(messages)} input messages' in stdout
    _, connections = read_with_anyreader(out)
    assert connections['/joint_states'].ext.offered_qos_profiles[0].depth == 7


def test_copy_input_refuses_a_bag_that_has_the_output_topics(tmp_path, capsys):
    # A bag recorded with the live node running holds its outputs too: copying it would put two
    # sources on one topic, unless the replay's outputs go under a namespace of their own.
    bag = write_bag(tmp_path / 'live.mcap', [
        ('/joint_states', joint_state(T0, ['input_shaft'], [0.0], [1.0]), T0),
        ('/cross_orientation', cdr.QuaternionStampedEncoder('b').encode(1, 0, 0., 0., 0., 1.),
         T0)], {'/cross_orientation': 'geometry_msgs/msg/QuaternionStamped'})
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out, '--copy-input')
    assert code == 1
    assert '/cross_orientation' in stderr and '--namespace' in stderr
    assert not out.exists()
    code, _, stderr = run_replay(capsys, bag, '-o', out, '--copy-input', '--namespace',
                                 'replayed')
    assert code == 0, stderr
    found = open_both_ways(out)
    assert len(found['/cross_orientation']) == len(found['/replayed/cross_orientation']) == 1


def test_namespace_qualifies_the_outputs_and_selects_its_parameters(tmp_path, capsys):
    rng = np.random.default_rng(18)
    bag = single_joint_bag(tmp_path / 'run.mcap', 300, rng, topic='/front/input_joint_states')
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'shaft_angle': 0.3, 'qos_depth': 250}},
        '/rear/ujoint': {'ros__parameters': {'shaft_angle': 0.5}},
    }))
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out, '--params-file', params,
                                 '--namespace', 'rear')
    assert code == 0, stderr
    topics = [f'/rear{name}' for name in OUTPUTS]
    expected, _ = reference(bag, '/front/input_joint_states',
                            default_values(shaft_angle=0.5, qos_depth=250))
    assert_outputs_match(out, expected, topics)
    _, channels = read_with_mcap(out)
    assert set(channels) == set(topics)
    for topic in topics:
        profiles = yaml.safe_load(channels[topic][0].metadata['offered_qos_profiles'])
        assert (profiles[0]['reliability'], profiles[0]['depth']) == ('reliable', 250)
    normalize = replay_engine.normalize_namespace
    assert normalize('/rear/') == normalize('rear') == '/rear'
    assert replay_engine.output_topics('/a/b').cross_wrench == '/a/b/cross_wrench'


@pytest.mark.parametrize('namespace', ['1rear', 'rear axle', 'a//b', 'a/-b'])
def test_an_invalid_namespace_is_a_usage_error(tmp_path, capsys, namespace):
    bag = single_joint_bag(tmp_path / 'run.mcap', 5, np.random.default_rng(19))
    code, stdout, stderr = run_replay(capsys, bag, '--namespace', namespace)
    assert code == 2
    assert 'invalid namespace' in stderr and 'Traceback' not in stderr
    assert not (tmp_path / 'run_ujoint.mcap').exists()


def test_the_input_topic_defaults_to_the_only_or_the_usual_joint_state_topic(tmp_path, capsys):
    t = T0
    data = joint_state(t, ['input_shaft'], [0.0], [1.0])
    cases = [
        (['/robot/joints'], '/robot/joints'),
        (['/joint_states', '/input_joint_states'], '/input_joint_states'),
        (['/arm/joint_states', '/joint_states'], '/joint_states'),
    ]
    for k, (topic_names, chosen) in enumerate(cases):
        bag = write_bag(tmp_path / f'case{k}.mcap',
                        [(name, data, t + i) for i, name in enumerate(topic_names)])
        code, stdout, stderr = run_replay(capsys, bag)
        assert code == 0, stderr
        assert f'1 inputs on {chosen}' in stdout
        found = open_both_ways(tmp_path / f'case{k}_ujoint.mcap')
        assert len(found['/cross_orientation']) == 1
    bag = write_bag(tmp_path / 'two.mcap', [('/a', data, t), ('/b', data, t + 1)])
    code, _, stderr = run_replay(capsys, bag)
    assert code == 1
    assert str(bag) in stderr and '/a, /b' in stderr and '--input-topic' in stderr
    code, stdout, stderr = run_replay(capsys, bag, '--input-topic', 'b', '--force')
    assert code == 0, stderr
    assert '1 inputs on /b' in stdout
    assert open_both_ways(tmp_path / 'two_ujoint.mcap')['/cross_wrench'][0][0] == t + 1


def test_the_output_goes_beside_the_input_by_default(tmp_path, capsys):
    rng = np.random.default_rng(20)
    bag = single_joint_bag(tmp_path / 'drive_test.mcap', 50, rng)
    code, _, stderr = run_replay(capsys, bag, '--quiet')
    assert code == 0, stderr
    assert len(open_both_ways(tmp_path / 'drive_test_ujoint.mcap')['/cross_wrench']) == 50
    # A rosbag2 directory: metadata.yaml as rosbag2 writes it, from the file's own record.
    directory = tmp_path / 'recording'
    directory.mkdir()
    single_joint_bag(directory / 'recording_0.mcap', 60, rng)
    with open(directory / 'recording_0.mcap', 'rb') as stream:
        # The last rosbag2 record: the writer's first one, on open, counts no messages yet.
        record = [m for m in make_reader(stream).iter_metadata() if m.name == 'rosbag2'][-1]
    metadata = yaml.safe_load(record.metadata['serialized_metadata'])
    (directory / 'metadata.yaml').write_text(
        yaml.safe_dump({'rosbag2_bagfile_information': metadata}))
    code, stdout, stderr = run_replay(capsys, directory)
    assert code == 0, stderr
    out = tmp_path / 'recording_ujoint.mcap'
    assert f'-> {out}' in stdout
    expected, _ = reference(directory, '/joint_states', default_values())
    assert_outputs_match(out, expected)
    assert sorted(p.name for p in directory.iterdir()) == ['metadata.yaml', 'recording_0.mcap']


def test_the_replay_refuses_to_overwrite(tmp_path, capsys):
    rng = np.random.default_rng(21)
    bag = single_joint_bag(tmp_path / 'run.mcap', 30, rng)
    original = bag.read_bytes()
    existing = tmp_path / 'existing.mcap'
    existing.write_bytes(b'keep me')
    link = tmp_path / 'link.mcap'
    link.symlink_to(bag)
    hard = tmp_path / 'hard.mcap'
    os.link(bag, hard)
    for target, force, problem in [
            (existing, (), 'already exists; pass --force'),
            (bag, ('--force',), 'is the input'),
            (tmp_path / '.' / 'run.mcap', ('--force',), 'is the input'),
            (link, ('--force',), 'is the input'),
            (hard, ('--force',), 'is the input'),
            (tmp_path, (), 'is a directory'),
            (tmp_path / 'no_such_dir' / 'out.mcap', (), 'no directory')]:
        code, _, stderr = run_replay(capsys, bag, '-o', target, *force)
        assert code == 1, (target, stderr)
        assert problem in stderr and stderr.count('\n') == 1, stderr
        assert 'Traceback' not in stderr
    assert bag.read_bytes() == original
    assert existing.read_bytes() == b'keep me'
    # A rosbag2 directory's own files are the input too.
    directory = tmp_path / 'bagdir'
    directory.mkdir()
    single_joint_bag(directory / 'bagdir_0.mcap', 10, rng)
    (directory / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': {
        'version': 9, 'storage_identifier': 'mcap', 'relative_file_paths': ['bagdir_0.mcap']}}))
    for name in ('bagdir_0.mcap', 'metadata.yaml'):
        code, _, stderr = run_replay(capsys, directory, '-o', directory / name, '--force')
        assert code == 1 and 'is the input' in stderr, stderr


def test_force_replaces_an_existing_output(tmp_path, capsys):
    rng = np.random.default_rng(22)
    bag = single_joint_bag(tmp_path / 'run.mcap', 40, rng)
    out = tmp_path / 'run_ujoint.mcap'
    out.write_bytes(b'an old, broken output')
    code, _, stderr = run_replay(capsys, bag, '--force', '--quiet')
    assert code == 0, stderr
    expected, _ = reference(bag, '/joint_states', default_values())
    assert_outputs_match(out, expected)


def test_quiet_prints_nothing_and_help_exits_zero(tmp_path, capsys):
    bag = single_joint_bag(tmp_path / 'run.mcap', 10, np.random.default_rng(23))
    assert run_replay(capsys, bag, '--quiet') == (0, '', '')
    assert len(open_both_ways(tmp_path / 'run_ujoint.mcap')['/output_joint_states']) == 10
    code, stdout, _ = run_replay(capsys, '--help')
    assert code == 0 and '--copy-input' in stdout
    code, _, stderr = run_replay(capsys, bag, '--no-such-option')
    assert code == 2 and 'usage:' in stderr


def test_progress_bar_goes_to_stderr_when_asked(tmp_path, capsys, monkeypatch):
    bag = single_joint_bag(tmp_path / 'run.mcap', 3000, np.random.default_rng(24))
    monkeypatch.setattr(replay_engine, 'PROGRESS_STEP', 500)
    monkeypatch.setenv('TQDM_MININTERVAL', '0')   # draw every update, however fast
    summary = replay_engine.replay(replay_engine.ReplaySettings(input_path=bag, progress=True))
    captured = capsys.readouterr()
    assert captured.out == ''
    assert 'ujoint_replay' in captured.err and '3.00k/3.00k' in captured.err
    assert summary.read == 3000 and summary.outputs_written == 6 * 3000
    assert summary.error is None
    expected, _ = reference(bag, '/joint_states', default_values())
    assert_outputs_match(tmp_path / 'run_ujoint.mcap', expected)
