# SPDX-License-Identifier: Apache-2.0
"""
The CDR codec against rclpy's own serializer, and on malformed buffers.

rclpy (rmw_fastrtps_cpp's typesupport) is the reference: our bytes are decoded with
``deserialize_message`` and its bytes with ours, and the decoded fields are compared (never the
bytes: rclpy leaves padding uninitialised). Serialization needs no DDS and no ``rclpy.init``.
"""

import math
import struct

from builtin_interfaces.msg import Time
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from hypothesis import example, given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from ujoint_ros import cdr

INT32_MIN, INT32_MAX, UINT32_MAX = -2 ** 31, 2 ** 31 - 1, 2 ** 32 - 1

# Derandomized (the same examples every run), bounded, and no example database in the tree.
SETTINGS = settings(derandomize=True, database=None, deadline=None, max_examples=150,
                    suppress_health_check=[HealthCheck.too_slow])

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
float_lists = st.lists(floats, max_size=20)
# Any Unicode but NUL (it ends a CDR string) and lone surrogates (they have no UTF-8 form).
texts = st.text(st.characters(exclude_characters='\x00', exclude_categories=('Cs',)),
                max_size=24)
secs = st.one_of(st.sampled_from([INT32_MIN, -1, 0, INT32_MAX]),
                 st.integers(INT32_MIN, INT32_MAX))
nanosecs = st.one_of(st.sampled_from([0, 999_999_999, UINT32_MAX]),
                     st.integers(0, UINT32_MAX))


def float_key(value):
    """Compare floats as the wire does: NaN equals NaN, and -0.0 differs from 0.0."""
    value = float(value)
    return 'nan' if math.isnan(value) else (value, math.copysign(1.0, value))


def float_keys(values):
    """Return the :func:`float_key` of each value."""
    return [float_key(value) for value in values]


def rclpy_joint_state(sec, nanosec, frame_id, names, position, velocity, effort):
    """Return an rclpy JointState with these fields."""
    message = JointState()
    message.header.stamp = Time(sec=sec, nanosec=nanosec)
    message.header.frame_id = frame_id
    message.name = list(names)
    message.position = list(position)
    message.velocity = list(velocity)
    message.effort = list(effort)
    return message


def assert_joint_state_equal(ours, message):
    """Assert that JointStateFields ``ours`` holds the fields of rclpy JointState ``message``."""
    assert (ours.sec, ours.nanosec) == (message.header.stamp.sec, message.header.stamp.nanosec)
    assert ours.frame_id == message.header.frame_id
    assert ours.name == list(message.name)
    assert float_keys(ours.position) == float_keys(message.position)
    assert float_keys(ours.velocity) == float_keys(message.velocity)
    assert float_keys(ours.effort) == float_keys(message.effort)


def stamp_of(message):
    """Return (sec, nanosec) of an rclpy stamped message."""
    return message.header.stamp.sec, message.header.stamp.nanosec


def quaternion_of(message):
    """Return the float keys of an rclpy QuaternionStamped's (x, y, z, w)."""
    q = message.quaternion
    return float_keys([q.x, q.y, q.z, q.w])


def wrench_of(message):
    """Return the float keys of an rclpy WrenchStamped's force then torque."""
    f, t = message.wrench.force, message.wrench.torque
    return float_keys([f.x, f.y, f.z, t.x, t.y, t.z])


# --------------------------------------------------------------------------------------------
# Against rclpy
# --------------------------------------------------------------------------------------------

@SETTINGS
@given(secs, nanosecs, texts, st.lists(texts, max_size=20), float_lists, float_lists,
       float_lists)
@example(0, 0, '', [], [], [], [])
@example(INT32_MAX, UINT32_MAX, 'ß→🙂', ['j'], [], [1.0], [])
def test_joint_state_decoder_reads_what_rclpy_serializes(
        sec, nanosec, frame_id, names, position, velocity, effort):
    """Our decoder reads rclpy-serialized JointStates of any shape, trailing slack included."""
    message = rclpy_joint_state(sec, nanosec, frame_id, names, position, velocity, effort)
    data = serialize_message(message)
    assert_joint_state_equal(cdr.decode_joint_state(data), message)
    assert isinstance(cdr.decode_joint_state(data).name, list)


@SETTINGS
@given(secs, nanosecs, texts, st.lists(texts, max_size=20), float_lists, float_lists,
       float_lists)
@example(INT32_MIN, 0, '', [], [], [], [])
@example(0, 0, 'é', ['a', 'bb', 'ccc'], [1.0], [], [float('nan'), -0.0])
def test_encode_joint_state_is_read_back_by_rclpy(
        sec, nanosec, frame_id, names, position, velocity, effort):
    """The rclpy deserializer reads encode_joint_state for any joint count and array lengths."""
    data = cdr.encode_joint_state(sec, nanosec, frame_id, names, position, velocity, effort)
    message = deserialize_message(data, JointState)
    expected = cdr.JointStateFields(sec, nanosec, frame_id, list(names), position, velocity,
                                    effort)
    assert_joint_state_equal(expected, message)


@SETTINGS
@given(texts, texts, secs, nanosecs, floats, floats, st.one_of(st.none(), floats))
@example('', '', 0, 0, 0.0, 0.0, None)
@example('base', 'ü' * 7, INT32_MIN, UINT32_MAX, float('inf'), float('nan'), -0.0)
def test_joint_state_encoder_is_read_back_by_rclpy(
        frame_id, joint_name, sec, nanosec, position, velocity, effort):
    """The rclpy deserializer reads the one-joint encoder, with and without an effort."""
    data = cdr.SingleJointStateEncoder(frame_id, joint_name).encode(
        sec, nanosec, position, velocity, effort)
    message = deserialize_message(data, JointState)
    expected = cdr.JointStateFields(sec, nanosec, frame_id, [joint_name], [position], [velocity],
                                    [] if effort is None else [effort])
    assert_joint_state_equal(expected, message)


@SETTINGS
@given(texts, secs, nanosecs, floats, floats, floats, floats)
@example('', INT32_MAX, UINT32_MAX, float('nan'), float('-inf'), -0.0, 1.0)
def test_quaternion_codec_agrees_with_rclpy(frame_id, sec, nanosec, x, y, z, w):
    """The rclpy deserializer reads our QuaternionStamped, and we read rclpy's."""
    data = cdr.QuaternionStampedEncoder(frame_id).encode(sec, nanosec, x, y, z, w)
    message = deserialize_message(data, QuaternionStamped)
    assert stamp_of(message) == (sec, nanosec)
    assert message.header.frame_id == frame_id
    assert quaternion_of(message) == float_keys([x, y, z, w])

    decoded = cdr.decode_quaternion_stamped(serialize_message(message))
    assert (decoded.sec, decoded.nanosec, decoded.frame_id) == (sec, nanosec, frame_id)
    assert float_keys([decoded.x, decoded.y, decoded.z, decoded.w]) == quaternion_of(message)


@SETTINGS
@given(texts, secs, nanosecs, st.lists(floats, min_size=6, max_size=6))
@example('abcde', INT32_MIN, 0, [float('nan'), 1.0, -0.0, float('inf'), 5.0, 6.0])
def test_wrench_codec_agrees_with_rclpy(frame_id, sec, nanosec, values):
    """The rclpy deserializer reads our WrenchStamped, and we read rclpy's."""
    data = cdr.WrenchStampedEncoder(frame_id).encode(sec, nanosec, *values)
    message = deserialize_message(data, WrenchStamped)
    assert stamp_of(message) == (sec, nanosec)
    assert message.header.frame_id == frame_id
    assert wrench_of(message) == float_keys(values)

    decoded = cdr.decode_wrench_stamped(serialize_message(message))
    assert (decoded.sec, decoded.nanosec, decoded.frame_id) == (sec, nanosec, frame_id)
    assert float_keys(decoded.force + decoded.torque) == wrench_of(message)
    assert len(decoded.force) == len(decoded.torque) == 3


@SETTINGS
@given(texts, secs, nanosecs, st.lists(floats, min_size=3, max_size=3))
def test_wrench_of_a_torque_alone_has_a_zero_force(frame_id, sec, nanosec, torque):
    """encode_torque (the node's shaft and cross moments) is rclpy's WrenchStamped, force 0."""
    data = cdr.WrenchStampedEncoder(frame_id).encode_torque(sec, nanosec, *torque)
    message = deserialize_message(data, WrenchStamped)
    assert stamp_of(message) == (sec, nanosec) and message.header.frame_id == frame_id
    assert wrench_of(message) == float_keys([0.0, 0.0, 0.0, *torque])


def test_frame_id_lengths_cover_every_padding():
    """Every amount of padding before the doubles is placed as rclpy expects."""
    # Frame ids of 0..8 bytes put the doubles after 0..7 padding bytes.
    for length in range(9):
        frame_id = 'f' * length
        data = cdr.QuaternionStampedEncoder(frame_id).encode(1, 2, 0.1, 0.2, 0.3, 0.4)
        assert quaternion_of(deserialize_message(data, QuaternionStamped)) == float_keys(
            [0.1, 0.2, 0.3, 0.4])
        data = cdr.WrenchStampedEncoder(frame_id).encode(1, 2, 1, 2, 3, 4, 5, 6)
        assert wrench_of(deserialize_message(data, WrenchStamped)) == float_keys(range(1, 7))
        for name_length in range(9):
            encoder = cdr.SingleJointStateEncoder(frame_id, 'n' * name_length)
            data = encoder.encode(1, 2, 3.0, 4.0, 5.0)
            message = deserialize_message(data, JointState)
            assert list(message.position) == [3.0] and list(message.effort) == [5.0]
            assert cdr.decode_joint_state(serialize_message(message)).velocity == (4.0,)


# --------------------------------------------------------------------------------------------
# encode_many
# --------------------------------------------------------------------------------------------

def random_columns(count, columns, seed):
    """Stamps with the int32/uint32 extremes first, then float64 columns with NaN and inf."""
    rng = np.random.default_rng(seed)
    sec = rng.integers(INT32_MIN, INT32_MAX, count, endpoint=True)
    nanosec = rng.integers(0, UINT32_MAX, count, endpoint=True).astype(np.uint32)
    sec[:2] = [INT32_MIN, INT32_MAX]
    nanosec[:2] = [0, UINT32_MAX]
    values = rng.standard_normal((columns, count)) * 10.0 ** rng.integers(-300, 300, (columns, 1))
    values[:, 2:6] = [np.nan, np.inf, -np.inf, -0.0]
    return sec, nanosec, list(values)


@pytest.mark.parametrize('with_effort', [False, True])
def test_joint_state_encode_many_equals_encode_loop(with_effort):
    """encode_many gives the messages a loop of encode gives, field for field."""
    encoder = cdr.SingleJointStateEncoder('ujoint_base', 'output_shaft')
    sec, nanosec, (position, velocity, effort) = random_columns(300, 3, seed=1)
    many = encoder.encode_many(sec, nanosec, position, velocity,
                               effort if with_effort else None)
    assert len(many) == 300
    for row, data in enumerate(many):
        single = encoder.encode(int(sec[row]), int(nanosec[row]), position[row], velocity[row],
                                effort[row] if with_effort else None)
        assert data == single
        ours, reference = (deserialize_message(b, JointState) for b in (data, single))
        assert_joint_state_equal(cdr.decode_joint_state(data), reference)
        assert_joint_state_equal(cdr.decode_joint_state(single), ours)
        assert stamp_of(ours) == (sec[row], nanosec[row])
        assert float_keys(ours.position) == [float_key(position[row])]
        assert len(ours.effort) == (1 if with_effort else 0)


def test_quaternion_encode_many_equals_encode_loop():
    """encode_many gives the messages a loop of encode gives, field for field."""
    encoder = cdr.QuaternionStampedEncoder('ujoint_base')
    sec, nanosec, columns = random_columns(300, 4, seed=2)
    many = encoder.encode_many(sec, nanosec, *columns)
    for row, data in enumerate(many):
        values = [column[row] for column in columns]
        single = encoder.encode(int(sec[row]), int(nanosec[row]), *values)
        ours, reference = (deserialize_message(b, QuaternionStamped) for b in (data, single))
        assert stamp_of(ours) == stamp_of(reference) == (sec[row], nanosec[row])
        assert quaternion_of(ours) == quaternion_of(reference) == float_keys(values)
        assert ours.header.frame_id == 'ujoint_base'


def test_wrench_encode_many_equals_encode_loop():
    """encode_many gives the messages a loop of encode gives, field for field."""
    encoder = cdr.WrenchStampedEncoder('cross')
    sec, nanosec, columns = random_columns(300, 6, seed=3)
    many = encoder.encode_many(sec, nanosec, *columns)
    for row, data in enumerate(many):
        values = [column[row] for column in columns]
        single = encoder.encode(int(sec[row]), int(nanosec[row]), *values)
        ours, reference = (deserialize_message(b, WrenchStamped) for b in (data, single))
        assert stamp_of(ours) == stamp_of(reference) == (sec[row], nanosec[row])
        assert wrench_of(ours) == wrench_of(reference) == float_keys(values)


def test_encode_many_of_nothing_is_an_empty_list():
    """Zero rows give no messages."""
    empty = np.zeros(0)
    stamps = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.uint32)
    assert cdr.SingleJointStateEncoder('', 'j').encode_many(*stamps, empty, empty) == []
    assert cdr.QuaternionStampedEncoder('').encode_many(*stamps, *[empty] * 4) == []
    assert cdr.WrenchStampedEncoder('').encode_many(*stamps, *[empty] * 6) == []


def test_encode_many_rejects_stamps_out_of_range_and_ragged_columns():
    """Stamps that do not fit int32/uint32 and columns of another length raise ValueError."""
    encoder = cdr.SingleJointStateEncoder('', 'j')
    ones = np.ones(2)
    with pytest.raises(ValueError, match='sec'):
        encoder.encode_many(np.array([0, 2 ** 31]), np.zeros(2, np.uint32), ones, ones)
    with pytest.raises(ValueError, match='nanosec'):
        encoder.encode_many(np.zeros(2, np.int64), np.array([-1, 0]), ones, ones)
    with pytest.raises(ValueError, match='velocity'):
        encoder.encode_many(np.zeros(2, np.int64), np.zeros(2, np.uint32), ones, np.ones(3))


# --------------------------------------------------------------------------------------------
# Encoder input checks
# --------------------------------------------------------------------------------------------

def test_encoders_refuse_a_nul_in_names_and_out_of_range_stamps():
    """A NUL in a string or a stamp outside int32/uint32 raises ValueError."""
    with pytest.raises(ValueError, match='NUL'):
        cdr.SingleJointStateEncoder('base', 'in\x00put')
    with pytest.raises(ValueError, match='NUL'):
        cdr.QuaternionStampedEncoder('ba\x00se')
    with pytest.raises(ValueError, match='NUL'):
        cdr.encode_joint_state(0, 0, '', ['a', '\x00'], [], [], [])
    with pytest.raises(ValueError):
        cdr.SingleJointStateEncoder('', 'j').encode(INT32_MAX + 1, 0, 0.0, 0.0)
    with pytest.raises(ValueError):
        cdr.WrenchStampedEncoder('').encode(0, -1, 0, 0, 0, 0, 0, 0)
    with pytest.raises(ValueError):
        cdr.encode_joint_state(0, UINT32_MAX + 1, '', [], [], [], [])


# --------------------------------------------------------------------------------------------
# Malformed buffers
# --------------------------------------------------------------------------------------------

DECODERS = {
    'JointState': cdr.decode_joint_state,
    'QuaternionStamped': cdr.decode_quaternion_stamped,
    'WrenchStamped': cdr.decode_wrench_stamped,
}


def valid_messages():
    """Return (type name, exact bytes) pairs without trailing slack, over many layouts."""
    messages = []
    for frame_id in ('', 'a', 'abcd', 'ujoint_base'):
        messages.append(('QuaternionStamped', cdr.QuaternionStampedEncoder(frame_id).encode(
            1, 2, 0.1, 0.2, 0.3, 0.4)))
        messages.append(('WrenchStamped', cdr.WrenchStampedEncoder(frame_id).encode(
            1, 2, 1, 2, 3, 4, 5, 6)))
        encoder = cdr.SingleJointStateEncoder(frame_id, 'output_shaft')
        messages.append(('JointState', encoder.encode(1, 2, 0.1, 0.2)))
        messages.append(('JointState', encoder.encode(1, 2, 0.1, 0.2, 0.3)))
        for names, lengths in ((['a', 'bc', 'def'], (3, 0, 2)), ([], (0, 0, 0)),
                               (['x'], (0, 1, 0)), (['é', 'ü'], (1, 2, 3))):
            arrays = [[float(i)] * count for i, count in enumerate(lengths)]
            messages.append(('JointState', cdr.encode_joint_state(5, 6, frame_id, names, *arrays)))
    return messages


@pytest.mark.parametrize('kind, data', valid_messages())
def test_decoder_rejects_every_truncation_of_a_valid_message(kind, data):
    """Every prefix of a valid message raises CdrError naming the type."""
    decode = DECODERS[kind]
    decode(data)
    for length in range(len(data)):
        with pytest.raises(cdr.CdrError, match=f'^{kind}: '):
            decode(data[:length])


@SETTINGS
@given(secs, nanosecs, texts, st.lists(texts, max_size=6), float_lists, float_lists,
       float_lists)
def test_decoder_rejects_truncated_rclpy_buffers(
        sec, nanosec, frame_id, names, position, velocity, effort):
    """Every prefix of an rclpy buffer shorter than the message proper raises CdrError."""
    # rclpy's buffers carry trailing slack; the message proper is as long as our encoding.
    data = serialize_message(
        rclpy_joint_state(sec, nanosec, frame_id, names, position, velocity, effort))
    exact = len(cdr.encode_joint_state(sec, nanosec, frame_id, names, position, velocity, effort))
    assert len(data) >= exact
    cdr.decode_joint_state(data[:exact])
    for length in range(exact):
        with pytest.raises(cdr.CdrError):
            cdr.decode_joint_state(data[:length])


@pytest.mark.parametrize('header', [b'\x00\x00\x00\x00', b'\x01\x00\x00\x00',
                                    b'\x00\x02\x00\x00', b'\x00\x03\x00\x00',
                                    b'\x01\x01\x00\x00', b'\xff\xff\xff\xff'])
@pytest.mark.parametrize('kind', sorted(DECODERS))
def test_decoder_rejects_a_wrong_encapsulation_header(header, kind):
    """Anything but CDR little-endian (00 01) raises CdrError at byte 0."""
    data = dict(valid_messages())[kind]
    with pytest.raises(cdr.CdrError, match='encapsulation header .* at byte 0'):
        DECODERS[kind](header + data[4:])


def test_decoder_checks_the_header_of_a_message_laid_out_as_the_last_one():
    """A buffer of the last message's size and names takes the reused layout; its header too."""
    data = cdr.encode_joint_state(1, 2, 'f', ['a'], [1.0], [2.0], [3.0])
    assert cdr.decode_joint_state(data).position == (1.0,)
    for header in (b'\x00\x00\x00\x00', b'\x00\x02\x00\x00', b'\x01\x01\x00\x00'):
        with pytest.raises(cdr.CdrError, match='encapsulation header .* at byte 0'):
            cdr.decode_joint_state(header + data[4:])
    again = cdr.encode_joint_state(3, 4, 'f', ['a'], [5.0], [6.0], [7.0])
    assert cdr.decode_joint_state(again) == (3, 4, 'f', ['a'], (5.0,), (6.0,), (7.0,))


def test_decoder_ignores_the_option_bytes_and_trailing_bytes():
    """Header option bytes and bytes after the message do not change the result."""
    data = cdr.encode_joint_state(1, 2, 'f', ['a'], [1.0], [2.0], [3.0])
    fields = cdr.decode_joint_state(data)
    assert cdr.decode_joint_state(data[:2] + b'\x00\x03' + data[4:]) == fields
    assert cdr.decode_joint_state(data + b'\xaa' * 7) == fields


def test_decoder_accepts_bytearray_and_memoryview_and_refuses_other_types():
    """Bytes-like buffers decode alike; an int is a TypeError, not a buffer of zeros."""
    data = cdr.encode_joint_state(1, 2, 'f', ['a'], [1.0], [2.0], [3.0])
    fields = cdr.decode_joint_state(data)
    assert cdr.decode_joint_state(bytearray(data)) == fields
    assert cdr.decode_joint_state(memoryview(data)) == fields
    with pytest.raises(TypeError):
        cdr.decode_joint_state(len(data))


def joint_state_with_counts(name_count=1, position_count=1):
    """Return a valid JointState with its name and position counts overwritten."""
    data = bytearray(cdr.encode_joint_state(0, 0, 'abc', ['j'], [1.0], [2.0], [3.0]))
    # Body layout: stamp 0..7, frame_id length 8, 'abc\0' 12..15, name count 16, name length
    # 20, 'j\0' 24..25, padding, position count 28; buffer offsets are 4 more.
    struct.pack_into('<I', data, 20, name_count)
    struct.pack_into('<I', data, 32, position_count)
    return bytes(data)


@pytest.mark.parametrize('count', [16, 1000, 2 ** 31, UINT32_MAX])
def test_decoder_rejects_a_huge_sequence_count_at_its_offset(count):
    """A count the buffer cannot hold raises CdrError at once, naming its offset."""
    with pytest.raises(cdr.CdrError, match=f'name count {count} at byte 20'):
        cdr.decode_joint_state(joint_state_with_counts(name_count=count))
    with pytest.raises(cdr.CdrError, match=f'position count {count} at byte 32'):
        cdr.decode_joint_state(joint_state_with_counts(position_count=count))


@pytest.mark.parametrize('length', [6, 1000, 2 ** 31, UINT32_MAX])
@pytest.mark.parametrize('kind', sorted(DECODERS))
def test_decoder_rejects_a_huge_frame_id_length(length, kind):
    """A frame_id length past the end raises CdrError naming byte 12."""
    data = bytearray(dict(valid_messages())[kind])
    struct.pack_into('<I', data, 12, length)
    with pytest.raises(cdr.CdrError, match=r'frame_id.* at byte 12'):
        DECODERS[kind](bytes(data))


def test_decoder_rejects_bad_strings_with_their_offsets():
    """Missing or early NUL, invalid UTF-8 and length 0 raise CdrError with the offset."""
    good = cdr.encode_joint_state(0, 0, 'abc', ['j'], [], [], [])
    cases = {
        'does not end with a NUL': good[:19] + b'x' + good[20:],
        'NUL before its end': good[:17] + b'\x00' + good[18:],
        'not UTF-8': good[:16] + b'\xff' + good[17:],
        'length 0': good[:12] + b'\x00\x00\x00\x00' + good[16:],
    }
    for reason, data in cases.items():
        with pytest.raises(cdr.CdrError) as raised:
            cdr.decode_joint_state(data)
        assert 'header.frame_id' in str(raised.value)
        assert 'at byte 12' in str(raised.value)
        assert reason in str(raised.value)
    # A fault in name[0], whose length is at byte 24 and whose text starts at byte 28.
    bad_name = good[:28] + b'\xff' + good[29:]
    with pytest.raises(cdr.CdrError, match=r'name\[0\] at byte 24 is not UTF-8'):
        cdr.decode_joint_state(bad_name)


def test_decoder_does_not_reuse_names_across_different_messages():
    """The reuse of decoded names never leaks between messages or to the caller."""
    first = cdr.encode_joint_state(0, 0, 'f', ['abc'], [1.0], [], [])
    second = cdr.encode_joint_state(0, 0, 'f', ['abd'], [1.0], [], [])
    decoded = cdr.decode_joint_state(first)
    assert decoded.name == ['abc']
    decoded.name.append('changed by the caller')
    assert cdr.decode_joint_state(first).name == ['abc']
    assert cdr.decode_joint_state(second).name == ['abd']
    assert cdr.decode_joint_state(first).name == ['abc']
    # A later fault is still found when the names are reused.
    # first: name count at byte 20, 'abc' at 28..31, position count at 32, its value at 36.
    with pytest.raises(cdr.CdrError, match='position count 1 at byte 32'):
        cdr.decode_joint_state(first[:40])


# Sequences whose lengths differ but whose buffers have the same size and the same names, so
# that only the counts tell the decoder's reused layout from a new one.
SAME_SIZE_LAYOUTS = [((1.0, 2.0), (), ()), ((1.0,), (2.0,), ()), ((), (1.0,), (2.0,)),
                     ((), (), (1.0, 2.0)), ((3.0,), (), (4.0,))]


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(range(len(SAME_SIZE_LAYOUTS))), floats, secs),
                min_size=1, max_size=12),
       st.sampled_from([[], ['j'], ['joint_a', 'b']]))
def test_decoder_reading_a_stream_of_alike_messages_agrees_with_rclpy(stream, names):
    """Each message of a stream is decoded as rclpy decodes it, whatever came before it."""
    for layout, value, sec in stream:
        position, velocity, effort = (tuple(value * v for v in seq)
                                      for seq in SAME_SIZE_LAYOUTS[layout])
        message = rclpy_joint_state(sec, 7, 'frame', names, position, velocity, effort)
        data = serialize_message(message)
        assert_joint_state_equal(cdr.decode_joint_state(data), message)
        assert_joint_state_equal(cdr.decode_joint_state(data), message)


def test_same_size_layouts_really_share_their_size():
    """The layouts above make buffers of one size (or the stream test proves little)."""
    sizes = {len(serialize_message(rclpy_joint_state(0, 0, 'frame', ['j'], *layout)))
             for layout in SAME_SIZE_LAYOUTS}
    assert len(sizes) == 1, sizes


@SETTINGS
@given(st.binary(max_size=200), st.sampled_from(sorted(DECODERS)), st.booleans())
def test_decoder_random_bytes_decode_or_raise_cdr_error(data, kind, with_header):
    """Random bytes either decode or raise CdrError, never another exception."""
    if with_header:
        data = cdr.CDR_LE_HEADER + data
    try:
        DECODERS[kind](data)
    except cdr.CdrError:
        pass


@SETTINGS
@given(st.sampled_from(valid_messages()), st.lists(st.tuples(st.integers(0, 10 ** 6),
                                                             st.integers(0, 255)),
                                                   min_size=1, max_size=4))
def test_decoder_corrupted_valid_messages_decode_or_raise_cdr_error(message, changes):
    """Valid messages with bytes overwritten either decode or raise CdrError."""
    kind, data = message
    data = bytearray(data)
    for position, value in changes:
        data[position % len(data)] = value
    try:
        DECODERS[kind](bytes(data))
    except cdr.CdrError:
        pass
