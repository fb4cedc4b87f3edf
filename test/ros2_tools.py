# SPDX-License-Identifier: Apache-2.0
"""
The real ROS 2 command line for tests: where it is, its environment, and Ctrl-C on it.

The real ``ros2`` (ros2cli, launch, launch_ros; Python) comes from a ROS 2 Jazzy installation
(``ros2`` on PATH, with ``ros2 launch``), or from the wheels of ``../shared/ros2-tools/``
beside the clone, which ``make env`` installs into ``.venv``. Without either, the tests that
need it skip with :data:`HOW_TO_GET_THEM`. The package under test is the colcon install
(``conftest.colcon_install``): ``AMENT_PREFIX_PATH`` holds it and the venv (where the message
packages' ament index lives).
"""

import functools
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from conftest import installed_env
import psutil
import pytest
from ujoint_ros.child_process import child_environment

HOW_TO_GET_THEM = (
    'the real ROS 2 command line (ros2 launch, ros2 run/param/topic) is not installed: source '
    'a ROS 2 Jazzy installation (source /opt/ros/jazzy/setup.bash), or put ros2-tools beside '
    'the clone (../shared/ros2-tools, as CI has it) and run make env (it runs '
    '../shared/ros2-tools/install.sh .venv)')


def _has_launch(ros2):
    """Return whether ``ros2`` has the ``launch`` verb (ros2launch) and runs."""
    try:
        completed = subprocess.run([ros2, 'launch', '--help'], capture_output=True, timeout=60,
                                   env=dict(os.environ, AMENT_PREFIX_PATH=sys.prefix))
    except (OSError, subprocess.TimeoutExpired):
        return False
    return completed.returncode == 0


@functools.lru_cache(maxsize=None)
def find_ros2():
    """Return the path of a real ``ros2`` with ``ros2 launch`` (venv's, else PATH's), or None."""
    for candidate in (Path(sys.executable).parent / 'ros2', shutil.which('ros2')):
        if candidate and Path(candidate).is_file() and _has_launch(str(candidate)):
            return str(candidate)
    return None


def require_ros2():
    """Return the path of ``ros2``; skip the test, saying how to get it, when there is none."""
    ros2 = find_ros2()
    if ros2 is None:
        pytest.skip(HOW_TO_GET_THEM)
    return ros2


def ros2_env(prefix, domain_id, home):
    """
    Return the environment of a real-tools test: the install ``prefix`` sourced, the venv in.

    DDS on ``domain_id``, discovery on localhost; ``ROS_HOME`` (logs) in ``home``; PATH starts
    with the directories of ``ros2`` and of this Python (``xacro`` is there in the venv).
    """
    env = installed_env(prefix, child_environment(domain_id))
    ament = [p for p in env['AMENT_PREFIX_PATH'].split(os.pathsep) if p]
    if sys.prefix not in ament:   # a ROS installation's Python keeps its own index elsewhere
        ament.append(sys.prefix)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(ament)
    ros2 = find_ros2()
    first = [str(Path(ros2).parent)] if ros2 else []
    first.append(str(Path(sys.executable).parent))
    rest = [p for p in env.get('PATH', '').split(os.pathsep) if p and p not in first]
    env['PATH'] = os.pathsep.join(first + rest)
    env['ROS_HOME'] = str(home)
    return env


def real_tool_fixtures():
    """
    Return the fixtures ``(ros2, env)`` of a test module that runs the real tools.

    ``ros2``: the path of ``ros2`` (module scope; the module's tests skip without it).
    ``env``: :func:`ros2_env` for the colcon install on the test's own domain (``ros_domain``,
    which marks the test ``dds``), ROS_HOME in tmp_path.
    Bind both at the test module's top level: ``ros2, env = real_tool_fixtures()``.
    """
    @pytest.fixture(scope='module')
    def ros2():
        return require_ros2()

    @pytest.fixture
    def env(colcon_install, tmp_path, ros_domain):
        return ros2_env(colcon_install, ros_domain, tmp_path / 'ros_home')

    return ros2, env


def run(command, env, timeout=120, cwd=None):
    """Run a command to its end; return the CompletedProcess (stdout and stderr as one text)."""
    return subprocess.run(command, env=env, cwd=cwd, stdin=subprocess.DEVNULL,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=timeout)


class Interactive:
    """
    A command run as a user runs it in a terminal: its own process group, Ctrl-C to stop it.

    Output goes to ``log_path`` (a file: a chatty child never blocks on a pipe).
    :meth:`wait_for` waits for text in it; :meth:`ctrl_c` sends SIGINT to the whole group, as a
    terminal does, and waits; every process of the group seen while it ran is remembered, so
    :meth:`left_behind` can name those still alive after it ended.
    """

    def __init__(self, command, env, log_path, cwd=None):
        self.command, self.log_path = list(command), Path(log_path)
        self._log = open(self.log_path, 'wb')
        self.process = subprocess.Popen(self.command, env=env, cwd=cwd,
                                        stdin=subprocess.DEVNULL, stdout=self._log,
                                        stderr=subprocess.STDOUT, start_new_session=True)
        self.seen = {}

    def output(self):
        """Return what it printed so far."""
        return self.log_path.read_text(errors='replace')

    def _remember_descendants(self):
        try:
            for child in psutil.Process(self.process.pid).children(recursive=True):
                self.seen.setdefault(child.pid, child)
        except psutil.NoSuchProcess:
            pass

    def wait_for(self, text, timeout=90.0):
        """Wait until ``text`` is in the output; fail (naming the command) if it never comes."""
        deadline = time.monotonic() + timeout
        while text not in self.output():
            self._remember_descendants()
            if self.process.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f'{" ".join(self.command)} did not print {text!r} '
                                     f'(exit code {self.process.poll()}):\n{self.output()}')
            time.sleep(0.2)
        self._remember_descendants()

    def ctrl_c(self, timeout=30.0, presses=1, gap=0.2):
        """
        SIGINT to the process group; return the exit code (None: it ignored SIGINT).

        ``presses`` Ctrl-Cs ``gap`` seconds apart, as an impatient person presses them.
        """
        self._remember_descendants()
        for press in range(presses):
            if press:
                time.sleep(gap)
            if self.process.poll() is None:
                os.killpg(self.process.pid, signal.SIGINT)
        try:
            return self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def wait(self, timeout=60.0):
        """Wait for it to end by itself; return the exit code."""
        deadline = time.monotonic() + timeout
        while self.process.poll() is None and time.monotonic() < deadline:
            self._remember_descendants()
            time.sleep(0.2)
        return self.process.wait(max(0.1, deadline - time.monotonic()))

    def left_behind(self, grace=10.0):
        """Return the command lines of processes it started that are still alive."""
        deadline = time.monotonic() + grace
        while True:
            alive = []
            for child in self.seen.values():
                try:
                    if child.is_running() and child.status() != psutil.STATUS_ZOMBIE:
                        alive.append(' '.join(child.cmdline()))
                except psutil.NoSuchProcess:
                    pass
            if not alive or time.monotonic() > deadline:
                return alive
            time.sleep(0.2)

    def close(self):
        """Kill what is left of it (a failed test), close the log. Idempotent."""
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()
        for child in self.seen.values():   # psutil checks that the pid is still that process
            try:
                child.kill()
            except psutil.Error:
                pass
        self._log.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
