# SPDX-License-Identifier: Apache-2.0
"""
The live node that answers none of its first second of inputs: one WARN that says why.

A robot's /joint_states holds several joints while ``input_joint`` is empty (or names a joint
that is not there): every input is dropped, for one reason, and without this WARN the node
would only publish nothing. The installed node over DDS (domains 1-2), and the rule's cases
in-process (domain 3), the first second shortened to nothing.
"""

import time

from dds import joint_state, Probe
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from ujoint_ros import cdr, node as node_module
from ujoint_ros.node import UJointNode

ROBOT = ['left_wheel', 'propshaft_in', 'right_wheel']
T0 = 1_700_000_000 * 1_000_000_000
ADVICE = 'set input_joint to one of: left_wheel, propshaft_in, right_wheel'


def publish_for(probe, publisher, seconds, names, first=0):
    """Publish ``names`` at about 100 Hz for ``seconds`` s; return the next message's number."""
    count, end = first, time.monotonic() + seconds
    while time.monotonic() < end:
        publisher.publish(joint_state(T0 + count * 10_000_000, names, [0.01 * count] * len(names),
                                      [1.0] * len(names)))
        probe.spin_for(0.01)
        count += 1
    return count


def warn_lines(node):
    """Return the node's log lines that say no input was answered."""
    return [line for line in node.output().splitlines() if 'no input answered' in line]


def publish_until_warned(node, domain, names, timeout=30.0):
    """
    Publish ``names`` until the node WARNs that it answers none (else fail), then 1 s more.

    The node looks once its dropped inputs span a second of its own time, which a busy machine
    may take longer to give it than a second of the probe's: hence until, not for.
    """
    with Probe(domain) as probe:
        publisher = probe.publisher(JointState, '/input_joint_states')
        probe.wait_for_subscribers(publisher)
        sent, deadline = 0, time.monotonic() + timeout
        while not warn_lines(node):
            assert time.monotonic() < deadline, (
                f'no "no input answered" WARN after {timeout} s of inputs:\n{node.output()}')
            sent = publish_for(probe, publisher, 0.5, names, sent)
        publish_for(probe, publisher, 1.0, names, sent)   # more drops: no second WARN
        probe.spin_for(0.5)


def test_several_joints_and_input_joint_empty_warn_once_naming_the_joints(
        start_node, ros_domain):
    node = start_node(ros_domain)
    publish_until_warned(node, ros_domain, ROBOT)
    lines = warn_lines(node)
    assert len(lines) == 1, node.output()
    assert '[WARN]' in lines[0], lines[0]
    assert 'dropped as not_single_joint' in lines[0] and ADVICE in lines[0], lines[0]


def test_a_missing_input_joint_warns_once_naming_the_joints(start_node, ros_domain):
    node = start_node(ros_domain, '-p', 'input_joint:=propshaft')
    publish_until_warned(node, ros_domain, ROBOT)
    lines = warn_lines(node)
    assert len(lines) == 1, node.output()
    assert "dropped as joint_missing (no joint 'propshaft')" in lines[0], lines[0]
    assert ADVICE in lines[0], lines[0]


class RecordingLogger:
    """Stands in for the node's logger: keeps each WARN's text."""

    def __init__(self):
        self.warnings = []

    def warn(self, text, **_):
        self.warnings.append(text)

    warning = warn

    def info(self, text, **_):
        pass


@pytest.fixture
def fed_node(monkeypatch, ros_domain):
    """Yield (feed, warnings) of an in-process node whose first second is over at once."""
    monkeypatch.setattr(node_module, 'FIRST_SECOND', 0.0)
    with Probe(ros_domain) as probe:
        node = UJointNode(context=probe.context,
                          parameter_overrides=[Parameter('input_joint', value='propshaft_in')])
        logger = RecordingLogger()
        monkeypatch.setattr(node, 'get_logger', lambda: logger)
        counter = iter(range(10**6))

        def feed(names, count=1):
            for _ in range(count):
                k = next(counter)
                data = cdr.encode_joint_state(1_700_000_000, k * 1_000_000, '', names,
                                              [0.01 * k] * len(names), [1.0] * len(names), [])
                with node.input.lock:
                    node._on_input(data)
        try:
            yield feed, logger.warnings
        finally:
            node.destroy_node()


def test_in_process_one_reason_warns_once(fed_node):
    feed, warnings = fed_node
    feed(['left_wheel'], 5)
    said = [w for w in warnings if 'no input answered' in w]
    assert said == ['no input answered: all 1 messages on /input_joint_states were dropped as '
                    "joint_missing (no joint 'propshaft_in'); set input_joint to one of: "
                    'left_wheel'], warnings


def test_in_process_answered_inputs_first_give_no_such_warn(fed_node):
    feed, warnings = fed_node
    feed(ROBOT, 5)
    feed(['left_wheel'], 5)
    assert any('dropping inputs' in w for w in warnings), warnings
    assert not [w for w in warnings if 'no input answered' in w], warnings
