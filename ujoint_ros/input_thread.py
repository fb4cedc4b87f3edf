# SPDX-License-Identifier: Apache-2.0
"""
One subscription taken on a thread of its own, outside the rclpy executor.

Why: at 1 kHz the rclpy ``SingleThreadedExecutor`` rebuilds its whole wait set (every
subscription, timer, parameter service and guard condition of the node) and wraps each callback
in a task before it runs it; that alone was most of the CPU of a relay that computes nothing
(measured: benchmarks/NOTES.md). This thread keeps one wait set that holds only the input
subscription, its QoS events and a stop guard condition, and takes one message per wait: a wait
returns at once while messages are queued, so a burst costs no sleep, and at 1 kHz, where
each wake-up finds one message, no take comes back empty. The subscription's QoS events are
looked at on the same thread, with a wait of their own that does not block, at most every
:data:`EVENT_POLL_PERIOD` seconds: in the message wait they cost CPU at every message. The
executor still serves everything else of the node (parameter services, timers) on the main
thread.

The callback runs on this thread with :attr:`InputThread.lock` held; code on the executor
thread that touches the state the callback uses (parameter changes, diagnostics) takes the same
lock, so every message sees one consistent state.

:func:`spin` serves such a node: the executor sleeps until it has work, as the thread wakes it
when it ends, instead of waking every 0.1 s to look whether it still runs (each wake of a
``SingleThreadedExecutor`` rebuilds its wait set, a cost measured in benchmarks/NOTES.md).

The thread's wait set is a private rclpy API (:mod:`ujoint_ros.rclpy_private`). Without it (a
future rclpy, or ``UJOINT_RCLPY_PUBLIC=wait``) the subscription goes to the node's executor
instead, as in a plain rclpy node: the same callbacks under the same lock, an exception ends it
the same way, at the executor's cost per message.
"""

from __future__ import annotations

from contextlib import ExitStack
import threading
import time
from typing import Any, Callable, Iterable, Optional, TYPE_CHECKING, Union

from rclpy.callback_groups import CallbackGroup
from rclpy.guard_condition import GuardCondition
from ujoint_ros import rclpy_private

if TYPE_CHECKING:   # for the annotations alone (postponed): no import at run time
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.executors import Executor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

#: What the thread calls with each message (a ROS message, or its CDR bytes when raw) or event.
MessageCallback = Callable[[Any], None]

#: Longest wait (ns) before the thread looks at its stop flag again even without a wake-up.
_WAIT_NS = 200_000_000
#: Longest time (s) between two looks at the subscription's QoS events.
EVENT_POLL_PERIOD = 0.1
#: Longest time (s) :func:`spin` lets its executor sleep without a wake-up: a safety net only,
#: as shutdown, timers, requests and the input thread's end all wake it.
SPIN_BACKSTOP = 1.0


class _NotForTheExecutor(CallbackGroup):
    """
    A callback group whose entities no executor waits for: the input thread serves them.

    That is the subscription and its QoS event handlers (rclpy puts those in the subscription's
    group). The event handlers must stay out of the executor too: in rmw_fastrtps a wait on a
    subscription's event also wakes on each of its messages, so an executor waiting on them
    woke at the input rate and cost more than the relay it was meant to spare.
    """

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


class InputThread:
    """
    Subscribe ``node`` to ``topic`` and call ``callback(message)`` on a thread of its own.

    ``raw=True`` hands the callback the serialized CDR bytes. ``event_callbacks`` (QoS events)
    run on this thread too, under the same lock. ``keep_in_use``: rclpy handles (for example
    publishers' ``handle``) that the callback calls directly; the thread holds them in use while
    it runs, as it does its subscription's, so that they are not destroyed under it.
    :meth:`start` starts the thread; :meth:`stop` stops and joins it (call it before destroying
    the node). If the callback raises, the thread stops and keeps the exception in
    :attr:`error`: the caller re-raises it, so a bug is never silent. When the thread ends, it
    triggers a guard condition of ``node``, which wakes an executor that serves the node.
    """

    def __init__(self, node: Node, msg_type: Any, topic: str, callback: MessageCallback,
                 qos: Union[QoSProfile, int], *, raw: bool = False,
                 event_callbacks: Optional[SubscriptionEventCallbacks] = None,
                 keep_in_use: Iterable[Any] = ()) -> None:
        self._wait_set_class = rclpy_private.wait_set_class()
        #: Whether a thread of its own takes the messages (else the node's executor does).
        self.own_thread = self._wait_set_class is not None
        self._started = False
        if self.own_thread:
            self.subscription = node.create_subscription(
                msg_type, topic, callback, qos, raw=raw, event_callbacks=event_callbacks,
                callback_group=_NotForTheExecutor())
        else:
            self.subscription = node.create_subscription(
                msg_type, topic, self._on_executor(callback), qos, raw=raw,
                event_callbacks=self._events_on_executor(event_callbacks))
        self._callback = callback
        self._raw = raw
        self._keep_in_use = tuple(keep_in_use)
        self._stop_condition: Optional[GuardCondition] = GuardCondition(
            None, None, context=node.context)
        # Triggered when the thread ends, so that the node's executor wakes and sees it (in the
        # node's default callback group: the executor waits for it).
        self._ended_condition = node.create_guard_condition(_nothing)
        self._context = node.context
        self._stopping = False
        self.lock = threading.Lock()
        self.error: Optional[BaseException] = None
        self._thread = threading.Thread(
            target=self._run, name=f'input {self.subscription.topic_name}', daemon=True)

    def _on_executor(self, callback: MessageCallback) -> MessageCallback:
        """Wrap ``callback`` for the executor: under the lock, an error kept and ending it."""
        def on_message(message: Any) -> None:
            if self._stopping:
                return   # after stop() or an error: left untaken, as the thread leaves it
            try:
                with self.lock:
                    callback(message)
            except BaseException as error:   # kept for spin(), which re-raises it
                self.error = error
                self._stopping = True
                self._ended_condition.trigger()
        return on_message

    def _events_on_executor(self, event_callbacks: Optional[SubscriptionEventCallbacks]
                            ) -> Optional[SubscriptionEventCallbacks]:
        """Return ``event_callbacks`` with each of its callbacks run under the lock."""
        if event_callbacks is None:
            return None
        for name in ('deadline', 'incompatible_qos', 'liveliness', 'message_lost',
                     'incompatible_type', 'matched'):
            function = getattr(event_callbacks, name, None)
            if function is not None:
                setattr(event_callbacks, name, self._locked(function))
        return event_callbacks

    def _locked(self, function: MessageCallback) -> MessageCallback:
        def locked(info: Any) -> None:
            with self.lock:
                function(info)
        return locked

    def start(self) -> None:
        """Start taking messages."""
        self._started = True
        if self.own_thread:
            self._thread.start()

    def is_alive(self) -> bool:
        """Return whether the thread still runs (False after :meth:`stop` or an error)."""
        if self.own_thread:
            return self._thread.is_alive()
        return self._started and not self._stopping

    def stop(self) -> None:
        """Stop the thread and wait for it; messages still queued stay untaken. Idempotent."""
        if self._stop_condition is None:
            return
        self._stopping = True
        if self._thread.is_alive():
            self._stop_condition.trigger()
            self._thread.join()
        self._stop_condition.destroy()
        self._stop_condition = None

    def _run(self) -> None:
        subscription = self.subscription
        # The stop condition is None after stop(), which ends this thread before it sets it.
        handle, stop_handle = (subscription.handle,
                               self._stop_condition.handle)  # type: ignore[union-attr]
        take, msg_type, raw = handle.take_message, subscription.msg_type, self._raw
        # rclpy's hint says one EventHandler; the attribute holds a list of them.
        events: list[Any] = list(subscription.event_handlers)  # type: ignore[call-overload]
        callback, lock = self._callback, self.lock
        monotonic, next_event_poll = time.monotonic, 0.0
        try:
            # The context's handle is None only once the context is destroyed.
            with handle, stop_handle, self._context.handle, (  # type: ignore[union-attr]
                    ExitStack()) as in_use:
                for held in events + list(self._keep_in_use):
                    in_use.enter_context(held)
                wait_set = self._wait_set_class(1, 1, 0, 0, 0, 0, self._context.handle)
                event_wait_set = self._wait_set_class(
                    0, 0, 0, 0, 0, len(events), self._context.handle) if events else None
                while not self._stopping and self._context.ok():
                    # rcl_wait clears the entries that are not ready, so they go back each time.
                    wait_set.clear_entities()
                    wait_set.add_subscription(handle)
                    wait_set.add_guard_condition(stop_handle)
                    wait_set.wait(_WAIT_NS)
                    # One message per wait (see the module docstring): taking until a take
                    # finds nothing cost one empty take per message at 1 kHz.
                    if self._stopping:
                        break
                    taken = take(msg_type, raw)
                    if taken is not None:
                        with lock:
                            callback(taken[0])
                    if events and monotonic() >= next_event_poll:
                        next_event_poll = monotonic() + EVENT_POLL_PERIOD
                        self._poll_events(event_wait_set, events)
        except BaseException as error:   # kept for the main thread, which re-raises it
            if self._context.ok() and not self._stopping:
                self.error = error   # else a wait that shutdown (Ctrl-C) interrupted
        finally:
            if self._context.ok():
                self._ended_condition.trigger()

    def _poll_events(self, wait_set: Any, events: list[Any]) -> None:
        """Handle the QoS events that are ready now, without waiting for any."""
        wait_set.clear_entities()
        for event in events:
            event.add_to_wait_set(wait_set)
        wait_set.wait(0)
        for event in events:
            if event.is_ready(wait_set):
                self._handle_event(event)

    def _handle_event(self, event: Any) -> None:
        """Take a QoS event and call its callback, as an executor would."""
        info = event.take_data()
        if info and event.callback is not None:
            with self.lock:
                event.callback(info)


def _nothing() -> None:
    """Do nothing: the guard condition that wakes the executor needs no callback of its own."""


def spin(executor: Executor, input_thread: InputThread,
         stop_requested: Callable[[], bool] = lambda: False) -> None:
    """
    Start ``input_thread``, spin ``executor`` until a stop, a shutdown or the thread's end.

    Then stop the thread and join it. The executor waits for its node's work (timers, parameter
    requests) with no polling: a shutdown wakes it, and so does the thread's end; whoever makes
    ``stop_requested()`` true must wake it too (:class:`ujoint_ros.stop_signals.StopSignals`
    does, through a guard condition of the node). If the thread died of an exception, it is
    raised here.
    """
    input_thread.start()
    try:
        while executor.context.ok() and input_thread.is_alive() and not stop_requested():
            executor.spin_once(timeout_sec=SPIN_BACKSTOP)
    finally:
        input_thread.stop()
    if input_thread.error is not None:
        raise input_thread.error
