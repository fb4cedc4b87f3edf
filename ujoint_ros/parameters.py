# SPDX-License-Identifier: Apache-2.0
"""
The node's parameters, declared once: names, types, defaults, units, bounds, read-only flags.

The live node turns these specs into rclpy parameter descriptors; the offline replay reads the
same ``ros__parameters`` YAML through :func:`load_params_file` and checks it with the same
:func:`check_parameters`, so that both run with identical settings. No rclpy import here.
"""

from argparse import ArgumentParser
import array
import math
import os
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, NamedTuple, Optional, Tuple, Union

from ujoint_ros.estimator import EstimatorSettings
from ujoint_ros.model import CardanJoint, LOCK_ANGLE
from ujoint_ros.urdf_joints import check_prefix
import yaml

#: Node name of the live node (``ros2 run ujoint_ros ujoint_node`` starts ``/ujoint``).
NODE_NAME = 'ujoint'
#: One parameters file, or a sequence of them (applied in order).
ParamsPath = Union[str, 'os.PathLike[str]', Iterable[Union[str, 'os.PathLike[str]']]]


class ParameterSpec(NamedTuple):
    """One declared parameter: its default fixes its type (float, int, bool, str, float list)."""

    name: str
    default: object
    description: str
    read_only: bool = False
    #: inclusive numeric bounds (from, to) for FloatingPointRange / IntegerRange
    bounds: Optional[tuple] = None
    #: the upper bound is excluded: [from, to). ROS ranges are closed, so such a parameter's
    #: descriptor states it in its constraints instead of a FloatingPointRange
    open_above: bool = False
    #: allowed values of a string parameter
    choices: Optional[tuple] = None


SPECS = (
    ParameterSpec(
        'shaft_angle', math.radians(30.0),
        'Bend angle a between the input and output shafts (rad), 0 <= a < pi/2; the joint '
        'locks at pi/2. May change at run time; the output angle may jump when it does.',
        bounds=(0.0, LOCK_ANGLE), open_above=True),
    ParameterSpec(
        'yoke_phase', 0.0,
        'Yoke phase beta (rad): angle of the input-yoke pin from the normal to the plane of '
        "the shafts at input angle 0, about +x3. 0 is the paper's first case; pi/2 puts the "
        'pin in the plane (second joint of a double Cardan shaft).'),
    ParameterSpec(
        'cross_inertia', [2.0e-4, 3.8e-4, 2.0e-4],
        'Principal inertias [I1, I2, I3] of the cross (kg*m^2) about its input-yoke pin, the '
        'normal to the cross plane, and its output-yoke pin. Each >= 0 and at most the sum of '
        'the other two. [0, 0, 0] is a massless cross.'),
    ParameterSpec(
        'input_joint', '',
        'Name of the input shaft joint within the incoming JointState. Empty: each message '
        'must hold exactly one joint.', read_only=True),
    ParameterSpec(
        'shaft_angle_joint', '',
        'Name of a joint within each incoming JointState whose position is the bend angle '
        'alpha (rad), for a bend that moves (its velocity, when finite, is alpha-dot; else '
        'it is estimated like the input speed). The output angle is then relative to the '
        "output shaft's housing. Empty: the bend is fixed at shaft_angle.", read_only=True),
    ParameterSpec(
        'output_joint', 'output_shaft',
        'Joint name written into output_joint_states.', read_only=True),
    ParameterSpec(
        'base_frame', 'ujoint_base',
        'Fixed frame of the joint (x3 along the input shaft, output shaft in the x2-x3 '
        'plane): frame of cross_orientation and of the shaft wrenches.', read_only=True),
    ParameterSpec(
        'cross_frame', 'ujoint_cross',
        'Frame attached to the cross (x1 input-yoke pin, x3 output-yoke pin): frame of '
        'cross_wrench; cross_orientation is the transform base_frame -> cross_frame.',
        read_only=True),
    ParameterSpec(
        'urdf_prefix', '',
        "Prefix of the joint names in cross_joint_states: the 'prefix' of the "
        'urdf/cardan_joint.urdf.xacro macro that describes this joint (its joints '
        "PREFIXcross_joint and PREFIXoutput_pin_joint). Letters, digits, '_', '.', '-', '/', "
        "starting with a letter or '_'; may be empty.", read_only=True),
    ParameterSpec(
        'qos_reliability', 'reliable',
        'Reliability of the input subscription and of every output publisher.',
        read_only=True, choices=('reliable', 'best_effort')),
    ParameterSpec(
        'qos_depth', 1000,
        'History depth (messages) of the input subscription and of every output publisher. '
        'At 1 kHz depth 10 loses messages in bursts, and depth 100 whenever a busy machine '
        'stalls the node for 0.1 s.', read_only=True, bounds=(1, 100000)),
    ParameterSpec(
        'pin_to_cpu', -1,
        'CPU core that every thread of the ujoint_node process runs on (its input thread, '
        "the executor, Fast DDS's threads): they wake one another for each message, and on "
        'one core that costs less. -1 leaves the affinity alone. Applied by the executable at '
        'start-up, not by a UJointNode in a process of your own.', read_only=True,
        bounds=(-1, 1023)),
    ParameterSpec(
        'event_thread_batch', True,
        "Run Fast DDS's event thread (dds.ev) of the ujoint_node process under Linux's "
        'SCHED_BATCH policy: each sample a reliable writer sends schedules an event on it, '
        'and woken at once it preempts the input thread for every message; a batch thread '
        'runs when a core is free instead, still with its fair share. Only a thread under '
        'the default policy (SCHED_OTHER) is changed. Applied by the executable at '
        'start-up, not by a UJointNode in a process of your own.', read_only=True),
    ParameterSpec(
        'stale_timeout', 1.0,
        'Age of the last input (s) after which /diagnostics warns that the input is stale.',
        bounds=(0.001, 3600.0)),
    ParameterSpec(
        'lock_warning_angle', math.radians(75.0),
        'Shaft angle (rad) from which /diagnostics warns that the joint nears its lock at '
        'pi/2.', bounds=(0.0, LOCK_ANGLE)),
    ParameterSpec(
        'publish_markers', False,
        'Publish visualization_msgs/MarkerArray on markers (shafts, yokes, cross, torques).'),
    ParameterSpec(
        'marker_rate', 30.0,
        'Highest rate (Hz) of markers, whatever the input rate.', bounds=(0.1, 1000.0)),
    ParameterSpec(
        'marker_torque_scale', 0.05,
        'Length of the torque arrows per unit torque (m per N*m).', bounds=(0.0, 1000.0)),
    ParameterSpec(
        'identify_output_joint', '',
        'Name of the output shaft joint, measured by an encoder of its own, within the '
        'incoming JointState (next to input_joint): the node then identifies the bend angle '
        'and the yoke phase from the two positions over a sliding window and reports them in '
        "/diagnostics. '' = off.", read_only=True),
    ParameterSpec(
        'identify_window', 4.0,
        'Span (s) of the sliding window of samples that identification fits; it must hold '
        'more than one input turn.', read_only=True, bounds=(0.05, 3600.0)),
    ParameterSpec(
        'identify_rate', 2.0,
        'Rate (Hz) of the identification fits, on the executor, never on the input thread.',
        read_only=True, bounds=(0.01, 100.0)),
    ParameterSpec(
        'identify_converged_sigma', math.radians(0.1),
        'Largest 1-sigma (rad) of the identified a and beta with which an estimate counts as '
        'converged.', bounds=(1.0e-9, 1.0)),
    ParameterSpec(
        'identify_drift_tolerance', math.radians(0.5),
        'Difference (rad) in a or in beta (modulo pi) between a converged estimate and the '
        'configured shaft_angle and yoke_phase beyond which /diagnostics warns: the driveline '
        'has moved.', bounds=(0.0, math.pi)),
    ParameterSpec(
        'use_identified_geometry', False,
        'Once identification has converged, let the model use the estimates: the node sets '
        'its own shaft_angle and yoke_phase parameters to them (ros2 param get shows them); '
        'the drift warning still compares with the geometry configured before.'),
) + (
    ParameterSpec(
        'estimator_bandwidth', EstimatorSettings._field_defaults['bandwidth_hz'],
        'Bandwidth (Hz) of the causal filter that estimates the input speed (when the message '
        'has no velocity) and acceleration: its three poles sit at -2 pi bandwidth. Higher '
        'follows faster, lower smooths encoder quantization more.', bounds=(0.01, 1.0e5)),
    ParameterSpec(
        'max_stamp_gap', EstimatorSettings._field_defaults['max_gap'],
        'Longest interval (s) between two input stamps; after a longer gap the estimator starts '
        'again (counted as repaired.gap).', bounds=(1.0e-6, 1.0e6)),
    ParameterSpec(
        'assume_constant_speed', EstimatorSettings._field_defaults['assume_constant_speed'],
        "Take the input acceleration as zero, as the paper's Theorems 3 and 4 do; the speed is "
        'still measured or estimated.'),
)

#: Node parameter -> field of :class:`ujoint_ros.estimator.EstimatorSettings`.
ESTIMATOR_PARAMETERS = {
    'estimator_bandwidth': 'bandwidth_hz',
    'max_stamp_gap': 'max_gap',
    'assume_constant_speed': 'assume_constant_speed',
}

SPEC_BY_NAME = {spec.name: spec for spec in SPECS}

#: Parameters that change the joint itself; the node rebuilds its model when they change.
JOINT_PARAMETERS = ('shaft_angle', 'yoke_phase', 'cross_inertia')


def defaults() -> Dict[str, Any]:
    """Return {name: default value} of every declared parameter."""
    return {spec.name: spec.default for spec in SPECS}


def check_parameters(values: Mapping[str, Any]) -> Tuple[CardanJoint, EstimatorSettings]:
    """
    Check a complete set of parameter values together; raise ValueError naming the bad one.

    Checks types, bounds, choices, the model's own rules (shaft angle below the lock, inertias
    of a rigid body) and the estimator's. Returns ``(joint, estimator_settings)`` built from
    the values.
    """
    for name, value in values.items():
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            raise ValueError(f'unknown parameter {name!r}')
        check_parameter_value(spec, value)
    if 'urdf_prefix' in values:
        check_prefix(values['urdf_prefix'])
    output_joint = values.get('identify_output_joint', '')
    if output_joint and not values.get('input_joint'):
        raise ValueError('identify_output_joint needs input_joint: the message carries both '
                         'shafts, so the input must be named')
    if output_joint and output_joint == values.get('input_joint'):
        raise ValueError(f'identify_output_joint and input_joint are both {output_joint!r}; '
                         'they must name the two shafts')
    bend_joint = values.get('shaft_angle_joint', '')
    if bend_joint and bend_joint == values.get('input_joint', ''):
        raise ValueError(f'shaft_angle_joint must name another joint than input_joint; both are '
                         f'{bend_joint!r}')
    try:
        joint = CardanJoint(values['shaft_angle'], values['yoke_phase'], values['cross_inertia'])
    except ValueError as error:
        raise ValueError(str(error)) from None
    estimator = estimator_settings(values)
    return joint, estimator


def estimator_settings(values: Mapping[str, Any]) -> EstimatorSettings:
    """Build and validate the estimator's settings from the node's parameter values."""
    settings = EstimatorSettings(**{
        field: values[name] for name, field in ESTIMATOR_PARAMETERS.items() if name in values})
    try:
        settings.validate()
    except ValueError as error:
        for name, field in ESTIMATOR_PARAMETERS.items():
            if str(error).startswith(field):
                raise ValueError(name + str(error)[len(field):]) from None
        raise
    return settings


def check_parameter_value(spec: ParameterSpec, value: Any) -> None:
    """
    Check one value against its spec alone; raise ValueError with the reason, else return None.

    In this order, the message naming the parameter and ending ``; got <repr of value>``:

    - type, as the default fixes it: a double takes a float or an int (not a bool) and must be
      finite (``NAME must be finite``); a double array takes a list, tuple or ``array.array``
      (as rclpy hands it over) of such numbers; any other takes exactly the default's type
      (``NAME must be of type double|integer|bool|string|double array``);
    - bounds, when the spec has them: ``from <= value <= to``, or ``< to`` when ``open_above``
      (``NAME must be in [from, to]`` or ``[from, to)``);
    - choices, when the spec has them (``NAME must be one of [...]``).

    What depends on other parameters (two joints with one name, the model's own rules) is
    left to the node's check of a complete set, such as :func:`check_parameters`.
    """
    expected = type(spec.default)
    if expected is float:
        ok = isinstance(value, (float, int)) and not isinstance(value, bool)
        if ok and not math.isfinite(value):
            raise ValueError(f'{spec.name} must be finite; got {value!r}')
    elif expected is list:
        # rclpy hands double arrays over as array.array('d')
        ok = isinstance(value, (list, tuple, array.array)) and all(
            isinstance(v, (float, int)) and not isinstance(v, bool) for v in value)
    else:
        ok = type(value) is expected
    if not ok:
        raise ValueError(
            f'{spec.name} must be of type {_type_name(spec.default)}; got {value!r}')
    if spec.bounds is not None:
        low, high = spec.bounds
        inside = low <= value < high if spec.open_above else low <= value <= high
        if not inside:
            raise ValueError(f'{spec.name} must be in {bounds_text(spec)}; got {value!r}')
    if spec.choices is not None and value not in spec.choices:
        raise ValueError(f'{spec.name} must be one of {list(spec.choices)}; got {value!r}')


def bounds_text(spec: ParameterSpec) -> str:
    """Return a spec's bounds as an interval, ``[from, to]`` or ``[from, to)``."""
    low, high = spec.bounds  # type: ignore[misc]  # asked only of a spec that has bounds
    return f'[{low}, {high}{")" if spec.open_above else "]"}'


def _type_name(default: object) -> str:
    if isinstance(default, list):
        return 'double array'
    return {float: 'double', int: 'integer', bool: 'bool', str: 'string'}[type(default)]


def parameter_help_lines(specs: Iterable[ParameterSpec]) -> List[str]:
    """
    Return the parameters part of a node's ``--help``: a heading, then one line a parameter.

    Every node's ``--help`` lists its specs through this, so that all show the same columns:
    ``  name (type, default): description [range [from, to]; one of: a, b; read-only]``, the
    bracket left out when there is nothing to put in it. ``type`` is the ROS parameter type the
    default fixes (``double``, ``integer``, ``bool``, ``string``, ``double array``); the range
    is :func:`bounds_text`'s interval. A double must be finite whether it has a range or not.
    """
    lines = ['parameters (name, type, default: description; range; a double is finite; read-only '
             'ones are set at start, the others at run time too):']
    for spec in specs:
        limits = []
        if spec.bounds is not None:
            limits.append('range ' + bounds_text(spec))
        if spec.choices is not None:
            limits.append('one of: ' + ', '.join(spec.choices))
        if spec.read_only:
            limits.append('read-only')
        extra = f' [{"; ".join(limits)}]' if limits else ''
        lines.append(f'  {spec.name} ({_type_name(spec.default)}, {spec.default!r}): '
                     f'{spec.description}{extra}')
    return lines


def markdown_table() -> List[str]:
    """
    Return the README's parameter table, one line a row: name, default, read-only, meaning.

    SPECS is the one source; ``tools/readme_parameter_table.py --write`` puts this table into
    README.md and ``test/test_readme.py`` checks that it is there as given.
    """
    def default_text(value: object) -> str:
        # As config/ujoint.yaml writes it.
        if isinstance(value, bool):
            return str(value).lower()
        return repr(value) if value == '' or not isinstance(value, str) else value

    return ['| name | default | read-only | meaning |', '| --- | --- | --- | --- |'] + [
        f'| `{spec.name}` | {default_text(spec.default)} | {"yes" if spec.read_only else ""} '
        f'| {spec.description} |' for spec in SPECS]


def config_path() -> Path:
    """Return the installed ``share/ujoint_ros/config/ujoint.yaml``, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory('ujoint_ros')) / 'config' / 'ujoint.yaml'
        if installed.is_file():
            return installed
    except (ImportError, LookupError, OSError, ValueError):   # no ament index, or not installed
        pass
    return Path(__file__).resolve().parent.parent / 'config' / 'ujoint.yaml'


def load_params_file(path: ParamsPath, node_name: str = NODE_NAME,
                     namespace: str = '') -> Dict[str, Any]:
    """
    Read a ``ros__parameters`` YAML file, or several, the way ROS does for one node.

    ``path`` is one file or a sequence of them, applied in order over the defaults: later
    files win, as repeated ``--params-file`` do in ROS. Within a file, sections apply in its
    order: ``/**`` (every node), then the node's name, then its fully qualified name; later keys
    win. Nested keys become dotted names (``estimator: {x: 1}`` gives ``estimator.x``). Returns
    the merged defaults with the files' values over them; raises ValueError naming the file for
    a file that is not such YAML.
    """
    values = defaults()
    for one in params_paths(path):
        values.update(_params_file_values(one, node_name, namespace))
    return values


def add_params_file_option(parser: ArgumentParser, meaning: str) -> None:
    """
    Add the repeatable ``--params-file FILE`` to an argparse ``parser``; ``meaning`` says what for.

    Its value is None or the list of files in the order given, for :func:`load_params_file`.
    """
    parser.add_argument('--params-file', type=Path, action='append', metavar='FILE',
                        help=f'{meaning}; repeat it to merge several in order, later values '
                             'winning, as ROS does')


def params_paths(path: ParamsPath) -> Tuple[Path, ...]:
    """Return ``path`` (one path, or a sequence of them) as a tuple of Paths."""
    if isinstance(path, (str, bytes, os.PathLike)):
        return (Path(os.fsdecode(path)),)
    return tuple(Path(os.fsdecode(one)) for one in path)


def params_files_label(path: ParamsPath) -> str:
    """Return one path, or several joined by ' + ' (their merge order), for messages."""
    return ' + '.join(str(one) for one in params_paths(path))


def _params_file_values(path: Path, node_name: str, namespace: str) -> Dict[str, Any]:
    """Return the values one parameters file sets for the node, without the defaults."""
    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except OSError as error:   # the system's words, not Python's "[Errno 2] ...: 'path'"
        raise ValueError(f'{path}: cannot read parameters file: {error.strerror or error}'
                         ) from None
    except yaml.YAMLError as error:
        raise ValueError(f'{path}: cannot read parameters file: {error}') from None
    if not isinstance(document, dict):
        raise ValueError(f'{path}: a parameters file maps node names to ros__parameters')
    full_name = namespace.rstrip('/') + '/' + node_name
    wanted = {'/**', node_name, full_name, full_name.lstrip('/')}
    values: Dict[str, Any] = {}
    for key, section in document.items():
        if key not in wanted:
            continue
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ValueError(f'{path}: section {key!r} has no ros__parameters')
        values.update(flatten_parameters(section['ros__parameters']))
    return values


def flatten_parameters(mapping: Optional[Mapping[Any, Any]],
                       prefix: str = '') -> Dict[str, Any]:
    """Return ``{dotted.name: value}`` of a nested ``ros__parameters`` mapping, as ROS does."""
    flat: Dict[str, Any] = {}
    for key, value in (mapping or {}).items():
        name = prefix + str(key)
        if isinstance(value, dict):
            flat.update(flatten_parameters(value, name + '.'))
        else:
            flat[name] = value
    return flat
