# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_driveline_node`` over real DDS, started from the colcon install.

The node's outputs are checked against chained single-joint models (each joint a CardanJoint of
the node's printed a_i, beta_i; each next joint fed the previous one's output and, through the
shaft's inertia, its torque), written out here, to 1e-12.
"""

import subprocess

from dds import assert_start_refused, Probe, ros_env, run_to_exit
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, QuaternionStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from ujoint_ros.driveline import Driveline
from ujoint_ros.model import CardanJoint

SHAFT_INERTIA = [0.01, 0.02, 0.03, 0.04]
CROSS_INERTIA = [2.0e-4, 3.8e-4, 2.0e-4]


def joint_state(t_ns, names, position, velocity, effort):
    message = JointState(name=list(names), position=list(position), velocity=list(velocity),
                         effort=list(effort))
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return message


def stamp_of(message):
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def chained_single_joints(line, phi1, omega1, torque1):
    """Every shaft's (angle, speed, acceleration, torque) from one CardanJoint per joint."""
    state = [(phi1, omega1, 0.0, torque1)]
    for i, (a, b) in enumerate(zip(line.bends, line.yoke_phases)):
        angle, speed, acceleration, torque = state[-1]
        out = CardanJoint(a, b, CROSS_INERTIA).solve(
            angle, speed, acceleration, torque - SHAFT_INERTIA[i] * acceleration)
        state.append((out.output_angle, out.output_speed, out.output_acceleration,
                      out.output_torque))
    return state


def test_the_example_driveline_live_equals_chained_single_joint_models(
        start_driveline, colcon_install, ros_domain):
    config = colcon_install / 'share' / 'ujoint_ros' / 'config' / 'driveline_example.yaml'
    node = start_driveline(
        ros_domain, '-r', '__ns:=/prop', '-p', f'driveline_file:={config}',
        '-p', 'input_joint:=motor',
        '-p', f'shaft_inertia:={SHAFT_INERTIA}', '-p', 'assume_constant_speed:=true',
        '-p', 'urdf_prefix:=prop_')
    assert 'joint 3: a = ' in node.output()
    line = Driveline.from_file(config)
    with Probe(ros_domain) as probe:
        shafts = probe.collect(JointState, '/prop/driveline_joint_states')
        crosses = probe.collect(JointState, '/prop/cross_joint_states')
        outputs = [probe.collect(JointState, f'/prop/joint_{i}/output_joint_states')
                   for i in (1, 2, 3)]
        accelerations = [probe.collect(AccelStamped, f'/prop/joint_{i}/output_shaft_acceleration')
                         for i in (1, 2, 3)]
        orientations = [probe.collect(QuaternionStamped, f'/prop/joint_{i}/cross_orientation')
                        for i in (1, 2, 3)]
        publisher = probe.publisher(JointState, '/prop/input_joint_states')
        probe.wait_for_subscribers(publisher)
        rng = np.random.default_rng(3)
        inputs = {}

        def publish(k):
            t = 1_000_000_000 + 10_000_000 * k
            phi, omega, torque = (float(v) for v in (rng.uniform(-20, 20), rng.uniform(-300, 300),
                                                     rng.uniform(-50, 50)))
            inputs[t] = (phi, omega, torque)
            publisher.publish(joint_state(t, ['other', 'motor'], [9.0, phi], [0.0, omega],
                                          [0.0, torque]))

        probe.publish_until(publish, lambda: len(shafts) > 0, 'the first driveline_joint_states')
        for k in range(1000, 1040):
            publish(k)
            probe.spin_for(0.01)
        assert probe.spin_until(lambda: len(shafts) >= 41 and all(
            len(o) >= 41 for o in outputs + accelerations + orientations), 30.0)
    names = [f'prop_shaft_{k}_joint' for k in (1, 2, 3, 4)]
    checked = 0
    for message in shafts:
        phi, omega, torque = inputs[stamp_of(message)]
        assert message.name == names
        expected = chained_single_joints(line, phi, omega, torque)
        for k, (angle, speed, _, effort) in enumerate(expected):
            assert message.position[k] == pytest.approx(angle, rel=1e-12, abs=1e-12)
            assert message.velocity[k] == pytest.approx(speed, rel=1e-12, abs=1e-12)
            assert message.effort[k] == pytest.approx(effort, rel=1e-12, abs=1e-12)
        checked += 1
    assert checked >= 41
    for i in range(3):
        for state, acceleration in zip(outputs[i], accelerations[i]):
            phi, omega, torque = inputs[stamp_of(state)]
            expected = chained_single_joints(line, phi, omega, torque)[i + 1]
            assert state.name == [names[i + 1]]
            assert state.position[0] == pytest.approx(expected[0], rel=1e-12, abs=1e-12)
            assert state.effort[0] == pytest.approx(expected[3], rel=1e-12, abs=1e-12)
            assert stamp_of(acceleration) == stamp_of(state)
            assert acceleration.header.frame_id == f'prop_shaft_{i + 2}'
            assert acceleration.accel.angular.z == pytest.approx(expected[2], rel=1e-12,
                                                                 abs=1e-12)
        assert {m.header.frame_id for m in orientations[i]} == {'base_link'}
    assert all(len(m.position) == 3 and m.name[0] == 'prop_cross_1_joint' for m in crosses)
    # The input's effort is the input shaft's; with shaft inertias the chain's torque changes.
    assert any(abs(m.effort[3] - m.effort[0]) > 1e-3 for m in shafts)


def test_a_bad_shaft_inertia_is_refused_at_run_time_and_a_good_one_applied(
        start_driveline, ros_domain):
    start_driveline(ros_domain, '-p', 'input_joint:=motor')
    with Probe(ros_domain) as probe:
        bad = probe.set_parameters('/ujoint_driveline', {'shaft_inertia': [0.1, 0.2]})
        assert not bad[0].successful and 'shaft_inertia' in bad[0].reason
        negative = probe.set_parameters('/ujoint_driveline', {'shaft_inertia': [-1.0]})
        assert not negative[0].successful
        good = probe.set_parameters('/ujoint_driveline', {'shaft_inertia': [0.5]})
        assert good[0].successful
        assert probe.get_parameters('/ujoint_driveline', ['shaft_inertia'])[
            'shaft_inertia'].tolist() == [0.5]
        read_only = probe.set_parameters('/ujoint_driveline', {'input_joint': 'x'})
        assert not read_only[0].successful


def test_a_bad_driveline_file_stops_the_node_with_a_line_naming_it(
        colcon_install, colcon_install_env, tmp_path, ros_domain):
    bad = tmp_path / 'bent.yaml'
    bad.write_text('driveline: {points: [[0, 0, 0], [0, 0, 1], [0, 1, 1]], input_yoke: [1, 0, 0]}')
    executable = colcon_install / 'lib' / 'ujoint_ros' / 'ujoint_driveline_node'
    code, output = run_to_exit([str(executable), '--ros-args', '-p', f'driveline_file:={bad}'],
                               ros_env(ros_domain, colcon_install_env), tmp_path / 'bad.log')
    assert_start_refused(code, output, str(bad), 'joint 1')


def test_help_prints_every_parameter_and_starts_no_node(
        colcon_install, colcon_install_env, ros_domain):
    executable = colcon_install / 'lib' / 'ujoint_ros' / 'ujoint_driveline_node'
    completed = subprocess.run([str(executable), '--help'],
                               env=ros_env(ros_domain, colcon_install_env),
                               capture_output=True, text=True, stdin=subprocess.DEVNULL,
                               timeout=60)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.startswith('usage: ros2 run ujoint_ros ujoint_driveline_node')
    for name in ('driveline_file', 'shaft_inertia', 'cross_inertia', 'input_joint',
                 'estimator_bandwidth'):
        assert f'  {name} (' in completed.stdout
    assert 'ready:' not in completed.stdout + completed.stderr


def test_bad_inputs_are_counted_in_diagnostics_and_the_node_goes_on(start_driveline, ros_domain):
    start_driveline(ros_domain, '-p', 'input_joint:=motor')
    with Probe(ros_domain) as probe:
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
        shafts = probe.collect(JointState, 'driveline_joint_states')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        stamps = iter(range(1, 10**6))

        def good(k):
            publisher.publish(joint_state(10**9 * next(stamps), ['motor'], [0.1 * k], [1.0], []))

        probe.publish_until(good, lambda: len(shafts) > 0, 'a first answer')
        for k in range(5):
            publisher.publish(joint_state(10**9 * next(stamps), ['wheel'], [0.0], [1.0], []))
            publisher.publish(joint_state(10**9 * next(stamps), ['motor'], [float('nan')],
                                          [1.0], []))
            probe.spin_for(0.02)
        answered = len(shafts)
        good(99)

        def counted():
            for array in diagnostics:
                for status in array.status:
                    values = {kv.key: kv.value for kv in status.values}
                    if (status.name == '/ujoint_driveline'
                            and values.get('dropped.joint_missing') == '5'
                            and values.get('dropped.non_finite_position') == '5'):
                        return True
            return False

        assert probe.spin_until(lambda: counted() and len(shafts) > answered, 15.0), (
            diagnostics[-1:])
