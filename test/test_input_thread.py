# SPDX-License-Identifier: Apache-2.0
"""
The node's input thread (ujoint_ros.input_thread) in-process over real DDS.

It must take every message itself (the executor beside it never runs the callback), keep
messages in order, take the subscription's QoS events on the same thread, hand a callback's
exception to its owner instead of dying silently, and stop promptly when asked even with no
message arriving; its spin() must wake at the thread's end and at shutdown without polling.
"""

import threading
import time

from dds import Probe, RELIABLE_DEEP
import pytest
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from ujoint_ros import input_thread
from ujoint_ros.input_thread import InputThread

pytestmark = pytest.mark.dds


def numbered(k):
    """Return a JointState whose position is ``k``."""
    return JointState(name=['j'], position=[float(k)])


def test_every_message_is_taken_on_the_input_thread_in_order(ros_domain):
    with Probe(ros_domain) as probe:
        seen = []

        def on_message(message):
            seen.append((threading.current_thread().name, message.position[0]))

        taker = InputThread(probe.node, JointState, 'in', on_message, RELIABLE_DEEP)
        publisher = probe.publisher(JointState, 'in')
        taker.start()
        try:
            probe.wait_for_subscribers(publisher)
            for k in range(300):
                publisher.publish(numbered(k))
                if k % 50 == 0:
                    probe.spin_for(0.01)   # the executor spins meanwhile: it must not take any
            assert probe.spin_until(lambda: len(seen) == 300, 10.0), len(seen)
        finally:
            taker.stop()
        assert not taker.is_alive()
        assert {name for name, _ in seen} == {'input /in'}, 'taken only by the input thread'
        assert [k for _, k in seen] == [float(k) for k in range(300)]
        assert taker.error is None


def test_a_callback_exception_stops_the_thread_and_is_kept(ros_domain):
    with Probe(ros_domain) as probe:
        def on_message(message):
            raise ZeroDivisionError(f'bad {message.position[0]}')

        taker = InputThread(probe.node, JointState, 'in', on_message, RELIABLE_DEEP)
        publisher = probe.publisher(JointState, 'in')
        taker.start()
        probe.wait_for_subscribers(publisher)
        publisher.publish(numbered(7))
        assert probe.spin_until(lambda: not taker.is_alive(), 10.0), 'the thread went on'
        taker.stop()
        assert isinstance(taker.error, ZeroDivisionError)
        assert str(taker.error) == 'bad 7.0'


def test_stop_returns_without_any_message_and_can_be_repeated(ros_domain):
    with Probe(ros_domain) as probe:
        taker = InputThread(probe.node, JointState, 'in', lambda message: None, RELIABLE_DEEP)
        taker.start()
        assert taker.is_alive()
        stopper = threading.Thread(target=taker.stop)
        stopper.start()
        stopper.join(5.0)
        assert not stopper.is_alive() and not taker.is_alive(), 'stop() hung'
        assert taker.error is None
        taker.stop()   # again: nothing happens (the node's spin and its owner may both stop it)


def test_qos_events_are_taken_on_the_input_thread_while_messages_flow(ros_domain):
    """An incompatible publisher is reported once per publisher, while the input keeps coming."""
    with Probe(ros_domain) as probe:
        seen, events = [], []

        def on_incompatible(info):
            events.append((threading.current_thread().name, info.total_count))

        taker = InputThread(
            probe.node, JointState, 'in', lambda message: seen.append(message.position[0]),
            RELIABLE_DEEP, event_callbacks=SubscriptionEventCallbacks(
                incompatible_qos=on_incompatible))
        publisher = probe.publisher(JointState, 'in')
        taker.start()
        try:
            probe.wait_for_subscribers(publisher)
            best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
            for count in (1, 2):
                probe.publisher(JointState, 'in', best_effort)
                for k in range(50):
                    publisher.publish(numbered(k))
                assert probe.spin_until(lambda: len(events) == count, 5.0), events
            assert probe.spin_until(lambda: len(seen) == 100, 10.0), len(seen)
        finally:
            taker.stop()
        assert events == [('input /in', 1), ('input /in', 2)]
        assert taker.error is None


def test_handles_kept_in_use_outlive_their_destruction_until_the_thread_stops(ros_domain):
    """A publisher destroyed while the thread runs keeps publishing for it; stop() frees it."""
    with Probe(ros_domain) as probe:
        relayed = probe.collect(JointState, 'out')
        relay = probe.node.create_publisher(JointState, 'out', RELIABLE_DEEP)
        handle = relay.handle
        taker = InputThread(probe.node, JointState, 'in', lambda data: handle.publish_raw(data),
                            RELIABLE_DEEP, raw=True, keep_in_use=[handle])
        publisher = probe.publisher(JointState, 'in')
        taker.start()
        try:
            probe.wait_for_subscribers(publisher)
            probe.wait_for_subscribers(relay)
            probe.node.destroy_publisher(relay)   # deferred: the thread holds the handle
            for k in range(20):
                publisher.publish(numbered(k))
            assert probe.spin_until(lambda: len(relayed) == 20, 10.0), (len(relayed), taker.error)
        finally:
            taker.stop()
        assert taker.error is None
        assert [m.position[0] for m in relayed] == [float(k) for k in range(20)]
        with pytest.raises(_rclpy.RCLError, match='publisher pointer is invalid'):
            handle.publish_raw(b'')   # destroyed once the thread let go of it


def test_spin_wakes_when_the_thread_dies_and_raises_its_error(monkeypatch, ros_domain):
    """spin() sleeps without polling: the thread's end wakes it, and its error is raised."""
    monkeypatch.setattr(input_thread, 'SPIN_BACKSTOP', 60.0)   # only a wake-up ends it early
    with Probe(ros_domain) as probe:
        def on_message(message):
            raise ZeroDivisionError(f'bad {message.position[0]}')

        taker = InputThread(probe.node, JointState, 'in', on_message, RELIABLE_DEEP)
        publisher = probe.publisher(JointState, 'in')

        def publish_when_matched():
            deadline = time.monotonic() + 15.0
            while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
                time.sleep(0.01)
            time.sleep(1.0)   # past the wake-ups that matching brings: the thread's end alone
            publisher.publish(numbered(3))

        sender = threading.Thread(target=publish_when_matched)
        started = time.monotonic()
        sender.start()
        with pytest.raises(ZeroDivisionError, match='bad 3.0'):
            input_thread.spin(probe.executor, taker)
        sender.join()
        # Discovery, the message and the wake-up take about a second here; the backstop alone
        # would have taken 60 s. The 30 s is a generous wait, not a figure.
        waited = time.monotonic() - started
        assert waited < 30.0, f'spin() woke only after {waited:.0f} s: by its 60 s backstop?'
        assert not taker.is_alive()


def test_spin_ends_at_shutdown_and_stops_the_thread(monkeypatch, ros_domain):
    """A shutdown of the context (Ctrl-C does one) wakes spin(): it stops the thread, raises."""
    monkeypatch.setattr(input_thread, 'SPIN_BACKSTOP', 60.0)
    probe = Probe(ros_domain)
    try:
        taker = InputThread(probe.node, JointState, 'in', lambda message: None, RELIABLE_DEEP)
        shutdown = threading.Timer(0.5, probe.context.shutdown)
        started = time.monotonic()
        shutdown.start()
        with pytest.raises(ExternalShutdownException):   # as rclpy.spin(); main() takes it
            input_thread.spin(probe.executor, taker)
        waited = time.monotonic() - started
        assert waited < 30.0, f'spin() ended {waited:.0f} s after shutdown: by its backstop?'
        assert not taker.is_alive() and taker.error is None
    finally:
        probe.close()
