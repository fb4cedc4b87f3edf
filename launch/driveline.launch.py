# SPDX-License-Identifier: Apache-2.0
"""
A Cardan joint in a robot description: robot_state_publisher, ``ujoint_node`` and RViz.

The xacro file is expanded with the node's ``shaft_angle`` and ``yoke_phase`` and its
``prefix``, and the node gets the same values (``urdf_prefix`` = ``prefix``), so that the URDF
and the node cannot disagree. One ``/joint_states`` serves everything: the input shaft's joint
``PREFIXinput_shaft_joint`` arrives there (from the robot's joint_state_broadcaster, or from
``ujoint_drive`` with ``with_drive:=true``), the node reads it and publishes its
``cross_joint_states`` there too (and ignores them when it hears them back), and
robot_state_publisher turns all of it into TF.

Launch arguments:

- ``xacro_file`` (default: the installed ``share/ujoint_ros/urdf/cardan_example.urdf.xacro``):
  the robot's xacro; it must take the arguments ``shaft_angle``, ``yoke_phase`` and ``prefix``
  and hand them to the ``cardan_joint`` macro.
- ``shaft_angle`` (default 30 deg), ``yoke_phase`` (default 0.0), rad; ``prefix`` (default
  ``''``): the joint's geometry and names, for the xacro and the node alike.
- ``params_file`` (default: the installed ``config/ujoint.yaml``): the node's other parameters.
- ``with_drive`` (default ``true``): start ``ujoint_drive`` as the input shaft.
- ``robot_state_publisher`` (default ``true``): start robot_state_publisher (needs the
  ``xacro`` executable too).
- ``rviz`` (default ``true``): start RViz with ``config/ujoint.rviz``.

Before it starts anything, the file looks for every package (and ``xacro``) that the nodes
asked for need, and stops with one line naming what is missing and the argument that leaves
it out: launch itself finds a missing package only when it reaches that node, and the ones
started before it were left running.

Example::

    ros2 launch ujoint_ros driveline.launch.py shaft_angle:=0.35 yoke_phase:=0.0
    ros2 launch ujoint_ros driveline.launch.py robot_state_publisher:=false rviz:=false

robot_state_publisher and RViz are C++ (no PyPI wheel): the suite runs this file under the
real ``ros2 launch`` without them (``test/test_ros2_launch.py``) and checks what they would
get statically (``test/test_driveline_launch.py``).
"""

import shutil

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import Command, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

#: What each optional part needs: (launch argument, package or None, executable on PATH or None).
NEEDS = (('robot_state_publisher', 'robot_state_publisher', 'xacro'), ('rviz', 'rviz2', None))


def missing_packages(context):
    """Return what the enabled nodes need and cannot find, one phrase each (empty: all found)."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    missing = []
    for argument, package, executable in NEEDS:
        if context.launch_configurations.get(argument, 'true').lower() not in ('true', '1'):
            continue
        try:
            get_package_prefix(package)
        except PackageNotFoundError:
            missing.append(f"package '{package}' (or {argument}:=false)")
        if executable is not None and shutil.which(executable) is None:
            missing.append(f"the executable '{executable}' on PATH (or {argument}:=false)")
    return missing


def check_packages(context):
    """Raise, before any node has started, when a package that a node needs is missing."""
    missing = missing_packages(context)
    if missing:
        raise RuntimeError('driveline.launch.py: not found: ' + '; '.join(missing)
                           + '. Nothing was started.')
    return []


def generate_launch_description():
    """Return the launch description of the joint in its robot description."""
    share = FindPackageShare('ujoint_ros')
    xacro_file = LaunchConfiguration('xacro_file')
    shaft_angle = LaunchConfiguration('shaft_angle')
    yoke_phase = LaunchConfiguration('yoke_phase')
    prefix = LaunchConfiguration('prefix')
    robot_description = ParameterValue(
        Command(['xacro ', xacro_file, ' shaft_angle:=', shaft_angle,
                 ' yoke_phase:=', yoke_phase, ' prefix:=', prefix]),
        value_type=str)
    input_joint = ParameterValue([prefix, 'input_shaft_joint'], value_type=str)
    return LaunchDescription([
        DeclareLaunchArgument(
            'xacro_file',
            default_value=PathJoinSubstitution([share, 'urdf', 'cardan_example.urdf.xacro']),
            description='xacro of the robot; takes shaft_angle, yoke_phase and prefix'),
        DeclareLaunchArgument(
            'shaft_angle', default_value='0.5235987755982988',
            description='Bend angle a (rad), for the xacro and the node'),
        DeclareLaunchArgument(
            'yoke_phase', default_value='0.0',
            description='Yoke phase beta (rad), for the xacro and the node'),
        DeclareLaunchArgument(
            'prefix', default_value='',
            description="The macro's prefix and the node's urdf_prefix"),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([share, 'config', 'ujoint.yaml']),
            description='ros__parameters YAML of ujoint_node'),
        DeclareLaunchArgument(
            'with_drive', default_value='true', choices=['true', 'false'],
            description='Start ujoint_drive, the simulated input shaft, on /joint_states'),
        DeclareLaunchArgument(
            'robot_state_publisher', default_value='true', choices=['true', 'false'],
            description='Start robot_state_publisher with the expanded xacro'),
        DeclareLaunchArgument(
            'rviz', default_value='true', choices=['true', 'false'],
            description='Start RViz with config/ujoint.rviz'),
        # First: a missing package stops the launch here, before any process exists.
        OpaqueFunction(function=check_packages),
        Node(
            package='robot_state_publisher',
            executable='robot_state_publisher',
            name='robot_state_publisher',
            parameters=[{'robot_description': robot_description}],
            output='screen',
            condition=IfCondition(LaunchConfiguration('robot_state_publisher')),
        ),
        Node(
            package='ujoint_ros',
            executable='ujoint_node',
            name='ujoint',
            parameters=[
                LaunchConfiguration('params_file'),
                {
                    'shaft_angle': ParameterValue(shaft_angle, value_type=float),
                    'yoke_phase': ParameterValue(yoke_phase, value_type=float),
                    'urdf_prefix': ParameterValue(prefix, value_type=str),
                    'input_joint': input_joint,
                    'base_frame': ParameterValue([prefix, 'ujoint_base'], value_type=str),
                    'cross_frame': ParameterValue([prefix, 'ujoint_cross'], value_type=str),
                    'publish_markers': True,
                },
            ],
            remappings=[('input_joint_states', '/joint_states'),
                        ('cross_joint_states', '/joint_states')],
            output='screen',
        ),
        Node(
            package='ujoint_ros',
            executable='ujoint_drive',
            name='ujoint_drive',
            parameters=[{'joint_name': input_joint}],
            remappings=[('input_joint_states', '/joint_states')],
            output='screen',
            condition=IfCondition(LaunchConfiguration('with_drive')),
        ),
        Node(
            package='rviz2',
            executable='rviz2',
            name='rviz2',
            arguments=['-d', PathJoinSubstitution([share, 'config', 'ujoint.rviz'])],
            output='screen',
            condition=IfCondition(LaunchConfiguration('rviz')),
        ),
    ])
