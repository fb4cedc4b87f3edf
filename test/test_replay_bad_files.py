# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay`` on files it cannot (fully) use: one line on stderr, exit 1, no traceback.

Each problem is reported as one line that names the file and the problem. When the damage is
found mid-way (a truncated file, a corrupt chunk), the outputs of every input read before it are
written and the output is a finished MCAP: the mcap library reads it with CRC validation and
rosbags' AnyReader reads it too. Which inputs precede the damage is worked out from the intact
original's chunk index, read with the mcap library, not with ``ujoint_ros.bag``.
"""

import os
from pathlib import Path
import subprocess
import sys

from mcap.reader import make_reader
from mcap.writer import Writer
import numpy as np
import pytest
from replay_helpers import (assert_outputs_match, default_values, joint_state, OUTPUTS,
                            read_with_anyreader, read_with_mcap, reference, run_replay,
                            single_joint_bag, T0, write_bag)
from ujoint_ros import replay
from ujoint_ros.bag import BagReader, BagWriter, mcap_reader, reader as bag_reader
import yaml

REPO_ROOT = Path(__file__).resolve().parent.parent


def assert_one_line_error(code, stderr, *words):
    """Exit code 1, a single stderr line naming every one of ``words``, no traceback."""
    assert code == 1, stderr
    assert 'Traceback' not in stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    for word in words:
        assert str(word) in lines[0], (word, lines[0])


def chunk_indexes(path):
    """Return the chunk index entries of an intact file, by the mcap library, in file order."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    return sorted(summary.chunk_indexes, key=lambda index: index.chunk_start_offset)


def log_times_of_chunks(path, indexes):
    """Return the log times of the messages in the first chunks ``indexes`` of ``path``."""
    last = max(index.message_end_time for index in indexes)
    with open(path, 'rb') as stream:
        return [message.log_time for _, _, message in make_reader(stream).iter_messages()
                if message.log_time <= last]


def expected_before(path, intact_copy, kept_log_times):
    """Return the reference outputs for the inputs of ``intact_copy`` with those log times."""
    kept = set(kept_log_times)
    messages = []
    with open(intact_copy, 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            if message.log_time in kept:
                messages.append((channel.topic, message.data, message.log_time))
    prefix = write_bag(path, messages)
    expected, pipeline = reference(prefix, '/joint_states', default_values())
    return expected, pipeline


def assert_valid_output(path):
    """Open the output with the mcap reader (CRCs checked) and rosbags' AnyReader."""
    messages, channels = read_with_mcap(path)
    assert set(OUTPUTS) <= set(channels)
    found, _ = read_with_anyreader(path)
    assert sum(len(rows) for rows in found.values()) == len(messages)
    return messages


@pytest.fixture
def damaged_pair(tmp_path):
    """Return (intact bag, its chunk indexes): 600 inputs in chunks of about 2 KiB."""
    path = tmp_path / 'intact.mcap'
    single_joint_bag(path, 600, np.random.default_rng(32), chunk_size=2048)
    indexes = chunk_indexes(path)
    assert len(indexes) > 8
    return path, indexes


def test_truncated_file_keeps_the_outputs_before_the_cut(tmp_path, capsys, damaged_pair):
    intact, indexes = damaged_pair
    data = intact.read_bytes()
    cut_chunk = indexes[len(indexes) // 2]
    cut = cut_chunk.chunk_start_offset + cut_chunk.chunk_length // 2   # inside a chunk
    truncated = tmp_path / 'truncated.mcap'
    truncated.write_bytes(data[:cut])
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, truncated, '-o', out)
    assert_one_line_error(code, stderr, truncated, 'truncated')
    complete = [index for index in indexes
                if index.chunk_start_offset + index.chunk_length <= cut]
    expected, pipeline = expected_before(tmp_path / 'prefix.mcap', intact,
                                         log_times_of_chunks(intact, complete))
    assert pipeline.accepted > 100
    assert_valid_output(out)
    assert_outputs_match(out, expected)
    assert 'stopped early' in stdout and 'truncated' in stdout


def test_truncated_file_by_the_console_script_has_no_traceback(tmp_path, damaged_pair):
    intact, indexes = damaged_pair
    truncated = tmp_path / 'cut.mcap'
    truncated.write_bytes(intact.read_bytes()[:indexes[3].chunk_start_offset + 5])
    out = tmp_path / 'out.mcap'
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(REPO_ROOT)] + os.environ.get('PYTHONPATH', '').split(os.pathsep)))
    completed = subprocess.run(
        [sys.executable, '-m', 'ujoint_ros.replay', str(truncated), '-o', str(out)],
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120, env=env)
    assert_one_line_error(completed.returncode, completed.stderr, truncated, 'truncated')
    messages = assert_valid_output(out)
    assert len(messages) > 0


def test_corrupt_chunk_keeps_the_outputs_of_the_chunks_before_it(tmp_path, capsys,
                                                                 damaged_pair):
    intact, indexes = damaged_pair
    data = bytearray(intact.read_bytes())
    bad = indexes[4]
    # A byte in the middle of the compressed records: zstd or the chunk's CRC rejects it.
    middle = bad.chunk_start_offset + bad.chunk_length - bad.compressed_size // 2
    data[middle] ^= 0x5A
    corrupt = tmp_path / 'corrupt.mcap'
    corrupt.write_bytes(bytes(data))
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, corrupt, '-o', out)
    assert_one_line_error(code, stderr, corrupt, 'corrupt chunk')
    expected, _ = expected_before(tmp_path / 'prefix.mcap', intact,
                                  log_times_of_chunks(intact, indexes[:4]))
    assert_valid_output(out)
    assert_outputs_match(out, expected)


def test_missing_input_topic(tmp_path, capsys):
    bag = single_joint_bag(tmp_path / 'run.mcap', 10, np.random.default_rng(33))
    code, _, stderr = run_replay(capsys, bag, '--input-topic', '/wheel_states')
    assert_one_line_error(code, stderr, bag, 'no topic /wheel_states', '/joint_states')
    assert not (tmp_path / 'run_ujoint.mcap').exists()


def test_input_topic_of_another_message_type(tmp_path, capsys):
    bag = write_bag(tmp_path / 'run.mcap', [
        ('/joint_states', joint_state(T0, ['input_shaft'], [0.0], [1.0]), T0),
        ('/imu', b'\x00\x01\x00\x00' + bytes(60), T0 + 1)],
        {'/imu': 'geometry_msgs/msg/QuaternionStamped'})
    code, _, stderr = run_replay(capsys, bag, '--input-topic', '/imu')
    assert_one_line_error(code, stderr, bag, '/imu', 'geometry_msgs/msg/QuaternionStamped',
                          'not sensor_msgs/msg/JointState')
    assert not (tmp_path / 'run_ujoint.mcap').exists()


def test_a_message_type_the_package_does_not_know(tmp_path, capsys):
    # Written with the mcap library directly: BagWriter only writes types it has .msg files of.
    path = tmp_path / 'custom.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema('acme_msgs/msg/ShaftState', 'ros2msg',
                                        b'float64 angle\nfloat64 speed\n')
        channel = writer.register_channel('/joint_states', 'cdr', schema)
        writer.add_message(channel, T0, b'\x00\x01\x00\x00' + bytes(16), T0)
        writer.finish()
    code, _, stderr = run_replay(capsys, path)
    assert_one_line_error(code, stderr, path, 'no sensor_msgs/msg/JointState topic',
                          '/joint_states')
    code, _, stderr = run_replay(capsys, path, '--input-topic', '/joint_states')
    assert_one_line_error(code, stderr, path, 'acme_msgs/msg/ShaftState')
    assert not (tmp_path / 'custom_ujoint.mcap').exists()


@pytest.mark.parametrize('kind', ['no_topics', 'topic_without_messages', 'zero_bytes'])
def test_empty_bag(tmp_path, capsys, kind):
    path = tmp_path / f'{kind}.mcap'
    if kind == 'zero_bytes':
        path.write_bytes(b'')
        words = ('empty', '0 bytes')
    else:
        with BagWriter(path) as writer:
            if kind == 'topic_without_messages':
                writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        words = ('holds no messages',)
    code, _, stderr = run_replay(capsys, path)
    assert_one_line_error(code, stderr, path, *words)
    assert not (tmp_path / f'{kind}_ujoint.mcap').exists()


def test_unreadable_path(tmp_path, capsys, monkeypatch):
    bag = single_joint_bag(tmp_path / 'secret.mcap', 10, np.random.default_rng(34))
    if os.geteuid() != 0:
        bag.chmod(0)
    else:
        # root reads any file whatever its mode: make the bag package's open fail as it would.
        real_open = open

        def refusing_open(file, *args, **kwargs):
            if Path(file) == bag:
                raise PermissionError(13, 'Permission denied', str(file))
            return real_open(file, *args, **kwargs)

        for module in (bag_reader, mcap_reader):
            monkeypatch.setattr(module, 'open', refusing_open, raising=False)
    try:
        code, _, stderr = run_replay(capsys, bag)
    finally:
        bag.chmod(0o644)
    assert_one_line_error(code, stderr, bag, 'Permission denied')
    assert not (tmp_path / 'secret_ujoint.mcap').exists()


def test_nonexistent_path(tmp_path, capsys):
    missing = tmp_path / 'never_recorded.mcap'
    code, _, stderr = run_replay(capsys, missing)
    assert_one_line_error(code, stderr, missing, 'no such file')


def test_directory_without_metadata(tmp_path, capsys):
    directory = tmp_path / 'loose'
    directory.mkdir()
    single_joint_bag(directory / 'loose_0.mcap', 10, np.random.default_rng(35))
    code, _, stderr = run_replay(capsys, directory)
    assert_one_line_error(code, stderr, directory, 'metadata.yaml', 'loose_0.mcap')
    assert not (tmp_path / 'loose_ujoint.mcap').exists()


@pytest.mark.parametrize('content, words', [
    # Before: '... parameters file: [Errno 2] No such file or directory: ...', Python's words.
    (None, ('cannot read parameters file: No such file or directory',)),
    ('/**: [unclosed\n', ('cannot read parameters file',)),
    ('- just\n- a list\n', ('maps node names',)),
    ('/**:\n  shaft_angle: 0.5\n', ('no ros__parameters',)),
    ('/**:\n  ros__parameters:\n    shaft_angle: 1.6\n', ('shaft_angle',)),
    ('/**:\n  ros__parameters:\n    qos_depth: many\n', ('qos_depth', 'integer')),
    ('/**:\n  ros__parameters:\n    cross_inertia: [1.0, 0.1, 0.1]\n', ('cross_inertia',)),
])
def test_bad_params_file(tmp_path, capsys, content, words):
    bag = single_joint_bag(tmp_path / 'run.mcap', 10, np.random.default_rng(36))
    params = tmp_path / 'params.yaml'
    if content is not None:
        params.write_text(content)
    code, _, stderr = run_replay(capsys, bag, '--params-file', params)
    assert_one_line_error(code, stderr, params, *words)
    assert not (tmp_path / 'run_ujoint.mcap').exists()


def test_params_the_node_does_not_declare_are_ignored_with_a_warning(tmp_path, capsys):
    bag = single_joint_bag(tmp_path / 'run.mcap', 10, np.random.default_rng(37))
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'shaft_angel': 0.2, 'use_sim_time': True}}}))
    code, _, stderr = run_replay(capsys, bag, '--params-file', params, '--quiet')
    assert code == 0
    assert 'shaft_angel' in stderr and 'use_sim_time' in stderr and str(params) in stderr
    assert len(assert_valid_output(tmp_path / 'run_ujoint.mcap')) == 6 * 10


def test_copy_input_keeps_a_type_without_a_definition_here(tmp_path, capsys):
    path = tmp_path / 'custom.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='test')
        custom = writer.register_schema('acme_msgs/msg/ShaftState', 'ros2msg',
                                        b'float64 angle\n')
        joints = writer.register_schema('sensor_msgs/msg/JointState', 'ros2msg', b'# any\n')
        writer.add_message(writer.register_channel('/acme', 'cdr', custom), T0,
                           b'\x00\x01\x00\x00' + bytes(8), T0)
        writer.add_message(writer.register_channel('/joint_states', 'cdr', joints), T0 + 1,
                           joint_state(T0, ['input_shaft'], [0.0], [1.0]), T0 + 1)
        writer.finish()
    code, _, stderr = run_replay(capsys, path, '--copy-input', '--quiet')
    assert code == 0, stderr
    # A type with no definition installed here is copied with the input's own schema.
    with open(tmp_path / 'custom_ujoint.mcap', 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        copied = [(channel.topic, schema.name, schema.data, message.data)
                  for schema, channel, message in reader.iter_messages(topics=['/acme'])]
    assert copied == [('/acme', 'acme_msgs/msg/ShaftState', b'float64 angle\n',
                       b'\x00\x01\x00\x00' + bytes(8))]
    (tmp_path / 'custom_ujoint.mcap').unlink()
    code, _, stderr = run_replay(capsys, path, '--quiet')   # without copying, it is fine
    assert code == 0, stderr
    assert len(assert_valid_output(tmp_path / 'custom_ujoint.mcap')) == 4   # no effort


def test_an_interrupt_finishes_the_output_with_what_was_read(tmp_path, capsys, monkeypatch):
    bag = single_joint_bag(tmp_path / 'run.mcap', 300, np.random.default_rng(38))
    real_messages = BagReader.messages

    def interrupted_after_120(self, topics=None):
        for count, message in enumerate(real_messages(self, topics)):
            if count == 120:
                raise KeyboardInterrupt
            yield message

    monkeypatch.setattr(BagReader, 'messages', interrupted_after_120)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out)
    monkeypatch.undo()
    assert code == 130 and stderr.splitlines() == [f'ujoint_replay: {replay.INTERRUPTED}']
    with open(bag, 'rb') as stream:
        first = [m.log_time for _, _, m in make_reader(stream).iter_messages()][:120]
    expected, _ = expected_before(tmp_path / 'prefix.mcap', bag, first)
    assert_valid_output(out)
    assert_outputs_match(out, expected)
    assert 'read      120 messages' in stdout
