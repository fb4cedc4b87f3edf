# SPDX-License-Identifier: Apache-2.0
"""
tools/busy.py: the command runs with the cores busy, and the busy processes always stop.

Its exit status is passed on; the busy processes stop when the command ends, when their time
runs out, or when busy.py is sent SIGTERM.

No figure of the machine is checked: only which processes exist before and after.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest

BUSY = Path(__file__).resolve().parent.parent / 'tools' / 'busy.py'
#: A command that prints the pids of its parent's other children (the busy processes), then
#: exits with the status given as its argument.
SIBLINGS = ('import os, pathlib, sys; ppid = os.getppid(); '
            "kids = pathlib.Path(f'/proc/{ppid}/task/{ppid}/children').read_text().split(); "
            "print(' '.join(k for k in kids if int(k) != os.getpid()), flush=True); "
            'sys.exit(int(sys.argv[1]))')


def gone(pid):
    """Return whether no process ``pid`` exists any more (a zombie counts as existing)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def children_of(pid):
    """Return the pids of the children of process ``pid`` (its main thread's)."""
    return [int(k) for k in Path(f'/proc/{pid}/task/{pid}/children').read_text().split()]


@pytest.mark.parametrize('status', [0, 3])
def test_the_command_runs_beside_the_busy_processes_and_its_status_is_returned(status):
    completed = subprocess.run(
        [sys.executable, str(BUSY), '--seconds', '60', '--processes', '2', '--',
         sys.executable, '-c', SIBLINGS, str(status)],
        capture_output=True, text=True, timeout=120)
    assert completed.returncode == status, completed.stderr
    assert 'Traceback' not in completed.stderr, completed.stderr
    busy = [int(pid) for pid in completed.stdout.split()]
    assert len(busy) == 2, completed.stdout
    assert all(gone(pid) for pid in busy), busy


def test_without_a_command_the_busy_processes_end_with_their_time():
    process = subprocess.Popen([sys.executable, str(BUSY), '--seconds', '1', '--processes', '2'],
                               stderr=subprocess.PIPE, text=True)
    try:
        assert 'busy processes' in process.stderr.readline()
        busy = children_of(process.pid)
        assert len(busy) == 2, busy
        assert process.wait(60) == 0
    finally:
        process.kill()
        process.wait()
    assert all(gone(pid) for pid in busy), busy


def test_sigterm_stops_the_command_and_the_busy_processes():
    process = subprocess.Popen(
        [sys.executable, str(BUSY), '--seconds', '60', '--processes', '1', '--',
         sys.executable, '-c', 'import sys, time; print("up", flush=True); time.sleep(60)'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline() == 'up\n'
        started = children_of(process.pid)
        assert len(started) == 2, started   # one busy process, the command
        process.send_signal(signal.SIGTERM)
        assert process.wait(60) == 130
    finally:
        process.kill()
        process.wait()
    assert all(gone(pid) for pid in started), started


def test_a_command_needs_the_separator():
    completed = subprocess.run([sys.executable, str(BUSY), '--seconds', '1', 'true'],
                               capture_output=True, text=True, timeout=60)
    assert completed.returncode == 2
    assert 'a command goes after --' in completed.stderr
