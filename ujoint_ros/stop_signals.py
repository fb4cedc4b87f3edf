# SPDX-License-Identifier: Apache-2.0
"""
SIGINT and SIGTERM as a request to stop, which the node's main thread then carries out in order.

Why not rclpy's own handlers (what ``rclpy.init`` installs by default): on a signal, rclpy 7.1
(Jazzy) shuts every context down from a C++ thread of its own, at whatever moment that thread
runs, while the main thread gets a KeyboardInterrupt at whatever bytecode it is on. So the
context went invalid while the input thread was inside a wait, a take or a raw publish, while a
timer callback published (an ``RCLError: publisher's context is invalid`` traceback, exit 1),
and while the main thread destroyed the node; under load, with both cores busy, the node then
also ended with SIGSEGV or SIGABRT instead of exit 0 (``tools/shutdown_crash.py`` reproduces it;
the counts are in benchmarks/NOTES.md).

With :class:`StopSignals`, a signal only sets a flag and wakes the executor through a guard
condition of the node (a thread reads the bytes that Python's C-level handler writes to
``signal.set_wakeup_fd``: the main thread, asleep in ``rcl_wait``, would not run a Python
handler before its next wake-up). The main thread then leaves its spin loop, stops and joins the
input thread, destroys the node and only then shuts the context down. A second signal raises
KeyboardInterrupt, as a second Ctrl-C forces a program that is slow to stop, until
:meth:`StopSignals.finishing` says the last steps (destroying the node, shutting the context
down) have begun: under ``ros2 launch`` a Ctrl-C reaches every node twice, from the terminal
and from launch, which forwards it, and the second one raised a KeyboardInterrupt traceback
out of ``destroy_node`` (exit -2). The forwarded copy can also come before those steps, while
the node still spins, and land inside rclpy's executor ("Exception ignored in Future.__del__"):
so a second signal within :data:`FORWARDED_COPY_SECONDS` of the first is taken for that copy
and only noted; a person who presses Ctrl-C again, later, still forces the stop.
:meth:`StopSignals.tear_down` is the last steps, in order, for every executable's ``main``.
"""

import os
import signal
import threading
import time
from types import FrameType
from typing import Any, Iterable, Optional, TYPE_CHECKING

if TYPE_CHECKING:   # rclpy is imported in tear_down: the demo's --offline and --help need no ROS
    from rclpy.node import Node

#: The signals that ask the node to stop.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: A second stop signal this soon after the first (s, monotonic) is ``ros2 launch``'s forwarded
#: copy of the same Ctrl-C (it follows the terminal's within milliseconds), not a person's second
#: Ctrl-C, which takes a few tenths of a second at the least.
FORWARDED_COPY_SECONDS = 0.5


class StopSignals:
    """
    Turn :data:`STOP_SIGNALS` into :attr:`requested`, and wake a node's executor when one comes.

    Create it on the main thread, before ``rclpy.init(..., signal_handler_options=NO)``; then
    :meth:`wake` a node once it exists (its executor wakes at each signal), :meth:`unwake`
    before the node is destroyed, and :meth:`close` at the end, which restores the handlers;
    an executable's ``main`` does the last three with :meth:`tear_down`.
    """

    def __init__(self, signums: Iterable[int] = STOP_SIGNALS) -> None:
        self._signums = frozenset(int(s) for s in signums)
        self._requested = threading.Event()
        self._handled = 0
        self._first_at = 0.0   # time.monotonic() of the first signal
        self._finishing = False
        self._lock = threading.Lock()
        self._guard: Any = None   # an rclpy GuardCondition while a node is woken
        self._read_fd, self._write_fd = os.pipe()
        os.set_blocking(self._write_fd, False)   # the C-level handler must never block
        self._previous_wakeup_fd = signal.set_wakeup_fd(self._write_fd,
                                                        warn_on_full_buffer=False)
        self._previous = {signum: signal.signal(signum, self._on_signal)
                          for signum in self._signums}
        self._watcher: Optional[threading.Thread] = threading.Thread(
            target=self._watch, name='stop signals', daemon=True)
        self._watcher.start()

    @property
    def requested(self) -> bool:
        """Whether a stop signal has arrived."""
        return self._requested.is_set()

    def wake(self, node: Any) -> None:
        """Wake ``node``'s executor at each stop signal (and now, if one has come already)."""
        with self._lock:
            self._guard = node.create_guard_condition(_nothing)
            if self._requested.is_set():
                self._guard.trigger()

    def unwake(self) -> None:
        """Stop waking the node (call it before the node, and its guard condition, go)."""
        with self._lock:
            self._guard = None

    def finishing(self) -> None:
        """From now on a signal only sets :attr:`requested`: the stop is past what can hang."""
        self._finishing = True

    def tear_down(self, node: Optional['Node']) -> None:
        """
        End an executable's ``main``: destroy ``node`` (None: none was made), shut ROS down, close.

        In this order: :meth:`finishing` (a second Ctrl-C, which ``ros2 launch`` forwards, must
        not interrupt what follows), :meth:`unwake`, ``node.destroy_node()`` (a node with an input
        thread stops and joins it first), ``rclpy.try_shutdown()`` (the context last, after the
        node), ``close(exiting=True)``.
        """
        import rclpy   # here, not at the top: see the TYPE_CHECKING import

        self.finishing()
        self.unwake()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        self.close(exiting=True)

    def close(self, exiting: bool = False) -> None:
        """
        Restore the previous handlers and wake-up fd; end the watcher thread. Idempotent.

        ``exiting=True`` is for an executable's ``main``, about to return its exit code: once a
        stop has been requested, SIGINT and SIGTERM are ignored from here to the process's end.
        Under ``ros2 launch`` the forwarded copy of a Ctrl-C can arrive after the node has
        finished; with the default handlers back it turned exit 0 into a KeyboardInterrupt
        traceback out of this very call (exit -2). Ignored, not a Python handler that notes
        them: while the interpreter finalizes (rclpy's and DDS's teardown, tenths of a second)
        Python puts SIG_DFL back in place of its own handlers but leaves SIG_IGN, and a second
        Ctrl-C there killed the node (exit -2 under ``ros2 launch``, after one at 0.2 s).
        """
        if self._watcher is None:
            return
        self.unwake()
        signal.set_wakeup_fd(self._previous_wakeup_fd)
        keep = exiting and self._requested.is_set()
        if keep:
            self._finishing = True
        for signum, previous in self._previous.items():
            signal.signal(signum, signal.SIG_IGN if keep else previous)
        os.close(self._write_fd)   # the watcher reads end-of-file and ends
        self._watcher.join()
        self._watcher = None
        os.close(self._read_fd)

    def _on_signal(self, signum: int, frame: Optional[FrameType]) -> None:
        # Python runs this on the main thread, between two bytecodes.
        self._handled += 1
        self._requested.set()
        now = time.monotonic()
        if self._handled == 1:
            self._first_at = now
        elif not self._finishing and now - self._first_at >= FORWARDED_COPY_SECONDS:
            raise KeyboardInterrupt(signal.Signals(signum).name)

    def _watch(self) -> None:
        while True:
            data = os.read(self._read_fd, 64)   # a byte per signal, its number
            if not data:
                return
            if self._signums.isdisjoint(data):
                continue
            self._requested.set()
            with self._lock:
                if self._guard is not None:
                    self._guard.trigger()


def _nothing() -> None:
    """Do nothing: the executor only has to wake and look at the flag."""
