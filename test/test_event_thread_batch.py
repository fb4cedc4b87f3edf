# SPDX-License-Identifier: Apache-2.0
"""
ujoint_ros.os_tuning.batch_event_threads on threads of this process named as Fast DDS names them.

No DDS here: the threads are plain Python threads that give themselves a kernel name (the
``comm`` of ``/proc/self/task/<tid>``) with prctl. The live case, the node's own event thread,
is in test_node.py.
"""

import ctypes
import os
import threading

import pytest
from ujoint_ros.os_tuning import batch_event_threads

PR_SET_NAME = 15


@pytest.fixture
def named_threads():
    """Start threads with the given kernel names and policies; yield {name: tid}."""
    done = threading.Event()
    started = []

    def start(names_and_policies):
        tids = {}
        for name, policy in names_and_policies:
            ready = threading.Event()

            def body(name=name, policy=policy, ready=ready):
                libc = ctypes.CDLL(None, use_errno=True)
                assert libc.prctl(PR_SET_NAME, name.encode(), 0, 0, 0) == 0
                os.sched_setscheduler(0, policy, os.sched_param(0))
                tids[name] = threading.get_native_id()
                ready.set()
                done.wait(30.0)

            thread = threading.Thread(target=body, daemon=True)
            thread.start()
            started.append(thread)
            assert ready.wait(5.0)
        return tids

    yield start
    done.set()
    for thread in started:
        thread.join(5.0)


def test_only_event_threads_under_the_default_policy_become_batch(named_threads):
    tids = named_threads([('dds.ev.0', os.SCHED_OTHER), ('dds.ev.1', os.SCHED_IDLE),
                          ('dds.shm.1', os.SCHED_OTHER), ('input', os.SCHED_OTHER)])
    assert batch_event_threads() == 1
    policies = {name: os.sched_getscheduler(tid) for name, tid in tids.items()}
    assert policies == {'dds.ev.0': os.SCHED_BATCH,
                        'dds.ev.1': os.SCHED_IDLE,   # someone chose it: left alone
                        'dds.shm.1': os.SCHED_OTHER, 'input': os.SCHED_OTHER}
    assert os.sched_getscheduler(0) == os.SCHED_OTHER   # the calling thread too
    assert batch_event_threads() == 0   # already batch: nothing more to change
