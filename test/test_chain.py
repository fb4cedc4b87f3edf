# SPDX-License-Identifier: Apache-2.0
"""
Chained joints over real topics: a double Cardan shaft of two nodes in their own namespaces.

The first joint's ``output_joint_states`` is the second joint's input. Phased as model.md's
double Cardan (beta = 0, then pi/2, equal shaft angles) the end shaft turns at the input speed
while the middle shaft fluctuates; with both yokes at 0 the fluctuations add up instead.
"""

import math

from dds import joint_state, Probe, stamp_ns
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from sensor_msgs.msg import JointState

ALPHA = 0.5


def drive_one_turn(probe, publisher, start_ns, omega=5.0, count=400):
    """Publish one input turn at constant speed ``omega`` (rad/s), 2 ms apart; return stamps."""
    stamps = []
    for k in range(count):
        t = k * 0.002
        stamps.append(start_ns + k * 2_000_000)
        publisher.publish(joint_state(stamps[-1], ['input_shaft'], [omega * t], [omega], [1.0]))
        probe.spin_for(0.002)
    return stamps


def prime_the_chain(probe, publisher, end, start_ns, omega=5.0):
    """
    Publish the turn's samples from before ``start_ns`` until the chain's end answers one.

    Under load the rear node lost the first 26 to 100 of the 400 samples (4 in 8 tries with four
    busy processes on two cores): the front node's writer had not matched it yet.
    """
    def publish(k):   # 1e5 ns apart: the 600 of 30 s stay before start_ns
        stamp = start_ns - 10**8 + k * 10**5
        t = (stamp - start_ns) * 1e-9
        publisher.publish(joint_state(stamp, ['input_shaft'], [omega * t], [omega], [1.0]))

    probe.publish_until(publish, lambda: end, 'the rear node to answer')


def answered(messages, stamps):
    """Return how many of ``stamps`` the ``messages`` answer (each counted once)."""
    return len({stamp_ns(m) for m in messages}.intersection(stamps))


def speeds_by_stamp(messages, stamps):
    """Return the velocities of ``messages`` in the order of ``stamps``."""
    by_stamp = {stamp_ns(m): m.velocity[0] for m in messages}
    return np.array([by_stamp[s] for s in stamps])


def wait_for_the_turn(probe, middle, end, stamps, timeout=30.0):
    """Spin until the rear node has answered every one of ``stamps``; else say what came."""
    assert probe.spin_until(lambda: answered(end, stamps) == len(stamps), timeout), (
        f'after {timeout:.0f} s the rear node had answered {answered(end, stamps)} and the '
        f'front node {answered(middle, stamps)} of {len(stamps)} samples')


def test_double_cardan_end_shaft_turns_at_input_speed(start_node, ros_domain):
    """Right phasing: end speed = input speed within 1e-6; wrong phasing doubles the ripple."""
    domain = ros_domain
    common = ('-p', f'shaft_angle:={ALPHA}', '-p', 'cross_inertia:=[0.0, 0.0, 0.0]')
    start_node(domain, '-r', '__ns:=/front', '-p', 'yoke_phase:=0.0', *common)
    start_node(domain, '-r', '__ns:=/rear', '-r', 'input_joint_states:=/front/output_joint_states',
               '-p', 'yoke_phase:=1.5707963267948966', '-p', 'output_joint:=end_shaft',
               *common)
    omega = 5.0
    with Probe(domain) as probe:
        middle = probe.collect(JointState, '/front/output_joint_states')
        end = probe.collect(JointState, '/rear/output_joint_states')
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
        publisher = probe.publisher(JointState, '/front/input_joint_states')
        probe.wait_for_subscribers(publisher)
        probe.wait_for_publishers('/rear/output_joint_states')
        prime_the_chain(probe, publisher, end, 10**9, omega)

        stamps = drive_one_turn(probe, publisher, 10**9, omega)
        wait_for_the_turn(probe, middle, end, stamps)
        middle_speed = speeds_by_stamp(middle, stamps)
        end_speed = speeds_by_stamp(end, stamps)
        assert {tuple(m.name) for m in end} == {('end_shaft',)}

        results = probe.set_parameters('/rear/ujoint', {'yoke_phase': 0.0})
        assert results[0].successful, results[0].reason
        end.clear()
        middle.clear()
        stamps = drive_one_turn(probe, publisher, 2 * 10**9, omega)
        wait_for_the_turn(probe, middle, end, stamps)
        wrong_middle_speed = speeds_by_stamp(middle, stamps)
        wrong_end_speed = speeds_by_stamp(end, stamps)

        # Each joint reports under its own identity (namespace and output joint), not the name
        # of the shaft it reads, which the rear joint shares with the front one.
        def hardware_ids():
            return {status.name: status.hardware_id for array in diagnostics
                    for status in array.status}

        wanted = {'/front/ujoint': '/front/output_shaft', '/rear/ujoint': '/rear/end_shaft'}
        assert probe.spin_until(lambda: wanted.items() <= hardware_ids().items(), 15.0), (
            f'/diagnostics hardware_id after 15 s: {hardware_ids()}, wanted {wanted}')

    np.testing.assert_allclose(end_speed, omega, rtol=1e-6, atol=0)
    middle_ripple = (middle_speed.max() - middle_speed.min()) / omega
    # One full turn passes theta = 0 and pi/2: the ripple spans 1/cos a - cos a.
    assert abs(middle_ripple - (1 / math.cos(ALPHA) - math.cos(ALPHA))) < 1e-3
    np.testing.assert_allclose(wrong_middle_speed, middle_speed, rtol=1e-12)
    wrong_ripple = (wrong_end_speed.max() - wrong_end_speed.min()) / omega
    assert 1.9 < wrong_ripple / middle_ripple < 2.2, (wrong_ripple, middle_ripple)
