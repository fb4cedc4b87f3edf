# SPDX-License-Identifier: Apache-2.0
"""
The replay beside rosbags' own reading of the same log, in one run: CPU seconds and ratios.

Issue 32's comparison. The log is ``tools/scale_logs.py``'s (three joints at 1 kHz on
``/joint_states``, zstd MCAP chunks, written by rosbags; 300,000 messages unless ``--messages``
says otherwise), written once into ``--log`` (kept, and reused when it is there) or a temporary
folder. Then, each in a process of its own and in alternating rounds (``--rounds``), three
subjects read it:

- ``raw``: rosbags' ``Reader.messages()``, the raw CDR bytes of every message, nothing else;
- ``deserialize``: the same, each message deserialized with rosbags' Jazzy typestore;
- ``replay``: ``ujoint_ros.replay.main`` on the log, writing its MCAP (``--quiet``).

Each subject times its own work with ``time.process_time`` (the process's CPU seconds, after its
imports) and the whole process is timed by its ``rusage`` (imports included). The line printed
per subject gives the median over the rounds; the ratios are replay's rate over raw's (the
issue's figure: 0.5 or more is the target) and over deserialize's, computed within each round
and then the median taken, so that a busy moment of the machine weighs on both sides alike::

    .venv/bin/python benchmarks/replay_speed.py --log /tmp/replay_speed_300k --rounds 3

``--profile FILE`` also runs the replay once under cProfile and writes its statistics to FILE
(``python -m pstats FILE``); ``--json`` prints the figures as one JSON object instead.
"""

import argparse
import json
import os
from pathlib import Path
import resource
import statistics
import subprocess
import sys
import tempfile

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: The body of each subject's process: it prints (messages, CPU seconds of its work).
RAW = """
import sys, time
from rosbags.rosbag2 import Reader
started = time.process_time()
count = 0
with Reader(sys.argv[1]) as reader:
    for _connection, _timestamp, _raw in reader.messages():
        count += 1
print(count, time.process_time() - started)
"""
DESERIALIZE = """
import sys, time
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
typestore = get_typestore(Stores.ROS2_JAZZY)
deserialize = typestore.deserialize_cdr
started = time.process_time()
count = 0
with Reader(sys.argv[1]) as reader:
    for connection, _timestamp, raw in reader.messages():
        deserialize(raw, connection.msgtype)
        count += 1
print(count, time.process_time() - started)
"""
REPLAY = """
import sys, time
from ujoint_ros import replay
started = time.process_time()
status = replay.main([sys.argv[1], '-o', sys.argv[2], '--force', '--params-file', sys.argv[3],
                      '--quiet'])
assert status == 0, status
print(int(sys.argv[4]), time.process_time() - started)
"""
PROFILE = """
import cProfile, sys
from ujoint_ros import replay
cProfile.run('replay.main([sys.argv[1], "-o", sys.argv[2], "--force", "--params-file", '
             'sys.argv[3], "--quiet"])', sys.argv[4])
"""
SUBJECTS = ('raw', 'deserialize', 'replay')


def make_log(path, messages):
    """Write the scale log at ``path`` (a rosbag2 directory) and its parameters file."""
    subprocess.run([sys.executable, str(ROOT / 'tools' / 'scale_logs.py'), str(path),
                    '--messages', str(messages)], check=True, capture_output=True)


def run_subject(subject, log, output, messages, trees):
    """Run one subject in a process of its own; return (work CPU s, process CPU s)."""
    script = {'raw': RAW, 'deserialize': DESERIALIZE}.get(subject, REPLAY)
    arguments = [str(log)]
    if script is REPLAY:
        arguments += [str(output), str(log.with_suffix('.yaml')), str(messages)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    tree = trees.get(subject, ROOT)
    done = subprocess.run([sys.executable, '-c', script, *arguments], cwd=tree, check=True,
                          capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(tree)))
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    count, work = done.stdout.split()
    if int(count) != messages:
        raise RuntimeError(f'{subject} read {count} messages, not {messages}')
    process = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return float(work), process


def main(argv=None):
    """Write (or reuse) the log, run the three subjects in rounds, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--messages', type=int, default=300_000)
    parser.add_argument('--log', type=Path,
                        help='the rosbag2 directory of the log (written if missing, kept)')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--profile', type=Path, metavar='FILE',
                        help='also profile one replay (cProfile) into FILE')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--before', type=Path, metavar='TREE',
                        help='also run the replay of this source tree (e.g. `git archive '
                             'COMMIT | tar -x -C TREE`) as subject replay_before')
    args = parser.parse_args(argv)
    subjects = SUBJECTS + (('replay_before',) if args.before else ())
    trees = {'replay_before': args.before.resolve()} if args.before else {}
    with tempfile.TemporaryDirectory(prefix='ujoint_replay_speed_') as folder:
        log = args.log or Path(folder) / 'log'
        if not log.exists():
            make_log(log, args.messages)
        output = Path(folder) / 'out.mcap'
        work = {subject: [] for subject in subjects}
        whole = {subject: [] for subject in subjects}
        for round_ in range(args.rounds):
            # Alternate the order, so that neither side always runs first in a round.
            order = subjects if round_ % 2 == 0 else subjects[::-1]
            for subject in order:
                seconds, process = run_subject(subject, log, output, args.messages, trees)
                work[subject].append(seconds)
                whole[subject].append(process)
        if args.profile is not None:
            subprocess.run([sys.executable, '-c', PROFILE, str(log), str(output),
                            str(log.with_suffix('.yaml')), str(args.profile)], cwd=ROOT,
                           check=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    # Rate ratio replay / other = other's CPU / replay's CPU, round by round.
    ratios = {other: statistics.median(o / r for o, r in zip(work[other], work['replay']))
              for other in ('raw', 'deserialize')}
    if args.before:
        ratios['before'] = statistics.median(
            o / r for o, r in zip(work['raw'], work['replay_before']))
    figures = {
        'messages': args.messages, 'rounds': args.rounds,
        'work_cpu_s': {s: statistics.median(v) for s, v in work.items()},
        'process_cpu_s': {s: statistics.median(v) for s, v in whole.items()},
        'rate_msg_per_s': {s: args.messages / statistics.median(v) for s, v in work.items()},
        'replay_over_raw': ratios['raw'],
        'replay_over_raw_rounds': [o / r for o, r in zip(work['raw'], work['replay'])],
        'replay_over_deserialize': ratios['deserialize'],
        'load_average': os.getloadavg(),
    }
    if args.before:
        figures['replay_before_over_raw'] = ratios['before']
        figures['replay_before_over_raw_rounds'] = [
            o / r for o, r in zip(work['raw'], work['replay_before'])]
    if args.json:
        print(json.dumps(figures, indent=1))
        return 0
    print(f'{args.messages} messages, {args.rounds} rounds, load average '
          + ' '.join(f'{x:.2f}' for x in figures['load_average']))
    for subject in subjects:
        print(f'  {subject:<12} work {figures["work_cpu_s"][subject]:7.3f} CPU s '
              f'({figures["rate_msg_per_s"][subject]:9,.0f} msg/s), whole process '
              f'{figures["process_cpu_s"][subject]:7.3f} CPU s')
    rounds = ', '.join(f'{x:.3f}' for x in figures['replay_over_raw_rounds'])
    print(f'  replay / raw read {figures["replay_over_raw"]:.3f} (rounds {rounds}); '
          f'replay / read+deserialize {figures["replay_over_deserialize"]:.3f}')
    if args.before:
        rounds = ', '.join(f'{x:.3f}' for x in figures['replay_before_over_raw_rounds'])
        print(f'  replay_before / raw read {figures["replay_before_over_raw"]:.3f} '
              f'(rounds {rounds})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
