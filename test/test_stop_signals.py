# SPDX-License-Identifier: Apache-2.0
"""
ujoint_ros.stop_signals in-process over real DDS: a stop signal is a flag and a wake-up.

SIGINT must neither raise KeyboardInterrupt (which lands at any bytecode of the main thread)
nor shut the context down (rclpy's handler does that from a thread of its own); it must wake an
executor asleep in ``rcl_wait`` at once. A second signal forces the stop, and closing restores
the handlers that were there before.
"""

import os
import signal
import threading
import time

from dds import Probe
import pytest
from ujoint_ros import stop_signals
from ujoint_ros.stop_signals import StopSignals


def _interrupt_later(seconds, signum=signal.SIGINT):
    timer = threading.Timer(seconds, os.kill, (os.getpid(), signum))
    timer.start()
    return timer


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_wakes_the_executor_and_only_sets_the_flag(signum, ros_domain):
    probe = Probe(ros_domain)
    stop = StopSignals()
    try:
        stop.wake(probe.node)
        assert signal.getsignal(signum) == stop._on_signal   # else the kill below ends pytest
        assert not stop.requested
        started = time.monotonic()
        timer = _interrupt_later(0.5, signum)
        # Each spin_once sleeps up to 60 s unless something wakes it: only the signal can.
        while not stop.requested and time.monotonic() - started < 120.0:
            probe.executor.spin_once(timeout_sec=60.0)
        timer.join()
        waited = time.monotonic() - started
        assert stop.requested, 'no stop requested 120 s after the signal'
        # The 30 s is a generous wait, not a figure: without the wake-up it would take 60 s.
        assert waited < 30.0, f'the executor woke {waited:.0f} s after the signal: by timeout?'
        assert probe.context.ok(), 'the signal shut the context down'
    finally:
        stop.close()
        probe.close()


@pytest.mark.parametrize('seconds_between', [
    [0.5],                            # a person's second Ctrl-C: forces the stop
    [0.01, 0.49],                     # launch's copy within milliseconds, noted; a third forces
])
def test_a_second_signal_forces_the_stop_unless_it_is_launchs_copy(monkeypatch,
                                                                   seconds_between):
    # ros2 launch forwards the terminal's Ctrl-C: two SIGINTs within milliseconds, while the
    # node may still spin; a KeyboardInterrupt there lands inside rclpy's executor.
    clock = [1000.0]
    monkeypatch.setattr(stop_signals.time, 'monotonic', lambda: clock[0])
    stop = StopSignals()
    try:
        signal.raise_signal(signal.SIGINT)
        *noted, forcing = seconds_between
        for seconds in noted:
            clock[0] += seconds
            signal.raise_signal(signal.SIGTERM)   # no KeyboardInterrupt
        assert stop.requested
        clock[0] += forcing
        assert clock[0] - 1000.0 >= stop_signals.FORWARDED_COPY_SECONDS
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
    finally:
        stop.close()


def test_close_when_exiting_after_a_stop_ignores_signals_to_the_end():
    # An executable's main after a Ctrl-C: launch's forwarded copy must not raise (exit 0).
    before = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    stop = StopSignals()
    try:
        signal.raise_signal(signal.SIGINT)
        stop.close(exiting=True)
        signal.raise_signal(signal.SIGINT)   # would raise KeyboardInterrupt with the default
        signal.raise_signal(signal.SIGTERM)   # would end the test process with the default
        assert stop.requested
        # SIG_IGN, which Python keeps while it finalizes (it resets its own handlers to SIG_DFL)
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
    finally:
        for signum, handler in before.items():
            signal.signal(signum, handler)


def test_close_when_exiting_without_a_stop_restores_the_handlers():
    before = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    StopSignals().close(exiting=True)
    assert {signum: signal.getsignal(signum) for signum in before} == before


def test_close_restores_the_handlers_and_the_wakeup_fd():
    before = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    stop = StopSignals()
    stop.close()
    stop.close()   # idempotent
    assert {signum: signal.getsignal(signum) for signum in before} == before
    previous_fd = signal.set_wakeup_fd(-1)
    assert previous_fd == -1, f'wake-up fd {previous_fd} left set'
