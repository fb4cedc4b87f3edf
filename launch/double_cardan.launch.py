# SPDX-License-Identifier: Apache-2.0
"""
Start a double Cardan shaft: two ``ujoint_node``s in series, and optionally ``ujoint_drive``.

Two joints with equal shaft angles, bent in one plane, with the intermediate shaft's two yokes
in line, transmit constant velocity: in this package's conventions the first joint runs at
yoke phase beta = 0 and the second at beta = pi/2 rad, the second joint's input being the first
one's output (doc/model.md, "Double Cardan").

Graph (every node is named ``ujoint`` or ``ujoint_drive``)::

    /ujoint_drive --/front_joint/input_joint_states--> /front_joint/ujoint (beta = 0)
    /front_joint/ujoint --/front_joint/output_joint_states--> /rear_joint/ujoint (beta = pi/2)
    /rear_joint/ujoint --> /rear_joint/output_joint_states

- ``front_joint``: the input-side joint. Loads the params file with ``yoke_phase`` left at the
  file's 0, names its output joint ``intermediate_shaft``.
- ``rear_joint``: the output-side joint. Same file, ``yoke_phase`` pi/2 rad, subscribes to the
  front joint's output (``input_joint_states:=/front_joint/output_joint_states``), reads the
  joint ``intermediate_shaft`` from it and names its own output joint ``output_shaft``.
- ``ujoint_drive`` (when ``with_drive`` is true): the simulated input shaft, remapped onto
  ``/front_joint/input_joint_states``. With ``with_drive:=false`` publish the real input shaft's
  JointState (one joint per message) on that topic instead.

Both joints get the same ``shaft_angle`` and their own base and cross frames
(``front_joint_base``, ``front_joint_cross``, ``rear_joint_base``, ``rear_joint_cross``).

Launch arguments: ``shaft_angle`` (rad, default 0.5235987755982988, the params file's),
``params_file`` (default: the installed ``share/ujoint_ros/config/ujoint.yaml``),
``with_drive`` (default ``true``), ``drive_profile`` (the drive's ``profile``: constant, ramp,
sine or reversal, default ``constant``), ``drive_speed`` (the drive's ``speed``, rad/s, default
2.0), ``use_sim_time`` (default ``false``).

Example::

    ros2 launch ujoint_ros double_cardan.launch.py shaft_angle:=0.35
    ros2 launch ujoint_ros double_cardan.launch.py drive_profile:=sine drive_speed:=5.0
"""

import math

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    """Return the launch description of the double Cardan shaft."""
    default_params_file = PathJoinSubstitution(
        [FindPackageShare('ujoint_ros'), 'config', 'ujoint.yaml'])
    params_file = LaunchConfiguration('params_file')
    shaft_angle = LaunchConfiguration('shaft_angle')
    use_sim_time = LaunchConfiguration('use_sim_time')
    return LaunchDescription([
        DeclareLaunchArgument(
            'shaft_angle', default_value='0.5235987755982988',
            description='Shaft angle of both joints (rad), 0 <= a < pi/2'),
        DeclareLaunchArgument(
            'params_file', default_value=default_params_file,
            description='ros__parameters YAML of both ujoint_nodes'),
        DeclareLaunchArgument(
            'with_drive', default_value='true', choices=['true', 'false'],
            description='Start ujoint_drive, the simulated input shaft'),
        DeclareLaunchArgument(
            'drive_profile', default_value='constant',
            choices=['constant', 'ramp', 'sine', 'reversal'],
            description="Speed profile of ujoint_drive (its 'profile' parameter)"),
        DeclareLaunchArgument(
            'drive_speed', default_value='2.0',
            description="Mean or base input speed of ujoint_drive (rad/s, its 'speed')"),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false', choices=['true', 'false'],
            description='Use the /clock topic as the clock of every node'),
        Node(
            package='ujoint_ros',
            executable='ujoint_node',
            name='ujoint',
            namespace='front_joint',
            parameters=[
                params_file,
                {
                    'shaft_angle': shaft_angle,
                    'output_joint': 'intermediate_shaft',
                    'base_frame': 'front_joint_base',
                    'cross_frame': 'front_joint_cross',
                    'use_sim_time': use_sim_time,
                },
            ],
            output='screen',
        ),
        Node(
            package='ujoint_ros',
            executable='ujoint_node',
            name='ujoint',
            namespace='rear_joint',
            parameters=[
                params_file,
                {
                    'shaft_angle': shaft_angle,
                    # The intermediate shaft's two yokes in line: the second joint's input
                    # yoke pin lies in the shafts' plane.
                    'yoke_phase': math.pi / 2.0,
                    'input_joint': 'intermediate_shaft',
                    'output_joint': 'output_shaft',
                    'base_frame': 'rear_joint_base',
                    'cross_frame': 'rear_joint_cross',
                    'use_sim_time': use_sim_time,
                },
            ],
            remappings=[('input_joint_states', '/front_joint/output_joint_states')],
            output='screen',
        ),
        Node(
            package='ujoint_ros',
            executable='ujoint_drive',
            name='ujoint_drive',
            parameters=[{
                'use_sim_time': use_sim_time,
                'profile': LaunchConfiguration('drive_profile'),
                'speed': LaunchConfiguration('drive_speed'),
            }],
            remappings=[('input_joint_states', '/front_joint/input_joint_states')],
            output='screen',
            condition=IfCondition(LaunchConfiguration('with_drive')),
        ),
    ])
