# SPDX-License-Identifier: Apache-2.0
"""
Test harness for real DDS: a node started as its own process, and an in-process probe node.

Every participant is on loopback only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and on a
domain of its test's own, so tests neither see each other nor send traffic off the machine.
"""

import os
import time

import numpy as np
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from ujoint_ros.child_process import child_environment, ChildProcess, keep_discovery_local
from ujoint_ros.listener import Listener, RELIABLE_DEEP  # noqa: F401 (RELIABLE_DEEP: for tests)

keep_discovery_local(os.environ)


def ros_env(domain_id, base=None):
    """Return an environment for a ROS subprocess on ``domain_id``, discovery on localhost."""
    return child_environment(domain_id, base)


class NodeProcess(ChildProcess):
    """
    A ROS executable run as its own process, stopped with SIGINT as Ctrl-C would.

    ``ready`` is a substring of a log line that says the node is up; waiting for it fails the
    test (AssertionError), and so does a node that ignores SIGINT.
    """

    def __init__(self, command, env, ready='ready:', log_path=None, timeout=30.0):
        super().__init__(command, env, log_path, error=AssertionError)
        if ready:
            self.wait_for_output(ready, timeout)

    def interrupt(self, timeout=15.0):
        """Send SIGINT, wait for the exit, return the exit code; fail if SIGINT is ignored."""
        code = super().interrupt(timeout)
        if code is None:
            raise AssertionError(f'{self.name} ignored SIGINT for {timeout} s:\n'
                                 f'{self.output()}')
        return code


def run_to_exit(command, env, log_path, timeout=30.0):
    """Run a ROS executable that should stop by itself; return (exit code, its output)."""
    with NodeProcess(command, env, ready=None, log_path=log_path) as process:
        code = process.process.wait(timeout)
        return code, process.output()


def assert_start_refused(code, output, *words):
    """Check that a node refused to start: exit code 1, a message with ``words``, no traceback."""
    assert code == 1, output
    assert all(word in output for word in words), (words, output)
    assert 'Traceback' not in output, output


class Probe(Listener):
    """An in-process rclpy node of the test's own, in its own context and domain."""

    def __init__(self, domain_id, name='probe'):
        super().__init__(domain_id, name)

    def publish_until(self, publish, answered, what, timeout=30.0, period=0.05):
        """
        Call ``publish(k)``, k = 0, 1, ..., every ``period`` s until ``answered()``; return k.

        Why: a reader accepts a writer a moment after the writer has seen it (longer on a busy
        machine), and what is published before is lost. The probe's graph shows that a node
        subscribes, not that another node's writer (or the node's writer to the probe) has
        matched it yet; what a test publishes this way, before its own input, falls on that gap.
        """
        deadline = time.monotonic() + timeout
        k = 0
        while not answered():
            assert time.monotonic() < deadline, (
                f'no answer in {timeout:.0f} s of {k} messages: waited for {what}')
            publish(k)
            k += 1
            self.spin_for(period)
        return k

    def wait_for_subscribers(self, publisher, count=1, timeout=15.0):
        """Wait until ``publisher`` is matched with ``count`` subscriptions."""
        ok = self.spin_until(lambda: publisher.get_subscription_count() >= count, timeout)
        assert ok, f'no subscriber on {publisher.topic_name} after {timeout} s'
        # Discovery is two-sided: the writer can see the reader a moment before the reader
        # accepts the writer, and a sample sent in that moment is lost even with reliable QoS.
        self.spin_for(0.5)

    def wait_for_publishers(self, topic, count=1, timeout=15.0):
        """Wait until ``topic`` has ``count`` publishers."""
        ok = self.spin_until(lambda: self.node.count_publishers(topic) >= count, timeout)
        assert ok, f'no publisher on {topic} after {timeout} s'

    def set_parameters(self, node_name, values, timeout=10.0):
        """Set parameters on a remote node; return its SetParametersResult list."""
        client = AsyncParameterClient(self.node, node_name)
        assert client.wait_for_services(timeout_sec=timeout), f'{node_name}: no services'
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f'{node_name}: set_parameters timed out'
        return future.result().results

    def get_parameters(self, node_name, names, timeout=10.0):
        """Return {name: value} of a remote node's parameters."""
        client = AsyncParameterClient(self.node, node_name)
        assert client.wait_for_services(timeout_sec=timeout), f'{node_name}: no services'
        future = client.get_parameters(list(names))
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f'{node_name}: get_parameters timed out'
        return {name: Parameter.from_parameter_msg(
                    _named(name, value)).value
                for name, value in zip(names, future.result().values)}


def _named(name, value):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    return ParameterMsg(name=name, value=value)


def joint_state(t_ns, names, position, velocity=(), effort=()):
    """Return a JointState stamped ``t_ns`` (int ns)."""
    message = JointState(name=list(names), position=[float(v) for v in position],
                         velocity=[float(v) for v in velocity],
                         effort=[float(v) for v in effort])
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return message


def stamp_ns(message):
    """Return a message's header stamp in ns."""
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def diagnostics_values(probe, messages, node_name, predicate=None, timeout=15.0):
    """Wait for a /diagnostics status of ``node_name`` (satisfying ``predicate``); its values."""
    def latest():
        for array in reversed(messages):
            for status in array.status:
                if status.name == node_name:
                    values = {kv.key: kv.value for kv in status.values}
                    values['_level'], values['_message'] = status.level, status.message
                    if predicate is None or predicate(values):
                        return values
        return None

    assert probe.spin_until(lambda: latest() is not None, timeout), (
        f'no matching /diagnostics from {node_name} in {timeout} s; last: {messages[-1:]}')
    return latest()


def publish_all(probe, publisher, messages, period=0.002):
    """Publish ``messages`` one by one, spinning between them."""
    for message in messages:
        publisher.publish(message)
        probe.spin_for(period)


def torques(messages):
    """Return the torques of WrenchStamped ``messages`` as an (n, 3) array."""
    return np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]
                     for m in messages])


def assert_outputs_equal(expected, states, orientations, wrenches, torque_tolerance):
    """
    Check received outputs against the model's ``expected`` JointSolution, message by message.

    ``states`` (JointState) and ``orientations`` (QuaternionStamped) to 1e-9; ``wrenches`` maps
    a JointSolution field (``cross_moment``, ``input_shaft_moment``, ...) to its WrenchStamped
    messages, compared with the output torques to ``torque_tolerance`` of each field's largest
    magnitude.
    """
    np.testing.assert_allclose([m.position[0] for m in states], expected.output_angle,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose([m.velocity[0] for m in states], expected.output_speed,
                               rtol=0, atol=1e-9)
    quaternion = np.array([[m.quaternion.x, m.quaternion.y, m.quaternion.z, m.quaternion.w]
                           for m in orientations])
    np.testing.assert_allclose(quaternion, expected.cross_quaternion, rtol=0, atol=1e-9)
    pairs = [(np.array([m.effort[0] for m in states]), expected.output_torque)]
    pairs += [(torques(messages), getattr(expected, field))
              for field, messages in wrenches.items()]
    for measured, model in pairs:
        np.testing.assert_allclose(measured, model, rtol=0,
                                   atol=torque_tolerance * np.abs(model).max())
