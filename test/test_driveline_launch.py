# SPDX-License-Identifier: Apache-2.0
"""
``launch/driveline.launch.py`` and ``config/ujoint.rviz``, checked without ROS's launch.

robot_state_publisher and RViz are C++, so nothing here starts them (``test_ros2_launch.py``
runs the file under the real ``ros2 launch`` without them, and with a package missing).
Instead ``generate_launch_description()`` runs against small stand-ins of the launch classes
it imports (they only record their arguments), and the recorded description is
resolved as ``ros2 launch`` would with the given arguments: ``FindPackageShare`` to the colcon
install, ``Command(['xacro ', ...])`` by the real ``xacro`` on the installed file. Then: the
URDF robot_state_publisher gets and the parameters ujoint_node gets describe one joint (the
URDF's forward kinematics with the node's joint positions equals the node's model), the remaps
put everything on one ``/joint_states``, and the RViz config shows RobotModel, TF and markers.
"""

import importlib.util
import io
import math
import shlex
import sys
import types

from conftest import console_scripts, REPO_ROOT
from launch_check import TOPICS
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from ujoint_ros.parameters import check_parameters, load_params_file
from ujoint_ros.urdf_joints import CrossJointState, joint_names
import xacro
import yaml
import yourdfpy

LAUNCH_FILE = REPO_ROOT / 'launch' / 'driveline.launch.py'


class Recorded:
    """A stand-in launch object: keeps its class name and arguments."""

    def __init__(self, kind, *args, **kwargs):
        self.kind, self.args, self.kwargs = kind, args, kwargs


def stand_in_modules():
    """Return ``{module name: module}`` of recording stand-ins for what the file imports."""
    names = {
        'launch': ['LaunchDescription'],
        'launch.actions': ['DeclareLaunchArgument', 'OpaqueFunction'],
        'launch.conditions': ['IfCondition'],
        'launch.substitutions': ['Command', 'LaunchConfiguration', 'PathJoinSubstitution'],
        'launch_ros.actions': ['Node'],
        'launch_ros.parameter_descriptions': ['ParameterValue'],
        'launch_ros.substitutions': ['FindPackageShare'],
    }
    modules = {'launch_ros': types.ModuleType('launch_ros')}
    for module_name, classes in names.items():
        module = types.ModuleType(module_name)
        for class_name in classes:
            setattr(module, class_name,
                    lambda *args, _kind=class_name, **kwargs: Recorded(_kind, *args, **kwargs))
        modules[module_name] = module
    return modules


class Resolver:
    """Resolve recorded substitutions to text as ``ros2 launch`` would."""

    def __init__(self, description, install, given):
        self.install = install
        self.arguments = {}
        for entity in description.args[0]:
            if entity.kind == 'DeclareLaunchArgument':
                name = entity.args[0]
                assert name not in self.arguments, f'{name} declared twice'
                self.arguments[name] = entity
        self.values = {}
        for name, entity in self.arguments.items():
            default = entity.kwargs.get('default_value')
            assert default is not None, f'launch argument {name} has no default'
            self.values[name] = given.get(name, None)
            if self.values[name] is None:
                self.values[name] = self.text(default)
            choices = entity.kwargs.get('choices')
            assert choices is None or self.values[name] in choices, (name, choices)
        unknown = set(given) - set(self.arguments)
        assert not unknown, f'not declared: {unknown}'
        self.used = set()

    def text(self, value):
        """Return the text of a substitution, a list of them, or a plain string."""
        if isinstance(value, str):
            return value
        if isinstance(value, list):
            return ''.join(self.text(part) for part in value)
        if value.kind == 'LaunchConfiguration':
            self.used = getattr(self, 'used', set()) | {value.args[0]}
            return self.values[value.args[0]]
        if value.kind == 'FindPackageShare':
            assert value.args == ('ujoint_ros',), value.args
            return str(self.install / 'share' / 'ujoint_ros')
        if value.kind == 'PathJoinSubstitution':
            return '/'.join(self.text(part) for part in value.args[0])
        if value.kind == 'Command':
            return run_xacro(self.text(value.args[0]))
        raise AssertionError(f'cannot resolve {value.kind}')

    def parameter(self, value):
        """Return a parameter value as launch_ros gives it to the node."""
        if isinstance(value, Recorded) and value.kind == 'ParameterValue':
            text = self.text(value.args[0])
            return value.kwargs['value_type'](text)
        if isinstance(value, Recorded):
            return yaml.safe_load(self.text(value))
        return value


def run_xacro(command):
    """Run ``xacro FILE name:=value ...`` with the xacro package; return the URDF text."""
    words = shlex.split(command)
    assert words[0] == 'xacro', command
    mappings = dict(word.split(':=', 1) for word in words[2:])
    return xacro.process_file(words[1], mappings=mappings).toxml()


def load_description(monkeypatch):
    """Run the launch file's generate_launch_description() among the stand-ins."""
    for name, module in stand_in_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('driveline_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    assert description.kind == 'LaunchDescription'
    return description


def nodes_by_executable(description):
    return {entity.kwargs['executable']: entity for entity in description.args[0]
            if entity.kind == 'Node'}


@pytest.mark.parametrize('given', [
    {},
    {'shaft_angle': '0.35', 'yoke_phase': '1.2', 'prefix': 'rear_'},
    {'shaft_angle': '1.0', 'yoke_phase': '-2.0', 'with_drive': 'false', 'rviz': 'false',
     'robot_state_publisher': 'false'},
])
def test_robot_state_publisher_and_the_node_describe_one_joint(
        monkeypatch, colcon_install, given):
    description = load_description(monkeypatch)
    resolver = Resolver(description, colcon_install, given)
    nodes = nodes_by_executable(description)
    assert set(nodes) == {'robot_state_publisher', 'ujoint_node', 'ujoint_drive', 'rviz2'}
    assert nodes['robot_state_publisher'].kwargs['package'] == 'robot_state_publisher'
    assert nodes['rviz2'].kwargs['package'] == 'rviz2'
    scripts = console_scripts()
    for executable in ('ujoint_node', 'ujoint_drive'):
        assert nodes[executable].kwargs['package'] == 'ujoint_ros'
        assert executable in scripts
        assert (colcon_install / 'lib' / 'ujoint_ros' / executable).is_file()

    # The node's parameters: the installed params file, then the launch file's own.
    node = nodes['ujoint_node']
    params_file, overrides = node.kwargs['parameters']
    values = load_params_file(resolver.text(params_file))
    values.update({name: resolver.parameter(value) for name, value in overrides.items()})
    joint, _ = check_parameters(values)
    prefix = resolver.values['prefix']
    assert values['urdf_prefix'] == prefix
    assert values['shaft_angle'] == float(resolver.values['shaft_angle'])
    assert values['yoke_phase'] == float(resolver.values['yoke_phase'])

    # robot_state_publisher's URDF, from the installed xacro with the same arguments.
    (parameters,) = nodes['robot_state_publisher'].kwargs['parameters']
    urdf = resolver.parameter(parameters['robot_description'])
    robot = yourdfpy.URDF.load(io.StringIO(urdf), build_collision_scene_graph=False,
                               load_meshes=False)
    movable = [values['input_joint'], *joint_names(prefix)]
    assert robot.actuated_joint_names == movable
    assert {values['base_frame'], values['cross_frame']} <= set(robot.link_map)
    cross_joints = CrossJointState(values['shaft_angle'], values['yoke_phase'])
    for phi1 in np.linspace(-3.0, 3.0, 13):
        s = joint.solve(phi1, 2.0)
        position, _ = cross_joints.of(float(phi1), s)
        robot.update_cfg(dict(zip(movable, (phi1, *position))))
        np.testing.assert_allclose(
            robot.get_transform(values['cross_frame'], values['base_frame'])[:3, :3],
            Rotation.from_quat(s.cross_quaternion).as_matrix(), atol=1e-9)

    # One /joint_states: the input (from the drive) in, cross_joint_states out.
    assert dict(node.kwargs['remappings']) == {'input_joint_states': '/joint_states',
                                               'cross_joint_states': '/joint_states'}
    assert {'input_joint_states', 'cross_joint_states'} <= set(TOPICS['ujoint_node'])
    drive = nodes['ujoint_drive']
    assert dict(drive.kwargs['remappings']) == {'input_joint_states': '/joint_states'}
    assert 'input_joint_states' in TOPICS['ujoint_drive']
    (drive_parameters,) = drive.kwargs['parameters']
    assert resolver.parameter(drive_parameters['joint_name']) == values['input_joint']
    for name, enabled in (('ujoint_drive', 'with_drive'), ('rviz2', 'rviz'),
                          ('robot_state_publisher', 'robot_state_publisher')):
        condition = nodes[name].kwargs['condition']
        assert condition.kind == 'IfCondition'
        assert resolver.text(condition.args[0]) == resolver.values[enabled]

    # RViz's config is installed and is the one checked below.
    arguments = nodes['rviz2'].kwargs['arguments']
    assert arguments[0] == '-d'
    rviz_file = resolver.text(arguments[1])
    assert rviz_file == str(colcon_install / 'share' / 'ujoint_ros' / 'config' / 'ujoint.rviz')
    assert (REPO_ROOT / 'config' / 'ujoint.rviz').read_text() == open(rviz_file).read()
    # robot_state_publisher and rviz are read by the package check too (check_packages).
    assert resolver.used | {'robot_state_publisher', 'rviz'} == set(resolver.arguments), \
        'every launch argument is used'
    # The package check comes first, before any Node.
    kinds = [entity.kind for entity in description.args[0]]
    assert kinds.index('OpaqueFunction') < kinds.index('Node'), kinds


def test_the_rviz_config_shows_the_robot_model_tf_and_the_nodes_markers():
    config = yaml.safe_load((REPO_ROOT / 'config' / 'ujoint.rviz').read_text())
    manager = config['Visualization Manager']
    displays = {display['Class']: display for display in manager['Displays']}
    model = displays['rviz_default_plugins/RobotModel']
    assert model['Enabled'] and model['Description Source'] == 'Topic'
    # robot_state_publisher publishes robot_description transient local.
    assert model['Description Topic']['Value'] == '/robot_description'
    assert model['Description Topic']['Durability Policy'] == 'Transient Local'
    assert displays['rviz_default_plugins/TF']['Enabled']
    markers = displays['rviz_default_plugins/MarkerArray']
    assert markers['Enabled'] and markers['Topic']['Value'] == '/markers'
    # The example's root link, so that the base frame needs no TF of anyone else.
    assert manager['Global Options']['Fixed Frame'] == 'world'
    assert math.isfinite(manager['Views']['Current']['Distance'])
