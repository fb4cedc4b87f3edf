# SPDX-License-Identifier: Apache-2.0
"""
The model's interface: float and array paths agree, arrays broadcast, bad values are refused.

The float path (``math``) and the array path (numpy) are separate evaluations of the same
formulas, so agreement to 1e-13 checks that neither backend drifts; the geometry, kinematics
and dynamics files check the values themselves.
"""

import math

from model_reference import random_rigid_inertia
import numpy as np
import pytest

from ujoint_ros import model
from ujoint_ros.model import CardanJoint, JointSolution, LOCK_ANGLE, solve


SCALAR_FIELDS = ('cross_roll', 'output_angle', 'output_speed', 'output_acceleration',
                 'kinetic_energy', 'output_torque')
VECTOR_FIELDS = ('body_rate', 'body_acceleration', 'cross_moment', 'input_shaft_moment',
                 'output_shaft_moment')


def assert_close(actual, expected, field):
    """Assert ``actual`` equals ``expected`` within 1e-13, relative above magnitude 1."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, field
    tolerance = 1e-13 * np.maximum(1.0, np.abs(expected))
    assert np.all(np.abs(actual - expected) <= tolerance), field


def float_solution(a, beta, inertia, phi1, omega1, epsilon1, torque1):
    """Return the float path's solution for one sample, every argument turned to a float."""
    joint = CardanJoint(float(a), float(beta), tuple(float(v) for v in inertia))
    return joint.solve(float(phi1), float(omega1), float(epsilon1),
                       None if torque1 is None else float(torque1))


def random_arguments(seed, count):
    """Return seeded random arrays for every argument of :func:`solve`."""
    rng = np.random.default_rng(seed)
    return {'shaft_angle': rng.uniform(0.0, 1.4, count),
            'yoke_phase': rng.uniform(-math.pi, math.pi, count),
            'inertia': random_rigid_inertia(rng, count),
            'phi1': rng.uniform(-30.0, 30.0, count), 'omega1': rng.uniform(-20.0, 20.0, count),
            'epsilon1': rng.uniform(-50.0, 50.0, count),
            'torque1': rng.uniform(-100.0, 100.0, count)}


@pytest.mark.parametrize('with_torque', [True, False])
def test_float_path_equals_the_array_path_for_every_field(with_torque):
    """CardanJoint.solve on floats equals solve() on arrays element-wise, every field."""
    arguments = random_arguments(41, 60)
    if not with_torque:
        arguments['torque1'] = None
    arrays = solve(**arguments)
    assert isinstance(arrays, JointSolution)
    for n in range(60):
        one = float_solution(*(None if v is None else v[n] for v in arguments.values()))
        assert all(type(getattr(one, f)) is float for f in SCALAR_FIELDS[:5])
        assert type(one.cross_quaternion) is tuple and len(one.cross_quaternion) == 4
        for field in SCALAR_FIELDS + VECTOR_FIELDS + ('cross_quaternion',):
            value = getattr(one, field)
            if value is None:
                assert not with_torque and getattr(arrays, field) is None, field
                continue
            if field in VECTOR_FIELDS:
                assert type(value) is tuple and len(value) == 3, field
            assert_close(value, getattr(arrays, field)[n], field)


@pytest.mark.parametrize('with_torque', [True, False])
def test_output_state_equals_the_output_fields_of_solve(with_torque):
    """output_state gives solve's output angle, speed and torque, near the lock angle too."""
    arguments = random_arguments(43, 80)
    arguments['shaft_angle'][:10] = np.linspace(1.5, 1.57, 10)   # T up to 1250
    arguments['shaft_angle'][10] = 0.0
    for n in range(80):
        a, beta, inertia, phi1, omega1, epsilon1, torque1 = (
            v[n] for v in arguments.values())
        torque1 = float(torque1) if with_torque else None
        joint = CardanJoint(float(a), float(beta), tuple(float(v) for v in inertia))
        inputs = (float(phi1), float(omega1), float(epsilon1), torque1)
        state, full = joint.output_state(*inputs), joint.solve(*inputs)
        assert isinstance(state, model.OutputState)
        for field in model.OutputState._fields:
            if not with_torque and field == 'output_torque':
                assert state.output_torque is None and full.output_torque is None
                continue
            expected = getattr(full, field)
            assert abs(getattr(state, field) - expected) <= 1e-12 * max(1.0, abs(expected)), (
                field, n, getattr(state, field), expected)


def test_output_state_refuses_arrays_and_non_finite_inputs():
    """output_state is the one-float path: arrays and nan are refused with a reason."""
    joint = CardanJoint(0.3)
    with pytest.raises(ValueError, match='floats'):
        joint.output_state(np.zeros(3), 1.0)
    with pytest.raises(ValueError, match='omega1 must be finite'):
        joint.output_state(0.1, math.nan)
    with pytest.raises(ValueError, match='torque1 must be finite'):
        joint.output_state(0.1, 1.0, 0.0, math.inf)


def test_joint_solve_on_arrays_equals_solve():
    """CardanJoint.solve with arrays equals the module-level solve with the same joint."""
    arguments = random_arguments(42, 200)
    joint = CardanJoint(0.8, -1.2, (1.0, 2.0, 2.5))
    from_joint = joint.solve(arguments['phi1'], arguments['omega1'], arguments['epsilon1'],
                             arguments['torque1'])
    from_function = solve(0.8, -1.2, (1.0, 2.0, 2.5), arguments['phi1'], arguments['omega1'],
                          arguments['epsilon1'], arguments['torque1'])
    for field in JointSolution._fields:
        assert_close(getattr(from_joint, field), getattr(from_function, field), field)


def test_integer_inputs_take_the_float_path():
    """Python ints are accepted as floats and give the same answer."""
    joint = CardanJoint(1, 0, (1, 1, 1))
    ints = joint.solve(2, 3, 0, 1)
    floats = CardanJoint(1.0, 0.0, (1.0, 1.0, 1.0)).solve(2.0, 3.0, 0.0, 1.0)
    assert ints == floats


def test_geometry_and_inputs_broadcast_together():
    """Geometry a (3,1,1), beta (1,4,1), inertia (3,1,1,3), inputs (5,) broadcast to (3,4,5)."""
    rng = np.random.default_rng(43)
    a = rng.uniform(0.0, 1.4, (3, 1, 1))
    beta = rng.uniform(-math.pi, math.pi, (1, 4, 1))
    inertia = random_rigid_inertia(rng, (3, 1, 1))
    phi1 = rng.uniform(-30.0, 30.0, 5)
    epsilon1 = rng.uniform(-50.0, 50.0, (4, 1))
    torque1 = rng.uniform(-100.0, 100.0, 5)
    result = solve(a, beta, inertia, phi1, 2.5, epsilon1, torque1)
    for field in SCALAR_FIELDS:
        assert np.shape(getattr(result, field)) == (3, 4, 5), field
    for field in VECTOR_FIELDS:
        assert np.shape(getattr(result, field)) == (3, 4, 5, 3), field
    assert np.shape(result.cross_quaternion) == (3, 4, 5, 4)
    for i in range(3):
        for j in range(4):
            for k in range(5):
                one = float_solution(a[i, 0, 0], beta[0, j, 0], inertia[i, 0, 0], phi1[k], 2.5,
                                     epsilon1[j, 0], torque1[k])
                for field in JointSolution._fields:
                    assert_close(getattr(one, field), getattr(result, field)[i, j, k], field)


def test_one_joint_broadcasts_over_a_grid_of_inputs():
    """A (7,1) input angle against a (1,6) input speed gives (7,6) answers."""
    joint = CardanJoint(0.6, 0.2, (1.0, 1.5, 2.0))
    phi1 = np.linspace(-3.0, 3.0, 7)[:, None]
    omega1 = np.linspace(-4.0, 4.0, 6)[None, :]
    result = joint.solve(phi1, omega1, 0.5, 2.0)
    assert np.shape(result.output_speed) == (7, 6)
    assert np.shape(result.input_shaft_moment) == (7, 6, 3)
    for field in JointSolution._fields:
        # Fields that depend on the angle alone may come back unbroadcast: (7, 1).
        value = np.asarray(getattr(result, field))
        trailing = value.shape[2:]
        grid = np.broadcast_to(value, (7, 6) + trailing)
        for i in range(7):
            for j in range(6):
                one = joint.solve(float(phi1[i, 0]), float(omega1[0, j]), 0.5, 2.0)
                assert_close(getattr(one, field), grid[i, j], field)


def test_every_field_has_the_broadcast_shape_of_all_inputs():
    """Every field of one solution has the shape of all the inputs broadcast together."""
    joint = CardanJoint(0.6, 0.2, (1.0, 1.5, 2.0))
    result = joint.solve(np.zeros((7, 1)), np.ones((1, 6)), 0.5, 2.0)
    for field in SCALAR_FIELDS:
        assert np.shape(getattr(result, field)) == (7, 6), field
    for field in VECTOR_FIELDS:
        assert np.shape(getattr(result, field)) == (7, 6, 3), field
    assert np.shape(result.cross_quaternion) == (7, 6, 4)


# Refused values: each message must name the argument and show the bad value.

GEOMETRY_CASES = [
    ('shaft_angle', -0.1, ['shaft_angle', '-0.1']),
    ('shaft_angle', -1e-300, ['shaft_angle', '-1e-300']),
    ('shaft_angle', LOCK_ANGLE, ['shaft_angle', repr(0.5 * math.pi)]),
    ('shaft_angle', 2.0, ['shaft_angle', '2.0']),
    ('shaft_angle', math.nan, ['shaft_angle', 'nan']),
    ('shaft_angle', math.inf, ['shaft_angle', 'inf']),
    ('yoke_phase', math.nan, ['yoke_phase', 'nan']),
    ('yoke_phase', math.inf, ['yoke_phase', 'inf']),
    ('yoke_phase', -math.inf, ['yoke_phase', '-inf']),
    ('inertia', (-1.0, 1.0, 1.0), ['inertia', '-1.0']),
    ('inertia', (1.0, math.nan, 1.0), ['inertia', 'nan']),
    ('inertia', (1.0, 1.0, math.inf), ['inertia', 'inf']),
    ('inertia', (1.0, 1.0), ['inertia', '(1.0, 1.0)']),
    ('inertia', (1.0, 1.0, 1.0, 1.0), ['inertia', '(1.0, 1.0, 1.0, 1.0)']),
    ('inertia', 1.0, ['inertia', '1.0']),
    ('inertia', (1.0, 1.0, 3.0), ['inertia', 'sum of the other two', '3.0']),
    ('inertia', (3.5, 1.0, 2.0), ['inertia', 'sum of the other two', '3.5']),
]


@pytest.mark.parametrize('name, value, words', GEOMETRY_CASES)
def test_joint_refuses_bad_geometry(name, value, words):
    """CardanJoint(...) raises ValueError naming the argument and its value."""
    arguments = {'shaft_angle': 0.5, 'yoke_phase': 0.0, 'inertia': (1.0, 1.0, 1.0)}
    arguments[name] = value
    with pytest.raises(ValueError) as error:
        CardanJoint(**arguments)
    for word in words:
        assert word in str(error.value)


@pytest.mark.parametrize('name, value, words', GEOMETRY_CASES)
def test_solve_refuses_bad_geometry(name, value, words):
    """solve(...) raises the same ValueError as the constructor."""
    arguments = {'shaft_angle': 0.5, 'yoke_phase': 0.0, 'inertia': (1.0, 1.0, 1.0)}
    arguments[name] = value
    with pytest.raises(ValueError) as error:
        solve(phi1=0.1, omega1=1.0, **arguments)
    for word in words:
        assert word in str(error.value)


@pytest.mark.parametrize('name, value, words', [
    ('shaft_angle', [0.1, 0.2, 1.6], ['shaft_angle', '1.6', 'index 2']),
    ('shaft_angle', [[0.1, -0.2]], ['shaft_angle', '-0.2', 'index (0, 1)']),
    ('yoke_phase', [0.0, math.nan], ['yoke_phase', 'nan', 'index 1']),
    ('inertia', [[1.0, 1.0, 1.0], [1.0, -2.0, 1.0]], ['inertia', '-2.']),
    ('inertia', [[1.0, 1.0, 1.0], [1.0, 1.0, 2.5]], ['inertia', 'sum of the other two']),
])
def test_solve_refuses_bad_geometry_arrays(name, value, words):
    """Array geometry: the message names the argument, the bad value and where it is."""
    arguments = {'shaft_angle': 0.5, 'yoke_phase': 0.0, 'inertia': (1.0, 1.0, 1.0)}
    arguments[name] = np.array(value)
    with pytest.raises(ValueError) as error:
        solve(phi1=0.1, omega1=1.0, **arguments)
    for word in words:
        assert word in str(error.value)


def test_inertia_message_names_the_bad_value_of_a_long_array():
    """A bad row in a long per-sample inertia array is still named in the message."""
    inertia = np.ones((2000, 3))
    inertia[500, 1] = -2.0
    with pytest.raises(ValueError) as error:
        solve(0.5, 0.0, inertia, 0.1, 1.0)
    assert '-2.' in str(error.value)


INPUT_NAMES = ('phi1', 'omega1', 'epsilon1', 'torque1')
BAD_NUMBERS = (math.nan, math.inf, -math.inf)


@pytest.mark.parametrize('name', INPUT_NAMES)
@pytest.mark.parametrize('bad', BAD_NUMBERS)
def test_joint_solve_refuses_non_finite_floats(name, bad):
    """A nan or infinite float input is refused by name and value."""
    arguments = {'phi1': 0.1, 'omega1': 1.0, 'epsilon1': 0.0, 'torque1': 1.0}
    arguments[name] = bad
    with pytest.raises(ValueError) as error:
        CardanJoint(0.5).solve(**arguments)
    assert name in str(error.value) and repr(bad) in str(error.value)


@pytest.mark.parametrize('name', INPUT_NAMES)
@pytest.mark.parametrize('bad', BAD_NUMBERS)
def test_inputs_refuse_non_finite_array_elements(name, bad):
    """A nan or infinite element is refused by name, value and index, by both entry points."""
    arguments = {'phi1': np.zeros(4), 'omega1': np.ones(4), 'epsilon1': np.zeros(4),
                 'torque1': np.ones(4)}
    arguments[name] = np.array([0.0, 1.0, bad, 2.0])
    with pytest.raises(ValueError) as error:
        CardanJoint(0.5).solve(**arguments)
    message = str(error.value)
    assert name in message and repr(bad) in message and 'index 2' in message
    with pytest.raises(ValueError) as error:
        solve(0.5, 0.0, (1.0, 1.0, 1.0), **arguments)
    assert str(error.value) == message


@pytest.mark.parametrize('name', INPUT_NAMES)
def test_solve_refuses_non_finite_floats(name):
    """The module-level solve refuses a nan float input by name."""
    arguments = {'phi1': 0.1, 'omega1': 1.0, 'epsilon1': 0.0, 'torque1': 1.0}
    arguments[name] = math.nan
    with pytest.raises(ValueError, match=name):
        solve(0.5, 0.0, (1.0, 1.0, 1.0), **arguments)


def test_edge_values_are_accepted():
    """Valid: a = 0, a just below pi/2, a massless cross, a flat cross (I3 = I1 + I2)."""
    for a in (0.0, LOCK_ANGLE - 1e-9):
        assert math.isfinite(CardanJoint(a).solve(0.3, 1.0).output_speed)
    for inertia in ((0.0, 0.0, 0.0), (1.0, 1.0, 2.0), (0.3, 0.1, 0.2)):
        solution = CardanJoint(0.5, 0.0, inertia).solve(0.3, 1.0, 0.2, 1.0)
        assert math.isfinite(solution.output_torque)


# --------------------------------------------------------------------------------------------
# out=: results written into arrays the caller owns


def empty_solution(shape):
    """Return a solution of arrays for inputs of ``shape``, NaN so that an unset value shows."""
    solution = model.empty_solution(shape)
    for array in solution:
        array.fill(np.nan)
    return solution


@pytest.mark.parametrize('count', [7, 8192 * 2 + 5])   # one block; blocks and a partial one
@pytest.mark.parametrize('with_torque', [True, False])
def test_out_receives_exactly_what_a_call_without_out_returns(count, with_torque):
    joint = CardanJoint(0.7, 0.3, (2e-3, 3.5e-3, 1.8e-3))
    out = empty_solution((count,))
    for seed in (51, 52):   # the second call overwrites every value of the first
        arguments = random_arguments(seed, count)
        inputs = [arguments[k] for k in ('phi1', 'omega1', 'epsilon1')]
        torque1 = arguments['torque1'] if with_torque else None
        fresh = joint.solve(*inputs, torque1)
        written = joint.solve(*inputs, torque1, out=out)
        for field in JointSolution._fields:
            value = getattr(written, field)
            if getattr(fresh, field) is None:
                assert value is None, field
                assert np.isnan(getattr(out, field)).all(), f'{field} is left alone'
                continue
            assert value is getattr(out, field), f'{field} is the caller array itself'
            np.testing.assert_array_equal(value, getattr(fresh, field), err_msg=field)


def test_out_serves_broadcast_inputs_and_torque_fields_may_be_none():
    joint = CardanJoint(0.5)
    phi1 = np.linspace(-3.0, 3.0, 12).reshape(3, 4)
    omega1 = np.array([1.0, 2.0, 3.0, 4.0])   # broadcast over rows: not the block path
    out = empty_solution((3, 4))._replace(output_torque=None, input_shaft_moment=None,
                                          output_shaft_moment=None)
    written = joint.solve(phi1, omega1, 0.5, out=out)
    fresh = joint.solve(phi1, omega1, 0.5)
    for field in JointSolution._fields[:-3]:
        assert getattr(written, field) is getattr(out, field), field
        np.testing.assert_array_equal(getattr(written, field), getattr(fresh, field))
    assert written.output_torque is None


def test_bad_out_is_refused_naming_the_field():
    joint = CardanJoint(0.5)
    phi1, omega1, torque1 = np.zeros(5), np.ones(5), np.ones(5)
    good = empty_solution((5,))
    cases = [
        (good._replace(body_rate=np.zeros((5, 4))), 'out.body_rate', 'shape (5, 3)'),
        (good._replace(output_speed=np.zeros(5, dtype=np.float32)), 'out.output_speed',
         'float32'),
        (good._replace(cross_moment=np.zeros((3, 5)).T), 'out.cross_moment',
         'not C-contiguous'),
        (good._replace(output_angle=np.zeros(10)[::2]), 'out.output_angle',
         'not C-contiguous'),
        (good._replace(output_torque=None), 'out.output_torque', 'NoneType'),
        (good._replace(kinetic_energy=omega1), 'out.kinetic_energy', 'an input'),
        (good._replace(output_acceleration=good.output_speed), 'out.output_acceleration',
         'out.output_speed'),
        (tuple(good), 'JointSolution', 'tuple'),
    ]
    read_only = np.zeros(5)
    read_only.flags.writeable = False
    cases.append((good._replace(cross_roll=read_only), 'out.cross_roll', 'read-only'))
    for out, *words in cases:
        with pytest.raises(ValueError) as error:
            joint.solve(phi1, omega1, 0.0, torque1, out=out)
        assert all(word in str(error.value) for word in words), (words, str(error.value))
    with pytest.raises(ValueError, match='floats'):
        joint.solve(0.1, 1.0, 0.0, 1.0, out=good)
