# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay LOG [LOG ...]``: many logs at once, in worker processes, one summary row each.

Each log is one call of :func:`ujoint_ros.replay.replay_file` in a
``concurrent.futures.ProcessPoolExecutor`` worker (``-j N`` of them; one log never spans
workers), so what a log gives is what a replay of it alone gives. A log that fails (unreadable,
truncated, no input topic) fails alone: its row holds its one-line reason, the others go on,
and the exit status is 1. Ctrl-C (SIGINT to the command or to its process group, as a terminal
sends it) asks every running worker to stop after the block in progress; each finishes its
output as a valid MCAP with what it read, logs not yet started are left out, and the exit
status is 130.
"""

from concurrent.futures import as_completed, ProcessPoolExecutor
import csv
import json
import math
import multiprocessing
import os
from pathlib import Path
import re
import signal

from ujoint_ros.pipeline import DROP_REASONS, REPAIR_REASONS

#: An output this command wrote; a folder scan skips these, so that a second run over the same
#: folder does not take the first run's outputs for logs.
OUTPUT_SUFFIX = '_ujoint.mcap'
NOT_STARTED = 'interrupted before it started'
PEAKS = ('input_torque', 'output_torque', 'cross_moment', 'input_shaft_moment',
         'output_shaft_moment')
#: Columns of the --summary CSV, in order; the drops and repairs get one column per reason.
CSV_COLUMNS = (
    ['input', 'output', 'status', 'error', 'input_topic', 'messages', 'inputs', 'answered',
     'outputs', 'copied', 'dropped']
    + [f'drop_{reason}' for reason in DROP_REASONS]
    + ['repaired'] + [f'repair_{reason}' for reason in REPAIR_REASONS]
    + ['ratio_min', 'ratio_max', 'cos_a', 'inv_cos_a', 'shaft_angle']
    + [f'peak_{name}' for name in PEAKS] + ['elapsed'])


def is_rosbag2_directory(path):
    """Return whether ``path`` is a rosbag2 directory (it holds a metadata.yaml)."""
    return (Path(path) / 'metadata.yaml').is_file()


def logs_in_folder(folder):
    """
    Return the logs directly in ``folder``, sorted: ``.mcap`` files and rosbag2 directories.

    Outputs of this command (``*_ujoint.mcap``) are skipped.
    """
    found = []
    for child in sorted(Path(folder).iterdir()):
        if child.is_dir() and is_rosbag2_directory(child):
            found.append(child)
        elif (child.is_file() and child.suffix == '.mcap'
              and not child.name.endswith(OUTPUT_SUFFIX)):
            found.append(child)
    return found


def is_folder_of_logs(path):
    """
    Return whether ``path`` is a directory holding logs rather than one rosbag2 log.

    A directory holding ``<its name>_<N>.mcap`` is a rosbag2 log even without its
    metadata.yaml (rosbag2 names its files so, and writes the metadata last): it stays one log,
    whose replay then says what is missing.
    """
    path = Path(path)
    if not path.is_dir() or is_rosbag2_directory(path):
        return False
    rosbag2_file = re.compile(re.escape(path.name) + r'_\d+\.mcap')
    logs = logs_in_folder(path)
    return bool(logs) and not any(rosbag2_file.fullmatch(log.name) for log in logs)


def expand_logs(paths):
    """
    Return the logs the command line names: files and rosbag2 directories as given, folders.

    A folder of logs (see :func:`logs_in_folder`) stands for the logs in it. Anything else
    (a missing path, a directory without logs) is kept as given, so that it fails in its row.
    Each log is listed once.
    """
    logs, seen = [], set()
    for path in paths:
        for log in (logs_in_folder(path) if is_folder_of_logs(path) else [Path(path)]):
            key = os.path.realpath(log)
            if key not in seen:
                seen.add(key)
                logs.append(Path(log))
    return logs


def output_paths(logs, output_dir):
    """
    Return each log's output: ``<stem>_ujoint.mcap`` in ``output_dir`` (None: beside the log).

    Raises ValueError if two logs would write the same file.
    """
    from ujoint_ros.replay import default_output_path
    outputs = []
    for log in logs:
        beside = default_output_path(log)
        outputs.append(beside if output_dir is None else Path(output_dir) / beside.name)
    taken = {}
    for log, output in zip(logs, outputs):
        key = os.path.abspath(output)
        if key in taken:
            raise ValueError(f'{taken[key]} and {log} would both write {output}; give them '
                             'different names or replay them into different --output-dir')
        taken[key] = log
    return outputs


# -- the workers ----------------------------------------------------------------------------

class _Stop:
    """
    A SIGINT in a worker only sets ``requested``.

    The replay in progress asks it between blocks and stops there (never half-way through
    opening or finishing its output); logs not started yet are not started.
    """

    requested = False

    @classmethod
    def asked(cls):
        return cls.requested


def _on_sigint(signum, frame):
    _Stop.requested = True


def _start_worker():
    signal.signal(signal.SIGINT, _on_sigint)


def replay_one(job):
    """
    Replay one log in a worker; ``job`` is (input, output, keywords of replay_file).

    Returns the :func:`replay_file` dict; one that a SIGINT stopped says 'interrupted'.
    """
    from ujoint_ros.replay import failed_summary, replay_file, ReplaySettings
    log, output, options = job
    if _Stop.requested:
        return failed_summary(ReplaySettings(Path(log), Path(output)), NOT_STARTED,
                              status='interrupted')
    return replay_file(log, output, stop=_Stop.asked, **options)


def replay_many(logs, outputs, options, jobs):
    """
    Replay ``logs`` into ``outputs`` with ``jobs`` worker processes; return the rows in order.

    ``options`` are the keywords of :func:`replay_file` for every log. Returns (rows,
    interrupted). With ``jobs`` 1 the logs run one after the other in this process.
    """
    work = [(str(log), str(output), options) for log, output in zip(logs, outputs)]
    rows = [None] * len(work)
    interrupted = False
    if jobs <= 1 or len(work) <= 1:
        # In this process, as a worker would: Ctrl-C stops the replay between blocks.
        previous = signal.signal(signal.SIGINT, _on_sigint)
        try:
            for k, job in enumerate(work):
                rows[k] = replay_one(job)
                if _Stop.requested:
                    break
        finally:
            signal.signal(signal.SIGINT, previous)
            _Stop.requested = False
    else:
        previous = signal.getsignal(signal.SIGINT)
        futures = {}
        try:
            with ProcessPoolExecutor(max_workers=min(jobs, len(work)),
                                     initializer=_start_worker) as pool:
                try:
                    for k, job in enumerate(work):
                        futures[pool.submit(replay_one, job)] = k
                    for future in as_completed(futures):
                        rows[futures[future]] = _row_of(future, work[futures[future]])
                except KeyboardInterrupt:
                    interrupted = True
                    # Finishing the outputs comes first now: a second Ctrl-C is ignored.
                    signal.signal(signal.SIGINT, signal.SIG_IGN)
                    for future in futures:
                        future.cancel()
                    # The pool's workers are this process's children (the command has no
                    # others); a SIGINT of the command alone reaches them so.
                    for child in multiprocessing.active_children():
                        try:
                            os.kill(child.pid, signal.SIGINT)
                        except OSError:
                            pass
                    for future, k in futures.items():
                        if rows[k] is None and not future.cancelled():
                            rows[k] = _row_of(future, work[k])
        finally:
            signal.signal(signal.SIGINT, previous)
    from ujoint_ros.replay import failed_summary, ReplaySettings
    for k, row in enumerate(rows):
        if row is None:
            log, output, _ = work[k]
            rows[k] = failed_summary(ReplaySettings(Path(log), Path(output)), NOT_STARTED,
                                     status='interrupted')
    return rows, interrupted or any(row['status'] == 'interrupted' for row in rows)


def _row_of(future, job):
    """Return the row of a finished future; a worker that died gives a failed row."""
    from ujoint_ros.replay import failed_summary, ReplaySettings
    try:
        return future.result()
    except Exception as error:  # noqa: B902 - a dead worker (BrokenProcessPool) or a bug
        log, output, _ = job
        reason = ' '.join(f'{log}: the worker failed: {type(error).__name__}: {error}'.split())
        return failed_summary(ReplaySettings(Path(log), Path(output)), reason)


# -- the summary ----------------------------------------------------------------------------

def _reasons(counts):
    total = sum(counts.values())
    if not total:
        return '0'
    return f'{total} (' + ', '.join(f'{reason} {n}' for reason, n in counts.items()) + ')'


def _number(value, spec):
    return '-' if value is None else format(value, spec)


def table(rows):
    """Return the summary table as text: a header line, then one line per log."""
    header = ('log', 'status', 'messages', 'answered', 'dropped', 'repaired',
              'w2/w1 min', 'cos a', 'w2/w1 max', '1/cos a', 'peak |T1|', 'peak |T2|',
              'time s')
    lines = [header]
    for row in rows:
        peaks = row['peaks']
        lines.append((
            Path(row['input']).name, row['status'], str(row['messages']), str(row['answered']),
            _reasons(row['drops']), _reasons(row['repairs']),
            _number(row['ratio_min'], '.6f'), _number(row['cos_a'], '.6f'),
            _number(row['ratio_max'], '.6f'), _number(row['inv_cos_a'], '.6f'),
            _number(peaks.get('input_torque'), '.4g'), _number(peaks.get('output_torque'), '.4g'),
            f'{row["elapsed"]:.2f}'))
    widths = [max(len(line[k]) for line in lines) for k in range(len(header))]
    text = ['  '.join(cell.ljust(width) for cell, width in zip(line, widths)).rstrip()
            for line in lines]
    for row in rows:
        if row['error']:
            text.append(f'{Path(row["input"]).name}: {row["error"]}')
    done = sum(row['status'] == 'ok' for row in rows)
    total = sum(row['messages'] for row in rows)
    text.append(f'{done} of {len(rows)} logs replayed without a problem; {total} messages read')
    return '\n'.join(text)


def csv_row(row):
    """Return one row of the --summary CSV as {column: value}."""
    flat = {name: row.get(name) for name in CSV_COLUMNS if name in row}
    flat['dropped'] = sum(row['drops'].values())
    flat['repaired'] = sum(row['repairs'].values())
    for reason in DROP_REASONS:
        flat[f'drop_{reason}'] = row['drops'].get(reason, 0)
    for reason in REPAIR_REASONS:
        flat[f'repair_{reason}'] = row['repairs'].get(reason, 0)
    for name in PEAKS:
        flat[f'peak_{name}'] = row['peaks'].get(name)
    return {name: ('' if flat.get(name) is None else flat[name]) for name in CSV_COLUMNS}


def write_summary(path, rows):
    """Write the rows to ``path``: CSV for ``.csv``, JSON (a list of the dicts) for ``.json``."""
    path = Path(path)
    if path.suffix.lower() == '.csv':
        with open(path, 'w', newline='') as stream:
            writer = csv.DictWriter(stream, fieldnames=CSV_COLUMNS)
            writer.writeheader()
            writer.writerows(csv_row(row) for row in rows)
    else:
        with open(path, 'w') as stream:
            json.dump([_finite(row) for row in rows], stream, indent=1)
            stream.write('\n')


def _finite(value):
    """Return ``value`` with non-finite floats as None, which JSON has no number for."""
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_finite(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summary_format(path):
    """Return 'csv' or 'json' for a --summary path, or raise ValueError."""
    suffix = Path(path).suffix.lower()
    if suffix not in ('.csv', '.json'):
        raise ValueError(f'--summary {path}: the file name must end in .csv or .json')
    return suffix[1:]
