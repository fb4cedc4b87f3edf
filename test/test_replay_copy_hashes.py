# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay --copy-input`` keeps each copied topic's RIHS01 type hash, as the input has it.

In the channel's ``topic_type_hash`` and in the rosbag2 metadata record's
``type_description_hash``, read back with the ``mcap`` reader. The inputs: a fixture recorded
from the live node, and a bare MCAP written here with the ``mcap`` library, whose hash is made
up so that it cannot be recomputed from a ``.msg`` file.
"""

from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import Writer
from replay_helpers import joint_state, run_replay
import yaml

FIXTURE = Path(__file__).resolve().parent / 'fixtures' / 'aligned_0deg.mcap'
MADE_UP = 'RIHS01_' + '5a' * 32
#: A JointState schema text, read from the fixture (what rosbag2 wrote there).
with open(FIXTURE, 'rb') as _stream:
    JOINT_STATE_TEXT = next(
        s.data.decode() for s in make_reader(_stream).get_summary().schemas.values()
        if s.name == 'sensor_msgs/msg/JointState')
T0 = 1_700_000_000 * 1_000_000_000


def channel_hashes(path):
    """Return {topic: topic_type_hash} of the channels and of the rosbag2 metadata record."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        channels = {c.topic: c.metadata.get('topic_type_hash')
                    for c in reader.get_summary().channels.values()}
        records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
    metadata = {}
    if records:
        document = yaml.safe_load(records[-1].metadata['serialized_metadata'])
        metadata = {entry['topic_metadata']['name']:
                    entry['topic_metadata'].get('type_description_hash')
                    for entry in document['topics_with_message_count']}
    return channels, metadata


def test_the_hashes_of_a_recorded_fixture_are_kept(tmp_path, capsys):
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, FIXTURE, '-o', out, '--copy-input',
                                 '--namespace', '/replayed')
    assert code == 0, stderr
    given, _ = channel_hashes(FIXTURE)
    assert all(h and h.startswith('RIHS01_') for h in given.values()), given
    channels, metadata = channel_hashes(out)
    for topic, type_hash in given.items():
        assert channels[topic] == type_hash, topic
        assert metadata[topic] == type_hash, topic


def test_a_hash_that_no_msg_file_gives_is_kept(tmp_path, capsys):
    bag = tmp_path / 'made_up.mcap'
    definition = 'string data\n'
    with open(bag, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='test')
        # The JointState channel without a hash, as a recorder that knows none writes it.
        joint_schema = writer.register_schema('sensor_msgs/msg/JointState', 'ros2msg',
                                              JOINT_STATE_TEXT.encode())
        string_schema = writer.register_schema('std_msgs/msg/String', 'ros2msg',
                                               definition.encode())
        joints = writer.register_channel('/joint_states', 'cdr', joint_schema, {})
        notes = writer.register_channel('/notes', 'cdr', string_schema,
                                        {'topic_type_hash': MADE_UP,
                                         'offered_qos_profiles': ''})
        for k in range(20):
            t = T0 + k * 1_000_000
            writer.add_message(joints, t, joint_state(t, ['input_shaft'], [0.01 * k], [10.0]),
                               t)
        writer.add_message(notes, T0, b'\x00\x01\x00\x00\x03\x00\x00\x00hi\x00', T0)
        writer.finish()
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out, '--copy-input')
    assert code == 0, stderr
    channels, metadata = channel_hashes(out)
    assert channels['/notes'] == metadata['/notes'] == MADE_UP
