# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay LOG [LOG ...] --dask ADDRESS``: many logs on an existing Dask cluster.

Each log is one task, :func:`ujoint_ros.replay_engine.replay_file` on one worker, submitted
through ``distributed.Client(ADDRESS)``; the rows come back in the order of the logs, the same rows
``-j N`` gives (:func:`ujoint_ros.replay_many.replay_many`), so the summary table, the
``--summary`` file and the exit status are the same. Nothing of ours schedules, queues or
retries: the cluster does (a task whose worker dies is retried by Dask's own rules, and a
task that still fails gives a failed row naming the log).

The paths are made absolute here and must be visible to every worker under the same names (a
shared file system); each worker needs this package installed.

Ctrl-C (SIGINT to the command) sets a ``distributed.Event`` that every task asks between blocks
of messages, at most every :data:`STOP_POLL_S` seconds: running replays stop at their next
block and finish their outputs as valid files; tasks not started yet return 'interrupted
before it started' without reading their log. The command waits for them, prints the summary
and exits with 130; a second Ctrl-C while it waits is ignored, as with ``-j``.
"""

import os
from pathlib import Path
import signal
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple
import uuid

from ujoint_ros.replay_engine import failed_summary, replay_file, ReplaySettings
from ujoint_ros.replay_many import NOT_STARTED

#: Seconds between two questions of a running task to the scheduler: has Ctrl-C been pressed?
STOP_POLL_S = 0.5
#: Seconds to wait for the scheduler when connecting (a scheduler answers in milliseconds; a
#: wrong address should not keep the command for long).
CONNECT_TIMEOUT_S = 10.0


class ClusterError(Exception):
    """The cluster cannot be reached; one line, naming its address."""


class _ClusterStop:
    """
    The ``stop`` of a replay on a worker: whether the command's Ctrl-C event is set.

    Pickled by name only; the ``distributed.Event`` is looked up on the worker, through its
    own client, and asked at most every :data:`STOP_POLL_S` seconds (a round trip to the
    scheduler each time).
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._event: Any = None
        self._asked = -float('inf')
        self._set = False

    def __getstate__(self) -> Dict[str, str]:
        return {'name': self.name}

    def __setstate__(self, state: Dict[str, str]) -> None:
        self.__init__(state['name'])  # type: ignore[misc]  # no subclass: this very class

    def __call__(self) -> bool:
        if self._set:
            return True
        now = time.monotonic()
        if now - self._asked >= STOP_POLL_S:
            self._asked = now
            if self._event is None:
                from distributed import Event
                self._event = Event(self.name)
            self._set = self._event.is_set()
        return self._set


def replay_on_worker(log: str, output: str, options: Dict, stop_event: str) -> Dict:
    """
    Replay one log on a Dask worker: :func:`replay_file` with the command's Ctrl-C as ``stop``.

    Returns the replay_file dict; 'interrupted before it started' if Ctrl-C came first.
    """
    stop = _ClusterStop(stop_event)
    if stop():
        return failed_summary(
            ReplaySettings(Path(log), Path(output)), NOT_STARTED, status='interrupted')
    return replay_file(log, output, stop=stop, **options)


def _portable(options: Dict) -> Dict:
    """Return the keywords of replay_file with paths absolute and as str, for other hosts."""
    return {key: (os.path.abspath(value) if isinstance(value, Path) else value)
            for key, value in options.items()}


def connect(address: str, timeout: float = CONNECT_TIMEOUT_S) -> Any:
    """Return a ``distributed.Client`` of the scheduler at ``address``, or raise ClusterError."""
    try:
        from distributed import Client
    except ImportError as error:
        raise ClusterError(f'--dask {address}: Dask distributed is not installed here '
                           f'({error}); pip install dask distributed') from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        reason = ' '.join(str(error).split()) or type(error).__name__
        raise ClusterError(f'--dask {address}: cannot reach the Dask scheduler: '
                           f'{reason}') from None


def replay_on_cluster(address: str, logs: Sequence[Any], outputs: Sequence[Any], options: Dict,
                      client: Any = None) -> Tuple[List[Dict], bool]:
    """
    Replay ``logs`` into ``outputs`` on the Dask cluster at ``address``; (rows, interrupted).

    ``options`` are the keywords of :func:`replay_file` for every log; ``client`` an open
    ``distributed.Client`` to use instead of connecting to ``address`` (it is left open).
    The rows are in the order of ``logs``, as :func:`ujoint_ros.replay_many.replay_many`
    returns them; ``interrupted`` tells a Ctrl-C or a row that says 'interrupted'. Raises
    ClusterError if the scheduler cannot be reached.
    """
    own_client = client is None
    if own_client:
        client = connect(address)
    try:
        return _run(client, logs, outputs, _portable(options))
    finally:
        if own_client:
            client.close()


def _run(client: Any, logs: Sequence[Any], outputs: Sequence[Any],
         options: Dict) -> Tuple[List[Dict], bool]:
    from distributed import as_completed, Event
    work = [(os.path.abspath(log), os.path.abspath(output)) for log, output in zip(logs, outputs)]
    stop_name = f'ujoint_replay-stop-{uuid.uuid4().hex}'
    stop_event = Event(stop_name, client=client)
    futures = {client.submit(replay_on_worker, log, output, options, stop_name, pure=False,
                             key=f'ujoint_replay-{Path(log).name}-{uuid.uuid4().hex}'): k
               for k, (log, output) in enumerate(work)}
    rows: List[Optional[Dict]] = [None] * len(work)
    interrupted = False
    previous = signal.getsignal(signal.SIGINT)
    try:
        try:
            for future in as_completed(futures, loop=client.loop):
                k = futures[future]
                rows[k] = _row_of(future, work[k])
        except KeyboardInterrupt:
            interrupted = True
            # Finishing the outputs comes first now: a second Ctrl-C is ignored. The tasks see
            # the event between blocks, finish their outputs and return their rows.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            stop_event.set()
            for future, k in futures.items():
                if rows[k] is None:
                    rows[k] = _row_of(future, work[k])
    finally:
        signal.signal(signal.SIGINT, previous)
        stop_event.clear()
    # Every row is set: each future's row is taken above, also after a Ctrl-C.
    return rows, interrupted or any(  # type: ignore[return-value]
        row['status'] == 'interrupted' for row in rows)  # type: ignore[index]


def _row_of(future: Any, job: Tuple[str, str]) -> Dict:
    """Return a finished task's row; a task that failed (its worker died) gives a failed row."""
    try:
        return future.result()  # type: ignore[no-any-return]  # distributed: untyped here
    except Exception as error:  # noqa: B902 - KilledWorker, a lost scheduler, or a bug
        log, output = job
        reason = ' '.join(f'{log}: the Dask task failed: {type(error).__name__}: '
                          f'{error}'.split())
        return failed_summary(ReplaySettings(Path(log), Path(output)), reason)


def workers(client: Any) -> int:
    """Return the number of workers the cluster has now."""
    return len(client.scheduler_info().get('workers', {}))
