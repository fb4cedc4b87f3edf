# SPDX-License-Identifier: Apache-2.0
"""
Bag I/O: what BagWriter writes other tools read, and BagReader reads bags and survives damage.

The references are independent of ``ujoint_ros.bag``: the ``mcap`` library's own reader,
``rosbags`` (its reader, typestore and CDR deserializer), rclpy's deserializer, and the
``.msg``/``.json`` files of the installed messages read directly. Messages are compared by
their decoded fields, never by bytes (rclpy leaves CDR padding uninitialised).
"""

import array
import dataclasses
import os
from pathlib import Path
import sys

from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from ujoint_ros.bag import BagError, BagReader, BagWriter, message_definition
import yaml

MESSAGE_CLASSES = {
    'sensor_msgs/msg/JointState': JointState,
    'geometry_msgs/msg/QuaternionStamped': QuaternionStamped,
    'geometry_msgs/msg/WrenchStamped': WrenchStamped,
    'std_msgs/msg/String': String,
}
TOPICS = {
    '/input/joint_states': 'sensor_msgs/msg/JointState',
    '/cross/orientation': 'geometry_msgs/msg/QuaternionStamped',
    '/output/wrench': 'geometry_msgs/msg/WrenchStamped',
    '/status': 'std_msgs/msg/String',
}
JOINTS = [f'joint_{i:02d}' for i in range(24)]
T0 = 1_717_171_717_000_000_000  # ns


def share_dir(package):
    """Return ``share/<package>`` of this Python environment (where the wheels put it)."""
    return Path(sys.prefix) / 'share' / package


def stamp(message, t_ns):
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(t_ns, 10**9)
    return message


def make_message(msgtype, rng, t_ns, index):
    """Return a message of ``msgtype`` with random content, stamped ``t_ns``."""
    if msgtype == 'sensor_msgs/msg/JointState':
        message = JointState(name=list(JOINTS))
        message.position = rng.uniform(-np.pi, np.pi, len(JOINTS)).tolist()
        message.velocity = rng.normal(0.0, 3.0, len(JOINTS)).tolist()
        message.effort = rng.normal(0.0, 10.0, len(JOINTS)).tolist()
    elif msgtype == 'geometry_msgs/msg/QuaternionStamped':
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        message = QuaternionStamped()
        message.quaternion.x, message.quaternion.y, message.quaternion.z, message.quaternion.w = (
            float(v) for v in q)
    elif msgtype == 'geometry_msgs/msg/WrenchStamped':
        message = WrenchStamped()
        f, m = rng.normal(size=3), rng.normal(size=3)
        message.wrench.force.x, message.wrench.force.y, message.wrench.force.z = map(float, f)
        message.wrench.torque.x, message.wrench.torque.y, message.wrench.torque.z = map(float, m)
    else:
        return String(data=f'status {index}: ok ü')
    message.header.frame_id = f'frame_{index % 3}'
    return stamp(message, t_ns)


def write_bag(path, rng, count=120, compression='zstd', chunk_size=4096, shuffle=False,
              topics=TOPICS, t0=T0):
    """
    Write ``count`` messages round-robin over ``topics``; return what was written, in order.

    Each entry is (topic, msgtype, message, log_time, publish_time). With ``shuffle`` the log
    times come out of order, with some duplicates.
    """
    times = t0 + np.arange(count, dtype=np.int64) * 1_000_000
    if shuffle:
        times = times[rng.permutation(count)]
        times[::7] = times[0]  # equal log times across topics and chunks
    written = []
    with BagWriter(path, compression=compression, chunk_size=chunk_size) as bag:
        ids = {topic: bag.add_topic(topic, msgtype, qos='best_effort' if 'status' in topic
                                    else 'reliable')
               for topic, msgtype in topics.items()}
        names = list(topics)
        for k in range(count):
            topic = names[k % len(names)]
            msgtype = topics[topic]
            log_time = int(times[k])
            publish_time = log_time - 1000 - k
            message = make_message(msgtype, rng, log_time, k)
            bag.write(ids[topic], serialize_message(message), log_time, publish_time)
            written.append((topic, msgtype, message, log_time, publish_time))
    return written


def in_log_time_order(written):
    """Written entries in log-time order, ties in writing order (what the mcap library does)."""
    return sorted(written, key=lambda entry: entry[3])


def plain(value):
    """Turn an rclpy or rosbags message into nested dicts/lists of Python scalars."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not f.name.startswith('__')}
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        return [plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_all(path, topics=None):
    with BagReader(path) as bag:
        return list(bag.messages(topics))


def assert_same_as_written(messages, expected):
    assert len(messages) == len(expected)
    for got, (topic, msgtype, message, log_time, publish_time) in zip(messages, expected):
        assert (got.topic, got.msgtype) == (topic, msgtype)
        assert (got.log_time, got.publish_time) == (log_time, publish_time)
        assert deserialize_message(got.data, MESSAGE_CLASSES[msgtype]) == message


def chunk_indexes(path):
    with open(path, 'rb') as f:
        return sorted(make_reader(f).get_summary().chunk_indexes,
                      key=lambda c: c.chunk_start_offset)


# -- what other tools see in a written bag ---------------------------------------------------


def test_rosbags_anyreader_decodes_written_bag_to_the_same_fields(tmp_path):
    rng = np.random.default_rng(1)
    path = tmp_path / 'run.mcap'
    written = write_bag(path, rng)
    by_time = {entry[3]: entry for entry in written}
    # rosbags 0.11 opens a bare .mcap file (no metadata.yaml) with the path of the file.
    with AnyReader([path]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        assert reader.message_count == len(written)
        for connection in reader.connections:
            assert connection.ext.serialization_format == 'cdr'
            (qos,) = connection.ext.offered_qos_profiles
            assert (qos.history, qos.depth, qos.durability) == (
                QosHistory.KEEP_LAST, 100, QosDurability.VOLATILE)
            assert qos.reliability == (QosReliability.BEST_EFFORT
                                       if connection.topic == '/status'
                                       else QosReliability.RELIABLE)
        seen = 0
        for connection, timestamp, rawdata in reader.messages():
            topic, msgtype, message, _, _ = by_time[timestamp]
            assert (connection.topic, connection.msgtype) == (topic, msgtype)
            decoded = reader.deserialize(rawdata, connection.msgtype)
            assert plain(decoded) == plain(message)
            seen += 1
    assert seen == len(written)


def test_mcap_reader_validates_crcs_and_rclpy_decodes_written_bag(tmp_path):
    rng = np.random.default_rng(2)
    path = tmp_path / 'run.mcap'
    written = write_bag(path, rng)
    with open(path, 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        got = list(reader.iter_messages())
        summary = reader.get_summary()
    assert summary.statistics.message_count == len(written)
    assert len(summary.chunk_indexes) > 1
    assert len(got) == len(written)
    for (schema, channel, record), (topic, msgtype, message, log_time, publish_time) in zip(
            got, in_log_time_order(written)):
        assert (channel.topic, schema.name) == (topic, msgtype)
        assert (schema.encoding, channel.message_encoding) == ('ros2msg', 'cdr')
        assert (record.log_time, record.publish_time) == (log_time, publish_time)
        assert deserialize_message(record.data, MESSAGE_CLASSES[msgtype]) == message


def test_schema_text_registers_in_rosbags_typestore_and_decodes(tmp_path):
    rng = np.random.default_rng(3)
    path = tmp_path / 'run.mcap'
    written = write_bag(path, rng, count=8)
    with open(path, 'rb') as f:
        schemas = {s.name: s.data.decode() for s in make_reader(f).get_summary().schemas.values()}
    assert set(schemas) == set(TOPICS.values())
    typestore = get_typestore(Stores.EMPTY)
    for name, text in schemas.items():
        types = get_types_from_msg(text, name)
        typestore.register(types)
    assert {'std_msgs/msg/Header', 'builtin_interfaces/msg/Time', 'geometry_msgs/msg/Wrench',
            'geometry_msgs/msg/Vector3', 'geometry_msgs/msg/Quaternion'} <= set(typestore.types)
    for _, msgtype, message, _, _ in written:
        decoded = typestore.deserialize_cdr(serialize_message(message), msgtype)
        assert plain(decoded) == plain(message)


def test_schema_text_follows_rosbag2_layout(tmp_path):
    """Dependencies depth first, sorted, each once, named as the .msg writes them."""
    def msg(package, name):
        return (share_dir(package) / 'msg' / f'{name}.msg').read_text()

    def part(dependency, package, name):
        return '\n' + '=' * 80 + '\n' + f'MSG: {dependency}\n' + msg(package, name)

    header = part('std_msgs/Header', 'std_msgs', 'Header') + part(
        'builtin_interfaces/Time', 'builtin_interfaces', 'Time')
    expected = {
        'sensor_msgs/msg/JointState': msg('sensor_msgs', 'JointState') + header,
        'geometry_msgs/msg/WrenchStamped': (
            msg('geometry_msgs', 'WrenchStamped')
            + part('geometry_msgs/Wrench', 'geometry_msgs', 'Wrench')
            + part('geometry_msgs/Vector3', 'geometry_msgs', 'Vector3') + header),
        'geometry_msgs/msg/QuaternionStamped': (
            msg('geometry_msgs', 'QuaternionStamped')
            + part('geometry_msgs/Quaternion', 'geometry_msgs', 'Quaternion') + header),
        'std_msgs/msg/String': msg('std_msgs', 'String'),
    }
    path = tmp_path / 'run.mcap'
    write_bag(path, np.random.default_rng(4), count=4)
    with open(path, 'rb') as f:
        schemas = {s.name: s.data.decode() for s in make_reader(f).get_summary().schemas.values()}
    assert schemas == expected


@pytest.fixture
def fresh_definitions():
    message_definition.cache_clear()
    yield
    message_definition.cache_clear()


def test_msg_files_are_found_without_ament_index_or_sys_prefix(
        tmp_path, monkeypatch, fresh_definitions):
    # Found next to the installed Python package (<prefix>/lib/... beside <prefix>/share).
    expected = (share_dir('std_msgs') / 'msg' / 'String.msg').read_text()
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    monkeypatch.setattr(sys, 'prefix', str(tmp_path))
    assert message_definition('std_msgs/msg/String')[0] == expected


def test_ament_index_overlay_wins_like_in_rosbag2(tmp_path, monkeypatch, fresh_definitions):
    overlay = tmp_path / 'install'
    (overlay / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (overlay / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'std_msgs').touch()
    (overlay / 'share' / 'std_msgs' / 'msg').mkdir(parents=True)
    (overlay / 'share' / 'std_msgs' / 'msg' / 'String.msg').write_text('string data  # overlay\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(overlay))
    assert message_definition('std_msgs/msg/String')[0] == 'string data  # overlay\n'


def test_unknown_message_type_raises_bag_error_on_add_topic(tmp_path):
    path = tmp_path / 'run.mcap'
    with BagWriter(path) as bag, pytest.raises(BagError) as info:
        bag.add_topic('/x', 'no_such_msgs/msg/Thing')
    assert_one_line_naming(info.value, path, 'no_such_msgs/msg/Thing')


def test_channel_metadata_and_rosbag2_record_match_what_rosbag2_writes(tmp_path):
    path = tmp_path / 'run.mcap'
    written = write_bag(path, np.random.default_rng(5), count=40)
    with open(path, 'rb') as f:
        reader = make_reader(f)
        channels = {c.topic: c for c in reader.get_summary().channels.values()}
        records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
    # The exact text yaml-cpp's YAML::Dump gives for one Jazzy QoS profile.
    infinite = '    sec: 9223372036\n    nsec: 854775807\n'
    expected_qos = (
        '- history: keep_last\n  depth: 100\n  reliability: reliable\n'
        '  durability: volatile\n  deadline:\n' + infinite + '  lifespan:\n' + infinite
        + '  liveliness: automatic\n  liveliness_lease_duration:\n' + infinite
        + '  avoid_ros_namespace_conventions: false')
    assert channels['/input/joint_states'].metadata['offered_qos_profiles'] == expected_qos
    best_effort = yaml.safe_load(channels['/status'].metadata['offered_qos_profiles'])
    assert best_effort[0]['reliability'] == 'best_effort'
    for topic, msgtype in TOPICS.items():
        package, _, name = msgtype.split('/')
        hashes = yaml.safe_load((share_dir(package) / 'msg' / f'{name}.json').read_text())
        expected_hash = next(h['hash_string'] for h in hashes['type_hashes']
                             if h['type_name'] == msgtype)
        assert channels[topic].metadata['topic_type_hash'] == expected_hash
        assert expected_hash.startswith('RIHS01_')
    # Written on open and on close, like rosbag2; readers take the last one.
    assert len(records) == 2
    final = records[-1].metadata
    assert set(final) == {'serialized_metadata', 'ROS_DISTRO'}
    distro = os.environ.get('ROS_DISTRO') or 'jazzy'  # rosbag2 also writes $ROS_DISTRO
    assert final['ROS_DISTRO'] == distro
    info = yaml.safe_load(final['serialized_metadata'])
    # The keys rosbag2's YAML::convert<BagMetadata> writes and reads (version 9).
    assert list(info) == [
        'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
        'topics_with_message_count', 'compression_format', 'compression_mode',
        'relative_file_paths', 'files', 'custom_data', 'ros_distro']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == distro
    assert info['message_count'] == len(written)
    assert info['relative_file_paths'] == ['run.mcap']
    start = min(entry[3] for entry in written)
    assert info['starting_time'] == {'nanoseconds_since_epoch': start}
    assert info['duration'] == {'nanoseconds': max(entry[3] for entry in written) - start}
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert {name: t['topic_metadata']['type'] for name, t in topics.items()} == TOPICS
    assert sum(t['message_count'] for t in topics.values()) == len(written)
    assert set(topics['/status']['topic_metadata']) == {
        'name', 'type', 'serialization_format', 'offered_qos_profiles', 'type_description_hash'}
    qos = topics['/input/joint_states']['topic_metadata']['offered_qos_profiles']
    assert qos == yaml.safe_load(expected_qos)
    assert info['files'][0]['message_count'] == len(written)


# -- reading ---------------------------------------------------------------------------------


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_reader_returns_written_messages_with_exact_fields_and_times(tmp_path, compression):
    path = tmp_path / f'{compression}.mcap'
    written = write_bag(path, np.random.default_rng(6), compression=compression)
    assert len(chunk_indexes(path)) > 3
    stored_as = '' if compression == 'none' else compression
    assert {c.compression for c in chunk_indexes(path)} == {stored_as}
    with BagReader(path) as bag:
        topics = bag.topics()
        assert bag.message_count == len(written)
        messages = list(bag.messages())
    assert {t: info.msgtype for t, info in topics.items()} == TOPICS
    assert {t: info.message_count for t, info in topics.items()} == {
        t: sum(1 for e in written if e[0] == t) for t in TOPICS}
    assert 'reliability: best_effort' in topics['/status'].offered_qos
    assert_same_as_written(messages, in_log_time_order(written))


def test_reader_orders_by_log_time_across_overlapping_chunks(tmp_path):
    path = tmp_path / 'shuffled.mcap'
    written = write_bag(path, np.random.default_rng(7), count=300, shuffle=True,
                        chunk_size=2048)
    expected = in_log_time_order(written)
    messages = read_all(path)
    assert_same_as_written(messages, expected)
    with open(path, 'rb') as f:
        by_mcap = [(c.topic, m.log_time) for _, c, m in make_reader(f).iter_messages()]
    assert [(m.topic, m.log_time) for m in messages] == by_mcap


def test_equal_log_times_in_different_chunks_come_in_file_order(tmp_path):
    # Chunk 1 holds t=5 only; chunk 2 (later in the file, earlier start) holds t=3 and t=5.
    path = tmp_path / 'ties.mcap'
    with open(path, 'wb') as f:
        writer = Writer(f, compression=CompressionType.NONE)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema('std_msgs/msg/String', 'ros2msg', b'string data\n')
        channel = writer.register_channel('/text', 'cdr', schema)
        for chunk in (('first chunk t5',), ('second chunk t3', 'second chunk t5')):
            for text in chunk:
                writer.add_message(channel, int(text[-1]), serialize_message(String(data=text)),
                                   0)
            writer.flush()
        writer.finish()
    assert len(chunk_indexes(path)) == 2
    got = [deserialize_message(m.data, String).data for m in read_all(path)]
    assert got == ['second chunk t3', 'first chunk t5', 'second chunk t5']
    with open(path, 'rb') as f:
        by_mcap = [deserialize_message(m.data, String).data
                   for _, _, m in make_reader(f).iter_messages()]
    assert got == by_mcap


def test_topic_filter_yields_only_the_requested_topics_in_order(tmp_path):
    path = tmp_path / 'run.mcap'
    written = write_bag(path, np.random.default_rng(8), count=200, shuffle=True)
    wanted = ['/input/joint_states', '/status']
    expected = [e for e in in_log_time_order(written) if e[0] in wanted]
    assert_same_as_written(read_all(path, wanted), expected)
    only = [e for e in in_log_time_order(written) if e[0] == '/output/wrench']
    assert_same_as_written(read_all(path, '/output/wrench'), only)


def test_asking_for_a_topic_the_bag_lacks_raises_bag_error(tmp_path):
    path = tmp_path / 'run.mcap'
    write_bag(path, np.random.default_rng(9), count=8)
    with BagReader(path) as bag, pytest.raises(BagError, match='/nope'):
        bag.messages(['/status', '/nope'])


def raw_bag(path, chunked=True, summary=True, encoding='cdr', log_times=(), compression=None):
    """Write a bag with the mcap library directly; return the String messages written."""
    options = {} if summary else {
        'repeat_channels': False, 'repeat_schemas': False, 'use_statistics': False,
        'use_summary_offsets': False, 'index_types': IndexType.NONE}
    written = []
    with open(path, 'wb') as f:
        writer = Writer(f, use_chunking=chunked, chunk_size=512,
                        compression=compression or CompressionType.NONE, **options)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema('std_msgs/msg/String', 'ros2msg', b'string data\n')
        channel = writer.register_channel('/text', encoding, schema)
        for k, log_time in enumerate(log_times):
            message = String(data=f'message {k}')
            writer.add_message(channel, log_time, serialize_message(message), log_time + 5)
            written.append(('/text', 'std_msgs/msg/String', message, log_time, log_time + 5))
        writer.finish()
    return written


def test_reader_reads_unchunked_file_in_log_time_order(tmp_path):
    path = tmp_path / 'unchunked.mcap'
    times = np.random.default_rng(10).permutation(500) * 1000 + T0
    written = raw_bag(path, chunked=False, log_times=[int(t) for t in times])
    assert chunk_indexes(path) == []
    with BagReader(path) as bag:
        assert bag.message_count == 500
        assert_same_as_written(list(bag.messages()), in_log_time_order(written))


def test_reader_reads_complete_file_without_summary(tmp_path):
    path = tmp_path / 'nosummary.mcap'
    written = raw_bag(path, summary=False, log_times=[T0 + 10 * k for k in range(200)],
                      compression=CompressionType.ZSTD)
    with open(path, 'rb') as f:
        assert make_reader(f).get_summary() is None
    assert_same_as_written(read_all(path), written)


def write_metadata_yaml(directory, files, message_count):
    """Write a Jazzy-style metadata.yaml (version 9) for ``files`` in ``directory``."""
    info = {'rosbag2_bagfile_information': {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': 0},
        'starting_time': {'nanoseconds_since_epoch': T0},
        'message_count': message_count,
        'topics_with_message_count': [],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': files,
        'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': T0},
                   'duration': {'nanoseconds': 0}, 'message_count': 0} for name in files],
        'custom_data': None,
        'ros_distro': 'jazzy',
    }}
    (directory / 'metadata.yaml').write_text(yaml.safe_dump(info, sort_keys=False))


@pytest.mark.parametrize('overlapping', [False, True])
def test_reader_reads_rosbag2_directory_in_log_time_order(tmp_path, overlapping):
    rng = np.random.default_rng(11)
    bag_dir = tmp_path / 'rosbag2_2024_06_01-12_00_00'
    bag_dir.mkdir()
    first = write_bag(bag_dir / 'rosbag2_2024_06_01-12_00_00_0.mcap', rng, count=90)
    second_start = T0 + (45 if overlapping else 90) * 1_000_000 + 500
    second = write_bag(bag_dir / 'rosbag2_2024_06_01-12_00_00_1.mcap', rng, count=70,
                       t0=second_start)
    write_metadata_yaml(bag_dir, ['rosbag2_2024_06_01-12_00_00_0.mcap',
                                  'rosbag2_2024_06_01-12_00_00_1.mcap'], 160)
    with BagReader(bag_dir) as bag:
        assert bag.message_count == 160
        assert {t: i.message_count for t, i in bag.topics().items()} == {
            t: sum(1 for e in first + second if e[0] == t) for t in TOPICS}
        messages = list(bag.messages())
    assert_same_as_written(messages, in_log_time_order(first + second))


# -- errors ----------------------------------------------------------------------------------


def assert_one_line_naming(err, path, *words):
    text = str(err)
    assert '\n' not in text
    assert str(path) in text
    for word in words:
        assert word in text


def test_missing_path_raises_bag_error_naming_it(tmp_path):
    path = tmp_path / 'absent.mcap'
    with pytest.raises(BagError) as info:
        BagReader(path)
    assert_one_line_naming(info.value, path, 'no such file')


def test_directory_without_metadata_yaml_raises_bag_error(tmp_path):
    write_bag(tmp_path / 'inside.mcap', np.random.default_rng(12), count=4)
    with pytest.raises(BagError) as info:
        BagReader(tmp_path)
    assert_one_line_naming(info.value, tmp_path, 'metadata.yaml', 'inside.mcap')


def test_directory_whose_metadata_names_a_missing_file_raises_bag_error(tmp_path):
    write_bag(tmp_path / 'a_0.mcap', np.random.default_rng(13), count=4)
    write_metadata_yaml(tmp_path, ['a_0.mcap', 'a_1.mcap'], 4)
    with pytest.raises(BagError) as info:
        BagReader(tmp_path)
    assert_one_line_naming(info.value, tmp_path / 'metadata.yaml', 'a_1.mcap')


@pytest.mark.parametrize('content', [
    'rosbag2_bagfile_information: [unclosed\n',
    'something_else: 1\n',
    'rosbag2_bagfile_information: {version: 9, storage_identifier: sqlite3, '
    'relative_file_paths: [a_0.db3]}\n',
    'rosbag2_bagfile_information: {version: 9, storage_identifier: mcap}\n',
])
def test_bad_metadata_yaml_raises_bag_error(tmp_path, content):
    (tmp_path / 'metadata.yaml').write_text(content)
    with pytest.raises(BagError) as info:
        BagReader(tmp_path)
    assert_one_line_naming(info.value, tmp_path / 'metadata.yaml')


def test_text_file_named_mcap_raises_not_an_mcap_file(tmp_path):
    path = tmp_path / 'notes.mcap'
    path.write_text('topic,time,value\n/joint_states,0,1.0\n')
    with pytest.raises(BagError) as info:
        BagReader(path)
    assert_one_line_naming(info.value, path, 'not an MCAP file')


@pytest.mark.parametrize('where', ['in_magic', 'in_header', 'first_chunk', 'chunk_boundary',
                                   'middle', 'in_summary', 'last_byte'])
def test_truncated_file_yields_intact_chunks_then_raises_truncated(tmp_path, where):
    path = tmp_path / 'cut.mcap'
    single = {'/input/joint_states': 'sensor_msgs/msg/JointState'}
    written = write_bag(path, np.random.default_rng(14), count=200, topics=single)
    data = path.read_bytes()
    chunks = chunk_indexes(path)
    # The footer: opcode, length, summary start, summary offset start, CRC; then the magic.
    summary_start = int.from_bytes(data[-8 - 4 - 8 - 8:-8 - 4 - 8], 'little')
    assert data[summary_start] == 0x03  # the summary starts with the repeated schemas
    cut = {
        'in_magic': 5,
        'in_header': 12,
        'first_chunk': chunks[0].chunk_start_offset + chunks[0].chunk_length // 2,
        'chunk_boundary': chunks[3].chunk_start_offset + chunks[3].chunk_length,
        'middle': len(data) // 2,
        'in_summary': summary_start + 40,
        'last_byte': len(data) - 1,
    }[where]
    path.write_bytes(data[:cut])
    intact = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
    expected = [e for e in written
                if any(c.message_start_time <= e[3] <= c.message_end_time for c in intact)]
    got = []
    with pytest.raises(BagError) as info:
        with BagReader(path) as bag:
            for message in bag.messages():
                got.append(message)
    assert_one_line_naming(info.value, path, 'truncated')
    assert_same_as_written(got, expected)
    if where in ('in_summary', 'last_byte'):
        assert len(got) == len(written)


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_flipped_byte_in_a_chunk_raises_bag_error_after_earlier_chunks(tmp_path, compression):
    path = tmp_path / 'flipped.mcap'
    single = {'/output/wrench': 'geometry_msgs/msg/WrenchStamped'}
    written = write_bag(path, np.random.default_rng(15), count=200, topics=single,
                        compression=compression, chunk_size=2048)
    chunks = chunk_indexes(path)
    bad = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    data[bad.chunk_start_offset + bad.chunk_length - 30] ^= 0x40
    path.write_bytes(bytes(data))
    expected = [e for e in written if e[3] < bad.message_start_time]
    got = []
    with pytest.raises(BagError) as info:
        with BagReader(path) as bag:
            for message in bag.messages():
                got.append(message)
    assert_one_line_naming(info.value, path, 'corrupt chunk')
    assert_same_as_written(got, expected)


def test_non_cdr_channel_raises_bag_error_when_read(tmp_path):
    path = tmp_path / 'json.mcap'
    raw_bag(path, encoding='json', log_times=[T0, T0 + 1])
    with BagReader(path) as bag:
        assert bag.topics()['/text'].message_count == 2
        with pytest.raises(BagError) as info:
            bag.messages()
    assert_one_line_naming(info.value, path, "'json'", '/text')


def test_existing_output_path_is_refused_unless_overwrite(tmp_path):
    path = tmp_path / 'out.mcap'
    path.write_bytes(b'precious')
    with pytest.raises(BagError) as info:
        BagWriter(path)
    assert_one_line_naming(info.value, path, 'already exists', 'overwrite=True')
    assert path.read_bytes() == b'precious'
    with BagWriter(path, overwrite=True) as bag:
        bag.add_topic('/status', 'std_msgs/msg/String')
    assert read_all(path) == []


def test_with_block_that_raises_leaves_valid_mcap_with_everything_written(tmp_path):
    path = tmp_path / 'crash.mcap'
    written = []
    with pytest.raises(RuntimeError, match='controller fault'):
        with BagWriter(path, chunk_size=1024) as bag:
            channel = bag.add_topic('/status', 'std_msgs/msg/String')
            for k in range(50):
                message = String(data=f'step {k}')
                bag.write(channel, serialize_message(message), T0 + k)
                written.append(('/status', 'std_msgs/msg/String', message, T0 + k, T0 + k))
            raise RuntimeError('controller fault')
    with open(path, 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_summary().statistics.message_count == 50
        assert len(list(reader.iter_messages())) == 50
    assert_same_as_written(read_all(path), written)


def test_log_times_are_kept_exactly(tmp_path):
    path = tmp_path / 'times.mcap'
    rng = np.random.default_rng(16)
    log_times = [0, 1, 999_999_999, 2**62 + 3, 2**63 - 1, 2**63 + 12_345, 2**64 - 1]
    log_times += [int(t) for t in rng.integers(0, 2**63, 50, dtype=np.int64)]
    publish_times = [int(t) for t in rng.integers(0, 2**63, len(log_times), dtype=np.int64)]
    with BagWriter(path) as bag:
        channel = bag.add_topic('/status', 'std_msgs/msg/String')
        for k, (log_time, publish_time) in enumerate(zip(log_times, publish_times)):
            bag.write(channel, serialize_message(String(data=str(k))), log_time, publish_time)
    with open(path, 'rb') as f:
        by_mcap = sorted((m.log_time, m.publish_time) for _, _, m in
                         make_reader(f).iter_messages())
    assert by_mcap == sorted(zip(log_times, publish_times))
    ours = [(m.log_time, m.publish_time) for m in read_all(path)]
    assert ours == sorted(zip(log_times, publish_times))


@pytest.mark.parametrize('chunk_size', [512, 4096, 1 << 20])
def test_write_many_writes_what_write_writes(tmp_path, chunk_size):
    """The bulk path gives the same messages, sequences, chunks and statistics as write()."""
    rng = np.random.default_rng(77)
    count = 700
    topics = rng.integers(0, 3, count).tolist()
    datas = [bytes(rng.integers(0, 256, int(rng.integers(4, 90)), dtype=np.uint8))
             for _ in range(count)]
    log_times = np.cumsum(rng.integers(0, 1000, count)).tolist()
    publish_times = [t + 7 for t in log_times]
    paths = tmp_path / 'one.mcap', tmp_path / 'many.mcap'
    for path in paths:
        with BagWriter(path, chunk_size=chunk_size) as writer:
            ids = [writer.add_topic(f'/t{k}', 'std_msgs/msg/String') for k in range(3)]
            channel_ids = [ids[k] for k in topics]
            if path.name == 'one.mcap':
                for args in zip(channel_ids, datas, log_times, publish_times):
                    writer.write(*args)
            else:
                writer.write_many(channel_ids[:100], datas[:100], log_times[:100],
                                  publish_times[:100])
                writer.write_many(channel_ids[100:], datas[100:], log_times[100:],
                                  publish_times[100:])

    def contents(path):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, validate_crcs=True)
            messages = [(c.topic, m.sequence, m.log_time, m.publish_time, m.data)
                        for _, c, m in reader.iter_messages(log_time_order=False)]
            summary = reader.get_summary()
        statistics = summary.statistics
        return (messages, statistics.message_count, dict(statistics.channel_message_counts),
                len(summary.chunk_indexes),
                [(i.message_start_time, i.message_end_time) for i in summary.chunk_indexes])

    assert contents(paths[0]) == contents(paths[1])
    with BagReader(paths[1]) as reader:
        assert [m.data for m in reader.messages()] == [
            d for _, d in sorted(zip(log_times, datas), key=lambda pair: pair[0])]


def rewrite_with_mcap_writer(path, out, compression, chunk_size):
    """
    Write ``out`` with mcap's own Writer (its public API only) from what ``path`` holds.

    The same calls BagWriter received: the header, the rosbag2 metadata of the open, every
    schema and channel, every message in file order with its sequence, the metadata of the
    close; mcap's Writer decides chunks, indexes, statistics and summary on its own.
    """
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
        messages = [m for _, _, m in reader.iter_messages(log_time_order=False)]
    with open(out, 'wb') as stream:
        writer = Writer(stream, chunk_size=chunk_size, compression=compression)
        writer.start(profile=header.profile, library=header.library)
        writer.add_metadata(metadata[0].name, metadata[0].metadata)
        for schema in summary.schemas.values():
            assert writer.register_schema(schema.name, schema.encoding, schema.data) == schema.id
        for channel in summary.channels.values():
            assert writer.register_channel(channel.topic, channel.message_encoding,
                                           channel.schema_id, channel.metadata) == channel.id
        for message in messages:
            writer.add_message(message.channel_id, message.log_time, message.data,
                               message.publish_time, message.sequence)
        writer.add_metadata(metadata[-1].name, metadata[-1].metadata)
        writer.finish()


@pytest.mark.parametrize('compression, mcap_compression', [
    ('zstd', CompressionType.ZSTD), ('lz4', CompressionType.LZ4), ('none', CompressionType.NONE)])
@pytest.mark.parametrize('chunk_size', [300, 4096, 1 << 20])
def test_bag_writer_file_is_byte_for_byte_what_mcaps_writer_writes(
        tmp_path, compression, mcap_compression, chunk_size):
    """write() and write_many() mixed, channels interleaved: the file mcap's Writer makes."""
    rng = np.random.default_rng(23)
    count = 900
    topics = rng.integers(0, 3, count).tolist()
    datas = [bytes(rng.integers(0, 256, int(rng.integers(4, 90)), dtype=np.uint8))
             for _ in range(count)]
    # Not sorted: chunks then overlap in time, and the bulk path must take each chunk's extremes.
    log_times = (10**18 + rng.integers(0, 10**9, count)).tolist()
    publish_times = [t - 5 for t in log_times]
    path = tmp_path / 'ours.mcap'
    with BagWriter(path, compression=compression, chunk_size=chunk_size) as writer:
        ids = [writer.add_topic(f'/t{k}', 'std_msgs/msg/String') for k in range(3)]
        channel_ids = [ids[k] for k in topics]
        for start, stop in ((0, 1), (1, 300), (300, 301), (301, 302), (302, count)):
            if stop - start == 1:
                writer.write(channel_ids[start], datas[start], log_times[start],
                             publish_times[start])
            else:
                writer.write_many(channel_ids[start:stop], datas[start:stop],
                                  log_times[start:stop], publish_times[start:stop])
    reference = tmp_path / 'mcap.mcap'
    rewrite_with_mcap_writer(path, reference, mcap_compression, chunk_size)
    assert path.read_bytes() == reference.read_bytes()
