# SPDX-License-Identifier: Apache-2.0
"""
The package under the real ``ros2`` command line (ros2cli 0.32), from the colcon install.

``ros2 pkg executables`` and ``ros2 run NAME --help`` for every executable of setup.py;
``ros2 node list`` and ``ros2 param describe/set`` on a running ``ujoint_node`` (a refusal
carries the node's reason);
``ros2 topic echo --once`` of its output; Ctrl-C on ``ros2 run`` (node, demo): exit 0, no
traceback.
"""

from conftest import console_scripts
import pytest
from ros2_tools import Interactive, real_tool_fixtures, run

pytestmark = [pytest.mark.dds, pytest.mark.colcon]


ros2, env = real_tool_fixtures()


def test_ros2_pkg_executables_lists_every_console_script(ros2, env):
    completed = run([ros2, 'pkg', 'executables', 'ujoint_ros'], env)
    assert completed.returncode == 0, completed.stdout
    listed = {line.split()[1] for line in completed.stdout.splitlines() if line.strip()}
    assert listed == set(console_scripts()), completed.stdout


# -h for ujoint_node alone (it had neither); the others' argparse or drive.py treat both alike.
@pytest.mark.parametrize('executable, flag', [(name, '--help') for name in sorted(
    console_scripts())] + [('ujoint_node', '-h')])
def test_ros2_run_help_answers_and_exits_0(ros2, env, executable, flag):
    completed = run([ros2, 'run', 'ujoint_ros', executable, flag], env, timeout=60)
    assert completed.returncode == 0, completed.stdout
    assert 'usage:' in completed.stdout and 'Traceback' not in completed.stdout, \
        completed.stdout


@pytest.fixture
def running_node(ros2, env, tmp_path):
    """Run the README's second quick-start line: a node in /rear_axle on /joint_states."""
    with Interactive([ros2, 'run', 'ujoint_ros', 'ujoint_node', '--ros-args', '-r',
                      '__ns:=/rear_axle', '-r', 'input_joint_states:=/joint_states', '-p',
                      'input_joint:=prop_shaft_joint'], env, tmp_path / 'node.log') as node:
        node.wait_for('ready:')
        yield node
        code = node.ctrl_c()
        assert code == 0, node.output()
        assert 'Traceback' not in node.output(), node.output()
        assert not node.left_behind(), node.output()


def test_ros2_param_describe_and_set_on_the_running_node(ros2, env, running_node):
    def param(*words):
        # Without the daemon each call discovers the node anew, for --spin-time seconds: on a
        # busy machine that may not be enough, and ros2 says 'Node not found'; then again.
        for _ in range(20):
            completed = run([ros2, 'param', *words, '--no-daemon', '--spin-time', '1'], env,
                            timeout=90)
            if 'Node not found' not in completed.stdout:
                return completed
        return completed

    for _ in range(20):   # ros2 node list: what discovery has seen so far
        listed = run([ros2, 'node', 'list', '--no-daemon', '--spin-time', '1'], env)
        if '/rear_axle/ujoint' in listed.stdout.split():
            break
    assert '/rear_axle/ujoint' in listed.stdout.split(), listed.stdout
    described = param('describe', '/rear_axle/ujoint', 'shaft_angle')
    assert described.returncode == 0, described.stdout
    assert 'Type: double' in described.stdout and 'Bend angle a' in described.stdout, \
        described.stdout
    read_only = param('describe', '/rear_axle/ujoint', 'input_joint')
    assert 'Read only: true' in read_only.stdout, read_only.stdout

    accepted = param('set', '/rear_axle/ujoint', 'shaft_angle', '0.4')
    assert 'Set parameter successful' in accepted.stdout, accepted.stdout
    got = param('get', '/rear_axle/ujoint', 'shaft_angle')
    assert 'Double value is: 0.4' in got.stdout, got.stdout
    refused = param('set', '/rear_axle/ujoint', 'shaft_angle', '1.6')
    assert 'Setting parameter failed: shaft_angle must be in' in refused.stdout, \
        refused.stdout
    refused = param('set', '/rear_axle/ujoint', 'input_joint', 'other')
    assert 'Setting parameter failed' in refused.stdout, refused.stdout


def test_ros2_topic_echo_once_sees_the_nodes_output(ros2, env, running_node, tmp_path):
    with Interactive([ros2, 'run', 'ujoint_ros', 'ujoint_drive', '--ros-args', '-r',
                      'input_joint_states:=/joint_states', '-p', 'joint_name:=prop_shaft_joint',
                      '-p', 'rate:=50.0'], env, tmp_path / 'drive.log') as drive:
        echoed = run([ros2, 'topic', 'echo', '--once', '--no-daemon', '--timeout', '60',
                      '/rear_axle/output_joint_states', 'sensor_msgs/msg/JointState'], env,
                     timeout=120)
        assert echoed.returncode == 0, echoed.stdout
        assert '- output_shaft' in echoed.stdout and 'velocity:' in echoed.stdout, echoed.stdout
        assert drive.ctrl_c() == 0, drive.output()


def test_ctrl_c_on_ros2_run_ujoint_demo_exits_0_without_traceback(ros2, env, tmp_path):
    with Interactive([ros2, 'run', 'ujoint_ros', 'ujoint_demo', '--duration', '120'], env,
                     tmp_path / 'demo.log') as demo:
        demo.wait_for('outputs=')
        code = demo.ctrl_c()
        assert code == 0, demo.output()
        assert 'Traceback' not in demo.output() and 'Summary' in demo.output(), demo.output()
        assert not demo.left_behind(), demo.output()
