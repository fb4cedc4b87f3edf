# SPDX-License-Identifier: Apache-2.0
"""Ctrl-C during ``ujoint_demo``: exit 0, a summary, no traceback (issue 28, item 2)."""

import os
import signal
import subprocess
import sys
import time

from dds import ros_env
import pytest

pytestmark = pytest.mark.dds


def interrupt_like_ctrl_c(command, env, ready, log_path, timeout=90.0, cwd=None):
    """
    Interrupt ``command`` as a terminal's Ctrl-C does; return (exit code, output).

    It runs in a process group of its own; once ``ready`` is in its output, SIGINT goes to the
    whole group.

    The output goes to ``log_path`` (a file: a chatty child never blocks on a pipe).
    """
    with open(log_path, 'wb') as log, subprocess.Popen(
            command, env=env, cwd=cwd, stdin=subprocess.DEVNULL, stdout=log,
            stderr=subprocess.STDOUT, start_new_session=True) as process:
        deadline = time.monotonic() + timeout
        while (ready not in log_path.read_text(errors='replace') and process.poll() is None
               and time.monotonic() < deadline):
            time.sleep(0.1)
        output = log_path.read_text(errors='replace')
        try:
            assert ready in output, f'{command} never printed {ready!r}:\n{output}'
            os.killpg(process.pid, signal.SIGINT)
            process.wait(30.0)
        finally:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    return process.returncode, log_path.read_text(errors='replace')


# Ctrl-C while the demo waits for the node's outputs (a traceback before issue 28's fix);
# test_ros2_cli.py presses it under ros2 run while the demo reads the outputs out.
@pytest.mark.parametrize('READY', ['starting: -m ujoint_ros.drive'])
def test_ctrl_c_ends_the_demo_with_exit_0_a_summary_and_no_traceback(
        tmp_path, READY, ros_domain):
    code, output = interrupt_like_ctrl_c(
        [sys.executable, '-m', 'ujoint_ros.demo', '--duration', '120'], ros_env(ros_domain),
        ready=READY, log_path=tmp_path / 'demo.log')
    assert code == 0, output
    assert 'Traceback' not in output, output
    assert 'Summary' in output, output
