# SPDX-License-Identifier: Apache-2.0
"""
The replay's output compressions and its worker processes, measured paired.

``compression``: one generated log (1 kHz JointStates with velocity and effort, zstd, as
``benchmarks/run.py`` writes it) replayed with ``--compression zstd``, ``lz4`` and ``none`` in
turn, ``--repeats`` rounds; prints each choice's output size and median wall and CPU time.

``jobs``: ``--logs`` such logs replayed with ``-j 1`` and with ``-j 2`` in turn; prints the
median wall times and their ratio (the throughput of ``-j 2`` against one process).

    .venv/bin/python -m benchmarks.replay_scale compression --messages 200000
    .venv/bin/python -m benchmarks.replay_scale jobs --logs 4 --messages 100000

Figures are wall-clock times of whole processes on a shared machine: read them as ratios of
runs made in the same minute.
"""

import argparse
import os
from pathlib import Path
import resource
import statistics
import subprocess
import sys
import tempfile
import time

from benchmarks.pairing import alternate
from benchmarks.run import REPO, write_bag


def timed(command):
    """Run ``command``; return (wall s, CPU s of it and its children)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)),
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def replay_command(*arguments):
    return [sys.executable, '-m', 'ujoint_ros.replay', *map(str, arguments), '--force',
            '--quiet']


def bench_compression(args, directory):
    log = directory / 'log.mcap'
    write_bag(log, args.messages)
    print(f'input: {args.messages} messages, {log.stat().st_size} bytes (zstd)')
    runs = alternate(lambda name, run: timed(replay_command(
        log, '-o', directory / f'{name}.mcap', '--compression', name)),
        args.repeats, ('zstd', 'lz4', 'none'))
    print('| --compression | output bytes | output / input | wall s (median) | CPU s (median) |')
    print('| --- | ---: | ---: | ---: | ---: |')
    for name, times in runs.items():
        size = (directory / f'{name}.mcap').stat().st_size
        print(f'| {name} | {size:,} | {size / log.stat().st_size:.1f} | '
              f'{statistics.median(t[0] for t in times):.2f} | '
              f'{statistics.median(t[1] for t in times):.2f} |')


def bench_jobs(args, directory):
    logs = directory / 'logs'
    logs.mkdir()
    for k in range(args.logs):
        write_bag(logs / f'log{k}.mcap', args.messages)
    loads = []   # the 1-minute load average after each run: how busy the machine was

    def replay_jobs(jobs, run):
        out = directory / f'out{jobs}'
        out.mkdir(exist_ok=True)
        figures = timed(replay_command(logs, '--output-dir', out, '-j', jobs))
        loads.append(os.getloadavg()[0])
        return figures

    timings = alternate(replay_jobs, args.repeats, (1, 2))
    runs = {jobs: [wall for wall, _ in t] for jobs, t in timings.items()}
    cpu = {jobs: [cpu_s for _, cpu_s in t] for jobs, t in timings.items()}
    one, two = (statistics.median(runs[j]) for j in (1, 2))
    total = args.logs * args.messages
    print(f'{args.logs} logs of {args.messages} messages, {args.repeats} rounds, '
          f'{os.cpu_count()} CPUs')
    for jobs, wall in ((1, one), (2, two)):
        # CPU s / wall s: the cores the run kept busy (2.0 is all of this machine's).
        print(f'-j {jobs}: {wall:.2f} s ({total / wall:,.0f} msg/s), CPU '
              f'{statistics.median(cpu[jobs]):.2f} s, cores busy '
              f'{statistics.median(c / w for c, w in zip(cpu[jobs], runs[jobs])):.2f}; '
              f'runs {[round(w, 2) for w in runs[jobs]]}')
    print(f'1-minute load average after each run: {[round(x, 2) for x in loads]}')
    print(f'throughput of -j 2 against -j 1: {one / two:.2f} x')


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('what', choices=('compression', 'jobs'))
    parser.add_argument('--messages', type=int, default=200_000, help='messages per log')
    parser.add_argument('--logs', type=int, default=4, help='logs (jobs)')
    parser.add_argument('--repeats', type=int, default=3, help='rounds')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix='ujoint-replay-scale-') as directory:
        {'compression': bench_compression, 'jobs': bench_jobs}[args.what](args, Path(directory))


if __name__ == '__main__':
    main()
