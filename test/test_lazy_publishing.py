# SPDX-License-Identifier: Apache-2.0
"""
Lazy publishing: the node encodes and publishes only the outputs that a subscription matches.

The node runs in-process in a probe's context, and its input callback is called directly with
serialized inputs, so that every encode it makes can be counted; the outputs still go out over
real DDS to the probe.
"""

import time

from dds import Probe
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from ujoint_ros import cdr
from ujoint_ros.model import CardanJoint
from ujoint_ros.node import SUBSCRIPTION_POLL_PERIOD, UJointNode

pytestmark = pytest.mark.dds
OUTPUTS = ('_encode_state', '_encode_orientation', '_encode_cross_wrench', '_encode_base_wrench')


def inputs(count, first_ms):
    """Return ``count`` serialized JointState inputs 1 ms apart, with velocity and effort."""
    stamps = 1_700_000_000_000_000_000 + (first_ms + np.arange(count)) * 1_000_000
    return cdr.JointStateEncoder('', 'shaft').encode_many(
        stamps // 1_000_000_000, stamps % 1_000_000_000, 0.01 * np.arange(count),
        np.full(count, 10.0), np.full(count, 1.5))


@pytest.fixture
def node_and_probe(ros_domain):
    with Probe(ros_domain) as probe:
        node = UJointNode(context=probe.context,
                          parameter_overrides=[Parameter('shaft_angle', value=0.4)])
        encodes = dict.fromkeys(OUTPUTS, 0)
        for name in OUTPUTS:   # count each encode, then do it
            def counted(*fields, _name=name, _encode=getattr(node, name)):
                encodes[_name] += 1
                return _encode(*fields)
            setattr(node, name, counted)
        try:
            yield node, probe, encodes
        finally:
            node.destroy_node()


def feed(node, messages):
    """Call the node's input callback with each message, holding its lock as its thread does."""
    for message in messages:
        with node.input.lock:
            node._on_input(message)


def test_no_output_is_encoded_while_nothing_subscribes(node_and_probe):
    node, _, encodes = node_and_probe
    feed(node, inputs(200, 0))
    assert node.pipeline.accepted >= 190, 'the inputs were answered'
    assert encodes == dict.fromkeys(OUTPUTS, 0)


def test_a_new_subscriber_gets_its_output_within_the_poll_period(node_and_probe):
    node, probe, encodes = node_and_probe
    feed(node, inputs(100, 0))
    assert encodes == dict.fromkeys(OUTPUTS, 0)

    orientations = probe.collect(QuaternionStamped, 'cross_orientation')
    assert probe.spin_until(lambda: node._pub_orientation.get_subscription_count() == 1, 15.0)
    probe.spin_for(0.5)   # the probe's reader accepts the node's writer (discovery is two-sided)
    time.sleep(SUBSCRIPTION_POLL_PERIOD)
    feed(node, inputs(50, 100))
    assert encodes == {'_encode_state': 0, '_encode_orientation': 50,
                       '_encode_cross_wrench': 0, '_encode_base_wrench': 0}
    assert probe.spin_until(lambda: len(orientations) == 50, 10.0), len(orientations)

    # Both shaft wrenches share an encoder: one subscribed shaft is one encode per input.
    probe.collect(WrenchStamped, 'output_shaft_wrench')
    probe.collect(JointState, 'output_joint_states')
    assert probe.spin_until(lambda: node._pub_output_wrench.get_subscription_count() == 1
                            and node._pub_state.get_subscription_count() == 1, 15.0)
    time.sleep(SUBSCRIPTION_POLL_PERIOD)
    feed(node, inputs(50, 150))
    assert encodes == {'_encode_state': 50, '_encode_orientation': 100,
                       '_encode_cross_wrench': 0, '_encode_base_wrench': 50}


def test_the_model_computes_what_the_subscribed_outputs_need(node_and_probe):
    """Only output_joint_states subscribed: the output state alone, and it equals solve's."""
    node, probe, _ = node_and_probe
    joint = node.pipeline.joint
    calls = {'solve': [], 'output_state': []}
    for name in calls:   # record each call's inputs, then make it
        def recorded(*inputs, _name=name, _call=getattr(joint, name), **options):
            calls[_name].append(inputs)
            return _call(*inputs, **options)
        setattr(joint, name, recorded)
    feed(node, inputs(100, 0))
    assert calls == {'solve': [], 'output_state': []}, 'nothing subscribed: no model call'

    states = probe.collect(JointState, 'output_joint_states')
    assert probe.spin_until(lambda: node._pub_state.get_subscription_count() == 1, 15.0)
    probe.spin_for(0.5)
    time.sleep(SUBSCRIPTION_POLL_PERIOD)
    feed(node, inputs(50, 100))
    assert len(calls['output_state']) == 50 and calls['solve'] == []
    assert probe.spin_until(lambda: len(states) == 50, 10.0), len(states)
    expected = CardanJoint(joint.shaft_angle, joint.yoke_phase, joint.inertia).solve(
        *np.array(calls['output_state']).T)
    for field, got in (('output_angle', [m.position[0] for m in states]),
                       ('output_speed', [m.velocity[0] for m in states]),
                       ('output_torque', [m.effort[0] for m in states])):
        np.testing.assert_allclose(got, getattr(expected, field), rtol=1e-13, atol=1e-13,
                                   err_msg=field)

    # Markers draw the whole joint: with them on, the callback takes the whole solution.
    node.set_parameters([Parameter('publish_markers', value=True)])
    feed(node, inputs(10, 150))
    assert len(calls['solve']) == 10 and len(calls['output_state']) == 50
