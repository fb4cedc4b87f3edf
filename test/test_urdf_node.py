# SPDX-License-Identifier: Apache-2.0
"""
``cross_joint_states`` over real DDS, from the colcon-installed node, on one ``/joint_states``.

A robot's one ``/joint_states`` feeds the node (``input_joint_states:=/joint_states``) and
takes its ``cross_joint_states`` back (``cross_joint_states:=/joint_states``), as it would feed
robot_state_publisher: the node must ignore its own messages (not answer them, not count them as
drops, not warn). The URDF's forward kinematics (``yourdfpy`` on the ``xacro``-expanded
example) with the joint positions heard on ``/joint_states`` must put the cross and the output
shaft where the node's other outputs say. Domains 9-13.
"""

import math

from dds import (assert_start_refused, diagnostics_values, joint_state, Probe, ros_env,
                 run_to_exit, stamp_ns)
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped
import numpy as np
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from ujoint_ros.urdf_joints import joint_names
from urdf_helpers import (angle_about_z, double_cardan_xacro, EXAMPLE, expand, load, rotation, rx,
                          TOLERANCE, wrapped)

SHARED = ('-r', 'input_joint_states:=/joint_states', '-r', 'cross_joint_states:=/joint_states')


def input_state(stamp, t, names, omega=6.0):
    """Return the angle and a JointState of the joint ``names[0]`` (others at 0) at ``t`` s."""
    phi = omega * t + 0.8 * math.sin(3.0 * t)
    speed = omega + 2.4 * math.cos(3.0 * t)
    zeros = [0.0] * (len(names) - 1)
    return phi, joint_state(stamp, names, [phi] + zeros, [speed] + zeros)


def publish_run(probe, publisher, names, count, start_ns, period=0.002):
    """Publish ``count`` inputs of the joint ``names[0]`` (others at 0) at a varying speed."""
    stamps, angles = [], []
    for k in range(count):
        stamps.append(start_ns + k * int(period * 1e9))
        phi, message = input_state(stamps[-1], k * period, names)
        angles.append(phi)
        publisher.publish(message)
        probe.spin_for(period)
    return stamps, angles


def settled_counts(probe, diagnostics, node_name, keys, since, timeout=30.0):
    """
    Return ``keys`` of ``node_name``'s /diagnostics once two successive ones agree on them.

    Only statuses in ``diagnostics[since:]`` count: those published after what came before.
    """
    def statuses():
        return [{kv.key: kv.value for kv in status.values} for array in diagnostics[since:]
                for status in array.status if status.name == node_name]

    def agreeing():
        last = statuses()[-2:]
        return len(last) == 2 and all(last[0][key] == last[1][key] for key in keys)

    assert probe.spin_until(agreeing, timeout), (
        f'/diagnostics of {node_name} did not settle on {keys} in {timeout} s: {statuses()[-2:]}')
    return {key: int(statuses()[-1][key]) for key in keys}


def by_stamp_and_names(messages):
    """Return ``{stamp: {joint name: position}}`` of JointState ``messages``."""
    table = {}
    for message in messages:
        table.setdefault(stamp_ns(message), {}).update(zip(message.name, message.position))
    return table


def test_on_one_joint_states_the_urdf_follows_the_node_and_its_own_messages_are_ignored(
        start_node, tmp_path, ros_domain):
    domain = ros_domain
    alpha, beta = 0.7, 0.4
    node = start_node(domain, *SHARED, '-p', f'shaft_angle:={alpha}', '-p', f'yoke_phase:={beta}',
                      '-p', 'input_joint:=input_shaft_joint')
    robot = load(expand(EXAMPLE, shaft_angle=repr(alpha), yoke_phase=repr(beta)))
    count = 250
    with Probe(domain) as probe:
        joint_states = probe.collect(JointState, '/joint_states')
        orientations = probe.collect(QuaternionStamped, 'cross_orientation')
        outputs = probe.collect(JointState, 'output_joint_states')
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
        publisher = probe.publisher(JointState, '/joint_states')
        probe.wait_for_subscribers(publisher, count=2)   # the node and the probe
        probe.wait_for_publishers('/joint_states', count=2)
        probe.wait_for_publishers('/output_joint_states')
        probe.wait_for_publishers('/cross_orientation')
        probe.spin_for(0.5)
        # The node's writer on /joint_states offers the QoS of its other outputs.
        writers = {info.topic_type: info.qos_profile for info
                   in probe.node.get_publishers_info_by_topic('/joint_states')
                   if info.node_name == 'ujoint'}
        (output_qos,) = [info.qos_profile for info
                         in probe.node.get_publishers_info_by_topic('/output_joint_states')]
        assert (writers['sensor_msgs/msg/JointState'].reliability,
                writers['sensor_msgs/msg/JointState'].durability) == (
            output_qos.reliability, output_qos.durability)
        stamps, angles = publish_run(probe, publisher, ['input_shaft_joint', 'wheel_joint'],
                                     count, 10**9)

        def own():
            return [m for m in joint_states if tuple(m.name) == joint_names('')]

        assert probe.spin_until(lambda: len(own()) == count and len(orientations) == count
                                and len(outputs) == count, 20.0), (
            f'waited for {count} cross_joint_states, cross_orientation and '
            f'output_joint_states; got {len(own())}, {len(orientations)}, {len(outputs)}')
        values = diagnostics_values(
            probe, diagnostics, '/ujoint',
            lambda v: v['accepted'] == str(count)
            and v['ignored.cross_joint_states'] == str(count), 10.0)

    assert {k: v for k, v in values.items() if k.startswith('dropped.')} == {
        k: '0' for k in values if k.startswith('dropped.')}
    assert values['received'] == str(count) and values['_message'] == 'OK', values
    log = node.output()
    assert 'dropping' not in log and 'WARN' not in log, log

    positions = by_stamp_and_names(joint_states)
    orientation = {stamp_ns(m): m.quaternion for m in orientations}
    output = {stamp_ns(m): m.position[0] for m in outputs}
    assert [stamp_ns(m) for m in own()] == stamps
    for stamp, phi1 in zip(stamps, angles):
        cfg = positions[stamp]
        assert cfg['input_shaft_joint'] == phi1
        robot.update_cfg({name: cfg[name] for name in robot.actuated_joint_names})
        q = orientation[stamp]
        np.testing.assert_allclose(rotation(robot, 'ujoint_cross', 'ujoint_base'),
                                   Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(),
                                   atol=TOLERANCE)
        phi2 = angle_about_z(rx(alpha) @ rotation(robot, 'ujoint_output_shaft', 'ujoint_base'))
        assert abs(wrapped(phi2 - output[stamp])) < TOLERANCE


def test_a_urdf_prefix_that_urdf_names_cannot_hold_is_refused_at_start_up(
        colcon_install, colcon_install_env, tmp_path, ros_domain):
    executable = colcon_install / 'lib' / 'ujoint_ros' / 'ujoint_node'
    code, output = run_to_exit([str(executable), '--ros-args', '-p', 'urdf_prefix:=rear axle/'],
                               ros_env(ros_domain, colcon_install_env), tmp_path / 'bad.log')
    assert_start_refused(code, output, 'cannot start', 'urdf_prefix', "'rear axle/'")


def test_a_double_cardan_urdf_turns_its_end_shaft_with_the_input_when_both_nodes_run(
        start_node, tmp_path, ros_domain):
    """Both nodes on one /joint_states, prefixes front_ and rear_: end angle = input angle."""
    domain = ros_domain
    alpha, length = 0.5, 0.6
    common = ('-p', f'shaft_angle:={alpha}', '-r', 'cross_joint_states:=/joint_states')
    start_node(domain, '-r', '__ns:=/front', '-r', 'input_joint_states:=/joint_states',
               '-p', 'input_joint:=front_input_shaft_joint', '-p', 'urdf_prefix:=front_',
               *common)
    start_node(domain, '-r', '__ns:=/rear', '-r', 'input_joint_states:=/front/output_joint_states',
               '-p', 'yoke_phase:=1.5707963267948966', '-p', 'urdf_prefix:=rear_', *common)
    robot = load(expand(double_cardan_xacro(tmp_path, alpha, length)))
    count = 300
    with Probe(domain) as probe:
        joint_states = probe.collect(JointState, '/joint_states')
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
        publisher = probe.publisher(JointState, '/joint_states')
        probe.wait_for_subscribers(publisher, count=2)   # the front node and the probe
        start_ns = 10**9

        def complete(stamps):
            table = by_stamp_and_names(joint_states)
            return sum(len(table.get(stamp, ())) == 5 for stamp in stamps)

        # Until the input and both cross_joint_states come back at one stamp, every writer on
        # the way (probe to front, front to rear, both to the probe) has matched its reader: a
        # late match lost the first 20 of 300 in a loaded run. The samples, 1e5 ns apart, stay
        # before the test's; the front's counts of them are taken once they have settled.
        def publish_early(k):
            stamp = start_ns - 10**8 + k * 10**5
            _, message = input_state(stamp, (stamp - start_ns) * 1e-9,
                                     ['front_input_shaft_joint'])
            publisher.publish(message)

        probe.publish_until(
            publish_early, lambda: complete(by_stamp_and_names(joint_states)) > 0,
            "the input and both nodes' cross_joint_states at one stamp")
        keys = ('accepted', 'ignored.cross_joint_states')
        before = settled_counts(probe, diagnostics, '/front/ujoint', keys, len(diagnostics))
        stamps, angles = publish_run(probe, publisher, ['front_input_shaft_joint'], count,
                                     start_ns)

        assert probe.spin_until(lambda: complete(stamps) == count, 30.0), (
            f'waited for the input and both cross_joint_states at {count} stamps; '
            f'{complete(stamps)} complete')
        front = diagnostics_values(
            probe, diagnostics, '/front/ujoint',
            lambda v: int(v['accepted']) == before['accepted'] + count
            and int(v['ignored.cross_joint_states'])
            == before['ignored.cross_joint_states'] + 2 * count, 15.0)
    assert front['_message'] == 'OK', front

    positions = by_stamp_and_names(joint_states)
    base = robot.get_transform('front_ujoint_base', 'world')[:3, :3]
    end_angles = []
    for stamp, phi1 in zip(stamps, angles):
        cfg = positions[stamp]
        robot.update_cfg({name: cfg[name] for name in robot.actuated_joint_names})
        end_shaft = rotation(robot, 'rear_ujoint_output_shaft', 'world')
        end_angle = angle_about_z((base @ rx(-alpha) @ rx(-alpha)).T @ end_shaft)
        assert abs(wrapped(end_angle - phi1)) < TOLERANCE, (stamp, end_angle, phi1)
        end_angles.append(end_angle)
    # Hence the speeds: the end shaft's angle steps as the input's between any two stamps.
    np.testing.assert_allclose(wrapped(np.diff(end_angles)), np.diff(angles), atol=2e-9)
