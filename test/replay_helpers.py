# SPDX-License-Identifier: Apache-2.0
"""Bags for the replay tests, the replay run as its command line, its outputs read three ways."""

import dataclasses
import math
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import get_typestore, Stores
from ujoint_ros import cdr, replay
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


def run_replay(capsys, *argv):
    """Run ``ujoint_replay`` in-process; return (exit code, stdout, stderr)."""
    code = replay.main([str(arg) for arg in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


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
