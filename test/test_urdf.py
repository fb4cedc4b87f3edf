# SPDX-License-Identifier: Apache-2.0
"""
The Cardan joint in a robot description: ``urdf/*.urdf.xacro`` against the node's outputs.

Each URDF is expanded by the real ``xacro`` package and loaded with ``yourdfpy``, whose forward
kinematics (not this package's code) places the links; the joint positions are those the node
publishes (the input's angle and ``cross_joint_states``). The expected frames are the issue's
contract: the cross is ``cross_orientation``, the output shaft ``Rx(-a) Rz(phi2)``, the input
shaft ``Rz(phi1)``. No DDS here (see test_urdf_node.py).
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from ujoint_ros.estimator import EstimatorSettings
from ujoint_ros.model import CardanJoint
from ujoint_ros.pipeline import JointPipeline
from ujoint_ros.urdf_joints import (check_prefix, CrossJointState, is_cross_joint_states,
                                    joint_names, pin_angle, pin_rate)
from urdf_helpers import (angle_about_z, double_cardan_xacro, EXAMPLE, expand, load, MACRO,
                          rotation, rx, rz, TOLERANCE, wrapped)


def random_inputs(rng, count):
    """Return stamps (ns) and phi1 (rad) of a random variable-speed run, with velocities."""
    dt = rng.uniform(0.5e-3, 5e-3, count)
    omega = rng.uniform(-30.0, 30.0) + rng.uniform(-20.0, 20.0) * np.sin(
        rng.uniform(0.5, 5.0) * np.cumsum(dt))
    phi1 = rng.uniform(-50.0, 50.0) + np.cumsum(omega * dt)
    stamps = 1_700_000_000_000_000_000 + np.cumsum(np.round(dt * 1e9).astype(np.int64))
    return stamps, phi1, omega


def test_the_example_has_the_issues_links_and_joints():
    robot = load(expand(EXAMPLE))
    assert {'world', 'ujoint_base', 'ujoint_input_shaft', 'ujoint_cross',
            'ujoint_output_shaft'} <= set(robot.link_map)
    assert robot.actuated_joint_names == ['input_shaft_joint', *joint_names('')]
    joint = robot.joint_map['input_shaft_joint']
    assert (joint.parent, joint.child) == ('ujoint_base', 'ujoint_input_shaft')
    np.testing.assert_array_equal(joint.axis, [0.0, 0.0, 1.0])
    cross = robot.link_map['ujoint_cross'].inertial
    np.testing.assert_allclose(np.diag(cross.inertia), [2.0e-4, 3.8e-4, 2.0e-4])
    assert all(robot.link_map[name].visuals for name in
               ('ujoint_input_shaft', 'ujoint_cross', 'ujoint_output_shaft'))


@pytest.mark.parametrize('seed', range(12))
def test_forward_kinematics_equals_the_pipelines_outputs(seed):
    """Any a in [0, 60 deg], any yoke phase, a variable speed: FK = the outputs to 1e-9 rad."""
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(0.0, math.radians(60.0)) if seed else 0.0
    beta = rng.uniform(-2.0 * math.pi, 2.0 * math.pi)
    prefix = '' if seed % 2 else f'joint{seed}_'
    robot = load(expand(EXAMPLE, shaft_angle=repr(alpha), yoke_phase=repr(beta), prefix=prefix))
    joint = CardanJoint(alpha, beta, (2e-4, 3.8e-4, 2e-4))
    pipeline = JointPipeline(joint, EstimatorSettings(), 'shaft')
    cross_joints = CrossJointState(alpha, beta)
    names = joint_names(prefix)
    base = prefix + 'ujoint_base'
    stamps, phi1, omega = random_inputs(rng, 60)
    checked = 0
    for stamp, position, speed in zip(stamps.tolist(), phi1.tolist(), omega.tolist()):
        out = pipeline.process(*divmod(stamp, 10**9), ['other', 'shaft'], [0.0, position],
                               [0.0, speed], [], 0)
        assert out is not None
        s = out.solution
        (gamma, eta), _ = cross_joints.of(out.phi1, s)
        robot.update_cfg({prefix + 'input_shaft_joint': position, names[0]: gamma,
                          names[1]: eta})
        np.testing.assert_allclose(rotation(robot, prefix + 'ujoint_input_shaft', base),
                                   rz(position), atol=TOLERANCE)
        np.testing.assert_allclose(rotation(robot, prefix + 'ujoint_cross', base),
                                   Rotation.from_quat(s.cross_quaternion).as_matrix(),
                                   atol=TOLERANCE)
        output = rotation(robot, prefix + 'ujoint_output_shaft', base)
        np.testing.assert_allclose(output[:, 2], [0.0, math.sin(alpha), math.cos(alpha)],
                                   atol=TOLERANCE)
        phi2 = angle_about_z(rx(alpha) @ output)
        assert abs(wrapped(phi2 - s.output_angle)) < TOLERANCE, (phi2, s.output_angle)
        checked += 1
    assert checked == 60


@pytest.mark.parametrize('alpha, beta', [(0.5, 0.0), (1.0, 1.2), (0.2, -2.5)])
def test_joint_speeds_are_the_derivatives_of_the_joint_positions(alpha, beta):
    """Central differences of the published positions over time give the published speeds."""
    joint = CardanJoint(alpha, beta)
    cross_joints = CrossJointState(alpha, beta)
    h = 1e-6
    omega = 3.7
    for phi1 in np.linspace(-4.0, 4.0, 41):
        (_, _), (gamma_rate, eta_rate) = cross_joints.of(float(phi1), joint.solve(phi1, omega))
        (g_plus, e_plus), _ = cross_joints.of(float(phi1 + omega * h),
                                              joint.solve(phi1 + omega * h, omega))
        (g_minus, e_minus), _ = cross_joints.of(float(phi1 - omega * h),
                                                joint.solve(phi1 - omega * h, omega))
        assert abs((g_plus - g_minus) / (2 * h) - gamma_rate) < 1e-6
        assert abs(wrapped(e_plus - e_minus) / (2 * h) - eta_rate) < 1e-6


def independent_joint(theta, alpha):
    """Return gamma (Theorem 1) and psi (tan psi = cos a tan theta) without the model's code."""
    gamma = 0.5 * math.pi - np.arctan(np.tan(alpha) * np.cos(theta))
    psi = np.arctan2(np.sin(theta) * np.cos(alpha), np.cos(theta))
    return gamma, psi


def test_the_pin_joint_stays_exact_when_the_bend_angle_moves():
    """
    A URDF built for a = 0.3 and beta = 0 follows a moving alpha(t) exactly.

    The bend angle is no joint of the tree: given the instant's cross and output yoke angle,
    the output pin angle puts the output shaft at ``Rx(-alpha(t)) Rz(psi)``, and its speed is
    the derivative of its angle (the cross's body rate taken from differences of its frames).
    """
    robot = load(expand(EXAMPLE, shaft_angle='0.3', yoke_phase='0.0'))

    def alpha_of(t):
        return 0.6 + 0.4 * math.sin(1.3 * t)

    def theta_of(t):
        return 2.0 * t + 0.5 * math.sin(3.0 * t)

    def cross_of(t):
        gamma, _ = independent_joint(theta_of(t), alpha_of(t))
        return rz(theta_of(t)) @ rx(gamma)

    h = 1e-5
    for t in np.linspace(0.0, 6.0, 37):
        alpha, theta = alpha_of(t), theta_of(t)
        gamma, psi = independent_joint(theta, alpha)
        eta = pin_angle(theta, gamma, alpha, psi)
        robot.update_cfg({'input_shaft_joint': theta, 'cross_joint': gamma,
                          'output_pin_joint': eta})
        np.testing.assert_allclose(rotation(robot, 'ujoint_output_shaft', 'ujoint_base'),
                                   rx(-alpha) @ rz(psi), atol=TOLERANCE)
        # Body rate of the cross, Omega^ = R^T R', by central differences of its frame.
        spin = cross_of(t).T @ (cross_of(t + h) - cross_of(t - h)) / (2 * h)
        body_rate_3 = 0.5 * (spin[1, 0] - spin[0, 1])
        bend_rate = (alpha_of(t + h) - alpha_of(t - h)) / (2 * h)
        etas = [pin_angle(theta_of(u), *independent_joint(theta_of(u), alpha_of(u))[:1],
                          alpha_of(u), independent_joint(theta_of(u), alpha_of(u))[1])
                for u in (t - h, t + h)]
        assert abs(wrapped(etas[1] - etas[0]) / (2 * h)
                   - pin_rate(theta, gamma, body_rate_3, bend_rate)) < 1e-5


@pytest.mark.parametrize('beta', [0.0, 0.7, -2.2])
def test_forward_kinematics_follows_a_moving_bend_through_the_pipeline(beta):
    """
    With shaft_angle_joint, the URDF of the nominal bend still equals the outputs at every input.

    The pipeline takes the bend from the message (25 +- 10 deg at 0.7 Hz); the joint positions
    the node publishes for it (the instant's alpha) put the output shaft along d(alpha(t)) and
    at the published output angle about it, and the cross at the published quaternion.
    """
    nominal = math.radians(25.0)
    robot = load(expand(EXAMPLE, shaft_angle=repr(nominal), yoke_phase=repr(beta)))
    joint = CardanJoint(nominal, beta, (2e-4, 3.8e-4, 2e-4))
    pipeline = JointPipeline(joint, EstimatorSettings(), 'shaft', 'bend')
    cross_joints = CrossJointState(nominal, beta)
    checked = 0
    for k in range(400):
        t = k * 1e-3
        alpha = nominal + math.radians(10.0) * math.sin(2 * math.pi * 0.7 * t)
        alpha_rate = math.radians(10.0) * 2 * math.pi * 0.7 * math.cos(2 * math.pi * 0.7 * t)
        phi1 = 8.0 * t + 0.3 * math.sin(5.0 * t)
        out = pipeline.process(1_700_000_000, k * 1_000_000, ['shaft', 'bend'], [phi1, alpha],
                               [8.0 + 1.5 * math.cos(5.0 * t), alpha_rate], [], 0)
        if out is None:
            continue
        s = out.solution
        (gamma, eta), _ = cross_joints.of(out.phi1, s, *out.bend[:2])
        robot.update_cfg({'input_shaft_joint': phi1, 'cross_joint': gamma,
                          'output_pin_joint': eta})
        np.testing.assert_allclose(rotation(robot, 'ujoint_cross', 'ujoint_base'),
                                   Rotation.from_quat(s.cross_quaternion).as_matrix(),
                                   atol=TOLERANCE)
        output = rotation(robot, 'ujoint_output_shaft', 'ujoint_base')
        np.testing.assert_allclose(output[:, 2], [0.0, math.sin(alpha), math.cos(alpha)],
                                   atol=TOLERANCE)
        phi2 = angle_about_z(rx(alpha) @ output)
        assert abs(wrapped(phi2 - s.output_angle)) < TOLERANCE, (k, phi2, s.output_angle)
        checked += 1
    assert checked > 300


def test_a_double_cardan_shaft_of_two_macros_turns_its_end_shaft_with_the_input(tmp_path):
    """Two prefixed macros, the second's input shaft the first's output shaft: end = input."""
    alpha, length = 0.5, 0.6
    robot = load(expand(double_cardan_xacro(tmp_path, alpha, length)))
    assert robot.actuated_joint_names == [
        'front_input_shaft_joint', *joint_names('front_'), *joint_names('rear_')]
    front, rear = CardanJoint(alpha, 0.0), CardanJoint(alpha, 0.5 * math.pi)
    front_joints, rear_joints = CrossJointState(alpha, 0.0), CrossJointState(alpha, 0.5 * math.pi)
    base = robot.get_transform('front_ujoint_base', 'world')[:3, :3]
    for phi1 in np.linspace(-7.0, 7.0, 57):
        middle = front.solve(phi1, 4.0)
        end = rear.solve(middle.output_angle, middle.output_speed)
        (g1, e1), _ = front_joints.of(float(phi1), middle)
        (g2, e2), _ = rear_joints.of(float(middle.output_angle), end)
        robot.update_cfg(dict(zip(robot.actuated_joint_names, (phi1, g1, e1, g2, e2))))
        # The rear joint's base frame is the middle shaft's at angle 0, `length` along it.
        rear_base = base @ rx(-alpha)
        np.testing.assert_allclose(rotation(robot, 'rear_ujoint_cross', 'world'),
                                   rear_base @ Rotation.from_quat(end.cross_quaternion)
                                   .as_matrix(), atol=TOLERANCE)
        end_shaft = rotation(robot, 'rear_ujoint_output_shaft', 'world')
        end_angle = angle_about_z((rear_base @ rx(-alpha)).T @ end_shaft)
        assert abs(wrapped(end_angle - phi1)) < TOLERANCE, (end_angle, phi1)
        centre = robot.get_transform('rear_ujoint_cross', 'world')[:3, 3]
        np.testing.assert_allclose(
            centre, [0.1, 0.2, 0.3] + base @ rx(-alpha) @ [0.0, 0.0, length], atol=1e-12)


def test_a_prefix_that_urdf_names_cannot_begin_with_is_refused():
    for good in ('', 'rear_', 'axle2/front_', '_x', 'a.b-c'):
        assert check_prefix(good) == good
    for bad in ('/rear_', '2rear', 'rear axle', 'a"b', 'a<b', '-x', 'ä'):
        with pytest.raises(ValueError, match='urdf_prefix'):
            check_prefix(bad)


def test_cross_joint_states_are_recognised_by_their_names():
    assert is_cross_joint_states(joint_names(''))
    assert is_cross_joint_states(joint_names('front_'))
    assert not is_cross_joint_states(('front_cross_joint', 'rear_output_pin_joint'))
    assert not is_cross_joint_states(('input_shaft_joint',))
    assert not is_cross_joint_states((*joint_names(''), 'input_shaft_joint'))


def test_the_cross_joint_states_encoder_writes_what_rclpy_reads():
    """One message and many: rclpy's deserializer reads back names, positions, velocities."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from ujoint_ros.cdr import JointStatesEncoder
    encoder = JointStatesEncoder('frame', joint_names('rear_'))
    message = deserialize_message(encoder.encode(-5, 7, (1.5, -2.25), (3.0, 4.0)), JointState)
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (-5, 7)
    assert message.header.frame_id == 'frame'
    assert list(message.name) == ['rear_cross_joint', 'rear_output_pin_joint']
    assert (list(message.position), list(message.velocity), list(message.effort)) == (
        [1.5, -2.25], [3.0, 4.0], [])
    rng = np.random.default_rng(3)
    positions, velocities = rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    many = encoder.encode_many(np.arange(5), np.arange(5) * 10, positions, velocities)
    for k, data in enumerate(many):
        assert data == encoder.encode(k, 10 * k, positions[k], velocities[k])
        decoded = deserialize_message(data, JointState)
        assert list(decoded.position) == positions[k].tolist()
        assert list(decoded.velocity) == velocities[k].tolist()
    with pytest.raises(ValueError, match='shape'):
        encoder.encode_many(np.arange(5), np.arange(5), positions[:, :1], velocities)


def test_a_users_xacro_can_read_the_geometry_from_the_nodes_params_file(tmp_path):
    """Declared once: the xacro takes shaft_angle, yoke_phase, prefix from the node's YAML."""
    from ujoint_ros.parameters import check_parameters, load_params_file
    params = tmp_path / 'rear_joint.yaml'
    params.write_text('/**:\n  ros__parameters:\n    shaft_angle: 0.45\n    yoke_phase: 0.8\n'
                      '    urdf_prefix: rear_\n    input_joint: rear_input_shaft_joint\n')
    robot_xacro = tmp_path / 'my_robot.urdf.xacro'
    robot_xacro.write_text(f"""<?xml version="1.0"?>
<robot name="my_robot" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:include filename="{MACRO}"/>
  <xacro:property name="rear"
                  value="${{xacro.load_yaml('{params}')['/**']['ros__parameters']}}"/>
  <link name="chassis"/>
  <xacro:cardan_joint prefix="${{rear['urdf_prefix']}}" parent="chassis"
                      shaft_angle="${{rear['shaft_angle']}}" yoke_phase="${{rear['yoke_phase']}}">
    <origin xyz="1.2 0 0.3" rpy="0 ${{pi / 2}} 0"/>
  </xacro:cardan_joint>
</robot>
""")
    robot = load(expand(robot_xacro))
    values = load_params_file(params)
    joint, _ = check_parameters(values)
    names = [values['input_joint'], *joint_names(values['urdf_prefix'])]
    assert robot.actuated_joint_names == names
    cross_joints = CrossJointState(joint.shaft_angle, joint.yoke_phase)
    for phi1 in np.linspace(-3.0, 3.0, 7):
        s = joint.solve(phi1, 1.0)
        position, _ = cross_joints.of(float(phi1), s)
        robot.update_cfg(dict(zip(names, (phi1, *position))))
        output = rotation(robot, 'rear_ujoint_output_shaft', 'rear_ujoint_base')
        phi2 = angle_about_z(rx(joint.shaft_angle) @ output)
        assert abs(wrapped(phi2 - s.output_angle)) < TOLERANCE
