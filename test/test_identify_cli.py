# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_identify`` reads a log of two encoders and writes the parameters the node takes.

Logs are written in ``tmp_path`` by the package's BagWriter with ``cdr.encode_joint_state``,
and one by ``rosbags`` (an independent writer). The motion is a drive profile
(``ujoint_ros.drive``) and the truth the pin-geometry reference (see ``test_identify``).
Every refusal is checked by its message and exit code (1 for the log, 2 for a flag). The test
that the node loads the written file uses DDS: run it inside ``/tmp/isolated``.
"""

import math

from identify_signals import drive_input, encoders, JOINT_STATE, T0, true_output, write_one_topic
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from ujoint_ros import cdr, replay, replay_engine
from ujoint_ros.bag import BagWriter
from ujoint_ros.identify_cli import main
import yaml

A, BETA = math.radians(25.0), 0.6


def motion(duration=10.0, a=A, beta=BETA, sign=1, **profile):
    """Return ``(t, x, y, omega1)`` of two 4096-count wrapped encoders on a sine-speed drive."""
    t, phi1, omega1 = drive_input(duration=duration, **profile)
    x, y = encoders(phi1, true_output(phi1, a, beta), sign=sign, offset=0.5)
    return t, x, y, omega1


def write_two_topics(path, t, x, y, skew_ns=0):
    """Write the input on /motor/joint_states, the output on /wheel/joint_states."""
    with BagWriter(path) as bag:
        motor = bag.add_topic('/motor/joint_states', JOINT_STATE)
        wheel = bag.add_topic('/wheel/joint_states', JOINT_STATE)
        for k in range(t.size):
            stamp = T0 + int(round(t[k] * 1e9))
            bag.write(motor, cdr.encode_joint_state(
                stamp // 1_000_000_000, stamp % 1_000_000_000, '', ['motor'], [x[k]], [], []),
                stamp)
            stamp += skew_ns
            bag.write(wheel, cdr.encode_joint_state(
                stamp // 1_000_000_000, stamp % 1_000_000_000, '', ['wheel'], [y[k]], [], []),
                stamp)
    return path


def identify_cli(capsys, *args):
    """Run ``ujoint_identify``; return ``(exit code, stdout, stderr)``."""
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_topic_args(path):
    return (path, '--input-topic', '/joint_states', '--input-joint', 'motor',
            '--output-joint', 'wheel')


def reported(out, name):
    """Return the value (deg) printed for ``name`` ('a' or 'beta')."""
    for line in out.splitlines():
        if f' {name} ' in line and '=' in line:
            return float(line.split('=')[1].split('deg')[0])
    raise AssertionError(f'no {name} in:\n{out}')


def test_one_topic_log_is_identified_and_written_as_node_parameters(tmp_path, capsys):
    t, x, y, _ = motion()
    bag = write_one_topic(tmp_path / 'run.mcap', t, x, y)
    params = tmp_path / 'params.yaml'
    code, out, err = identify_cli(capsys, *one_topic_args(bag), '-o', params)
    assert code == 0, err
    assert abs(reported(out, 'a') - 25.0) < 0.05
    assert abs(reported(out, 'beta') - math.degrees(BETA)) < 0.2
    assert 'counts of 4096 per turn' in out
    document = yaml.safe_load(params.read_text())
    # input_joint too: without it a replay of these two-joint messages answers nothing.
    assert set(document['/**']['ros__parameters']) == {'shaft_angle', 'yoke_phase', 'input_joint'}
    assert document['/**']['ros__parameters']['input_joint'] == 'motor'
    values = document['/**']['ros__parameters']
    assert abs(math.degrees(values['shaft_angle']) - 25.0) < 0.05
    # The replay takes the file as it is: no unknown key, the joint it describes.
    loaded, (joint, _), ignored = replay_engine.load_parameters(params)
    assert ignored == []
    assert joint.shaft_angle == values['shaft_angle']
    assert joint.yoke_phase == values['yoke_phase']


def test_replay_runs_with_the_written_parameters_file(tmp_path, capsys):
    t, x, y, _ = motion(duration=3.0)
    bag = write_one_topic(tmp_path / 'run.mcap', t, x, y)
    params = tmp_path / 'params.yaml'
    assert identify_cli(capsys, *one_topic_args(bag), '-o', params)[0] == 0
    single = write_two_topics(tmp_path / 'input.mcap', t[:200], x[:200], y[:200])
    code = replay.main([str(single), '--input-topic', '/motor/joint_states', '--params-file',
                        str(params), '-o', str(tmp_path / 'out.mcap'), '--quiet'])
    assert code == 0, capsys.readouterr().err
    assert (tmp_path / 'out.mcap').stat().st_size > 0


def test_node_loads_the_written_parameters_file(tmp_path, capsys, ros_domain):
    """A UJointNode started with --params-file of the written file has its geometry (DDS)."""
    import rclpy
    from ujoint_ros.node import UJointNode

    t, x, y, _ = motion(duration=3.0)
    bag = write_one_topic(tmp_path / 'run.mcap', t, x, y)
    params = tmp_path / 'params.yaml'
    assert identify_cli(capsys, *one_topic_args(bag), '-o', params)[0] == 0
    values = yaml.safe_load(params.read_text())['/**']['ros__parameters']
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain,
               args=['ujoint_node', '--ros-args', '--params-file', str(params)])
    try:
        node = UJointNode(context=context)
        try:
            assert node.get_parameter('shaft_angle').value == values['shaft_angle']
            assert node.get_parameter('yoke_phase').value == values['yoke_phase']
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_speeds_in_the_messages_are_used(tmp_path, capsys):
    t, x, y, omega1 = motion(duration=4.0)
    from ujoint_ros.model import CardanJoint
    omega2 = CardanJoint(A, BETA).solve(np.unwrap(x), omega1).output_speed
    with BagWriter(tmp_path / 'v.mcap') as bag:
        channel = bag.add_topic('/joint_states', JOINT_STATE)
        for k in range(t.size):
            stamp = T0 + int(round(t[k] * 1e9))
            bag.write(channel, cdr.encode_joint_state(
                stamp // 1_000_000_000, stamp % 1_000_000_000, '', ['motor', 'wheel'],
                [x[k], y[k]], [omega1[k], omega2[k]], []), stamp)
    code, out, err = identify_cli(capsys, *one_topic_args(tmp_path / 'v.mcap'))
    assert code == 0, err
    assert 'speeds used' in out
    code, out, err = identify_cli(capsys, *one_topic_args(tmp_path / 'v.mcap'), '--no-velocity')
    assert 'positions only' in out


def test_two_topics_are_paired_by_stamp_within_the_tolerance(tmp_path, capsys):
    t, x, y, _ = motion(duration=4.0)
    bag = write_two_topics(tmp_path / 'two.mcap', t, x, y, skew_ns=20_000)
    args = (bag, '--input-topic', '/motor/joint_states', '--input-joint', 'motor',
            '--output-topic', '/wheel/joint_states', '--output-joint', 'wheel')
    code, out, err = identify_cli(capsys, *args)
    assert code == 0, err
    assert abs(reported(out, 'a') - 25.0) < 0.05
    # A skew of 20 us beyond a 10 us tolerance pairs nothing.
    code, out, err = identify_cli(capsys, *args, '--stamp-tolerance', '1e-5')
    assert code == 1
    assert err.startswith('ujoint_identify: too few samples: 0 ')


def test_a_log_written_by_rosbags_is_identified(tmp_path, capsys):
    """An independent writer: rosbags' rosbag2 MCAP directory and its CDR serializer."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    JointState = typestore.types['sensor_msgs/msg/JointState']
    Header = typestore.types['std_msgs/msg/Header']
    Time = typestore.types['builtin_interfaces/msg/Time']
    t, x, y, _ = motion(duration=4.0, a=math.radians(40.0), beta=-0.9, sign=-1)
    path = tmp_path / 'rosbags_log'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/joint_states', JointState.__msgtype__,
                                           typestore=typestore)
        for k in range(t.size):
            stamp = T0 + int(round(t[k] * 1e9))
            message = JointState(
                header=Header(stamp=Time(sec=stamp // 1_000_000_000,
                                         nanosec=stamp % 1_000_000_000), frame_id=''),
                name=['motor', 'wheel'], position=np.array([x[k], y[k]]),
                velocity=np.array([], dtype=float), effort=np.array([], dtype=float))
            writer.write(connection, stamp, typestore.serialize_cdr(message,
                                                                    JointState.__msgtype__))
    code, out, err = identify_cli(capsys, *one_topic_args(path))
    assert code == 0, err
    assert abs(reported(out, 'a') - 40.0) < 0.05
    assert abs(reported(out, 'beta') - math.degrees(-0.9)) < 0.2
    assert 'counts the other way' in out


def test_plot_draws_a_png(tmp_path, capsys):
    t, x, y, _ = motion(duration=2.0)
    bag = write_one_topic(tmp_path / 'run.mcap', t, x, y)
    code, _, err = identify_cli(capsys, *one_topic_args(bag), '--plot', tmp_path / 'fit.png')
    assert code == 0, err
    assert (tmp_path / 'fit.png').read_bytes().startswith(b'\x89PNG')


def test_start_and_end_select_the_window(tmp_path, capsys):
    """A window of 0.3 s holds less than a turn: refused; 1 s to 3 s is identified."""
    t, x, y, _ = motion(duration=4.0)
    bag = write_one_topic(tmp_path / 'run.mcap', t, x, y)
    code, _, err = identify_cli(capsys, *one_topic_args(bag), '--start', '1.0', '--end', '1.3')
    assert code == 1
    assert err.startswith('ujoint_identify: less than one input turn: ')
    code, out, err = identify_cli(capsys, *one_topic_args(bag), '--start', '1', '--end', '3')
    assert code == 0, err
    assert '2001 samples' in out


@pytest.mark.parametrize('flags, named', [
    (('--stamp-tolerance', '-0.001'), 'argument --stamp-tolerance: must be a finite number >= 0, '
                                      "got '-0.001'"),
    (('--stamp-tolerance', 'nan'), 'argument --stamp-tolerance: must be a finite number >= 0, '
                                   "got 'nan'"),
    (('--stamp-tolerance', 'soon'), 'argument --stamp-tolerance: expected a number of seconds, '
                                    "got 'soon'"),
    (('--start', '3', '--end', '1'), 'argument --start: 3 is after --end 1'),
])
def test_a_window_or_tolerance_that_selects_nothing_is_a_usage_error(tmp_path, capsys, flags,
                                                                     named):
    """Before: exit 1 and 'too few samples: 0', which did not say which flag was wrong."""
    t, x, y, _ = motion(duration=4.0)
    bag = write_one_topic(tmp_path / 'run.mcap', t, x, y)
    code, out, err = identify_cli(capsys, *one_topic_args(bag), *flags)
    assert code == 2, err
    assert err.splitlines()[0].startswith('usage: ujoint_identify ')
    assert err.splitlines()[-1] == f'ujoint_identify: error: {named}', err
    assert 'too few samples' not in err and out == ''
    # The same window the right way round, and a tolerance of 0, are taken.
    code, _, err = identify_cli(capsys, *one_topic_args(bag), '--start', '1', '--end', '3',
                                '--stamp-tolerance', '0')
    assert code == 0, err


@pytest.mark.parametrize('case, expected', [
    ('missing_output_joint', "joint 'shaft' is in no message on /joint_states (joints seen "
                             'there: motor, wheel)'),
    ('missing_topic', 'no topic /nothing in the log'),
    ('too_few', 'too few samples: 30 '),
    ('still', 'the shafts stand still'),
    ('short', 'less than one input turn'),
    ('aligned', 'beta is unobservable; a < '),
    ('unrelated', 'the output does not follow the input'),
    ('not_a_bag', 'not'),
])
def test_each_refusal_is_one_line_and_exit_1(tmp_path, capsys, case, expected):
    t, x, y, _ = motion(duration=3.0)
    args = None
    if case == 'missing_output_joint':
        bag = write_one_topic(tmp_path / 'b.mcap', t, x, y)
        args = (bag, '--input-topic', '/joint_states', '--input-joint', 'motor',
                '--output-joint', 'shaft')
    elif case == 'missing_topic':
        bag = write_one_topic(tmp_path / 'b.mcap', t, x, y)
        args = (bag, '--input-topic', '/nothing', '--input-joint', 'motor',
                '--output-joint', 'wheel')
    elif case == 'too_few':
        bag = write_one_topic(tmp_path / 'b.mcap', t[:30], x[:30], y[:30])
    elif case == 'still':
        bag = write_one_topic(tmp_path / 'b.mcap', t, np.full(t.size, x[0]),
                              np.full(t.size, y[0]))
    elif case == 'short':
        bag = write_one_topic(tmp_path / 'b.mcap', t[:300], x[:300], y[:300])
    elif case == 'aligned':
        t, x, y, _ = motion(duration=3.0, a=0.0)
        bag = write_one_topic(tmp_path / 'b.mcap', t, x, y)
    elif case == 'unrelated':
        y = np.random.default_rng(2).uniform(-math.pi, math.pi, t.size)
        bag = write_one_topic(tmp_path / 'b.mcap', t, x, y)
    else:
        bag = tmp_path / 'b.mcap'
        bag.write_bytes(b'this is not an mcap file at all')
    code, out, err = identify_cli(capsys, *(args or one_topic_args(bag)))
    assert code == 1
    assert err.startswith('ujoint_identify: ') and err.count('\n') == 1, err
    assert expected in err, err
    assert 'Traceback' not in err + out


def test_joint_names_come_from_repeated_params_files_merged_in_order(tmp_path, capsys):
    """--params-file twice (issue 28): the later file's values win, the earlier's stay."""
    t, x, y, _ = motion(duration=4.0)
    bag = write_one_topic(tmp_path / 'run.mcap', t, x, y)
    node = tmp_path / 'node.yaml'
    node.write_text('/**:\n  ros__parameters:\n    input_joint: motor\n'
                    '    identify_output_joint: spindle\n')
    wheel = tmp_path / 'wheel.yaml'
    wheel.write_text('/**:\n  ros__parameters:\n    identify_output_joint: wheel\n')
    code, out, err = identify_cli(capsys, bag, '--input-topic', '/joint_states',
                                  '--params-file', node, '--params-file', wheel)
    assert code == 0, err
    assert abs(reported(out, 'a') - 25.0) < 0.05   # motor and wheel: the joint of motion()
    # The other order: 'spindle' wins, and the log has no such joint.
    code, _, err = identify_cli(capsys, bag, '--input-topic', '/joint_states',
                                '--params-file', wheel, '--params-file', node)
    assert code == 1 and 'spindle' in err and err.count('\n') == 1
    # An option given wins over the files; neither: a usage error naming the option.
    code, out, err = identify_cli(capsys, bag, '--input-topic', '/joint_states',
                                  '--params-file', node, '--output-joint', 'wheel')
    assert code == 0, err
    code, _, err = identify_cli(capsys, bag, '--input-topic', '/joint_states',
                                '--params-file', wheel)
    assert code == 2 and '--input-joint is required' in err


@pytest.mark.parametrize('flag, name', [('-o', 'params.yaml'), ('--plot', 'fit.png')])
def test_a_file_that_cannot_be_written_is_named_with_the_reason(tmp_path, capsys, flag, name):
    # Before: "ujoint_identify: [Errno 2] No such file or directory: '.../params.yaml'".
    t, x, y, _ = motion(duration=2.0)
    bag = write_one_topic(tmp_path / 'run.mcap', t, x, y)
    target = tmp_path / 'no_such_directory' / name
    code, _, err = identify_cli(capsys, *one_topic_args(bag), flag, target)
    assert code == 1
    assert err == f'ujoint_identify: {target}: cannot write it: No such file or directory\n'
