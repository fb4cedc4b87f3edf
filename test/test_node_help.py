# SPDX-License-Identifier: Apache-2.0
"""``ujoint_node --help`` and ``-h``: the parameters, exit 0, no ROS started (issue 28, item 3)."""

import subprocess
import sys

import pytest
import rclpy
from ujoint_ros import command_node, drive, driveline_node, node
from ujoint_ros.command_parameters import COMMAND_SPECS
from ujoint_ros.driveline_parameters import SPECS as DRIVELINE_SPECS
from ujoint_ros.parameters import bounds_text, SPECS

# The ROS parameter type of each kind of default, as ros2 param describe names it.
ROS_TYPE = {float: 'double', int: 'integer', bool: 'bool', str: 'string', list: 'double array'}


@pytest.mark.parametrize('argv', [
    ['ujoint_node', '--help'],
    ['ujoint_node', '-h'],
    ['ujoint_node', '--ros-args', '--help'],
    ['ujoint_node', '--help', '--ros-args', '-p', 'shaft_angle:=0.2'],
])
def test_help_prints_every_parameter_and_starts_no_ros(argv, monkeypatch, capsys):
    def no_init(*args, **kwargs):
        raise AssertionError('rclpy.init was called: --help would start a DDS participant')

    monkeypatch.setattr(rclpy, 'init', no_init)
    assert node.main(argv) == 0
    text = capsys.readouterr().out
    assert text.startswith('usage: ros2 run ujoint_ros ujoint_node')
    lines = text.splitlines()
    for spec in SPECS:
        (line,) = [line for line in lines if line.startswith(f'  {spec.name} (')]
        assert f'{spec.default!r}' in line, line
        assert ('read-only' in line) == spec.read_only, line
        if spec.bounds is not None:
            assert bounds_text(spec) in line, line
        for choice in spec.choices or ():
            assert choice in line, line


def test_help_as_its_own_process_exits_0_at_once():
    # Before: --help started the node, which ran until killed here.
    completed = subprocess.run([sys.executable, '-m', 'ujoint_ros.node', '-h'],
                               capture_output=True, text=True, timeout=30)
    assert completed.returncode == 0, completed.stderr
    assert 'shaft_angle (double, 0.5235987755982988)' in completed.stdout
    assert completed.stderr == ''


@pytest.mark.parametrize('module, specs', [
    (node, SPECS), (command_node, COMMAND_SPECS), (driveline_node, DRIVELINE_SPECS),
    (drive, drive.DRIVE_SPECS)], ids=['ujoint_node', 'ujoint_command', 'ujoint_driveline_node',
                                      'ujoint_drive'])
def test_every_node_lists_its_parameters_in_the_same_columns(module, specs):
    # Before: ujoint_command gave no type and wrote ranges '0.0 .. 1.57 (upper excluded)',
    # ujoint_driveline_node gave neither ranges nor choices, ujoint_drive printed its own.
    lines = module.help_text().splitlines()
    (heading,) = [line for line in lines if line.startswith('parameters (')]
    assert heading.startswith('parameters (name, type, default: description; range'), heading
    assert lines.index(heading) + 1 + len(specs) == len(lines), 'one line a parameter, last'
    for spec in specs:
        (line,) = [line for line in lines if line.startswith(f'  {spec.name} (')]
        start = (f'  {spec.name} ({ROS_TYPE[type(spec.default)]}, {spec.default!r}): '
                 f'{spec.description}')
        assert line.startswith(start), line
        bracket = line[len(start):]
        assert ('read-only' in bracket) == spec.read_only, line
        assert ('range ' in bracket) == (spec.bounds is not None), line
        if spec.bounds is not None:
            assert f'range {bounds_text(spec)}' in bracket, line
        for choice in spec.choices or ():
            assert choice in bracket, line
