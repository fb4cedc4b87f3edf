# SPDX-License-Identifier: Apache-2.0
"""
ujoint_replay on an input that it cannot answer at all: exit 1, one line why, no output file.

A log of a robot's /joint_states with three joints and the package's config (``input_joint``
empty, which takes single-joint messages only), a joint name that is not in the log, a topic
whose messages are no JointState: each would otherwise give a valid but empty output bag and
exit 0, a silent empty result.
"""

from pathlib import Path

import pytest
from replay_helpers import joint_state, params_file, run_replay, write_bag
from ujoint_ros import cdr

T0 = 1_700_000_000 * 1_000_000_000
ROBOT = ['left_wheel', 'propshaft_in', 'right_wheel']
UNKNOWN = 'sensor_msgs/msg/JointState'


def robot_log(path, count=50, names=ROBOT):
    """Write a /joint_states log of ``count`` messages holding the joints ``names``."""
    messages = [('/joint_states', joint_state(T0 + k * 1_000_000, names,
                                              [0.01 * k] * len(names), [1.0] * len(names)),
                 T0 + k * 1_000_000 + 1000) for k in range(count)]
    return write_bag(path, messages)


def assert_refused(code, stderr, output, *words):
    """Exit 1, a single line on stderr holding ``words``, and no output file."""
    assert code == 1, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    for word in words:
        assert word in lines[0], lines[0]
    assert not Path(output).exists(), 'an output file was left behind'
    return lines[0]


def test_a_three_joint_log_with_input_joint_empty_names_the_joints(tmp_path, capsys):
    bag = robot_log(tmp_path / 'robot.mcap')
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out)
    line = assert_refused(code, stderr, out, str(bag), 'no input answered',
                          'all 50 messages on /joint_states were dropped as not_single_joint',
                          'set input_joint to one of: left_wheel, propshaft_in, right_wheel')
    assert line.startswith('ujoint_replay: ')
    assert stdout == ''


def test_an_input_joint_that_is_not_in_the_log_names_the_joints(tmp_path, capsys):
    bag = robot_log(tmp_path / 'robot.mcap')
    out = tmp_path / 'out.mcap'
    params = params_file(tmp_path / 'params.yaml', input_joint='propshaft')
    code, _, stderr = run_replay(capsys, bag, '-o', out, '--params-file', params)
    assert_refused(code, stderr, out, 'dropped as joint_missing', "no joint 'propshaft'",
                   'set input_joint to one of: left_wheel, propshaft_in, right_wheel')


def test_the_same_log_with_the_joint_named_is_answered(tmp_path, capsys):
    """The line's advice works: the named joint answers every message."""
    bag = robot_log(tmp_path / 'robot.mcap')
    out = tmp_path / 'out.mcap'
    params = params_file(tmp_path / 'params.yaml', input_joint='propshaft_in')
    code, stdout, stderr = run_replay(capsys, bag, '-o', out, '--params-file', params)
    assert code == 0, stderr
    assert 'answered  50 inputs' in stdout
    assert out.exists()


def test_messages_that_are_no_joint_state_are_named_so(tmp_path, capsys):
    """A JointState topic whose messages do not decode as one: every message malformed."""
    garbage = cdr.encode_joint_state(1, 0, '', ['a'], [1.0], [], [])[:10]
    bag = write_bag(tmp_path / 'garbage.mcap', [
        ('/joint_states', garbage, T0 + k * 1_000_000) for k in range(20)])
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out)
    assert_refused(code, stderr, out, 'all 20 messages on /joint_states were dropped as '
                   'malformed', 'none is a sensor_msgs/msg/JointState')


def test_a_log_without_a_joint_state_topic_says_so_in_one_line(tmp_path, capsys):
    bag = write_bag(tmp_path / 'strings.mcap', [('/chatter', b'\x00\x01\x00\x00', T0)],
                    topics={'/chatter': 'std_msgs/msg/String'})
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out)
    assert_refused(code, stderr, out, 'no sensor_msgs/msg/JointState topic', '/chatter')


def test_mixed_reasons_are_counted_and_the_joints_named(tmp_path, capsys):
    messages = [('/joint_states', joint_state(T0 + k * 1_000_000, ROBOT, [0.0] * 3),
                 T0 + k * 1_000_000) for k in range(5)]
    messages += [('/joint_states', joint_state(T0 + (10 + k) * 1_000_000, [], []),
                  T0 + (10 + k) * 1_000_000) for k in range(3)]
    bag = write_bag(tmp_path / 'mixed.mcap', messages)
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out)
    assert_refused(code, stderr, out, 'the 8 messages on /joint_states were dropped',
                   'empty 3', 'not_single_joint 5',
                   'joints seen: left_wheel, propshaft_in, right_wheel')


@pytest.mark.parametrize('copy_input', [False, True])
def test_force_over_an_old_output_leaves_none(tmp_path, capsys, copy_input):
    """--force replaces the old output; a run that answers nothing then leaves no file."""
    bag = robot_log(tmp_path / 'robot.mcap')
    out = tmp_path / 'out.mcap'
    out.write_bytes(b'old')
    argv = [bag, '-o', out, '--force'] + (['--copy-input'] if copy_input else [])
    code, _, stderr = run_replay(capsys, *argv)
    assert_refused(code, stderr, out, 'set input_joint to one of:')
