# SPDX-License-Identifier: Apache-2.0
"""
A moving bend through the pipeline, the live node, the fixture and the plot.

``shaft_angle_joint`` names the input message's joint whose position is the bend alpha. The
pipeline's rules are checked in-process; the live node over DDS (domain 7) against the model
fed the bend; the fixture ``moving_bend_25deg`` against the pin geometry of
``test_model_reference`` at the recorded alpha (the output angle relative to the housing).
"""

import math

from dds import assert_outputs_equal, diagnostics_values, joint_state, Probe, publish_all
from diagnostic_msgs.msg import DiagnosticArray
from fixture_bags import bag_messages, ENTRIES, FIXTURES, recorded
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from model_reference import pin_frames, signed_angle_about
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from ujoint_ros import cdr
from ujoint_ros.estimator import EstimatorSettings, InputEstimator
from ujoint_ros.model import CardanJoint
from ujoint_ros.parameters import check_parameters, defaults
from ujoint_ros.pipeline import JointPipeline

T0 = 1_700_000_000 * 1_000_000_000


def pipeline(**parameters):
    """Return a JointPipeline for the parameter values over the defaults."""
    values = {**defaults(), **parameters}
    joint, settings = check_parameters(values)
    return JointPipeline(joint, settings, values['input_joint'], values['shaft_angle_joint'])


def test_messages_without_the_bend_or_with_a_bad_one_are_dropped_by_their_own_reason():
    """Missing bend joint, alpha < 0, alpha >= pi/2, NaN: each counted, nothing else moves."""
    p = pipeline(input_joint='shaft', shaft_angle_joint='bend')
    good = 0
    for k, (names, alpha) in enumerate([
            (['shaft', 'bend'], 0.3), (['shaft'], None), (['shaft', 'bend'], -0.1),
            (['shaft', 'bend'], 0.5 * math.pi), (['shaft', 'bend'], math.nan),
            (['shaft', 'bend'], 0.31)]):
        position = [0.01 * k] + ([] if alpha is None else [alpha])
        out = p.process(1, k * 1_000_000, names, position, [5.0] * len(names), [], 0)
        good += out is not None
    assert good == 2
    assert dict(p.drops) == {'shaft_angle_missing': 1, 'shaft_angle_out_of_range': 3}
    assert p.shaft_angle == 0.31
    # Only those two reached the estimators: the second is their second sample.
    assert p.accepted == 2


def test_a_single_joint_rule_counts_the_bend_apart():
    """With input_joint '' a message holds the bend and exactly one other joint."""
    p = pipeline(shaft_angle_joint='bend')
    assert p.process(1, 0, ['bend', 'x'], [0.2, 1.0], [0.0, 3.0], [], 0).phi1 == 1.0
    assert p.process(1, 1000, ['bend', 'x', 'y'], [0.2, 1.0, 2.0], [], [], 0) is None
    assert p.process(1, 2000, ['x', 'y'], [1.0, 2.0], [], [], 0) is None
    assert dict(p.drops) == {'not_single_joint': 1, 'shaft_angle_missing': 1}


def test_the_bend_rate_is_measured_when_finite_and_else_estimated():
    """alpha-dot from the message when finite; else the estimator's (the input's kind)."""
    p = pipeline(input_joint='shaft', shaft_angle_joint='bend', assume_constant_speed=True)
    reference = InputEstimator(EstimatorSettings())
    t = np.arange(40) * 0.002
    alpha = (0.3 + 0.1 * np.sin(7.0 * t)).tolist()     # floats, as a decoded message has
    rate = np.where(np.arange(40) < 20, 0.7 * np.cos(7.0 * t), math.nan).tolist()
    for k in range(40):
        out = p.process(1, k * 2_000_000, ['shaft', 'bend'], [3.0 * float(t[k]), alpha[k]],
                        [3.0, rate[k]], [], 0)
        expected = reference.step(k * 2_000_000 * 1e-9, alpha[k],
                                  None if math.isnan(rate[k]) else rate[k])
        assert out.bend == (alpha[k], *expected)
        if k < 20:
            assert out.bend[1] == rate[k]
        assert out.epsilon1 == 0.0    # assume_constant_speed is the input's alone
    assert out.bend[2] != 0.0
    solution = CardanJoint(0.5235987755982988, 0.0, (2.0e-4, 3.8e-4, 2.0e-4)).solve(
        out.phi1, out.omega1, out.epsilon1, None, shaft_angle=out.bend[0],
        shaft_angle_rate=out.bend[1], shaft_angle_acceleration=out.bend[2])
    assert out.solution == solution


def test_shaft_angle_joint_must_differ_from_input_joint():
    """The same joint for both is refused with a reason."""
    with pytest.raises(ValueError, match='shaft_angle_joint'):
        check_parameters({**defaults(), 'input_joint': 'a', 'shaft_angle_joint': 'a'})


def fixture_bend():
    """Return the moving fixture's alpha (rad) at each recorded output."""
    entry = ENTRIES['moving_bend_25deg']
    inputs = [cdr.decode_joint_state(bytes(m.data))
              for m in bag_messages(FIXTURES / entry['bag']) if m.topic == entry['input_topic']]
    by_stamp = {f.sec * 1_000_000_000 + f.nanosec: f.position[f.name.index('bend')]
                for f in inputs}
    data = recorded('moving_bend_25deg')
    stamps = [by_stamp[k] for k in sorted(by_stamp)]
    assert len(stamps) == len(data['phi1'])
    return np.array(stamps), data


def test_fixture_outputs_follow_the_pin_geometry_at_the_recorded_bend():
    """Cross frame = the pins' at (theta, alpha); output angle = pb about d from the housing."""
    alpha, data = fixture_bend()
    assert np.ptp(alpha) > 0.3
    theta = data['phi1'] + data['beta']
    pins = pin_frames(theta, alpha)
    frames = Rotation.from_quat(data['quaternion']).as_matrix()
    np.testing.assert_allclose(frames, pins['frame'], rtol=0.0, atol=1e-9)
    b0 = np.stack([0.0 * alpha, -np.cos(alpha), np.sin(alpha)], axis=-1)
    housing_angle = signed_angle_about(pins['d'], b0, pins['pb'])
    nominal = data['a']
    zero = signed_angle_about(pin_frames(data['beta'], nominal)['d'],
                              np.array([0.0, -math.cos(nominal), math.sin(nominal)]),
                              pin_frames(data['beta'], nominal)['pb'])
    difference = np.angle(np.exp(1j * (data['phi2'] + zero - housing_angle)))
    assert np.abs(difference).max() < 1e-9
    # T2 is the output shaft's moment along d(t), and differs from T1 omega1 / omega2.
    torque = np.sum(data['output_shaft'] * pins['d'], axis=-1)
    np.testing.assert_allclose(data['t2'], torque, rtol=0, atol=1e-9 * np.abs(torque).max())


def test_plot_draws_the_bend_as_a_trace(tmp_path):
    """ujoint_plot of the moving fixture draws alpha(t) from the recorded parameters."""
    from ujoint_ros import plot
    entry = ENTRIES['moving_bend_25deg']
    bag = FIXTURES / entry['bag']
    data = plot.load(bag, None, None, 'prop_shaft', 'bend')
    alpha, _ = fixture_bend()
    np.testing.assert_array_equal(data.alpha, alpha)
    nominal = 0.4363323129985824   # 25 deg, the fixture's shaft_angle
    figure = plot.draw(data, nominal, 'recorded parameters')
    labels = [line.get_label() for line in figure.axes[2].get_lines()]
    assert any('alpha' in label for label in labels), labels
    assert plot.plot(bag, tmp_path / 'bend.png') == pytest.approx(nominal)
    assert (tmp_path / 'bend.png').stat().st_size > 10_000


def test_live_node_with_a_moving_bend_outputs_the_model(start_node, ros_domain):
    """Over DDS: the node fed a bend ramp (velocity given) answers with the model's outputs."""
    domain = ros_domain
    inertia = (2e-3, 3.5e-3, 1.8e-3)
    node = start_node(domain, '-p', 'shaft_angle:=0.4', '-p', f'cross_inertia:={list(inertia)}',
                      '-p', 'input_joint:=shaft', '-p', 'shaft_angle_joint:=bend',
                      '-p', 'assume_constant_speed:=true', '-p', 'lock_warning_angle:=0.5')
    del node
    with Probe(domain) as probe:
        states = probe.collect(JointState, 'output_joint_states')
        orientations = probe.collect(QuaternionStamped, 'cross_orientation')
        cross = probe.collect(WrenchStamped, 'cross_wrench')
        output_wrench = probe.collect(WrenchStamped, 'output_shaft_wrench')
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
        publisher = probe.publisher(JointState, 'input_joint_states')
        probe.wait_for_subscribers(publisher)
        probe.wait_for_publishers('/output_shaft_wrench')
        count = 300
        t = np.arange(count) * 0.002
        omega = 12.0 + 6.0 * np.sin(9.0 * t)
        phi = 12.0 * t - 6.0 / 9.0 * (np.cos(9.0 * t) - 1.0)
        # A ramp of the bend at a constant rate: its estimated acceleration is exactly 0.
        alpha, alpha_rate = 0.3 + 0.5 * t, 0.5
        torque = 2.0 + np.cos(3.0 * t)
        stamps = [T0 + k * 2_000_000 for k in range(count)]
        messages = [joint_state(stamps[k], ['shaft', 'bend'], [phi[k], alpha[k]],
                                [omega[k], alpha_rate], [torque[k], 0.0]) for k in range(count)]
        # Three bad ones between: no bend joint, a bend past the lock, a negative one.
        messages[100:100] = [joint_state(T0 + 199_000_001, ['shaft'], [0.0], [1.0], [0.0]),
                             joint_state(T0 + 199_000_002, ['shaft', 'bend'], [0.0, 1.6],
                                         [1.0, 0.0], [0.0, 0.0]),
                             joint_state(T0 + 199_000_003, ['shaft', 'bend'], [0.0, -0.2],
                                         [1.0, 0.0], [0.0, 0.0])]
        publish_all(probe, publisher, messages)
        assert probe.spin_until(lambda: len(output_wrench) == count, 20.0), (
            f'waited for {count} output_shaft_wrench messages, got {len(output_wrench)}')
        values = diagnostics_values(
            probe, diagnostics, '/ujoint',
            lambda v: v.get('accepted') == str(count), timeout=20.0)
    assert values['dropped.shaft_angle_missing'] == '1'
    assert values['dropped.shaft_angle_out_of_range'] == '2'
    assert float(values['shaft_angle_rad']) == pytest.approx(alpha[-1], abs=1e-9)
    assert 'nears the lock' in values['_message']

    expected = CardanJoint(0.4, 0.0, inertia).solve(
        phi, omega, 0.0, torque, shaft_angle=alpha, shaft_angle_rate=alpha_rate,
        shaft_angle_acceleration=0.0)
    assert [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            for m in states] == stamps
    assert_outputs_equal(expected, states, orientations,
                         {'cross_moment': cross, 'output_shaft_moment': output_wrench}, 1e-9)
    # The bend's terms are in them: the fixed-angle formulas at alpha(t) differ.
    frozen = CardanJoint(0.4, 0.0, inertia).solve(phi, omega, 0.0, torque, shaft_angle=alpha)
    assert np.abs(frozen.output_speed - expected.output_speed).max() > 1e-2


def test_markers_draw_the_output_shaft_at_the_live_bend():
    """joint_markers with the bend: the output shaft along d(alpha), the yoke about it."""
    from builtin_interfaces.msg import Time
    from ujoint_ros.markers import joint_markers, MARKER_IDS
    joint = CardanJoint(0.3, 0.2, (1e-3, 1.5e-3, 1e-3))
    alpha = 0.8
    solution = joint.solve(0.7, 4.0, 1.0, 2.0, shaft_angle=alpha, shaft_angle_rate=0.5)
    markers = {m.ns + str(m.id): m for m in joint_markers(
        joint, solution, 'base', Time(sec=1), shaft_angle=alpha).markers}
    shaft = markers['ujoint' + str(MARKER_IDS['output_shaft'])]
    q = shaft.pose.orientation
    axis = Rotation.from_quat([q.x, q.y, q.z, q.w]).apply([0.0, 0.0, 1.0])
    d = np.array([0.0, math.sin(alpha), math.cos(alpha)])
    np.testing.assert_allclose(axis, d, atol=1e-12)
    p = shaft.pose.position
    np.testing.assert_allclose(np.cross([p.x, p.y, p.z], d), 0.0, atol=1e-12)
    # The output-yoke pin of the drawn cross is normal to that d, as the pins require.
    pb = Rotation.from_quat(solution.cross_quaternion).apply([0.0, 0.0, 1.0])
    assert abs(pb @ d) < 1e-12
