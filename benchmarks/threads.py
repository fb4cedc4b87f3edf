# SPDX-License-Identifier: Apache-2.0
"""
Where a subject's threads spend their time at 1 kHz, and how often they are woken or preempted.

Starts one subject (the node, or the bare relay), drives it at 1 kHz with ``driver.py`` and,
over ``--seconds`` in the middle of the run, reads each of its threads' ``/proc`` counters:
CPU (``schedstat``'s run time, % of a core), time slices per second, voluntary context
switches (the thread slept: it waits for a message, or for a lock) and involuntary ones (it was
preempted, mostly by a thread it had just woken). The psutil figures of the dds section say how
much; these say why. Then the driver's own figures for the run.

    python -m benchmarks.threads node --domain 74 [--param event_thread_batch:=false]
    python -m benchmarks.threads node --domain 74 --dds-profile --param event_thread_batch:=false
    python -m benchmarks.threads relay --domain 74

The last column, wake-ups per input sample (voluntary switches / 1000 per s), is the figure
test_node.py once asserted for Fast DDS's event thread (``dds.ev``): about three by default,
one under ``event_thread_batch`` (SCHED_BATCH), fewer with ``config/fastdds_profile.xml``
(``--dds-profile``). It moves with the machine's load, so it is reported here, not tested.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import tempfile
import time

from benchmarks.run import module_command, node_command, QOS_DEPTH, relay_command, REPO
from ujoint_ros.child_process import child_environment, ChildProcess


def thread_counters(pid):
    """Return {'comm/tid': (run time ns, time slices, voluntary, involuntary switches)}."""
    counters = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        task = f'/proc/{pid}/task/{tid}'
        try:
            with open(f'{task}/comm') as comm, open(f'{task}/schedstat') as schedstat, \
                    open(f'{task}/status') as status:
                name = comm.read().strip()
                run_ns, _, slices = map(int, schedstat.read().split())
                fields = dict(line.split(':', 1) for line in status.read().splitlines())
        except OSError:   # a thread that ended meanwhile
            continue
        counters[f'{name}/{tid}'] = (run_ns, slices, int(fields['voluntary_ctxt_switches']),
                                     int(fields['nonvoluntary_ctxt_switches']))
    return counters


def main():
    """Run one subject at 1 kHz and print its threads' counters and the driver's figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('subject', choices=('node', 'relay'))
    parser.add_argument('--domain', type=int, required=True, help='ROS_DOMAIN_ID (70-79)')
    parser.add_argument('--seconds', type=float, default=8.0, help='s of counters')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a node parameter (repeatable)')
    parser.add_argument('--dds-profile', action='store_true',
                        help="the subject loads the package's config/fastdds_profile.xml")
    arguments = parser.parse_args()
    env = child_environment(source_tree=REPO)
    env['ROS_DOMAIN_ID'] = str(arguments.domain)
    subject_env = dict(env)
    if arguments.dds_profile:
        profile = REPO / 'config' / 'fastdds_profile.xml'
        subject_env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    if arguments.subject == 'node':
        command = node_command(arguments.param)
    else:
        command = relay_command()
    with tempfile.TemporaryDirectory() as workdir:
        subject = ChildProcess(command, subject_env, Path(workdir) / 'subject.log', cwd=REPO,
                               name=f'the {arguments.subject}')
        try:
            subject.wait_for_output('ready:', 30.0)
            pid = subject.process.pid
            result_path = Path(workdir) / 'driver.json'
            driver = subprocess.Popen(
                [*module_command('driver'), '--subject', arguments.subject,
                 '--domain', str(arguments.domain), '--pid', str(pid),
                 '--depth', str(QOS_DEPTH), '--cpu-duration', str(arguments.seconds + 6),
                 '--windows', '2', '--rates', '1000', '--step-duration', '1',
                 '--flood-count', '1000', '--json', str(result_path)],
                env=env, cwd=REPO, stdout=subprocess.DEVNULL)
            time.sleep(5.0)   # discovery, the driver's warm-up
            before, start = thread_counters(pid), time.monotonic()
            time.sleep(arguments.seconds)
            after, seconds = thread_counters(pid), time.monotonic() - start
            if driver.wait(120.0) != 0:
                raise SystemExit(f'driver.py failed (exit {driver.returncode})')
        finally:
            subject.interrupt(10.0)
            subject.close()
        results = json.loads(result_path.read_text())
    print(f'{"thread":24s} {"CPU %":>6s} {"slices/s":>9s} {"slept/s":>8s} {"preempted/s":>12s} '
          f'{"us/slice":>9s} {"wake-ups/sample":>15s}')
    for name, (run_ns, slices, voluntary, involuntary) in after.items():
        if name not in before:
            continue
        d_run, d_slices, d_voluntary, d_involuntary = (
            b - a for a, b in zip(before[name], (run_ns, slices, voluntary, involuntary)))
        if d_run / seconds / 1e7 >= 0.05:
            print(f'{name:24s} {d_run / seconds / 1e7:6.2f} {d_slices / seconds:9.0f} '
                  f'{d_voluntary / seconds:8.0f} {d_involuntary / seconds:12.0f} '
                  f'{d_run / 1e3 / max(1, d_slices):9.1f} '
                  f'{d_voluntary / seconds / 1000.0:15.2f}')
    windows = results['windows']
    print('driver, per window: subject CPU %',
          [round(w['subject_cpu_percent'], 1) for w in windows],
          'latency p99 ms', [round(w['p99_us'] / 1e3, 3) for w in windows],
          'own send lateness p99 ms', [round(w['send_late_p99_us'] / 1e3, 3) for w in windows])


if __name__ == '__main__':
    main()
