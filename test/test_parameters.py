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


def _private(name):
    return name.startswith('_') and not name.startswith('__')


def _module_name(path):
    parts = list(path.relative_to(PACKAGE.parent).with_suffix('').parts)
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _is_module(dotted):
    if dotted.split('.')[0] != 'ujoint_ros':
        return False
    relative = Path(*dotted.split('.')[1:])
    return ((PACKAGE / relative).with_suffix('.py').is_file()
            or (PACKAGE / relative / '__init__.py').is_file())


def _private_names_reached(path, source=None):
    """Yield each ``_name`` of another ujoint_ros module that ``path`` (or ``source``) reaches."""
    here = _module_name(path)
    package = here if path.name == '__init__.py' else here.rpartition('.')[0]
    tree = ast.parse(path.read_text(encoding='utf-8') if source is None else source)
    bound = {}   # a local name -> the ujoint_ros module or name it stands for
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:   # from . import x, from .bag import y
                parts = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(parts + ([node.module] if node.module else []))
            if base.split('.')[0] != 'ujoint_ros':
                continue
            for alias in node.names:
                if _private(alias.name) and base != here:
                    yield f'from {base} import {alias.name}'
                bound[alias.asname or alias.name] = f'{base}.{alias.name}'
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split('.')[0] != 'ujoint_ros':
                    continue
                # import ujoint_ros.cdr as cdr; import ujoint_ros.cdr binds ujoint_ros
                bound[alias.asname or 'ujoint_ros'] = alias.name if alias.asname else 'ujoint_ros'
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            chain, value = [], node.value
            while isinstance(value, ast.Attribute):
                chain.insert(0, value.attr)
                value = value.value
            if isinstance(value, ast.Name) and value.id in bound:
                owner = '.'.join([bound[value.id]] + chain)
                # a module's name only: a class's _field_defaults or _replace is public API
                if owner != here and _is_module(owner):
                    yield f'line {node.lineno}: {owner}.{node.attr}'


def test_no_module_reaches_into_a_private_name_of_another_ujoint_ros_module():
    # Before: command_parameters, driveline_parameters and driveline_node used parameters'
    # _check_one; then block_pipeline imported estimator._TWO_PI and replay_blocks called
    # cdr._check_stamp_columns.
    reaching = [f'{path.relative_to(PACKAGE.parent)}: {what}'
                for path in sorted(PACKAGE.rglob('*.py'))
                for what in _private_names_reached(path)]
    assert not reaching, reaching


def test_the_private_name_guard_sees_each_way_of_reaching_in():
    # The guard must not pass for want of looking: each spelling below reaches in.
    source = ('from ujoint_ros.estimator import _TWO_PI\n'
              'from ujoint_ros import cdr\n'
              'import ujoint_ros.parameters as parameters\n'
              'from . import model\n'
              'import numpy as np\n'
              'np._NoValue\n'
              'cdr._check_stamp_columns([], [], 0)\n'
              'parameters._type_name(1.0)\n'
              'model._solve\n'
              'parameters.SPECS[0]._replace(name="x")\n'
              'cdr.EncoderThing._field_defaults\n')
    assert sorted(_private_names_reached(PACKAGE / 'reaching.py', source)) == [
        'from ujoint_ros.estimator import _TWO_PI',
        'line 7: ujoint_ros.cdr._check_stamp_columns',
        'line 8: ujoint_ros.parameters._type_name',
        'line 9: ujoint_ros.model._solve']
