#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""
Hold the machine's cores busy for a bounded time, or while a command runs.

Starts N processes (default: ``os.cpu_count()``) that spin on the CPU, so that a test run sees
the machine as a loaded CI runner or laptop would be. They stop after ``--seconds`` s at the
latest, and sooner when the command given after ``--`` ends; the exit status is then the
command's (0 without a command). Each busy process also stops itself at its deadline, so none
outlives this script even if it is killed with SIGKILL.

    python tools/busy.py --seconds 1800 -- bash .ci/run
    python tools/busy.py --seconds 60 --processes 2
"""

import argparse
import multiprocessing
import os
import signal
import subprocess
import sys
import time


def spin(deadline):
    """Burn CPU until ``deadline`` (``time.monotonic()`` s) or until the parent is gone."""
    # Forked with the parent's handlers: SIGTERM (stop_busy) must just end this process, and
    # a Ctrl-C in the terminal is the parent's to handle.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    while time.monotonic() < deadline:
        for _ in range(100_000):
            pass
        if os.getppid() != parent:   # orphaned: the script that started us died
            return


def start_busy(count, seconds):
    """Start ``count`` spinning processes that end by themselves after ``seconds`` s."""
    deadline = time.monotonic() + seconds
    context = multiprocessing.get_context('fork')
    processes = [context.Process(target=spin, args=(deadline,), name=f'busy-{k}', daemon=True)
                 for k in range(count)]
    for process in processes:
        process.start()
    return processes


def stop_busy(processes, grace=5.0):
    """Terminate the busy processes (SIGTERM, then SIGKILL) and reap them."""
    for process in processes:
        if process.is_alive():
            process.terminate()
    end = time.monotonic() + grace
    for process in processes:
        process.join(max(0.0, end - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join()


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv=None):
    """Run the busy processes, and the command if one is given; return the exit status."""
    parser = argparse.ArgumentParser(
        description=__doc__.split('\n\n')[0],
        usage='%(prog)s --seconds S [--processes N] [-- COMMAND ...]')
    parser.add_argument('--seconds', type=float, required=True,
                        help='longest time the cores are held busy (s), with or without a '
                        'command')
    parser.add_argument('--processes', type=int, default=os.cpu_count() or 1,
                        help='busy processes (default: os.cpu_count(), here %(default)s)')
    arguments, command = parser.parse_known_args(argv)
    if command and command[0] == '--':
        command = command[1:]
    elif command:
        parser.error(f'unrecognized arguments: {" ".join(command)} (a command goes after --)')
    if not arguments.seconds > 0.0:
        parser.error(f'--seconds must be > 0; got {arguments.seconds}')
    if arguments.processes < 1:
        parser.error(f'--processes must be >= 1; got {arguments.processes}')

    # SIGTERM and SIGHUP as Ctrl-C: the finally below stops the busy processes.
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _raise_interrupt)
    processes = start_busy(arguments.processes, arguments.seconds)
    child = None
    print(f'busy.py: {arguments.processes} busy processes for at most {arguments.seconds:g} s',
          file=sys.stderr, flush=True)
    try:
        if not command:
            for process in processes:
                process.join()
            return 0
        child = subprocess.Popen(command)
        code = child.wait()
        return 128 - code if code < 0 else code   # killed by signal N: 128 + N, as a shell says
    except KeyboardInterrupt:
        if child is not None and child.poll() is None:
            child.send_signal(signal.SIGINT)
            try:
                child.wait(30.0)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        return 130
    finally:
        stop_busy(processes)


if __name__ == '__main__':
    sys.exit(main())
