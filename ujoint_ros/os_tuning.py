# SPDX-License-Identifier: Apache-2.0
"""
The node process's OS tuning: CPU pinning and the scheduling policy of Fast DDS's event thread.

``ujoint_node`` applies both at start-up, after rclpy has started Fast DDS's threads and before
its input thread starts (parameters ``pin_to_cpu`` and ``event_thread_batch``; why and what they
buy: ``doc/tuning.md``). Linux only (``/proc/self/task``). No rclpy import here; a bad CPU
raises ValueError with the message the node reports.
"""

import os
from typing import Any

#: Fast DDS names its event threads dds.ev.<n> (Fast DDS 2.14, the one of ROS 2 Jazzy).
EVENT_THREAD_PREFIX = 'dds.ev'


def check_cpu(cpu: int) -> None:
    """Raise ValueError naming the CPUs this process may use when ``cpu`` is not one of them."""
    allowed = sorted(os.sched_getaffinity(0))
    if cpu not in allowed:
        raise ValueError(f'pin_to_cpu {cpu}: this process may run on CPUs {allowed} only')


def pin_process_to_cpu(cpu: int) -> None:
    """
    Run every thread of this process, and every thread it starts later, on CPU ``cpu``.

    Raises ValueError (see :func:`check_cpu`) when ``cpu`` is not one this process may use. A
    thread inherits the affinity of the thread that starts it, so the input thread, started
    after this, runs there too.
    """
    check_cpu(cpu)
    for task in os.listdir('/proc/self/task'):
        try:
            os.sched_setaffinity(int(task), {cpu})
        except ProcessLookupError:   # a thread that ended meanwhile
            pass


def batch_event_threads() -> int:
    """
    Put this process's Fast DDS event threads under SCHED_BATCH; return how many it changed.

    Each sample a reliable writer sends schedules an event on the event thread at once. Woken
    under SCHED_OTHER, it preempts the publishing input thread, runs a few microseconds and
    sleeps, several times per message. Under SCHED_BATCH it does not preempt on
    wake-up: it runs when the input thread blocks or at the next tick, and one wake-up serves
    about a message. Its share of the CPU under load is unchanged (same weight). A thread
    someone gave another policy (a real-time one, say) is left alone. Threads that end
    meanwhile are skipped.
    """
    changed = 0
    for task in os.listdir('/proc/self/task'):
        try:
            with open(f'/proc/self/task/{task}/comm') as comm:
                if not comm.read().startswith(EVENT_THREAD_PREFIX):
                    continue
            tid = int(task)
            if os.sched_getscheduler(tid) == os.SCHED_OTHER:
                os.sched_setscheduler(tid, os.SCHED_BATCH, os.sched_param(0))
                changed += 1
        except (FileNotFoundError, ProcessLookupError):   # a thread that ended meanwhile
            pass
    return changed


def tune_process(logger: Any, pin_to_cpu: int, event_thread_batch: bool) -> None:
    """
    Apply the node's ``pin_to_cpu`` (-1: leave alone) and ``event_thread_batch`` to this process.

    ``logger`` (an rclpy logger) says what was done, and why nothing was when no event thread
    could be changed. Raises ValueError for a CPU this process may not use.
    """
    if pin_to_cpu >= 0:
        pin_process_to_cpu(pin_to_cpu)
        logger.info(f'every thread of this process runs on CPU {pin_to_cpu}')
    if event_thread_batch:
        count = batch_event_threads()
        if count:
            logger.debug(f'{count} Fast DDS event thread(s) under SCHED_BATCH')
        else:   # another rmw, or a policy someone set: say why nothing changed
            logger.info(
                f'event_thread_batch: no {EVENT_THREAD_PREFIX}* thread under SCHED_OTHER '
                'in this process; scheduling left as it is')
