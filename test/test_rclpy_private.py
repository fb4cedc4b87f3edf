# SPDX-License-Identifier: Apache-2.0
"""
ujoint_ros.rclpy_private: the private rclpy calls and their public fallbacks.

The rclpy versions they were checked on, the choice of path, and the input served by the
executor when rclpy has no wait set for it.
"""

import threading

from dds import Probe, RELIABLE_DEEP
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from ujoint_ros import input_thread, rclpy_private
from ujoint_ros.input_thread import InputThread


def test_the_installed_rclpy_is_one_the_private_calls_were_checked_on():
    """A new rclpy fails here first: check the calls of rclpy_private, then add its version."""
    version = rclpy_private.rclpy_version()
    assert version in rclpy_private.CHECKED_ON, (
        f'rclpy {version} is not in CHECKED_ON {rclpy_private.CHECKED_ON}')


@pytest.mark.parametrize('words, publish, wait', [
    ('', False, False), ('publish', True, False), ('wait', False, True),
    (' wait , publish ', True, True), ('all', True, True)])
def test_the_environment_picks_the_public_path_per_use(words, publish, wait):
    environ = {rclpy_private.PUBLIC_ENV: words}
    assert rclpy_private.public_requested('publish', environ) is publish
    assert rclpy_private.public_requested('wait', environ) is wait


def test_an_unknown_word_or_use_is_refused_with_the_choices():
    with pytest.raises(ValueError, match="unknown \\['waitset'\\]; use a comma-separated"):
        rclpy_private.public_requested('wait', {rclpy_private.PUBLIC_ENV: 'waitset'})
    with pytest.raises(ValueError, match='unknown use'):
        rclpy_private.public_requested('take', {})


class _Handle:
    def publish_raw(self, data):
        raise AssertionError('not this one')


class _Publisher:
    """Stands in for an rclpy Publisher, with or without the private handle method."""

    def __init__(self, handle):
        self.handle = handle

    def publish(self, data):
        raise AssertionError('not this one')


def test_bytes_publisher_is_the_private_call_when_there_and_else_publish():
    with_handle, without = _Publisher(_Handle()), _Publisher(object())
    assert rclpy_private.bytes_publisher(with_handle, {}) == with_handle.handle.publish_raw
    assert rclpy_private.bytes_publisher(without, {}) == without.publish
    public = {rclpy_private.PUBLIC_ENV: 'publish'}
    assert rclpy_private.bytes_publisher(with_handle, public) == with_handle.publish


def test_the_wait_set_is_rclpys_and_none_when_the_public_path_is_asked_for():
    assert rclpy_private.wait_set_class({}) is not None
    assert rclpy_private.wait_set_class({rclpy_private.PUBLIC_ENV: 'wait'}) is None


def numbered(k):
    """Return a JointState whose position is ``k``."""
    return JointState(name=['j'], position=[float(k)])


@pytest.fixture
def public_wait(monkeypatch):
    monkeypatch.setenv(rclpy_private.PUBLIC_ENV, 'wait')


def test_without_the_wait_set_the_executor_serves_the_input_in_order_under_the_lock(
        public_wait, ros_domain):
    with Probe(ros_domain) as probe:
        seen = []
        taker = None

        def on_message(message):
            seen.append((threading.current_thread().name, taker.lock.locked(),
                         message.position[0]))

        taker = InputThread(probe.node, JointState, 'in', on_message, RELIABLE_DEEP)
        assert not taker.own_thread
        publisher = probe.publisher(JointState, 'in')
        taker.start()
        assert taker.is_alive()
        probe.wait_for_subscribers(publisher)
        for k in range(200):
            publisher.publish(numbered(k))
        assert probe.spin_until(lambda: len(seen) == 200, 10.0), len(seen)
        taker.stop()
        assert not taker.is_alive() and taker.error is None
    assert {(name, locked) for name, locked, _ in seen} == {
        (threading.current_thread().name, True)}
    assert [k for _, _, k in seen] == [float(k) for k in range(200)]


def test_without_the_wait_set_an_error_ends_spin_and_is_raised(public_wait, ros_domain):
    with Probe(ros_domain) as probe:
        def on_message(message):
            raise ZeroDivisionError(f'bad {message.position[0]}')

        taker = InputThread(probe.node, JointState, 'in', on_message, RELIABLE_DEEP)
        publisher = probe.publisher(JointState, 'in')
        probe.wait_for_subscribers(publisher)
        publisher.publish(numbered(5))
        with pytest.raises(ZeroDivisionError, match='bad 5.0'):
            input_thread.spin(probe.executor, taker)
        assert not taker.is_alive()


def test_without_the_wait_set_qos_events_reach_their_callback_under_the_lock(
        public_wait, ros_domain):
    from rclpy.event_handler import SubscriptionEventCallbacks
    with Probe(ros_domain) as probe:
        events = []
        taker = None
        callbacks = SubscriptionEventCallbacks(
            incompatible_qos=lambda info: events.append(taker.lock.locked()))
        taker = InputThread(probe.node, JointState, 'in', lambda message: None, RELIABLE_DEEP,
                            event_callbacks=callbacks)
        best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        probe.publisher(JointState, 'in', best_effort)   # cannot serve a reliable reader
        taker.start()
        assert probe.spin_until(lambda: events, 15.0), 'no incompatible QoS event'
        taker.stop()
    assert events == [True]
