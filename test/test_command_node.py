# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_command`` over real DDS: commands and trajectories converted, bad ones counted, Ctrl-C.

Each test runs the node as its own process on a domain of its own (50-59), loopback only, and
checks what it publishes against :meth:`ujoint_ros.model.CardanJoint.solve` (the forward model,
checked against independent references in test_model_*.py): the converted input mapped forward
must give the output that was commanded.
"""

import math
import subprocess
import sys

from dds import NodeProcess, Probe, ros_env
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from scipy.interpolate import BPoly
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from ujoint_ros.model import CardanJoint

SHAFT_ANGLE, YOKE_PHASE = math.radians(30.0), 0.4
INERTIA = (2.0e-4, 3.8e-4, 2.0e-4)
JOINT = CardanJoint(SHAFT_ANGLE, YOKE_PHASE, INERTIA)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                             reliability=ReliabilityPolicy.RELIABLE)


def start_command_node(domain, tmp_path, *arguments):
    command = [sys.executable, '-m', 'ujoint_ros.command_node', '--ros-args',
               '-p', f'shaft_angle:={SHAFT_ANGLE!r}', '-p', f'yoke_phase:={YOKE_PHASE!r}',
               '-p', f'cross_inertia:={list(INERTIA)!r}', *arguments]
    return NodeProcess(command, ros_env(domain), log_path=tmp_path / 'command.log')


def joint_state(name, stamp_s, position=(), velocity=(), effort=()):
    message = JointState()
    message.header.stamp.sec, nanosec = divmod(int(round(stamp_s * 1e9)), 1_000_000_000)
    message.header.stamp.nanosec = nanosec
    message.name = list(name)
    message.position, message.velocity, message.effort = (
        [float(v) for v in values] for values in (position, velocity, effort))
    return message


def latest_status(diagnostics):
    status = diagnostics[-1].status[0]
    return status, {value.key: value.value for value in status.values}


def test_commands_are_converted_bad_ones_counted_and_sigint_exits_0(tmp_path, ros_domain):
    with Probe(ros_domain) as probe, start_command_node(
            ros_domain, tmp_path, '-p', 'command_interface:=position') as process:
        commands = probe.collect(JointState, 'input_command')
        arrays = probe.collect(Float64MultiArray, 'input_command_array')
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        measured = probe.publisher(JointState, 'input_joint_states')
        publisher = probe.publisher(JointState, 'output_command')
        probe.wait_for_subscribers(publisher)
        probe.wait_for_subscribers(measured)
        # The motor has turned 7 times and a bit: the turn count is kept from it.
        motor = 7 * 2.0 * math.pi + 0.3
        probe.publish_until(
            lambda k: measured.publish(joint_state(['input_shaft'], 1.0 + 1e-3 * k, [motor])),
            lambda: any({v.key: v.value for v in d.status[0].values}.get(
                'turn_reference') == 'measured input' for d in diagnostics),
            'the measured input to be taken', timeout=30.0)
        sent = [(0.25, 2.0, 1.5), (0.5, 2.1, -0.7), (1.0, 1.9, 0.2)]
        for k, (position, velocity, effort) in enumerate(sent):
            publisher.publish(joint_state(['wheel_left', 'output_shaft'], 10.0 + k,
                                          [9.0, position], [9.0, velocity], [9.0, effort]))
        bad = [joint_state(['wheel_left'], 20.0, [1.0]),             # joint_missing
               joint_state(['output_shaft'], 21.0, [math.nan]),      # non_finite
               joint_state(['output_shaft'], 5.0, [0.1]),            # time_backwards
               joint_state(['output_shaft'], 22.0, [0.1, 0.2]),      # length_mismatch
               joint_state(['output_shaft'], 23.0)]                  # no_value
        for message in bad:
            publisher.publish(message)
        publisher.publish(joint_state(['output_shaft'], 30.0, velocity=[3.0]))   # no position
        assert probe.spin_until(lambda: len(commands) >= 4, timeout=20.0), process.output()
        assert probe.spin_until(lambda: latest_status(diagnostics)[1].get(
            'dropped.no_value') == '1', timeout=20.0), process.output()
        status, values = latest_status(diagnostics)
        code = process.interrupt()
    assert code == 0, process.output()
    assert 'Traceback' not in process.output()

    assert len(commands) == 4 and len(arrays) == 3
    for (position, velocity, effort), message, array in zip(sent, commands, arrays):
        assert list(message.name) == ['input_shaft']
        phi1, omega1, torque1 = message.position[0], message.velocity[0], message.effort[0]
        assert list(array.data) == [phi1]
        # Within pi of the measured motor: the same turn (7 turns on).
        assert abs(phi1 - motor) < math.pi
        forward = JOINT.solve(phi1 - 7 * 2.0 * math.pi, omega1, 0.0, torque1)
        assert forward.output_angle == pytest.approx(position, abs=1e-12)
        assert forward.output_speed == pytest.approx(velocity, abs=1e-12)
        # The output acceleration is taken as zero: the input acceleration that gives it.
        state = JOINT.solve_input(position, velocity, 0.0)
        forward = JOINT.solve(phi1, omega1, state.input_acceleration, torque1)
        assert forward.output_torque == pytest.approx(effort, abs=1e-12)
    velocity_only = commands[3]
    assert len(velocity_only.position) == 0 and len(velocity_only.effort) == 0
    assert values['dropped.joint_missing'] == '1'
    assert values['dropped.non_finite'] == '1'
    assert values['dropped.time_backwards'] == '1'
    assert values['dropped.length_mismatch'] == '1'
    assert values['dropped.no_value'] == '1'
    assert values['array_skipped.no_position'] == '1'
    assert float(values['turn_offset_rad']) == pytest.approx(7 * 2.0 * math.pi, rel=1e-8)
    assert status.level == b'\x01'   # WARN: drops


def test_trajectory_is_converted_within_tolerance_between_points(tmp_path, ros_domain):
    tolerance = 1e-5
    with Probe(ros_domain) as probe, start_command_node(
            ros_domain, tmp_path, '-p', f'trajectory_tolerance:={tolerance}') as process:
        received = probe.collect(JointTrajectory, 'input_trajectory')
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        publisher = probe.publisher(JointTrajectory, 'output_trajectory')
        probe.wait_for_subscribers(publisher)
        # A uniform output speed of one turn a second for 3 s, quintic (accelerations given).
        request = JointTrajectory()
        request.header.frame_id = 'plan'
        request.joint_names = ['other', 'output_shaft']
        times = np.linspace(0.0, 3.0, 7)
        omega = 2.0 * math.pi
        for t in times:
            point = JointTrajectoryPoint()
            point.positions, point.velocities, point.accelerations = (
                [0.0, omega * t], [0.0, omega], [0.0, 0.0])
            point.time_from_start.sec, point.time_from_start.nanosec = divmod(
                int(round(t * 1e9)), 1_000_000_000)
            request.points.append(point)
        bad = JointTrajectory()
        bad.joint_names = ['other']
        bad.points = [JointTrajectoryPoint(positions=[0.0])]
        backwards = JointTrajectory()
        backwards.joint_names = ['output_shaft']
        backwards.points = [JointTrajectoryPoint(positions=[0.0]),
                            JointTrajectoryPoint(positions=[1.0])]   # both at 0 s
        probe.publish_until(lambda k: publisher.publish(request), lambda: received,
                            'a converted trajectory')
        publisher.publish(bad)
        publisher.publish(backwards)
        assert probe.spin_until(lambda: diagnostics and latest_status(diagnostics)[1].get(
            'dropped.times_not_increasing') == '1', timeout=20.0), process.output()
        values = latest_status(diagnostics)[1]
        code = process.interrupt()
    assert code == 0, process.output()

    result = received[0]
    assert result.header.frame_id == 'plan'
    assert list(result.joint_names) == ['input_shaft']
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                  for p in result.points])
    assert t[0] == 0.0 and t[-1] == 3.0 and len(t) > len(times)
    derivatives = np.array([[p.positions[0], p.velocities[0], p.accelerations[0]]
                            for p in result.points])
    # joint_trajectory_controller's quintic between points, here by scipy (no package code).
    spline = BPoly.from_derivatives(t, derivatives)
    dense = np.linspace(0.0, 3.0, 30001)
    mapped = JOINT.solve(spline(dense), spline(dense, 1), spline(dense, 2))
    assert np.abs(mapped.output_angle - omega * dense).max() <= tolerance
    # And the output speed is uniform to what the tolerance allows.
    assert np.abs(mapped.output_speed / omega - 1.0).max() < 1e-3
    assert values['dropped.joint_missing'] == '1'
    assert values['trajectory.interpolation'] == 'quintic'
    assert int(values['trajectory.points_out']) == len(t)


def test_help_prints_parameters_without_starting_a_participant(ros_domain):
    # No ROS_DOMAIN_ID and no network namespace needed: --help must not start DDS at all.
    completed = subprocess.run(
        [sys.executable, '-m', 'ujoint_ros.command_node', '--help'], capture_output=True,
        text=True, timeout=60, env=ros_env(ros_domain))
    assert completed.returncode == 0, completed.stderr
    for name in ('command_interface', 'trajectory_tolerance', 'shaft_angle_joint',
                 'output_command', 'input_trajectory'):
        assert name in completed.stdout


def test_a_bad_parameter_is_refused_with_a_reason(tmp_path, ros_domain):
    completed = subprocess.run(
        [sys.executable, '-m', 'ujoint_ros.command_node', '--ros-args',
         '-p', 'input_joint:=output_shaft'], capture_output=True, text=True, timeout=60,
        env=ros_env(ros_domain))
    assert completed.returncode == 1
    assert 'input_joint and output_joint' in completed.stderr + completed.stdout
    assert 'Traceback' not in completed.stderr


def test_parameters_change_at_run_time_and_bad_values_are_refused_with_a_reason(
        tmp_path, ros_domain):
    with Probe(ros_domain) as probe, start_command_node(ros_domain, tmp_path) as process:
        arrays = probe.collect(Float64MultiArray, 'input_command_array')
        publisher = probe.publisher(JointState, 'output_command')
        probe.wait_for_subscribers(publisher)
        name = '/ujoint_command'
        refused = probe.set_parameters(name, {'shaft_angle': 1.6})[0]
        assert not refused.successful and 'shaft_angle' in refused.reason
        refused = probe.set_parameters(name, {'command_interface': 'torque'})[0]
        assert not refused.successful and 'command_interface' in refused.reason
        refused = probe.set_parameters(name, {'input_joint': 'motor'})[0]
        assert not refused.successful   # read-only
        results = probe.set_parameters(name, {'command_interface': 'effort',
                                              'shaft_angle': 0.2})
        assert all(result.successful for result in results), results
        probe.publish_until(
            lambda k: publisher.publish(joint_state(['output_shaft'], 1.0 + k, [0.3], [2.0],
                                                    [1.0])),
            lambda: arrays, 'an array')
        code = process.interrupt()
    assert code == 0, process.output()
    joint = CardanJoint(0.2, YOKE_PHASE, INERTIA)
    state = joint.solve_input(0.3, 2.0, 0.0, 1.0)
    assert arrays[0].data[0] == pytest.approx(state.input_torque, abs=1e-12)
