# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay LOG [LOG ...]``: many logs at once, in worker processes, one summary row each.

Each log is one call of :func:`ujoint_ros.replay_engine.replay_file` in a
``concurrent.futures.ProcessPoolExecutor`` worker (``-j N`` of them; one log never spans
workers), so what a log gives is what a replay of it alone gives. A log that fails (unreadable,
truncated, no input topic) fails alone: its row holds its one-line reason, the others go on,
and the exit status is 1. Ctrl-C (SIGINT to the command or to its process group, as a terminal
sends it) asks every running worker to stop after the block in progress; each finishes its
output as a valid MCAP with what it read, logs not yet started are left out, and the exit
status is 130.
"""

from concurrent.futures import as_completed, Future, ProcessPoolExecutor
import multiprocessing
import os
from pathlib import Path
import re
import signal
from types import FrameType
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from ujoint_ros.replay_engine import (default_output_path, failed_summary, OUTPUT_SUFFIX,
                                      replay_file, ReplaySettings)

#: The ``error`` of a log that an interruption left unstarted.
NOT_STARTED = 'interrupted before it started'

#: A path as the command line or a caller gives it.
PathLike = Union[str, 'os.PathLike[str]']
#: One worker's job: (input, output, keywords of replay_file).
Job = Tuple[str, str, Mapping[str, Any]]


def is_rosbag2_directory(path: PathLike) -> bool:
    """Return whether ``path`` is a rosbag2 directory (it holds a metadata.yaml)."""
    return (Path(path) / 'metadata.yaml').is_file()


def logs_in_folder(folder: PathLike) -> List[Path]:
    """
    Return the logs directly in ``folder``, sorted: ``.mcap`` files and rosbag2 directories.

    Outputs of this command (``*_ujoint.mcap``) are skipped.
    """
    found: List[Path] = []
    for child in sorted(Path(folder).iterdir()):
        if child.is_dir() and is_rosbag2_directory(child):
            found.append(child)
        elif (child.is_file() and child.suffix == '.mcap'
              and not child.name.endswith(OUTPUT_SUFFIX)):
            found.append(child)
    return found


def is_folder_of_logs(path: PathLike) -> bool:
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


def expand_logs(paths: Iterable[PathLike]) -> List[Path]:
    """
    Return the logs the command line names: files and rosbag2 directories as given, folders.

    A folder of logs (see :func:`logs_in_folder`) stands for the logs in it. Anything else
    (a missing path, a directory without logs) is kept as given, so that it fails in its row.
    Each log is listed once.
    """
    logs: List[Path] = []
    seen = set()
    for path in paths:
        for log in (logs_in_folder(path) if is_folder_of_logs(path) else [Path(path)]):
            key = os.path.realpath(log)
            if key not in seen:
                seen.add(key)
                logs.append(Path(log))
    return logs


def output_paths(logs: Sequence[Path], output_dir: Optional[PathLike],
                 output_format: str = 'mcap') -> List[Path]:
    """
    Return each log's output: ``<stem>_ujoint.mcap`` in ``output_dir`` (None: beside the log).

    ``<stem>_ujoint.parquet`` for the ``output_format`` 'parquet'. Raises ValueError if two
    logs would write the same file.
    """
    outputs: List[Path] = []
    for log in logs:
        beside = default_output_path(log, output_format)
        outputs.append(beside if output_dir is None else Path(output_dir) / beside.name)
    taken: Dict[str, Path] = {}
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
    def asked(cls) -> bool:
        return cls.requested


def _on_sigint(signum: int, frame: Optional[FrameType]) -> None:
    _Stop.requested = True


def _start_worker() -> None:
    signal.signal(signal.SIGINT, _on_sigint)


def replay_one(job: Job) -> Dict[str, Any]:
    """
    Replay one log in a worker; ``job`` is (input, output, keywords of replay_file).

    Returns the :func:`replay_file` dict; one that a SIGINT stopped says 'interrupted'.
    """
    log, output, options = job
    if _Stop.requested:
        return failed_summary(
            ReplaySettings(Path(log), Path(output)), NOT_STARTED, status='interrupted')
    return replay_file(log, output, stop=_Stop.asked, **options)


def replay_many(logs: Sequence[PathLike], outputs: Sequence[PathLike],
                options: Mapping[str, Any],
                jobs: int) -> Tuple[List[Dict[str, Any]], bool]:
    """
    Replay ``logs`` into ``outputs`` with ``jobs`` worker processes; return the rows in order.

    ``options`` are the keywords of :func:`replay_file` for every log. Returns (rows,
    interrupted). With ``jobs`` 1 the logs run one after the other in this process.
    """
    work = [(str(log), str(output), options) for log, output in zip(logs, outputs)]
    rows: List[Any] = [None] * len(work)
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
        futures: Dict[Future[Dict[str, Any]], int] = {}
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
                            os.kill(child.pid, signal.SIGINT)  # type: ignore[arg-type]  # started
                        except OSError:
                            pass
                    for future, k in futures.items():
                        if rows[k] is None and not future.cancelled():
                            rows[k] = _row_of(future, work[k])
        finally:
            signal.signal(signal.SIGINT, previous)
    for k, row in enumerate(rows):
        if row is None:
            log, output, _ = work[k]
            rows[k] = failed_summary(ReplaySettings(Path(log), Path(output)), NOT_STARTED,
                                     status='interrupted')
    return rows, interrupted or any(row['status'] == 'interrupted' for row in rows)


def _row_of(future: 'Future[Dict[str, Any]]', job: Job) -> Dict[str, Any]:
    """Return the row of a finished future; a worker that died gives a failed row."""
    try:
        return future.result()
    except Exception as error:  # noqa: B902 - a dead worker (BrokenProcessPool) or a bug
        log, output, _ = job
        reason = ' '.join(f'{log}: the worker failed: {type(error).__name__}: {error}'.split())
        return failed_summary(ReplaySettings(Path(log), Path(output)), reason)
