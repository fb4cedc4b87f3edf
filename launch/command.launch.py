# SPDX-License-Identifier: Apache-2.0
"""
Start one Cardan joint with its command node: ``ujoint_node`` and ``ujoint_command`` side by side.

Both nodes read the same params file (its ``/**`` section sets the joint's geometry for both;
``ujoint_command`` ignores what only ``ujoint_node`` has) and take the measured input shaft
from ``input_topic``: ``ujoint_node`` computes the output from it, ``ujoint_command`` keeps the
motor's turn count from it. Commands for the output shaft go to
``<namespace>/output_command`` and ``<namespace>/output_trajectory``; the motor's commands come
out on ``<namespace>/input_command``, ``<namespace>/input_command_array`` and
``<namespace>/input_trajectory``.

Launch arguments:

- ``namespace`` (default ``''``): namespace of both nodes and their relative topics.
- ``params_file`` (default: the installed ``share/ujoint_ros/config/ujoint.yaml``).
- ``input_topic`` (default ``input_joint_states``): the measured input shaft's JointState,
  remapped onto both nodes' ``input_joint_states``.
- ``input_joint`` (default ``input_shaft``): the input shaft's joint name, in the measured
  input and in the converted commands.
- ``output_joint`` (default ``output_shaft``): the output shaft's joint name.
- ``command_interface`` (default ``velocity``): what ``input_command_array`` carries.
- ``use_sim_time`` (default ``false``).

Example::

    ros2 launch ujoint_ros command.launch.py namespace:=rear_axle command_interface:=position
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    """Return the launch description of ``ujoint_node`` and ``ujoint_command``."""
    default_params_file = PathJoinSubstitution(
        [FindPackageShare('ujoint_ros'), 'config', 'ujoint.yaml'])
    names = {'input_joint': LaunchConfiguration('input_joint'),
             'output_joint': LaunchConfiguration('output_joint'),
             'use_sim_time': LaunchConfiguration('use_sim_time')}
    remappings = [('input_joint_states', LaunchConfiguration('input_topic'))]
    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='Namespace of both nodes and of their relative topics'),
        DeclareLaunchArgument(
            'params_file', default_value=default_params_file,
            description='ros__parameters YAML of both nodes (the joint geometry)'),
        DeclareLaunchArgument(
            'input_topic', default_value='input_joint_states',
            description='Measured input shaft JointState, remapped onto input_joint_states'),
        DeclareLaunchArgument(
            'input_joint', default_value='input_shaft',
            description='Joint name of the input shaft (the motor)'),
        DeclareLaunchArgument(
            'output_joint', default_value='output_shaft',
            description='Joint name of the output shaft'),
        DeclareLaunchArgument(
            'command_interface', default_value='velocity',
            choices=['position', 'velocity', 'effort'],
            description='The interface input_command_array carries'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false', choices=['true', 'false'],
            description='Use the /clock topic as the node clock'),
        Node(
            package='ujoint_ros',
            executable='ujoint_node',
            name='ujoint',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('params_file'), names],
            remappings=remappings,
            output='screen',
        ),
        Node(
            package='ujoint_ros',
            executable='ujoint_command',
            name='ujoint_command',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('params_file'), names,
                        {'command_interface': LaunchConfiguration('command_interface')}],
            remappings=remappings,
            output='screen',
        ),
    ])
