# SPDX-License-Identifier: Apache-2.0
"""
The parameters of ``ujoint_command`` (:mod:`ujoint_ros.command_node`), declared once.

The joint's geometry, the moving bend's joint and the QoS are ``ujoint_node``'s own
parameters (:data:`ujoint_ros.parameters.SPECS`), taken from there as they are, so that one
params file sets both nodes; the names and what only the command node has are declared here.
No rclpy import.
"""

from typing import Any, Mapping

from ujoint_ros.model import CardanJoint
from ujoint_ros.parameters import check_parameter_value, ParameterSpec, SPEC_BY_NAME

#: Node name of the command node (``ros2 run ujoint_ros ujoint_command`` starts it).
COMMAND_NODE_NAME = 'ujoint_command'
#: The interfaces of forward_command_controller that input_command_array can carry.
COMMAND_INTERFACES = ('position', 'velocity', 'effort')

#: ujoint_node's parameters that mean the same here.
_SHARED = ('shaft_angle', 'yoke_phase', 'cross_inertia', 'shaft_angle_joint',
           'qos_reliability', 'qos_depth', 'stale_timeout', 'lock_warning_angle')

COMMAND_SPECS = tuple(SPEC_BY_NAME[name] for name in _SHARED) + (
    ParameterSpec(
        'input_joint', 'input_shaft',
        'Joint name of the input shaft (the motor): written into input_command and '
        'input_trajectory, and looked for in input_joint_states (the measured motor, whose '
        'angle keeps the turn count).', read_only=True),
    ParameterSpec(
        'output_joint', 'output_shaft',
        'Joint name of the output shaft that output_command and output_trajectory must name.',
        read_only=True),
    ParameterSpec(
        'command_interface', 'velocity',
        'The one interface input_command_array (std_msgs/Float64MultiArray, as '
        'forward_command_controller takes it) carries: the converted position, velocity or '
        'effort. A command without that field publishes no array (counted).',
        choices=COMMAND_INTERFACES),
    ParameterSpec(
        'trajectory_tolerance', 1.0e-4,
        'Largest difference (rad) between the requested output trajectory and the converted '
        'input trajectory mapped through the joint, at every instant as '
        'joint_trajectory_controller interpolates both (linear, cubic with velocities, '
        'quintic with accelerations); points are added until it holds.',
        bounds=(1.0e-9, 1.0)),
)

COMMAND_SPEC_BY_NAME = {spec.name: spec for spec in COMMAND_SPECS}


def command_defaults() -> dict[str, Any]:
    """Return {name: default value} of every parameter of the command node."""
    return {spec.name: spec.default for spec in COMMAND_SPECS}


def check_command_parameters(values: Mapping[str, Any]) -> CardanJoint:
    """
    Check a complete set of the command node's values; raise ValueError naming the bad one.

    Returns the :class:`ujoint_ros.model.CardanJoint` they describe.
    """
    for name, value in values.items():
        spec = COMMAND_SPEC_BY_NAME.get(name)
        if spec is None:
            raise ValueError(f'unknown parameter {name!r}')
        check_parameter_value(spec, value)
    for name in ('input_joint', 'output_joint'):
        if not values.get(name, COMMAND_SPEC_BY_NAME[name].default):
            raise ValueError(f'{name} must name a joint; got an empty string')
    if values.get('input_joint') == values.get('output_joint'):
        raise ValueError(f'input_joint and output_joint are both {values["input_joint"]!r}; '
                         'they must name the two shafts')
    bend_joint = values.get('shaft_angle_joint', '')
    if bend_joint and bend_joint == values.get('input_joint'):
        raise ValueError(f'shaft_angle_joint must name another joint than input_joint; both are '
                         f'{bend_joint!r}')
    try:
        return CardanJoint(values['shaft_angle'], values['yoke_phase'], values['cross_inertia'])
    except ValueError as error:
        raise ValueError(str(error)) from None
