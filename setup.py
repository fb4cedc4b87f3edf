# SPDX-License-Identifier: Apache-2.0
"""Install the ujoint_ros ament_python package (colcon build, or pip for tools)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'ujoint_ros'


def example_files():
    """Return the data_files of examples/ (tools/make_examples.py): each folder as it is."""
    entries = []
    for folder in sorted(glob('examples/**/', recursive=True)):
        files = sorted(path for path in glob(os.path.join(folder, '*')) if os.path.isfile(path))
        if files:
            entries.append(('share/' + package_name + '/' + folder.rstrip('/'), files))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'benchmarks', 'benchmarks.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         glob('config/*.yaml') + glob('config/*.xml') + glob('config/*.rviz')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf.xacro')),
    ] + example_files(),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ujoint_ros developers',
    maintainer_email='dev@ujoint-ros.invalid',
    description='Cardan joint quaternion model as a ROS 2 node, with MCAP replay.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'ujoint_node = ujoint_ros.executables:ujoint_node',
            'ujoint_drive = ujoint_ros.executables:ujoint_drive',
            'ujoint_replay = ujoint_ros.executables:ujoint_replay',
            'ujoint_plot = ujoint_ros.executables:ujoint_plot',
            'ujoint_demo = ujoint_ros.executables:ujoint_demo',
            'ujoint_identify = ujoint_ros.executables:ujoint_identify',
            'ujoint_driveline_node = ujoint_ros.executables:ujoint_driveline_node',
            'ujoint_driveline = ujoint_ros.executables:ujoint_driveline',
            'ujoint_command = ujoint_ros.executables:ujoint_command',
        ],
    },
)
