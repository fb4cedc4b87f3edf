# SPDX-License-Identifier: Apache-2.0
"""
A second signal once the stop is finishing is only noted (issue 28).

Under ``ros2 launch`` one Ctrl-C reaches each node twice (the terminal's, and launch's
forwarded one); the second used to raise KeyboardInterrupt out of ``destroy_node``.
``test_ros2_launch.py`` sees it end to end; this is the unit, and the unit of
``StopSignals.tear_down``, the last steps of every executable's ``main``.
"""

import signal

import rclpy
from ujoint_ros.stop_signals import StopSignals


def test_signals_after_finishing_raise_nothing():
    stop = StopSignals()
    try:
        signal.raise_signal(signal.SIGINT)
        stop.finishing()
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGTERM)
        assert stop.requested
    finally:
        stop.close()


class _RecordingNode:
    """A stand-in node: its guard condition and what happens while it is destroyed."""

    def __init__(self, stop, steps):
        self._stop, self._steps = stop, steps

    def create_guard_condition(self, callback):
        return self

    def trigger(self):
        pass

    def destroy_node(self):
        # launch's forwarded copy of the Ctrl-C, arriving while the node is destroyed
        signal.raise_signal(signal.SIGINT)
        self._steps.append(('destroy_node', self._stop._guard is None))


def test_tear_down_destroys_the_unwoken_node_through_a_second_signal_then_shuts_down(
        monkeypatch):
    before = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    steps = []
    monkeypatch.setattr(rclpy, 'try_shutdown', lambda: steps.append('shutdown'))
    stop = StopSignals()
    try:
        node = _RecordingNode(stop, steps)
        stop.wake(node)
        signal.raise_signal(signal.SIGINT)   # the stop
        stop.tear_down(node)   # no KeyboardInterrupt out of it
        # Unwoken before the node went; the context shut down after it.
        assert steps == [('destroy_node', True), 'shutdown']
        # Closed as an exiting main: a later signal is only noted.
        signal.raise_signal(signal.SIGINT)
        assert signal.set_wakeup_fd(-1) == -1
    finally:
        stop.close()
        for signum, handler in before.items():
            signal.signal(signum, handler)


def test_tear_down_without_a_node_shuts_down_and_restores_the_handlers(monkeypatch):
    before = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    steps = []
    monkeypatch.setattr(rclpy, 'try_shutdown', lambda: steps.append('shutdown'))
    StopSignals().tear_down(None)   # start-up failed before a node existed
    assert steps == ['shutdown']
    assert {signum: signal.getsignal(signum) for signum in before} == before
