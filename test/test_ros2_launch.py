# SPDX-License-Identifier: Apache-2.0
"""
Each launch file under the real ``ros2 launch`` (launch 3.4, launch_ros 0.26).

From the colcon install: its arguments, namespace and remaps, outputs on the topics they
should reach (read by the real ``ros2 topic echo --once``), Ctrl-C: exit 0 and no process left
behind.

``driveline.launch.py`` needs robot_state_publisher and RViz (C++, not installed here): started
as it is, it must stop naming what is missing before anything runs, also when only RViz is
missing (a stand-in robot_state_publisher package, in a prefix of its own, says whether it was
started); ``robot_state_publisher:=false rviz:=false`` runs the rest.
"""

import math
import os
import stat

from conftest import REPO_ROOT
import pytest
from ros2_tools import Interactive, real_tool_fixtures, run

pytestmark = [pytest.mark.dds, pytest.mark.colcon, pytest.mark.slow]


ros2, env = real_tool_fixtures()


def echo_once(ros2, env, topic, message_type='sensor_msgs/msg/JointState', timeout=60):
    """Return what the real ``ros2 topic echo --once`` prints of ``topic``; fail if nothing."""
    # The type given: echo then subscribes at once instead of looking the topic up, which
    # fails while discovery has not yet seen the publisher.
    completed = run([ros2, 'topic', 'echo', '--once', '--no-daemon', '--timeout', str(timeout),
                     topic, message_type], env, timeout=timeout + 30)
    assert completed.returncode == 0, completed.stdout
    return completed.stdout


def first_value(echoed, field):
    """Return the first number of the list ``field`` in what ``ros2 topic echo`` printed."""
    lines = echoed.splitlines()
    start = lines.index(f'{field}:')
    return float(lines[start + 1].lstrip('- '))


def stop_and_check(launch):
    """Ctrl-C the launch; assert exit 0, no traceback, and no process of it left alive."""
    code = launch.ctrl_c()
    output = launch.output()
    assert code == 0, f'ros2 launch exit code {code} on Ctrl-C:\n{output}'
    assert 'Traceback' not in output, output
    left = launch.left_behind()
    assert not left, f'left running after ros2 launch ended: {left}\n{output}'
    return output


#: The arguments each launch file declares, as ``--show-args`` lists them.
ARGUMENTS = {
    'ujoint.launch.py': {'namespace', 'params_file', 'input_topic', 'use_sim_time'},
    'double_cardan.launch.py': {'shaft_angle', 'params_file', 'with_drive', 'drive_profile',
                                'drive_speed', 'use_sim_time'},
    'command.launch.py': {'namespace', 'params_file', 'input_topic', 'input_joint',
                          'output_joint', 'command_interface', 'use_sim_time'},
    'driveline.launch.py': {'xacro_file', 'shaft_angle', 'yoke_phase', 'prefix', 'params_file',
                            'with_drive', 'robot_state_publisher', 'rviz'},
}
LAUNCH_FILES = sorted(path.name for path in (REPO_ROOT / 'launch').glob('*.launch.py'))


def test_every_launch_file_is_run_here():
    # Each file of launch/ has a test below that starts it (a new one needs its own).
    assert set(LAUNCH_FILES) == set(ARGUMENTS), (
        f'launch files without a real-launch test here: {set(LAUNCH_FILES) - set(ARGUMENTS)}')


@pytest.mark.parametrize('launch_file', LAUNCH_FILES)
def test_show_args_lists_the_declared_arguments(ros2, env, launch_file):
    completed = run([ros2, 'launch', 'ujoint_ros', launch_file, '--show-args'], env)
    assert completed.returncode == 0, completed.stdout
    shown = {line.strip().strip("'").rstrip(':').strip("'")
             for line in completed.stdout.splitlines() if line.startswith("    '")}
    assert shown == ARGUMENTS.get(launch_file), completed.stdout


def test_one_joint_in_a_namespace_with_its_input_remapped(ros2, env, tmp_path):
    with Interactive([ros2, 'launch', 'ujoint_ros', 'ujoint.launch.py', 'namespace:=rear_axle',
                      'input_topic:=/joint_states'], env, tmp_path / 'launch.log') as launch, \
            Interactive([ros2, 'run', 'ujoint_ros', 'ujoint_drive', '--ros-args', '-r',
                         'input_joint_states:=/joint_states', '-p', 'rate:=50.0'], env,
                        tmp_path / 'drive.log') as drive:
        launch.wait_for('ready:')
        echoed = echo_once(ros2, env, '/rear_axle/output_joint_states')
        assert 'output_shaft' in echoed, echoed
        stop_and_check(launch)
        assert drive.ctrl_c() == 0, drive.output()


def test_double_cardan_turns_the_rear_shaft(ros2, env, tmp_path):
    with Interactive([ros2, 'launch', 'ujoint_ros', 'double_cardan.launch.py',
                      'shaft_angle:=0.35', 'drive_profile:=sine', 'drive_speed:=5.0'], env,
                     tmp_path / 'launch.log') as launch:
        launch.wait_for('ready:')
        echoed = echo_once(ros2, env, '/rear_joint/output_joint_states')
        assert 'output_shaft' in echoed, echoed
        # The front joint's output is the rear joint's input, under the name it reads.
        assert 'intermediate_shaft' in echo_once(ros2, env, '/front_joint/output_joint_states')
        stop_and_check(launch)


def test_two_quick_ctrl_cs_still_end_every_process_cleanly(ros2, env, tmp_path):
    # Each node gets three SIGINTs: the terminal's two and launch's forwarded copy of the
    # first. The last came while the node's interpreter finalized, after Python had put the
    # default handler back: "process has died [..., exit code -2]".
    with Interactive([ros2, 'launch', 'ujoint_ros', 'double_cardan.launch.py'], env,
                     tmp_path / 'launch.log') as launch:
        launch.wait_for('ready:')
        launch.wait_for('/rear_joint/ujoint ')
        launch.wait_for('profile on ')   # the drive, whose Ctrl-C during its imports is Python's
        code = launch.ctrl_c(presses=2, gap=0.2)
        output = launch.output()
        assert code == 0, output
        assert 'process has died' not in output and 'Traceback' not in output, output
        assert output.count('process has finished cleanly') == 3, output
        assert not launch.left_behind(), output


def test_command_in_a_namespace_converts_an_output_command_for_the_motor(ros2, env, tmp_path):
    # The README's line: both nodes in /rear_axle; an output command (published until the
    # converted one is echoed: a reader matches late on a busy machine) comes out for the motor.
    with Interactive([ros2, 'launch', 'ujoint_ros', 'command.launch.py', 'namespace:=rear_axle',
                      'command_interface:=position'], env, tmp_path / 'launch.log') as launch:
        launch.wait_for('/rear_axle/ujoint_command')
        launch.wait_for('/rear_axle/ujoint ')
        with Interactive([ros2, 'topic', 'pub', '-r', '5', '/rear_axle/output_command',
                          'sensor_msgs/msg/JointState',
                          '{name: [output_shaft], position: [0.5], velocity: [6.28]}'], env,
                         tmp_path / 'pub.log') as publisher:
            echoed = echo_once(ros2, env, '/rear_axle/input_command')
            array = echo_once(ros2, env, '/rear_axle/input_command_array',
                              'std_msgs/msg/Float64MultiArray')
            publisher.ctrl_c()
        assert '- input_shaft' in echoed, echoed
        # At a = 30 deg and beta = 0 the motor leads: phi1 = atan(tan(0.5) / cos a) > 0.5.
        expected = math.atan(math.tan(0.5) / math.cos(math.radians(30.0)))
        assert first_value(echoed, 'position') == pytest.approx(expected, abs=1e-9), echoed
        assert first_value(array, 'data') == pytest.approx(expected, abs=1e-9), array
        stop_and_check(launch)


def test_driveline_without_robot_state_publisher_and_rviz_runs_the_rest(ros2, env, tmp_path):
    with Interactive([ros2, 'launch', 'ujoint_ros', 'driveline.launch.py',
                      'robot_state_publisher:=false', 'rviz:=false'], env,
                     tmp_path / 'launch.log') as launch:
        launch.wait_for('ready:')
        echoed = echo_once(ros2, env, '/cross_orientation', 'geometry_msgs/msg/QuaternionStamped')
        assert 'frame_id: ujoint_base' in echoed, echoed
        stop_and_check(launch)


def _stand_in_package(prefix, package, executable):
    """
    Put a package ``package`` with a script ``executable`` into the ament prefix ``prefix``.

    The script writes ``<prefix>/started`` and sleeps: whether it ran is then a file.
    """
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True, exist_ok=True)
    (index / package).write_text('')
    (prefix / 'share' / package).mkdir(parents=True, exist_ok=True)
    script = prefix / 'lib' / package / executable
    script.parent.mkdir(parents=True, exist_ok=True)
    script.write_text(f'#!/bin/sh\ntouch {prefix / "started"}\nexec sleep 600\n')
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return prefix / 'started'


@pytest.mark.parametrize('missing, with_stand_in', [
    ('robot_state_publisher', False),   # neither installed, as here
    ('rviz2', True),   # robot_state_publisher there, RViz not (the default rviz:=true)
])
def test_driveline_with_a_package_missing_starts_nothing(ros2, env, tmp_path, missing,
                                                         with_stand_in):
    started = None
    if with_stand_in:
        prefix = tmp_path / 'stand_in'
        started = _stand_in_package(prefix, 'robot_state_publisher', 'robot_state_publisher')
        env = dict(env, AMENT_PREFIX_PATH=os.pathsep.join([str(prefix),
                                                           env['AMENT_PREFIX_PATH']]))
    with Interactive([ros2, 'launch', 'ujoint_ros', 'driveline.launch.py'], env,
                     tmp_path / 'launch.log') as launch:
        code = launch.wait(timeout=120)
        output = launch.output()
        assert code != 0, output
        assert f"package '{missing}'" in output and 'Nothing was started' in output, output
        assert 'process started' not in output, output
        assert not launch.left_behind(grace=1.0), output
    if started is not None:
        assert not started.exists(), 'the stand-in robot_state_publisher was started'
        # The stand-in is a package launch finds: with rviz:=false it is started.
        with Interactive([ros2, 'launch', 'ujoint_ros', 'driveline.launch.py', 'rviz:=false'],
                         env, tmp_path / 'with_rsp.log') as launch:
            launch.wait_for('ready:')
            assert started.exists(), launch.output()
            stop_and_check(launch)


@pytest.mark.parametrize('launch_file, argument', [
    ('double_cardan.launch.py', 'drive_profile:=wobble'),
    ('ujoint.launch.py', 'use_sim_time:=no'),
    ('driveline.launch.py', 'rviz:=maybe'),
])
def test_an_argument_outside_its_choices_is_refused_before_anything_starts(
        ros2, env, tmp_path, launch_file, argument):
    # What launch_check no longer checks: the real launch does.
    completed = run([ros2, 'launch', 'ujoint_ros', launch_file, argument], env)
    assert completed.returncode != 0, completed.stdout
    assert argument.split(':=')[1] in completed.stdout and 'process started' not in \
        completed.stdout, completed.stdout
