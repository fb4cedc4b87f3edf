# SPDX-License-Identifier: Apache-2.0
"""
Start one Cardan joint: ``ujoint_node`` as node ``ujoint`` of package ``ujoint_ros``.

Launch arguments:

- ``namespace`` (default ``''``): namespace of the node and of its relative topics, e.g.
  ``rear_axle`` gives ``/rear_axle/ujoint`` on ``/rear_axle/output_joint_states``.
- ``params_file`` (default: the installed ``share/ujoint_ros/config/ujoint.yaml``): the node's
  ``ros__parameters`` YAML.
- ``input_topic`` (default ``input_joint_states``): the input shaft's sensor_msgs/JointState,
  remapped onto the node's ``input_joint_states``. A relative name is resolved in
  ``namespace``, an absolute one (``/drivetrain/prop_shaft/joint_states``) is taken as is.
- ``use_sim_time`` (default ``false``): stamp and time-out by ``/clock``.

Example::

    ros2 launch ujoint_ros ujoint.launch.py namespace:=rear_axle input_topic:=/prop_shaft/states
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    """Return the launch description of one ``ujoint_node``."""
    default_params_file = PathJoinSubstitution(
        [FindPackageShare('ujoint_ros'), 'config', 'ujoint.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='Namespace of the node and of its relative topics'),
        DeclareLaunchArgument(
            'params_file', default_value=default_params_file,
            description='ros__parameters YAML of ujoint_node'),
        DeclareLaunchArgument(
            'input_topic', default_value='input_joint_states',
            description='Input shaft JointState topic, remapped onto input_joint_states'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false', choices=['true', 'false'],
            description='Use the /clock topic as the node clock'),
        Node(
            package='ujoint_ros',
            executable='ujoint_node',
            name='ujoint',
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                LaunchConfiguration('params_file'),
                {'use_sim_time': LaunchConfiguration('use_sim_time')},
            ],
            remappings=[('input_joint_states', LaunchConfiguration('input_topic'))],
            output='screen',
        ),
    ])
