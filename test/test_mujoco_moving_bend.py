# SPDX-License-Identifier: Apache-2.0
"""
The model against a short MuJoCo simulation of a joint whose bend moves (25 +- 10 deg, 0.7 Hz).

The simulation (``tools/mujoco_moving_bend.py``) closes the joint's loop with a connect
equality and knows none of the model's formulas; the model is fed the simulated input and
bend. ``python tools/mujoco_moving_bend.py --duration 20`` runs the long version.
"""

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip('mujoco')

TOOL = Path(__file__).resolve().parents[1] / 'tools' / 'mujoco_moving_bend.py'


@pytest.fixture(scope='module')
def errors():
    """Return the tool's errors of a 0.6 s simulation."""
    spec = importlib.util.spec_from_file_location('mujoco_moving_bend', TOOL)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    return tool.compare(tool.simulate(0.6))


def test_simulation_holds_its_loop(errors):
    """The connect equality holds the output yoke's pin end on the cross's pin."""
    assert errors['connect_error'] < 1e-8


@pytest.mark.parametrize('quantity', ['quaternion', 'output_angle', 'output_speed',
                                      'body_rate'])
def test_motion_equals_the_simulation(errors, quantity):
    """Cross quaternion, output angle and speed, body rate: within 1e-6 of their scale."""
    assert errors[quantity] < 1e-6


@pytest.mark.parametrize('quantity', ['output_torque', 'output_shaft_moment',
                                      'input_shaft_moment'])
def test_torques_equal_the_constraint_forces(errors, quantity):
    """T2 and both shaft moments: within 1e-5 of their scale."""
    assert errors[quantity] < 1e-5


def test_fixed_angle_formulas_at_alpha_t_would_not(errors):
    """Without the bend's rate terms T2 is off by far more than the tolerance."""
    assert errors['frozen_output_torque'] > 1e-2
