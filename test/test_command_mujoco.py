# SPDX-License-Identifier: Apache-2.0
"""
A servoed motor through a MuJoCo Cardan joint at a = 30 deg: the converted command evens it.

``tools/mujoco_command.py`` closes the joint's loop with a connect equality (no formula of the
model in the simulation) and servoes the motor (PD with feed-forward) on the input, either
turning uniformly or following ``input_trajectory`` of a uniform output speed. Short runs here;
``python tools/mujoco_command.py --duration 6`` prints the long ones.
"""

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip('mujoco')

TOOL = Path(__file__).resolve().parents[1] / 'tools' / 'mujoco_command.py'
DURATION = 1.6   # s; the swing is taken after the first second


@pytest.fixture(scope='module')
def tool():
    spec = importlib.util.spec_from_file_location('mujoco_command', TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# Six seconds of MuJoCo simulation for each bend.
@pytest.mark.slow
@pytest.mark.parametrize('moving', [False, True], ids=['fixed', 'moving'])
def test_converted_command_takes_the_output_speed_swing_below_half_a_percent(tool, moving):
    uniform = tool.swing(*tool.simulate(DURATION, converted=False, moving=moving))
    converted = tool.swing(*tool.simulate(DURATION, converted=True, moving=moving))
    # A uniform motor: 1/cos a - cos a = 28.9 % at 30 deg (more with the bend moving).
    assert uniform > 0.25
    assert converted < 0.005
