# SPDX-License-Identifier: Apache-2.0
"""
Live identification in the node, over real DDS (run inside ``/tmp/isolated``).

The node runs in-process, in a probe's context and executor (its identification timer and
diagnostics run there), and takes its input over DDS on its input thread. The probe publishes
both shafts' 4096-count positions in one JointState, reads /diagnostics, and asks for the
node's parameters through the parameter services, as ``ros2 param get`` does. The truth is
the pin-geometry reference (see ``test_identify``).
"""

import math

from dds import Probe
from diagnostic_msgs.msg import DiagnosticArray
from identify_signals import drive_input, encoders, true_output
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from ujoint_ros.node import StartupError, UJointNode

pytestmark = pytest.mark.dds
A_TRUE, BETA_TRUE = math.radians(25.0), 0.6
T0_NS = 1_717_000_000_000_000_000


def messages(duration):
    """Return JointStates of motor and wheel at 1 kHz over ``duration`` s of the sine drive."""
    t, phi1, _ = drive_input(duration=duration)
    x, y = encoders(phi1, true_output(phi1, A_TRUE, BETA_TRUE), offset=0.3)
    out = []
    for k in range(t.size):
        message = JointState(name=['motor', 'wheel'], position=[float(x[k]), float(y[k])])
        stamp = T0_NS + k * 1_000_000
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        out.append(message)
    return out


def identify_status(arrays):
    """Return the key/values of the newest /diagnostics status that carries identify.*."""
    for array in reversed(arrays):
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'identify.converged' in values:
                values['_message'] = status.message
                values['_level'] = status.level
                return values
    return None


@pytest.fixture
def probe_and_node(ros_domain):
    with Probe(ros_domain) as probe:
        node = UJointNode(context=probe.context, parameter_overrides=[
            Parameter('input_joint', value='motor'),
            Parameter('identify_output_joint', value='wheel'),
            Parameter('identify_window', value=2.0),
            Parameter('identify_rate', value=4.0),
            Parameter('shaft_angle', value=0.3),
            Parameter('yoke_phase', value=0.0),
            Parameter('use_identified_geometry', value=True)])
        probe.executor.add_node(node)
        node.input.start()
        try:
            yield probe, node
        finally:
            node.input.stop()
            probe.executor.remove_node(node)
            node.destroy_node()


def test_node_identifies_warns_of_drift_and_adopts_the_geometry(probe_and_node):
    probe, node = probe_and_node
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    publisher = probe.publisher(JointState, 'input_joint_states')
    probe.wait_for_subscribers(publisher)
    for message in messages(3.0):
        publisher.publish(message)
        probe.executor.spin_once(timeout_sec=0.0)

    def converged():
        values = identify_status(diagnostics)
        return values is not None and values['identify.converged'] == 'true'

    assert probe.spin_until(converged, timeout=30.0), (
        f'/diagnostics never reported identify.converged true; last: '
        f'{identify_status(diagnostics)}')
    values = identify_status(diagnostics)
    a = float(values['identify.shaft_angle_rad'])
    beta = float(values['identify.yoke_phase_rad'])
    assert abs(math.degrees(a - A_TRUE)) < 0.05, values
    assert abs(math.degrees(beta - BETA_TRUE)) < 0.2, values
    assert float(values['identify.shaft_angle_sigma_rad']) > 0.0
    # Configured 0.3 rad, identified 25 deg: the driveline "has moved".
    assert 'identified geometry drifted from the parameters' in values['_message'], values
    assert values['_level'] == b'\x01'
    # use_identified_geometry: the parameters (what ros2 param get shows) and the model follow.
    got = probe.get_parameters(node.get_fully_qualified_name(), ['shaft_angle', 'yoke_phase'])
    assert abs(math.degrees(got['shaft_angle'] - A_TRUE)) < 0.05, got
    assert abs(math.degrees(got['yoke_phase'] - BETA_TRUE)) < 0.2, got
    assert node.pipeline.joint.shaft_angle == got['shaft_angle']


def test_identification_needs_the_input_joint_named(ros_domain):
    with Probe(ros_domain) as probe:
        with pytest.raises(StartupError, match='identify_output_joint needs input_joint'):
            UJointNode(context=probe.context, parameter_overrides=[
                Parameter('identify_output_joint', value='wheel')])
