# SPDX-License-Identifier: Apache-2.0
"""``ujoint_node --help`` and ``-h``: the parameters, exit 0, no ROS started (issue 28, item 3)."""

import subprocess
import sys

import pytest
import rclpy
from ujoint_ros import node
from ujoint_ros.parameters import bounds_text, SPECS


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
