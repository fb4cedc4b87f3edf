# SPDX-License-Identifier: Apache-2.0
"""
The launch files, checked statically for what the real launch accepts silently (``launch_check``).

The real ``ros2 launch`` runs them in ``test_ros2_launch.py`` (namespace, remaps, outputs
flowing, argument choices, missing executables). Here the files run against stand-ins of the
launch classes that record what they are given; the broken launch texts kept inline below show
that the checker reports what it should: a parameter name or value the node refuses, a params
file not installed, a remap that connects nothing, two nodes of one name.
"""

import math

from conftest import REPO_ROOT
from launch_check import (check_double_cardan, check_launch_file, check_launch_text,
                          expand_name, remap_name, TOPICS)
import pytest
from ujoint_ros import topics
from ujoint_ros.drive import PROFILES
import yaml

LAUNCH_DIR = REPO_ROOT / 'launch'
SINGLE = LAUNCH_DIR / 'ujoint.launch.py'
DOUBLE = LAUNCH_DIR / 'double_cardan.launch.py'
CONFIG_INSTALLED = 'share/ujoint_ros/config/ujoint.yaml'


def _config_value(name):
    """Return a value of config/ujoint.yaml, read here on its own."""
    document = yaml.safe_load((REPO_ROOT / 'config' / 'ujoint.yaml').read_text())
    return document['/**']['ros__parameters'][name]


def _problems(report):
    return '\n'.join(report.problems)


def _single(**launch_arguments):
    report = check_launch_file(SINGLE, launch_arguments=launch_arguments)
    assert not report.problems, _problems(report)
    (node,) = report.nodes
    return node


def _double(**launch_arguments):
    report = check_launch_file(DOUBLE, launch_arguments=launch_arguments)
    check_double_cardan(report)
    assert not report.problems, _problems(report)
    return report


# --- ROS 2 name resolution, against the examples of the ROS 2 design article "Remapping
# Names" (design.ros2.org/articles/static_remapping.html), written out by hand. ---

@pytest.mark.parametrize('name, namespace, expected', [
    ('bar', '/ns', '/ns/bar'),
    ('bar', '/', '/bar'),
    ('foo/bar', '/ns', '/ns/foo/bar'),
    ('/foo/bar', '/ns', '/foo/bar'),
    ('~', '/ns', '/ns/node'),
    ('~/camera_info', '/ns', '/ns/node/camera_info'),
    ('~/camera_info', '/', '/node/camera_info'),
])
def test_expand_name_follows_ros2_rules(name, namespace, expected):
    assert expand_name(name, namespace, 'node') == expected


@pytest.mark.parametrize('name, rules, expected', [
    # "foo:=bar in namespace /ns is identical to /ns/foo:=/ns/bar"
    ('foo', [('foo', 'bar')], '/ns/bar'),
    ('/ns/foo', [('foo', 'bar')], '/ns/bar'),
    # "foo:=/foo/bar in namespace /ns is identical to /ns/foo:=/foo/bar"
    ('foo', [('foo', '/foo/bar')], '/foo/bar'),
    # "/foo/bar:=foo in namespace /ns is identical to /foo/bar:=/ns/foo"
    ('/foo/bar', [('/foo/bar', 'foo')], '/ns/foo'),
    # exact match only: /ns/bar:=/ns/foo leaves /ns/barista alone
    ('barista', [('/ns/bar', '/ns/foo')], '/ns/barista'),
    # the first rule that matches wins
    ('foo', [('foo', 'one'), ('/ns/foo', 'two')], '/ns/one'),
    ('foo', [('other', 'x')], '/ns/foo'),
])
def test_remap_name_follows_ros2_rules(name, rules, expected):
    assert remap_name(name, '/ns', 'node', rules) == expected


# --- The package's launch files. ---

def test_the_package_ships_both_launch_files():
    assert sorted(path.name for path in LAUNCH_DIR.glob('*.launch.py')) == [
        'command.launch.py', 'double_cardan.launch.py', 'driveline.launch.py',
        'ujoint.launch.py']


# driveline.launch.py starts robot_state_publisher and RViz, which this checker does not know:
# test_driveline_launch.py checks it.
@pytest.mark.parametrize('path', sorted(set(LAUNCH_DIR.glob('*.launch.py'))
                                        - {LAUNCH_DIR / 'driveline.launch.py'}),
                         ids=lambda p: p.name)
def test_launch_file_passes_the_static_check(path):
    report = check_launch_file(path)
    assert not report.problems, _problems(report)
    assert report.nodes, f'{path.name} starts no Node'
    assert all(node.input_topic or node.output_topic for node in report.nodes), report.nodes


def test_single_joint_launch_starts_ujoint_node_with_the_installed_config():
    report = check_launch_file(SINGLE)
    assert set(report.arguments) == {'namespace', 'params_file', 'input_topic', 'use_sim_time'}
    node = _single()
    assert (node.executable, node.name, node.namespace) == ('ujoint_node', 'ujoint', '/')
    assert node.params_files == [CONFIG_INSTALLED]
    assert node.parameters['use_sim_time'] is False
    assert node.parameters['shaft_angle'] == _config_value('shaft_angle')
    assert node.input_topic == '/input_joint_states'
    assert node.output_topic == '/output_joint_states'


def test_single_joint_launch_arguments_move_the_node_and_its_input():
    node = _single(namespace='rear_axle', input_topic='/prop_shaft/states', use_sim_time='true')
    assert node.fully_qualified_name == '/rear_axle/ujoint'
    assert node.input_topic == '/prop_shaft/states'
    assert node.output_topic == '/rear_axle/output_joint_states'
    assert node.topics['cross_orientation'] == '/rear_axle/cross_orientation'
    assert node.topics['/diagnostics'] == '/diagnostics'
    assert node.parameters['use_sim_time'] is True
    # A relative input topic is resolved in the node's namespace.
    assert _single(namespace='rear_axle', input_topic='sensors/shaft').input_topic == \
        '/rear_axle/sensors/shaft'


def test_double_cardan_chains_drive_front_joint_and_rear_joint():
    report = _double()
    assert set(report.arguments) == {'shaft_angle', 'params_file', 'with_drive', 'drive_profile',
                                     'drive_speed', 'use_sim_time'}
    front, rear = [node for node in report.nodes if node.executable == 'ujoint_node']
    (drive,) = [node for node in report.nodes if node.executable == 'ujoint_drive']
    assert front.fully_qualified_name == '/front_joint/ujoint'
    assert rear.fully_qualified_name == '/rear_joint/ujoint'
    assert drive.output_topic == front.input_topic == '/front_joint/input_joint_states'
    assert front.output_topic == rear.input_topic == '/front_joint/output_joint_states'
    assert rear.output_topic == '/rear_joint/output_joint_states'
    assert front.params_files == rear.params_files == [CONFIG_INSTALLED]
    assert drive.enabled


def test_double_cardan_phases_are_zero_then_half_pi_at_one_shaft_angle():
    front, rear = [node for node in _double().nodes if node.executable == 'ujoint_node']
    # The first joint keeps the config file's yoke phase, which is 0.
    assert _config_value('yoke_phase') == 0.0
    assert front.parameters['yoke_phase'] == 0.0
    assert rear.parameters['yoke_phase'] == pytest.approx(math.pi / 2.0, abs=1e-15)
    assert front.parameters['shaft_angle'] == rear.parameters['shaft_angle'] == \
        _config_value('shaft_angle') == 0.5235987755982988
    assert rear.parameters['input_joint'] == front.parameters['output_joint']
    assert rear.parameters['output_joint'] != front.parameters['output_joint']


def test_double_cardan_arguments_set_both_shaft_angles_and_the_drive():
    report = _double(shaft_angle='0.35', with_drive='false')
    front, rear, drive = report.nodes
    assert front.parameters['shaft_angle'] == rear.parameters['shaft_angle'] == 0.35
    assert drive.executable == 'ujoint_drive' and not drive.enabled


def test_double_cardan_passes_the_drive_profile_and_speed_through():
    (drive,) = [node for node in _double().nodes if node.executable == 'ujoint_drive']
    assert drive.parameters['profile'] == 'constant' and drive.parameters['speed'] == 2.0
    report = _double(drive_profile='sine', drive_speed='5.5')
    (drive,) = [node for node in report.nodes if node.executable == 'ujoint_drive']
    assert drive.parameters['profile'] == 'sine' and drive.parameters['speed'] == 5.5
    # The real launch refuses others (test_ros2_launch.py); these are the drive's own.
    assert report.choices['drive_profile'] == list(PROFILES)


def test_double_cardan_shaft_angle_beyond_the_lock_is_reported():
    report = check_launch_file(DOUBLE, launch_arguments={'shaft_angle': '1.6'})
    assert any('ujoint_node would refuse its parameters' in problem and 'shaft_angle' in problem
               for problem in report.problems), _problems(report)


# --- The checker reports broken launch files. ---

GOOD_SINGLE = """\
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('use_sim_time', default_value='false'),
        Node(package='ujoint_ros', executable='ujoint_node', name='ujoint',
             parameters=[
                 PathJoinSubstitution([FindPackageShare('ujoint_ros'), 'config', 'ujoint.yaml']),
                 {'shaft_angle': 0.25, 'use_sim_time': LaunchConfiguration('use_sim_time')}],
             remappings=[('input_joint_states', 'sensors/input_shaft')]),
    ])
"""

GOOD_DOUBLE = """\
import math

from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    return LaunchDescription([
        Node(package='ujoint_ros', executable='ujoint_node', name='ujoint',
             namespace='joint1', parameters=[{'output_joint': 'middle', 'base_frame': 'b1',
                                              'cross_frame': 'c1'}]),
        Node(package='ujoint_ros', executable='ujoint_node', name='ujoint',
             namespace='joint2', parameters=[{'yoke_phase': math.pi / 2, 'base_frame': 'b2',
                                              'cross_frame': 'c2'}],
             remappings=[('input_joint_states', '/joint1/output_joint_states')]),
        Node(package='ujoint_ros', executable='ujoint_drive', name='ujoint_drive',
             namespace='joint1', parameters=[{'speed': 3.0}]),
    ])
"""


def _broken(good, old, new):
    assert old in good, old
    return good.replace(old, new)


def test_inline_good_launch_texts_pass():
    report = check_launch_text(GOOD_SINGLE, 'good_single.launch.py')
    assert not report.problems, _problems(report)
    assert report.nodes[0].input_topic == '/sensors/input_shaft'
    report = check_launch_text(GOOD_DOUBLE, 'good_double.launch.py')
    check_double_cardan(report)
    assert not report.problems, _problems(report)


@pytest.mark.parametrize('old, new, expected', [
    # parameter names and values valid
    ("{'shaft_angle': 0.25", "{'shaft_angel': 0.25",
     "broken.launch.py: ujoint_node /ujoint: parameter 'shaft_angel' is not declared by "
     'ujoint_node'),
    ("{'shaft_angle': 0.25", "{'speed': 0.25",
     "parameter 'speed' is not declared by ujoint_node"),
    ("{'shaft_angle': 0.25", "{'shaft_angle': 'steep'",
     'ujoint_node would refuse its parameters: shaft_angle must be of type double'),
    ("{'shaft_angle': 0.25", "{'shaft_angle': 1.6",
     'ujoint_node would refuse its parameters: shaft_angle'),
    ("'config', 'ujoint.yaml'", "'config', 'ujoint_params.yaml'",
     'params file share/ujoint_ros/config/ujoint_params.yaml is not installed by setup.py'),
    ("[FindPackageShare('ujoint_ros'), 'config', 'ujoint.yaml']", "['config', 'ujoint.yaml']",
     'params file config/ujoint.yaml is not installed by setup.py'),
    ("LaunchConfiguration('use_sim_time')", "LaunchConfiguration('sim_time')",
     "LaunchConfiguration('sim_time') has no DeclareLaunchArgument"),
    # remaps connect
    ("('input_joint_states', 'sensors", "('input_joint_state', 'sensors",
     'remapping input_joint_state:=sensors/input_shaft matches no topic of ujoint_node'),
])
def test_checker_reports_a_broken_single_joint_launch_file(old, new, expected):
    report = check_launch_text(_broken(GOOD_SINGLE, old, new), 'broken.launch.py')
    assert any(problem.startswith('broken.launch.py: ') and expected in problem
               for problem in report.problems), _problems(report)


@pytest.mark.parametrize('old, new, expected', [
    # A relative remap target is resolved in the node's own namespace, so it misses.
    ("'/joint1/output_joint_states'", "'joint1/output_joint_states'",
     'broken.launch.py: ujoint_node /joint2/ujoint: input /joint2/joint1/output_joint_states '
     'is not the output /joint1/output_joint_states of /joint1/ujoint'),
    ("namespace='joint1', parameters=[{'speed'", "parameters=[{'speed'",
     'broken.launch.py: ujoint_node /joint1/ujoint: input /joint1/input_joint_states is not '
     'the output /input_joint_states of /ujoint_drive'),
    ("parameters=[{'speed': 3.0}]", "parameters=[{'speed': 3.0, 'shaft_angle': 0.5}]",
     "ujoint_drive /joint1/ujoint_drive: parameter 'shaft_angle' is not declared by "
     'ujoint_drive'),
    ("namespace='joint2'", "namespace='joint1'", '2 nodes are named /joint1/ujoint'),
])
def test_checker_reports_a_double_cardan_that_does_not_connect(old, new, expected):
    report = check_launch_text(_broken(GOOD_DOUBLE, old, new), 'broken.launch.py')
    check_double_cardan(report)
    assert any(expected in problem for problem in report.problems), _problems(report)


@pytest.mark.parametrize('old, new, expected', [
    ("'/front_joint/output_joint_states'", "'front_joint/output_joint_states'",
     'input /rear_joint/front_joint/output_joint_states is not the output '
     '/front_joint/output_joint_states'),
    ("'/front_joint/input_joint_states'", "'input_joint_states'",
     'input /front_joint/input_joint_states is not the output /input_joint_states'),
])
def test_checker_reports_the_shipped_double_cardan_once_broken(old, new, expected):
    # The shipped file itself, one edit away from a shaft that does not connect.
    report = check_launch_text(_broken(DOUBLE.read_text(), old, new), 'double_cardan.launch.py')
    check_double_cardan(report)
    assert any(expected in problem for problem in report.problems), _problems(report)


def test_checker_reports_a_params_file_that_sets_undeclared_parameters():
    # ujoint.yaml is ujoint_node's: loaded into ujoint_drive, each of its names is unknown.
    text = _broken(GOOD_SINGLE, "executable='ujoint_node'", "executable='ujoint_drive'")
    text = _broken(text, "{'shaft_angle': 0.25, ", '{')
    text = _broken(text, "'input_joint_states', 'sensors", "'input_joint_states', '/sensors")
    report = check_launch_text(text, 'broken.launch.py')
    assert any("parameter 'yoke_phase' is not declared by ujoint_drive" in problem
               for problem in report.problems), _problems(report)


def test_checker_reports_a_file_without_generate_launch_description():
    report = check_launch_text('"""Nothing."""\n', 'empty.launch.py')
    assert report.problems == ["empty.launch.py: line ?: KeyError: 'generate_launch_description'"]


def test_the_checker_knows_the_topics_the_node_and_the_drive_create():
    # Read from the modules' own source, apart from the constants the checker imports.
    for executable, module in (('ujoint_node', 'node'), ('ujoint_drive', 'drive')):
        source = (REPO_ROOT / 'ujoint_ros' / f'{module}.py').read_text()
        created = source.count('create_publisher(') + source.count('InputThread(self,') + \
            source.count('create_subscription(')
        # The node creates one publisher per row of topics.OUTPUTS in one loop: its call
        # stands for as many topics as the table has rows.
        in_loop = source.count('for output in topics.OUTPUTS:\n'
                               '            publisher = self.create_publisher(')
        created += in_loop * (len(topics.OUTPUTS) - 1)
        assert created == len(TOPICS[executable]), (executable, created)
