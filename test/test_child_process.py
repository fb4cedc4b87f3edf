# SPDX-License-Identifier: Apache-2.0
"""
ujoint_ros.child_process.ChildProcess, on small Python children (no ROS).

The tests' NodeProcess, the benchmarks' subjects and the fixture recorder's node all run on it:
a ready line waited for, a failure raised as the caller's exception, SIGINT then kill.
"""

import sys

import pytest
from ujoint_ros.child_process import child_environment, ChildProcess


class Refused(Exception):
    """The exception a caller chose for a child that fails."""


def python(code):
    """Return the command that runs ``code`` in this interpreter."""
    return [sys.executable, '-c', code]


def test_waits_for_a_line_and_stops_with_sigint(tmp_path):
    code = ('import signal, sys, time\n'
            'signal.signal(signal.SIGINT, lambda *a: sys.exit(3))\n'
            'print("ready: up", flush=True)\n'
            'while True: time.sleep(0.01)\n')
    with ChildProcess(python(code), child_environment(), tmp_path / 'log') as child:
        child.wait_for_output('ready:', 10.0)
        assert child.interrupt(10.0) == 3
    assert 'ready: up' in child.output(), 'the output outlives close()'
    assert (tmp_path / 'log').read_text().startswith('ready: up')


def test_a_child_that_exits_first_raises_the_callers_error_and_is_closed():
    child = ChildProcess(python('print("no luck"); raise SystemExit(2)'), child_environment(),
                         name='the thing', error=Refused)
    with pytest.raises(Refused, match=r"the thing exited with 2 before printing 'ready:'"):
        child.wait_for_output('ready:', 10.0)
    assert 'no luck' in child.output()
    child.close()   # again: nothing happens


def test_a_silent_child_times_out_and_is_killed():
    child = ChildProcess(python('import time; time.sleep(60)'), child_environment())
    with pytest.raises(RuntimeError, match=r"did not print 'ready:' in 0.3 s"):
        child.wait_for_output('ready:', 0.3)
    assert child.process.returncode is not None, 'killed by close()'


def test_a_child_that_ignores_sigint_is_killed_and_none_returned():
    code = ('import signal, time\n'
            'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
            'print("ready:", flush=True)\n'
            'time.sleep(60)\n')
    with ChildProcess(python(code), child_environment()) as child:
        child.wait_for_output('ready:', 10.0)
        assert child.interrupt(0.5) is None
        assert child.process.returncode < 0


def test_reading_the_output_never_overwrites_what_the_child_writes():
    code = ('import sys\n'
            'for k in range(20000): print(f"line {k}")\n'
            'print("done", flush=True)\n')
    with ChildProcess(python(code), child_environment()) as child:
        while 'done' not in child.output():   # reads while the child writes
            pass
        child.process.wait(10.0)
        lines = child.output().splitlines()
    assert lines == [f'line {k}' for k in range(20000)] + ['done']


def test_child_environment_keeps_discovery_local():
    env = child_environment(7, {'ROS_STATIC_PEERS': '10.0.0.1', 'PYTHONPATH': 'b'}, 'a')
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_STATIC_PEERS' not in env
    assert (env['ROS_DOMAIN_ID'], env['PYTHONUNBUFFERED']) == ('7', '1')
    assert env['PYTHONPATH'].split(':') == ['a', 'b']
