# SPDX-License-Identifier: Apache-2.0
"""
The driveline node's parameters, declared once, and its topic names (no rclpy here).

``ujoint_driveline_node`` turns these specs into descriptors; ``ujoint_driveline replay``
reads the same ``ros__parameters`` YAML with :func:`load_params_file` and checks it with the
same :func:`check_parameters`, so both run with identical settings. The input rules, the
estimator and QoS parameters are the single-joint node's own specs
(:data:`ujoint_ros.parameters.SPEC_BY_NAME`), taken as they are.
"""

import os
from typing import Any, Mapping, Optional, Union

from ujoint_ros import parameters
from ujoint_ros.driveline import Driveline, example_path, read_yaml
from ujoint_ros.parameters import ParameterSpec
from ujoint_ros.urdf_joints import check_prefix

#: Node name of ``ujoint_driveline_node``.
NODE_NAME = 'ujoint_driveline'

INPUT_JOINT_STATES = 'input_joint_states'
#: Every shaft's angle, speed and driving torque in one JointState (robot_state_publisher).
DRIVELINE_JOINT_STATES = 'driveline_joint_states'
#: Every cross's roll and roll rate: the xacro's cross joints.
CROSS_JOINT_STATES = 'cross_joint_states'


def joint_topic(joint: int, name: str) -> str:
    """Return the relative topic ``joint_<joint>/<name>`` of joint ``joint`` (1-based)."""
    return f'joint_{joint}/{name}'


#: Per joint i: its output shaft's JointState, that shaft's angular acceleration
#: (geometry_msgs/AccelStamped, angular z in the shaft's frame), the cross's orientation in the
#: driveline frame, the Euler moment on the cross (cross frame).
JOINT_OUTPUTS = ('output_joint_states', 'output_shaft_acceleration', 'cross_orientation',
                 'cross_wrench')


def shaft_joint_name(prefix: str, shaft: int) -> str:
    """Return the URDF joint name of shaft ``shaft`` (1-based): ``PREFIXshaft_<k>_joint``."""
    return f'{prefix}shaft_{shaft}_joint'


def cross_joint_name(prefix: str, joint: int) -> str:
    """Return the URDF joint name of cross ``joint`` (1-based): ``PREFIXcross_<i>_joint``."""
    return f'{prefix}cross_{joint}_joint'


def shaft_link_name(prefix: str, shaft: int) -> str:
    """Return the URDF link of shaft ``shaft`` (1-based): its frame, z along the shaft."""
    return f'{prefix}shaft_{shaft}'


def cross_link_name(prefix: str, joint: int) -> str:
    """Return the URDF link of cross ``joint`` (1-based): x its pin on shaft i, z on i+1."""
    return f'{prefix}cross_{joint}'


_SHARED = ('input_joint', 'qos_reliability', 'qos_depth', 'estimator_bandwidth',
           'max_stamp_gap', 'assume_constant_speed', 'stale_timeout')

SPECS = (
    ParameterSpec(
        'driveline_file', '',
        'Driveline YAML (points, input_yoke, phasing; config/driveline_example.yaml). Empty: '
        'the installed example.', read_only=True),
    ParameterSpec(
        'shaft_inertia', [0.0],
        'Inertia of each shaft about its axis (kg*m^2), input shaft first, one per shaft; '
        '[0.0] (one value) gives every shaft that value. Shaft k passes on its driving torque '
        'less J_k epsilon_k.'),
    ParameterSpec(
        'cross_inertia', [2.0e-4, 3.8e-4, 2.0e-4],
        'Principal inertias [I1, I2, I3] of every cross (kg*m^2) about its pin on the shaft '
        "before it, its normal, its pin on the shaft after it, as ujoint_node's."),
    ParameterSpec(
        'urdf_prefix', '',
        'Prefix of the joint and frame names (PREFIXshaft_K_joint, PREFIXcross_I_joint, '
        "PREFIXshaft_K): urdf/driveline.urdf.xacro's prefix.", read_only=True),
) + tuple(parameters.SPEC_BY_NAME[name] for name in _SHARED)

SPEC_BY_NAME = {spec.name: spec for spec in SPECS}
#: Parameters that rebuild the driveline when they change at run time.
DRIVELINE_PARAMETERS = ('shaft_inertia', 'cross_inertia')


def defaults() -> dict[str, Any]:
    """Return {name: default value} of every parameter."""
    return {spec.name: spec.default for spec in SPECS}


def driveline_of(values: Mapping[str, Any]) -> Driveline:
    """Return the :class:`Driveline` the parameter ``values`` describe; ValueError if none."""
    path = values['driveline_file'] or str(example_path())
    document = read_yaml(path)
    inertia = [float(v) for v in values['shaft_inertia']]
    shafts = _shaft_count(document)
    if len(inertia) == 1 and shafts is not None:
        inertia = inertia * shafts
    return Driveline.from_mapping(document, inertia, [float(v) for v in values['cross_inertia']],
                                  source=path)


def _shaft_count(document: Any) -> Optional[int]:
    try:
        return len(document['driveline']['points']) - 1
    except (TypeError, KeyError):
        return None


def check_parameters(values: Mapping[str, Any]) -> tuple[Driveline, Any]:
    """
    Check a complete set of values; return ``(driveline, estimator_settings)``.

    Raises ValueError naming the bad parameter (or the driveline file and what is wrong in it).
    """
    for name, value in values.items():
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            raise ValueError(f'unknown parameter {name!r}')
        parameters.check_parameter_value(spec, value)
    check_prefix(values['urdf_prefix'])
    driveline = driveline_of(values)
    return driveline, parameters.estimator_settings(values)


def load_params_file(path: Union[str, os.PathLike[str]], node_name: str = NODE_NAME,
                     namespace: str = '') -> dict[str, Any]:
    """
    Read a ``ros__parameters`` YAML as ROS does for this node; the defaults fill the rest.

    The sections and their order are :func:`ujoint_ros.parameters.load_params_file`'s; what
    this node does not declare (``ujoint_node``'s other parameters) is left out. Raises
    ValueError naming the file for a file that is not such YAML.
    """
    values = defaults()
    read = parameters.load_params_file(path, node_name, namespace)
    values.update((name, value) for name, value in read.items() if name in SPEC_BY_NAME)
    return values
