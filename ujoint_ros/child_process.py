# SPDX-License-Identifier: Apache-2.0
"""
The ROS child processes that the tools and the tests start: their environment and lifetime.

Every such process (a node under test, a recorded fixture's node, a soak's or a benchmark's
subject) keeps DDS discovery on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, no
static peers), so that nothing it sends leaves loopback, runs on a domain of its caller's
choosing, and prints unbuffered, so its ``ready:`` line reaches whoever waits for it
(:func:`child_environment`). :class:`ChildProcess` runs one with its output in a file, waits
for a line it prints and stops it with SIGINT, as Ctrl-C would.
"""

import os
import shlex
import signal
import subprocess
import tempfile
import time
from typing import Iterable, Mapping, MutableMapping, Optional, TypeVar, Union

#: An environment: a dict, or ``os.environ``.
_Environment = TypeVar('_Environment', bound=MutableMapping[str, str])


def keep_discovery_local(env: _Environment) -> _Environment:
    """Set ``env`` (a dict, or ``os.environ`` for this process) to discover on localhost only."""
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    return env


def child_environment(domain_id: Optional[int] = None, base: Optional[Mapping[str, str]] = None,
                      source_tree: Union[str, os.PathLike[str], None] = None
                      ) -> dict[str, str]:
    """
    Return a copy of ``base`` (default ``os.environ``) for a ROS child process.

    Discovery on localhost only and unbuffered output always; ``ROS_DOMAIN_ID`` set when
    ``domain_id`` is given; ``source_tree`` (a path) first on ``PYTHONPATH`` when given.
    """
    env = keep_discovery_local(dict(os.environ if base is None else base))
    env['PYTHONUNBUFFERED'] = '1'
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    if source_tree is not None:
        rest = [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p]
        env['PYTHONPATH'] = os.pathsep.join([str(source_tree)] + rest)
    return env


class ChildProcess:
    """
    ``command`` run as its own process, stdout and stderr in one file, stdin closed.

    The file is ``log_path``, or a temporary file without it; a file, not a pipe, so that a
    chatty child never blocks on a full pipe. ``name`` (default: the command line) names it in
    messages, and ``error`` is the exception class that :meth:`wait_for_output` raises, so each
    caller reports a child that fails its own way. Use it as a context manager, or call
    :meth:`close`: a child still running then is killed.
    """

    def __init__(self, command: Iterable[str], env: Optional[Mapping[str, str]],
                 log_path: Union[str, os.PathLike[str], None] = None,
                 cwd: Union[str, os.PathLike[str], None] = None, name: Optional[str] = None,
                 error: type[Exception] = RuntimeError) -> None:
        self.command = list(command)
        self.name = name or shlex.join(self.command)
        self.error = error
        self._log = open(log_path, 'w+b') if log_path is not None else tempfile.TemporaryFile()
        self._final_output: Optional[str] = None
        self.process = subprocess.Popen(self.command, env=env, cwd=cwd, stdout=self._log,
                                        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def output(self) -> str:
        """Return everything the process printed so far (after :meth:`close`, all of it)."""
        if self._final_output is not None:
            return self._final_output
        # pread leaves the file offset alone: the child writes at the offset this file shares.
        fd = self._log.fileno()
        return os.pread(fd, os.fstat(fd).st_size, 0).decode(errors='replace')

    def wait_for_output(self, text: str, timeout: float = 30.0) -> None:
        """Wait until ``text`` appears in the output; else close and raise :attr:`error`."""
        deadline = time.monotonic() + timeout
        while text not in self.output():
            if self.process.poll() is not None:
                message = (f'{self.name} exited with {self.process.returncode} before printing '
                           f'{text!r}')
            elif time.monotonic() > deadline:
                message = f'{self.name} did not print {text!r} in {timeout} s'
            else:
                time.sleep(0.05)
                continue
            self.close()
            raise self.error(f'{message}:\n{self.output()}')

    def interrupt(self, timeout: float = 15.0) -> Optional[int]:
        """
        Send SIGINT and wait up to ``timeout`` s; return the exit code.

        A child that ignores SIGINT that long is killed, and None returned.
        """
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            return self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            return None

    def close(self) -> None:
        """Kill the child if it still runs, keep its output, close the file. Idempotent."""
        if self._final_output is not None:
            return
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self._final_output = self.output()
        self._log.close()

    def __enter__(self) -> 'ChildProcess':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
