# SPDX-License-Identifier: Apache-2.0
"""
The live node over real DDS, started as its own process from the colcon install.

Each test starts the installed ``lib/ujoint_ros/ujoint_node`` (what ``ros2 run`` starts) on a
domain of its own, drives it from an in-process probe node, and stops it with SIGINT, expecting
exit code 0 and no traceback.
"""

import math
import os
from pathlib import Path
import re
import signal
import sys
import time

from dds import (assert_outputs_equal, assert_start_refused, diagnostics_values, joint_state,
                 Probe, publish_all, ros_env, run_to_exit, stamp_ns)
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from ujoint_ros.model import CardanJoint
from visualization_msgs.msg import MarkerArray

CONFIG = 'config/ujoint.yaml'


def test_outputs_equal_the_model_at_constant_speed_assumption(start_node, ros_domain):
    """A sine-speed input with velocity and effort; assume_constant_speed: model with eps = 0."""
    domain = ros_domain
    alpha, beta, inertia = 0.6, 0.2, (2e-3, 3.5e-3, 1.8e-3)
    start_node(domain, '-p', f'shaft_angle:={alpha}', '-p', f'yoke_phase:={beta}',
               '-p', f'cross_inertia:={list(inertia)}', '-p', 'assume_constant_speed:=true',
               '-p', 'output_joint:=out', '-p', 'base_frame:=b', '-p', 'cross_frame:=c')
    with Probe(domain) as probe:
        states = probe.collect(JointState, 'output_joint_states')
        orientations = probe.collect(QuaternionStamped, 'cross_orientation')
        cross = probe.collect(WrenchStamped, 'cross_wrench')
        input_wrench = probe.collect(WrenchStamped, 'input_shaft_wrench')
        output_wrench = probe.collect(WrenchStamped, 'output_shaft_wrench')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        probe.wait_for_publishers('/output_shaft_wrench')

        count = 300
        t = np.arange(count) * 0.005
        omega = 12.0 + 6.0 * np.sin(2.0 * math.pi * 1.5 * t)
        phi = 12.0 * t - 6.0 / (2.0 * math.pi * 1.5) * (np.cos(2.0 * math.pi * 1.5 * t) - 1.0)
        torque = 2.0 + np.cos(3.0 * t)
        t0 = 1_700_000_000 * 1_000_000_000
        stamps = [t0 + int(round(k * 5e6)) for k in range(count)]
        publish_all(probe, publisher, [
            joint_state(stamps[k], ['shaft'], [phi[k]], [omega[k]], [torque[k]])
            for k in range(count)])
        assert probe.spin_until(lambda: len(output_wrench) == count, 30.0), len(output_wrench)

    expected = CardanJoint(alpha, beta, inertia).solve(phi, omega, 0.0, torque)
    assert [stamp_ns(m) for m in states] == stamps
    assert all(m.name == ['out'] for m in states)
    assert all(m.header.frame_id == 'b' for m in orientations + input_wrench + output_wrench)
    assert all(m.header.frame_id == 'c' for m in cross)
    assert_outputs_equal(expected, states, orientations,
                         {'cross_moment': cross, 'input_shaft_moment': input_wrench,
                          'output_shaft_moment': output_wrench}, 1e-6)
    forces = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                       for m in cross + input_wrench + output_wrench])
    assert not forces.any(), 'the joint applies pure couples: forces are zero'


def test_constant_velocity_input_gives_zero_acceleration_torques(start_node, ros_domain):
    """Velocity given and constant: epsilon1 is estimated as 0, torques are the model's."""
    domain = ros_domain
    alpha, inertia = 0.4, (1e-3, 1.9e-3, 1e-3)
    start_node(domain, '-p', f'shaft_angle:={alpha}', '-p', f'cross_inertia:={list(inertia)}')
    with Probe(domain) as probe:
        states = probe.collect(JointState, 'output_joint_states')
        cross = probe.collect(WrenchStamped, 'cross_wrench')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        count, omega = 200, 20.0
        t = np.arange(count) * 0.001
        publish_all(probe, publisher, [
            joint_state(10**9 + k * 10**6, ['shaft'], [omega * t[k]], [omega], [1.5])
            for k in range(count)])
        assert probe.spin_until(lambda: len(cross) == count, 30.0), len(cross)
    expected = CardanJoint(alpha, 0.0, inertia).solve(omega * t, omega, 0.0, 1.5)
    model = expected.cross_moment
    measured = np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]
                         for m in cross])
    np.testing.assert_allclose(measured, model, rtol=0, atol=1e-6 * np.abs(model).max())
    np.testing.assert_allclose([m.effort[0] for m in states], expected.output_torque,
                               rtol=0, atol=1e-6 * np.abs(expected.output_torque).max())


def test_namespace_and_remap_with_multi_joint_input(start_node, ros_domain):
    """Under a namespace, input remapped to /joint_states, only the configured joint is used."""
    domain = ros_domain
    start_node(domain, '-r', '__ns:=/rear_axle', '-r', 'input_joint_states:=/joint_states',
               '-p', 'input_joint:=drive_shaft', '-p', 'assume_constant_speed:=true')
    with Probe(domain) as probe:
        states = probe.collect(JointState, '/rear_axle/output_joint_states')
        publisher = probe.publisher(JointState, '/joint_states')
        probe.wait_for_subscribers(publisher)
        names = ['wheel_left', 'drive_shaft', 'wheel_right']
        inputs = [joint_state(10**9 + k * 10**7, names, [9.0, 0.1 * k, -9.0], [5.0, 3.0, -5.0],
                              []) for k in range(20)]
        publish_all(probe, publisher, inputs)
        assert probe.spin_until(lambda: len(states) == 20, 30.0), len(states)
    expected = CardanJoint(math.radians(30.0)).solve(0.1 * np.arange(20), 3.0)
    np.testing.assert_allclose([m.position[0] for m in states], expected.output_angle,
                               atol=1e-12)
    np.testing.assert_allclose([m.velocity[0] for m in states], expected.output_speed,
                               atol=1e-12)
    assert all(len(m.effort) == 0 for m in states), 'no effort in, no effort out'


def test_parameters_change_at_run_time_and_bad_ones_are_rejected(start_node, ros_domain):
    """shaft_angle, yoke_phase, cross_inertia change live; bad values keep the old ones."""
    domain = ros_domain
    start_node(domain, '-p', 'assume_constant_speed:=true')
    with Probe(domain) as probe:
        states = probe.collect(JointState, 'output_joint_states')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)

        def output_speed_at(k, phi=1.0, omega=2.0):
            publisher.publish(joint_state(10**9 + k * 10**7, ['s'], [phi], [omega]))
            assert probe.spin_until(lambda: len(states) == k + 1, 30.0), (
                f'no answer to input {k} after 30 s')
            return states[-1].velocity[0]

        assert output_speed_at(0) == pytest.approx(
            CardanJoint(math.radians(30)).solve(1.0, 2.0).output_speed, abs=1e-12)
        results = probe.set_parameters('/ujoint', {'shaft_angle': 0.9, 'yoke_phase': 0.3})
        assert all(r.successful for r in results), results
        assert output_speed_at(1) == pytest.approx(
            CardanJoint(0.9, 0.3).solve(1.0, 2.0).output_speed, abs=1e-12)

        for bad, words in (({'shaft_angle': math.pi / 2}, 'shaft_angle'),
                           ({'shaft_angle': -0.1}, 'shaft_angle'),
                           ({'cross_inertia': [1.0, 1.0, 3.0]}, 'cross_inertia'),
                           ({'cross_inertia': [-1.0, 1.0, 1.0]}, 'cross_inertia'),
                           ({'cross_inertia': [1.0, 1.0]}, 'cross_inertia'),
                           ({'estimator_bandwidth': -1.0}, 'estimator_bandwidth'),
                           ({'qos_depth': 5}, 'read-only'),
                           ({'shaft_angle': 'steep'}, 'shaft_angle')):
            results = probe.set_parameters('/ujoint', bad)
            assert not results[0].successful, bad
            assert words in results[0].reason, (bad, results[0].reason)
        values = probe.get_parameters('/ujoint', ['shaft_angle', 'cross_inertia'])
        assert values['shaft_angle'] == 0.9
        assert output_speed_at(2) == pytest.approx(
            CardanJoint(0.9, 0.3).solve(1.0, 2.0).output_speed, abs=1e-12)

        results = probe.set_parameters('/ujoint', {'cross_inertia': [0.0, 0.0, 0.0]})
        assert results[0].successful, results[0].reason


def test_every_input_case_is_counted_in_diagnostics(start_node, ros_domain):
    """Each bad or repaired input is counted by reason; every good one is answered."""
    domain = ros_domain
    start_node(domain, '-p', 'input_joint:=j', '-p', 'max_stamp_gap:=0.5')
    with Probe(domain) as probe:
        states = probe.collect(JointState, 'output_joint_states')
        wrenches = probe.collect(WrenchStamped, 'input_shaft_wrench')
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        nan, s = float('nan'), 10**9
        ms = 10**6
        cases = [
            joint_state(s + 0 * ms, ['j'], [0.0], [1.0], [1.0]),         # good
            joint_state(s + 1 * ms, ['j'], [nan], [1.0], [1.0]),         # non_finite_position
            joint_state(s + 2 * ms, [], [], [], []),                     # empty
            joint_state(s + 3 * ms, ['j', 'k'], [0.0], [], []),          # length_mismatch
            joint_state(s + 4 * ms, ['k'], [0.0], [1.0], []),            # joint_missing
            joint_state(s + 5 * ms, ['j'], [0.005], [nan], [1.0]),       # non_finite_velocity
            joint_state(s + 6 * ms, ['j'], [0.006], [1.0], [nan]),       # non_finite_effort
            joint_state(s + 6 * ms, ['j'], [0.006], [1.0], [1.0]),       # duplicate_stamp
            joint_state(s + 3 * ms, ['j'], [0.003], [1.0], [1.0]),       # stamp_backwards
            joint_state(s + 900 * ms, ['j'], [0.9], [1.0], [1.0]),       # gap
            joint_state(0, ['j'], [0.91], [1.0], [1.0]),                 # zero_stamp
        ]
        publish_all(probe, publisher, cases, period=0.02)
        answered = 6   # good, both repairs (velocity, effort), backwards, gap, zero stamp
        assert probe.spin_until(lambda: len(states) == answered, 30.0), [
            stamp_ns(m) for m in states]
        probe.spin_until(lambda: len(wrenches) == answered - 1, 30.0)
        values = diagnostics_values(probe, diagnostics, '/ujoint',
                                    lambda v: v['received'] == str(len(cases)), timeout=15.0)
    assert len(wrenches) == answered - 1, 'no shaft wrenches without a finite effort'
    assert states[-1].header.stamp.sec > 1_000_000, 'a zero stamp is replaced by receive time'
    expected = {
        'accepted': answered, 'dropped.non_finite_position': 1, 'dropped.empty': 1,
        'dropped.length_mismatch': 1, 'dropped.joint_missing': 1,
        'dropped.duplicate_stamp': 1, 'repaired.non_finite_velocity': 1,
        'repaired.non_finite_effort': 1, 'repaired.stamp_backwards': 1,
        # the zero-stamped input, stamped with the receive time, lies far after 1 s: a gap too
        'repaired.gap': 2,
        'repaired.zero_stamp': 1, 'dropped.malformed': 0, 'dropped.warmup': 0}
    assert {k: int(values[k]) for k in expected} == expected, values
    assert float(values['speed_ratio_min']) == pytest.approx(math.cos(math.radians(30)))
    assert float(values['speed_ratio_max']) == pytest.approx(1 / math.cos(math.radians(30)))
    assert values['_level'] == b'\x01', 'drops make the status a warning'
    assert values['outputs.subscribed'] == '/output_joint_states, /input_shaft_wrench', (
        'the outputs that lazy publishing serves: those the probe subscribed to')


def test_input_without_velocity_warms_up_then_answers(start_node, ros_domain):
    """Positions only: the first sample is warm-up, every later one is answered."""
    domain = ros_domain
    start_node(domain)
    with Probe(domain) as probe:
        states = probe.collect(JointState, 'output_joint_states')
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        publish_all(probe, publisher, [
            joint_state(10**9 + k * 10**6, ['s'], [0.01 * k]) for k in range(50)])
        assert probe.spin_until(lambda: len(states) == 49, 30.0), len(states)
        values = diagnostics_values(probe, diagnostics, '/ujoint',
                                    lambda v: v['received'] == '50')
    assert values['dropped.warmup'] == '1'
    assert states[-1].velocity[0] == pytest.approx(
        CardanJoint(math.radians(30)).solve(0.49, 10.0).output_speed, rel=1e-6)


@pytest.mark.parametrize('argument, words', [
    ('shaft_angle:=1.5707963267948966', 'shaft_angle'),
    ('shaft_angle:=2.0', 'shaft_angle'),
    ('cross_inertia:=[-1.0, 1.0, 1.0]', 'cross_inertia'),
    ('cross_inertia:=[1.0, 1.0, 3.0]', 'cross_inertia'),
    ('shaft_angle:=steep', 'shaft_angle'),
    ('qos_depth:=many', 'qos_depth'),
    ('qos_reliability:=sometimes', 'qos_reliability'),
    ('pin_to_cpu:=-2', 'pin_to_cpu'),
    ('pin_to_cpu:=1000', 'may run on CPUs'),
])
def test_bad_start_up_parameter_exits_with_a_message(colcon_install, colcon_install_env,
                                                     tmp_path, argument, words, ros_domain):
    """A parameter the node cannot run with: one clear line naming it, exit code 1."""
    executable = colcon_install / 'lib' / 'ujoint_ros' / 'ujoint_node'
    code, output = run_to_exit([str(executable), '--ros-args', '-p', argument],
                               ros_env(ros_domain, colcon_install_env), tmp_path / 'bad.log')
    assert_start_refused(code, output, 'cannot start', words)


def test_markers_are_published_at_a_bounded_rate(start_node, ros_domain):
    """1 kHz of input, marker_rate 5 Hz: at most five MarkerArrays a second, the joint's parts."""
    domain = ros_domain
    start_node(domain, '-p', 'publish_markers:=true', '-p', 'marker_rate:=5.0',
               '-p', 'base_frame:=axle')
    with Probe(domain) as probe:
        markers = probe.collect(MarkerArray, 'markers')
        states = probe.collect(JointState, 'output_joint_states')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        started = time.monotonic()
        for k in range(1500):
            publisher.publish(joint_state(10**9 + k * 10**6, ['s'], [0.002 * k], [2.0], [1.0]))
            probe.spin_for(0.001)
        answered = probe.spin_until(lambda: len(states) == 1500, 30.0)
        # Every marker the probe holds was published after ``started`` and received before
        # now: whatever the load, at most one per 1/marker_rate of this span, plus one.
        elapsed = time.monotonic() - started
    assert answered, f'{len(states)} of 1500 inputs answered after 30 s'
    assert 1 <= len(markers) <= 5.0 * elapsed + 1, (len(markers), elapsed)
    assert all(m.header.frame_id == 'axle' for array in markers for m in array.markers)
    assert len(markers[-1].markers) >= 7


def test_zero_stamps_take_the_simulated_clock_with_use_sim_time(start_node, ros_domain):
    """use_sim_time: a zero-stamped input is answered with the /clock time."""
    domain = ros_domain
    start_node(domain, '-p', 'use_sim_time:=true')
    with Probe(domain) as probe:
        states = probe.collect(JointState, 'output_joint_states')
        clock = probe.publisher(Clock, '/clock')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        probe.wait_for_subscribers(clock)
        for k in range(5):
            tick = Clock()
            tick.clock.sec, tick.clock.nanosec = 4242 + k, 0
            clock.publish(tick)
            probe.spin_for(0.2)
            publisher.publish(joint_state(0, ['s'], [0.1 * k], [1.0]))
            probe.spin_for(0.2)
        assert probe.spin_until(lambda: len(states) == 5, 30.0), len(states)
    assert [m.header.stamp.sec for m in states] == [4242, 4243, 4244, 4245, 4246]


def test_incompatible_qos_is_reported_and_the_input_still_served(start_node, ros_domain):
    """A best-effort publisher cannot reach the reliable input: counted, warned, node goes on."""
    domain = ros_domain
    node = start_node(domain)
    best_effort = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
    with Probe(domain) as probe:
        states = probe.collect(JointState, 'output_joint_states')
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
        probe.publisher(JointState, 'input_joint_states', best_effort)
        values = diagnostics_values(
            probe, diagnostics, '/ujoint',
            lambda v: int(v['qos.incompatible_events']) >= 1, timeout=10.0)
        assert values['_level'] == b'\x01', values
        assert 'incompatible QoS' in values['_message'], values
        node.wait_for_output('offers incompatible QoS', timeout=30.0)
        # The QoS events are served on the input thread; the inputs still come through.
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        publish_all(probe, publisher, [
            joint_state(10**9 + k * 10**6, ['input_shaft'], [0.01 * k], [10.0])
            for k in range(20)])
        assert probe.spin_until(lambda: len(states) == 20, 30.0), len(states)


def event_thread_tasks(pid):
    """Return the /proc task folders of Fast DDS's event threads (dds.ev.*) of process ``pid``."""
    return [task for task in Path(f'/proc/{pid}/task').iterdir()
            if (task / 'comm').read_text().startswith('dds.ev')]


def event_thread_policies(pid):
    """Return the scheduling policy of each of Fast DDS's event threads of process ``pid``."""
    return [os.sched_getscheduler(int(task.name)) for task in event_thread_tasks(pid)]


@pytest.mark.parametrize('with_profile, batch', [(True, False), (False, False), (False, True)])
def test_the_fast_dds_profile_and_the_batch_policy_leave_the_outputs_whole(
        start_node, colcon_install, with_profile, batch, ros_domain):
    """
    The installed Fast DDS profile loads, event_thread_batch sets the policy (doc/tuning.md).

    What holds on any machine: the event thread runs under SCHED_BATCH exactly when asked, and
    every input is answered with the model's output, whatever the profile and the policy. How
    often the event thread wakes per sample (what the profile and the policy are for) depends
    on the machine's load: ``benchmarks/threads.py`` reports it (``slept/s`` of ``dds.ev``).
    """
    domain = ros_domain
    profile = colcon_install / 'share' / 'ujoint_ros' / 'config' / 'fastdds_profile.xml'
    node = start_node(domain, '-p', f'event_thread_batch:={str(batch).lower()}',
                      env={'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}
                      if with_profile else {})
    assert 'XMLPARSER' not in node.output(), node.output()
    joint = CardanJoint(math.radians(30))   # config/ujoint.yaml's joint
    t0, count = 1_700_000_000 * 1_000_000_000, 300
    with Probe(domain) as probe:
        states = probe.collect(JointState, 'output_joint_states')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        probe.wait_for_publishers('/output_joint_states')
        publish_all(probe, publisher, [
            joint_state(t0 + k * 1_000_000, ['shaft'], [1e-3 * k], [1.0]) for k in range(count)],
            period=0.001)
        assert probe.spin_until(lambda: len(states) == count, 30.0), (
            f'{len(states)} of {count} inputs answered after 30 s')
    policies = event_thread_policies(node.process.pid)
    assert policies == [os.SCHED_BATCH if batch else os.SCHED_OTHER], policies
    assert [stamp_ns(m) for m in states] == [t0 + k * 1_000_000 for k in range(count)]
    expected = joint.solve(1e-3 * np.arange(count), 1.0)
    np.testing.assert_allclose([m.position[0] for m in states], expected.output_angle,
                               atol=1e-12)
    np.testing.assert_allclose([m.velocity[0] for m in states], expected.output_speed,
                               atol=1e-12)


def test_event_thread_batch_leaves_a_policy_someone_chose(start_node, ros_domain):
    """
    Started under SCHED_BATCH (as ``chrt --batch 0`` starts it), the node finds nothing to do.

    Not SCHED_IDLE, which the node leaves alone too (test_event_thread_batch.py, on threads
    named as Fast DDS names them): a SCHED_IDLE node gets no CPU at all beside busy processes,
    and would not start on a loaded machine.
    """
    under_batch = [sys.executable, '-c', 'import os, sys; '
                   'os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0)); '
                   'os.execv(sys.argv[1], sys.argv[1:])']
    node = start_node(ros_domain, prefix=under_batch)
    node.wait_for_output('event_thread_batch: no dds.ev* thread under SCHED_OTHER', 30.0)
    assert event_thread_policies(node.process.pid) == [os.SCHED_BATCH]


def serve_inputs(probe, count):
    """Publish ``count`` single-joint inputs 1 ms apart and wait until each is answered."""
    states = probe.collect(JointState, 'output_joint_states')
    publisher = probe.publisher(JointState, 'input_joint_states')
    probe.wait_for_subscribers(publisher)
    probe.wait_for_publishers('/output_joint_states')
    t0 = 1_700_000_000 * 1_000_000_000
    publish_all(probe, publisher, [joint_state(t0 + k * 1_000_000, ['shaft'], [1e-3 * k], [1.0])
                                   for k in range(count)])
    assert probe.spin_until(lambda: len(states) == count, 30.0), \
        f'{len(states)} of {count} inputs answered on output_joint_states in 30 s'


def test_pin_to_cpu_runs_every_thread_of_the_node_on_one_core(start_node, ros_domain):
    """pin_to_cpu:=0: each thread (the input thread, Fast DDS's) may run on CPU 0 alone."""
    domain = ros_domain
    node = start_node(domain, '-p', 'pin_to_cpu:=0')
    node.wait_for_output('every thread of this process runs on CPU 0', 30.0)
    with Probe(domain) as probe:
        serve_inputs(probe, 50)
    tasks = list(Path(f'/proc/{node.process.pid}/task').iterdir())
    assert len(tasks) > 5, 'the input thread and Fast DDS threads are there'
    allowed = {(task / 'comm').read_text().strip(): re.search(
        r'Cpus_allowed_list:\s*(\S+)', (task / 'status').read_text()).group(1) for task in tasks}
    assert set(allowed.values()) == {'0'}, allowed


def test_sigterm_stops_the_node_as_sigint_does(start_node, ros_domain):
    """SIGTERM (what launch sends after SIGINT) ends a serving node with exit 0, no traceback."""
    domain = ros_domain
    node = start_node(domain)
    with Probe(domain) as probe:
        serve_inputs(probe, 20)
        node.process.send_signal(signal.SIGTERM)
        code = node.process.wait(30.0)
    output = node.output()
    assert code == 0, f'exit code {code} after SIGTERM:\n{output}'
    assert 'Traceback' not in output, output
