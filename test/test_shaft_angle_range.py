# SPDX-License-Identifier: Apache-2.0
"""
shaft_angle is in [0, pi/2): what ``ros2 param describe`` shows and what a refusal says agree.

ROS's FloatingPointRange is closed, and rclpy refuses a value outside it with its own message
("out of range") before the node's check runs. So shaft_angle's descriptor states the open
interval in its constraints, and every refusal is the node's, with the same interval. The node
runs in-process (domain 4); parameters are set as the parameter service sets them.
"""

import math

from dds import Probe
import pytest
from rclpy.parameter import Parameter
from ujoint_ros.model import CardanJoint
from ujoint_ros.node import UJointNode
from ujoint_ros.parameters import check_parameters, defaults

INTERVAL = f'[0.0, {math.pi / 2})'


@pytest.fixture(scope='module')
def node(ros_domain_ids):
    with Probe(ros_domain_ids.take()) as probe:
        node = UJointNode(context=probe.context)
        try:
            yield node
        finally:
            node.destroy_node()


def test_the_descriptor_states_the_open_interval_and_no_closed_range(node):
    descriptor = node.describe_parameter('shaft_angle')
    assert list(descriptor.floating_point_range) == []
    assert descriptor.additional_constraints == f'in {INTERVAL}: {math.pi / 2} excluded'
    assert '0 <= a < pi/2' in descriptor.description


@pytest.mark.parametrize('value', [math.pi / 2, math.nextafter(math.pi / 2, 4.0), 2.0, 10.0,
                                   -0.1])
def test_a_refused_angle_gets_the_node_reason_with_the_same_interval(node, value):
    result, = node.set_parameters([Parameter('shaft_angle', value=value)])
    assert not result.successful
    assert result.reason == f'shaft_angle must be in {INTERVAL}; got {value!r}', result.reason
    assert node.get_parameter('shaft_angle').value == pytest.approx(math.radians(30.0))


def test_the_largest_angle_below_the_lock_is_taken_by_node_and_model(node):
    below = math.nextafter(math.pi / 2, 0.0)
    CardanJoint(below)   # the model takes it too
    result, = node.set_parameters([Parameter('shaft_angle', value=below)])
    assert result.successful, result.reason
    node.set_parameters([Parameter('shaft_angle', value=math.radians(30.0))])


def test_the_replay_check_gives_the_same_reason():
    with pytest.raises(ValueError, match=r'^shaft_angle must be in \[0\.0, 1\.57079632679489'
                                         r'66\); got 2\.0$'):
        check_parameters({**defaults(), 'shaft_angle': 2.0})
