# SPDX-License-Identifier: Apache-2.0
"""The check of one parameter value, ``parameters.check_parameter_value``, public for all nodes."""

import array
import ast
import math
from pathlib import Path

import pytest
from ujoint_ros.parameters import check_parameter_value, ParameterSpec

PACKAGE = Path(__file__).resolve().parent.parent / 'ujoint_ros'

ANGLE = ParameterSpec('angle', 0.5, 'a bend', bounds=(0.0, 1.5), open_above=True)
DEPTH = ParameterSpec('depth', 10, 'a depth', bounds=(1, 100))
MODE = ParameterSpec('mode', 'a', 'a mode', choices=('a', 'b'))
INERTIA = ParameterSpec('inertia', [1.0, 2.0], 'inertias')


@pytest.mark.parametrize('spec, value', [
    (ANGLE, 0.0), (ANGLE, 1), (ANGLE, 1.4999), (DEPTH, 1), (DEPTH, 100), (MODE, 'b'),
    (INERTIA, [0, 1.5]), (INERTIA, (1.0,)), (INERTIA, array.array('d', [3.0]))])
def test_a_value_within_its_spec_passes(spec, value):
    assert check_parameter_value(spec, value) is None


@pytest.mark.parametrize('spec, value, message', [
    (ANGLE, True, 'angle must be of type double; got True'),
    (ANGLE, '0.5', "angle must be of type double; got '0.5'"),
    (ANGLE, math.inf, 'angle must be finite; got inf'),
    (ANGLE, math.nan, 'angle must be finite; got nan'),
    (ANGLE, 1.5, 'angle must be in [0.0, 1.5); got 1.5'),
    (ANGLE, -0.1, 'angle must be in [0.0, 1.5); got -0.1'),
    (DEPTH, 10.0, 'depth must be of type integer; got 10.0'),
    (DEPTH, 101, 'depth must be in [1, 100]; got 101'),
    (MODE, 'c', "mode must be one of ['a', 'b']; got 'c'"),
    (INERTIA, [1.0, 'x'], "inertia must be of type double array; got [1.0, 'x']"),
    (INERTIA, [True], 'inertia must be of type double array; got [True]'),
])
def test_a_value_outside_its_spec_is_refused_with_the_documented_reason(spec, value, message):
    with pytest.raises(ValueError) as refused:
        check_parameter_value(spec, value)
    assert str(refused.value) == message


def test_no_other_module_reaches_into_a_private_name_of_parameters():
    # Before: command_parameters, driveline_parameters and driveline_node used _check_one.
    reaching = []
    for path in sorted(PACKAGE.rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.ImportFrom) and node.module == 'ujoint_ros.parameters':
                reaching += [f'{path.name}: {a.name}' for a in node.names
                             if a.name.startswith('_')]
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id == 'parameters' and node.attr.startswith('_')):
                reaching.append(f'{path.name}: parameters.{node.attr}')
    assert not reaching, reaching
