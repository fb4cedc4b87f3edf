# SPDX-License-Identifier: Apache-2.0
"""
rosbag2 logs in sqlite3 storage (``.db3``), written by rosbags' writer, read and replayed.

The same messages written by rosbags in MCAP storage are the reference: the replay of either
must write the same outputs, message for message.
"""

from pathlib import Path
import sqlite3
import subprocess
import sys

import pytest
from ujoint_ros import cdr
from ujoint_ros.bag import BagError, BagReader

T0 = 1_700_000_000 * 10**9
PARAMETERS = """\
/**:
  ros__parameters:
    input_joint: input_shaft
    shaft_angle: 0.5235987755982988
"""


def joint_states(count):
    """Return [(log time ns, CDR bytes)] of a 3-joint JointState at 1 kHz."""
    messages = []
    for k in range(count):
        t = T0 + k * 1_000_000
        messages.append((t, cdr.encode_joint_state(
            *divmod(t, 10**9), '', ['input_shaft', 'wheel_left', 'wheel_right'],
            [0.01 * k, 0.5, -0.5], [10.0, 0.0, 0.0], [1.5, 0.0, 0.0])))
    return messages


def write_rosbags(path, messages, storage):
    """Write ``messages`` on /joint_states into the rosbag2 directory ``path`` with rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import get_typestore, Stores
    plugin = StoragePlugin.SQLITE3 if storage == 'sqlite3' else StoragePlugin.MCAP
    writer = Writer(path, version=9, storage_plugin=plugin)
    if storage == 'mcap':
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        connection = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                           typestore=get_typestore(Stores.ROS2_JAZZY))
        for log_time, data in messages:
            writer.write(connection, log_time, data)
    return path


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Return (sqlite3 bag directory, MCAP bag directory, params file, messages)."""
    directory = tmp_path_factory.mktemp('sqlite3_bags')
    messages = joint_states(1500)
    sqlite_bag = write_rosbags(directory / 'in_sqlite3', messages, 'sqlite3')
    mcap_bag = write_rosbags(directory / 'in_mcap', messages, 'mcap')
    params = directory / 'params.yaml'
    params.write_text(PARAMETERS, encoding='utf-8')
    return sqlite_bag, mcap_bag, params, messages


def replay(*args):
    return subprocess.run([sys.executable, '-m', 'ujoint_ros.replay', *map(str, args)],
                          capture_output=True, text=True, timeout=300,
                          cwd=Path(__file__).resolve().parent.parent)


def everything(path):
    with BagReader(path) as bag:
        return [tuple(message) for message in bag.messages()]


def test_bag_reader_reads_a_sqlite3_bag_as_written(bags):
    sqlite_bag, _, _, messages = bags
    assert sorted(p.suffix for p in sqlite_bag.iterdir()) == ['.db3', '.yaml']
    database = sqlite3.connect(next(sqlite_bag.glob('*.db3')))
    ((stored_qos,),) = database.execute('SELECT offered_qos_profiles FROM topics').fetchall()
    database.close()
    for path in (sqlite_bag, next(sqlite_bag.glob('*.db3'))):
        with BagReader(path) as bag:
            info = bag.topics()['/joint_states']
            assert info.msgtype == 'sensor_msgs/msg/JointState'
            assert info.message_count == len(messages)
            assert info.offered_qos == stored_qos
            read = list(bag.messages('/joint_states'))
        assert [(m.log_time, m.data) for m in read] == messages
        # sqlite3 storage keeps one time per message.
        assert all(m.publish_time == m.log_time for m in read)


@pytest.mark.parametrize('copy_input', [False, True])
def test_a_sqlite3_bag_replays_like_the_same_data_in_mcap(bags, tmp_path, copy_input):
    sqlite_bag, mcap_bag, params, messages = bags
    flags = ['--copy-input'] if copy_input else []
    outputs = {}
    for name, bag in (('sqlite3', sqlite_bag), ('db3', next(sqlite_bag.glob('*.db3'))),
                      ('mcap', mcap_bag)):
        output = tmp_path / f'{name}.mcap'
        done = replay(bag, '-o', output, '--params-file', params, '--quiet', *flags)
        assert done.returncode == 0, done.stderr
        outputs[name] = everything(output)
    answered = [m for m in outputs['mcap'] if m[0] == '/output_joint_states']
    assert len(answered) == len(messages)
    assert outputs['sqlite3'] == outputs['mcap']
    assert outputs['db3'] == outputs['mcap']


def test_a_message_above_the_limit_is_refused_before_it_is_read(bags, tmp_path):
    sqlite_bag, _, params, _ = bags
    done = replay(sqlite_bag, '-o', tmp_path / 'out.mcap', '--params-file', params,
                  '--max-chunk-size', '100')
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr
    assert str(next(sqlite_bag.glob('*.db3'))) in lines[0] and 'more than the limit' in lines[0]
    assert not (tmp_path / 'out.mcap').exists()


def test_an_absurd_metadata_yaml_is_not_read(bags, tmp_path):
    sqlite_bag, _, _, _ = bags
    bag = tmp_path / 'bag'
    bag.mkdir()
    for path in sqlite_bag.iterdir():
        (bag / path.name).write_bytes(path.read_bytes())
    with open(bag / 'metadata.yaml', 'a', encoding='utf-8') as stream:
        stream.write(('#' + ' ' * 1023 + '\n') * (17 << 10))
    with pytest.raises(BagError, match='more than the') as raised:
        BagReader(bag)
    assert str(bag / 'metadata.yaml') in str(raised.value)


def test_a_huge_text_in_the_topics_table_is_not_read(tmp_path):
    path = tmp_path / 'big.db3'
    database = sqlite3.connect(path)
    database.executescript(
        'CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, '
        'serialization_format TEXT, offered_qos_profiles TEXT);'
        'CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, '
        'data BLOB);')
    database.execute("INSERT INTO topics VALUES (1, '/joint_states', "
                     "'sensor_msgs/msg/JointState', 'cdr', zeroblob(17 << 20))")
    database.commit()
    database.close()
    with pytest.raises(BagError, match='topics.offered_qos_profiles holds'):
        BagReader(path)


@pytest.mark.parametrize('keep', [0, 100, 4096, 20000])
def test_a_damaged_db3_is_refused_in_one_line(bags, tmp_path, keep):
    sqlite_bag, _, _, _ = bags
    data = next(sqlite_bag.glob('*.db3')).read_bytes()
    path = tmp_path / 'cut.db3'
    path.write_bytes(data[:keep])
    try:
        with BagReader(path) as bag:
            list(bag.messages())
    except BagError as error:
        assert str(error).startswith(str(path)) and '\n' not in str(error)
    else:
        pytest.fail(f'{keep} bytes of {len(data)} read as a bag')
