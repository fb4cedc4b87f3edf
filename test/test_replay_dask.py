# SPDX-License-Identifier: Apache-2.0
"""
Many logs on a Dask cluster (``ujoint_ros.replay_dask``): the rows and outputs of ``-j``.

The cluster is a ``distributed.LocalCluster`` of two worker processes on 127.0.0.1 (no
dashboard); the logs are fixtures copied into ``tmp_path`` beside a truncated copy, a file that
is no MCAP and a log none of whose inputs is answered. Each row must equal the row of the same
log replayed in this process (``replay_many`` with one job), and each output its messages,
read back with the mcap reader with CRCs checked.
"""

import json
import os
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

from log_helpers import messages, without_times, write_long_log
import pytest
from ujoint_ros import replay, replay_engine, replay_many, replay_summary

# Every test here starts a Dask cluster, or a scheduler and workers, of processes.
pytestmark = pytest.mark.slow
distributed = pytest.importorskip('distributed')
replay_dask = pytest.importorskip('ujoint_ros.replay_dask')
pq = pytest.importorskip('pyarrow.parquet')

FIXTURES = Path(__file__).resolve().parent / 'fixtures'
PARAMS = FIXTURES / 'constant_speed_30deg.yaml'
REPO = Path(__file__).resolve().parents[1]
LOGS = ('constant_speed_30deg', 'reversal_40deg', 'encoder_4096cpr', 'multi_joint_remap')


@pytest.fixture(scope='module')
def cluster():
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None, host='127.0.0.1') as local:
        yield local


def copy_logs(folder):
    """Copy the fixtures into ``folder`` beside a truncated copy and a non-MCAP file."""
    folder.mkdir(parents=True)
    for name in LOGS:
        shutil.copy(FIXTURES / f'{name}.mcap', folder)
    data = (FIXTURES / 'steep_60deg.mcap').read_bytes()
    (folder / 'cut.mcap').write_bytes(data[:len(data) // 2])
    (folder / 'notes.mcap').write_text('not a bag\n')
    return replay_many.expand_logs([folder])


def test_rows_and_outputs_on_the_cluster_are_those_of_one_process(tmp_path, cluster):
    logs = copy_logs(tmp_path / 'logs')
    options = {'params': PARAMS}
    here, there = tmp_path / 'here', tmp_path / 'there'
    here.mkdir()
    there.mkdir()
    local_rows, local_interrupted = replay_many.replay_many(
        logs, replay_many.output_paths(logs, here), options, jobs=1)
    rows, interrupted = replay_dask.replay_on_cluster(
        cluster.scheduler_address, logs, replay_many.output_paths(logs, there), options)
    assert not interrupted and not local_interrupted
    assert [without_times(row) for row in rows] == [without_times(row) for row in local_rows]
    statuses = {Path(row['input']).name: row['status'] for row in rows}
    assert statuses == {'constant_speed_30deg.mcap': 'ok', 'cut.mcap': 'failed',
                        'encoder_4096cpr.mcap': 'ok', 'multi_joint_remap.mcap': 'failed',
                        'notes.mcap': 'failed', 'reversal_40deg.mcap': 'ok'}
    for row, local in zip(rows, local_rows):
        if row['status'] == 'ok':
            assert Path(row['output']).parent == there
            assert messages(row['output']) == messages(local['output'])
            assert len(messages(row['output'])) == row['outputs'] > 0
        else:
            assert not Path(row['output']).exists()
    # The table the command prints is made of these rows: the same text but for the times.
    assert (replay_summary.table([dict(row, elapsed=0.0) for row in rows])
            == replay_summary.table([dict(row, elapsed=0.0) for row in local_rows]))


def test_an_open_client_is_used_and_left_open(tmp_path, cluster):
    logs = copy_logs(tmp_path / 'logs')[:1]
    with distributed.Client(cluster, set_as_default=False) as client:
        rows, _ = replay_dask.replay_on_cluster(None, logs, [tmp_path / 'out.mcap'],
                                                {'params': PARAMS}, client=client)
        assert client.status == 'running'
        assert replay_dask.workers(client) == 2
    assert rows[0]['status'] == 'ok' and rows[0]['answered'] == 200


def free_port():
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def test_an_unreachable_scheduler_is_one_line_naming_it():
    address = f'tcp://127.0.0.1:{free_port()}'   # nothing listens there
    with pytest.raises(replay_dask.ClusterError) as raised:
        replay_dask.connect(address, timeout=2.0)
    message = str(raised.value)
    assert address in message and 'cannot reach the Dask scheduler' in message
    assert '\n' not in message


def test_ctrl_c_stops_the_running_tasks_and_leaves_their_outputs_valid(tmp_path, cluster):
    """SIGINT to this process while two long replays run on the cluster's two workers."""
    folder = tmp_path / 'logs'
    folder.mkdir()
    count = 600_000
    for k in range(4):
        write_long_log(folder / f'long_{k}.mcap', count)
    logs = replay_many.expand_logs([folder])
    outputs = replay_many.output_paths(logs, None)

    def interrupt_once_running():
        # Both workers have opened their outputs: the first two replays are under way.
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and sum(o.exists() for o in outputs) < 2:
            time.sleep(0.05)
        # As Ctrl-C: to the main thread, so that its wait for the tasks is interrupted.
        signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)

    interrupter = threading.Thread(target=interrupt_once_running, daemon=True)
    previous = signal.getsignal(signal.SIGINT)
    interrupter.start()
    rows, interrupted = replay_dask.replay_on_cluster(cluster.scheduler_address, logs, outputs,
                                                      {'params': PARAMS})
    interrupter.join()
    assert signal.getsignal(signal.SIGINT) is previous   # given back
    assert interrupted
    stopped = [row for row in rows if row['status'] == 'interrupted' and row['messages']]
    not_started = [row for row in rows if row['error'] == replay_many.NOT_STARTED]
    # The replays running when Ctrl-C came stopped part-way; the others never read their log.
    assert len(stopped) + len(not_started) + sum(row['status'] == 'ok' for row in rows) == 4
    assert stopped, [row['status'] for row in rows]
    for row in stopped:
        assert 0 < row['answered'] < count
        assert len(messages(row['output'])) == row['outputs']   # a complete MCAP
    for row in not_started:
        assert not Path(row['output']).exists()


def run_main(capsys, *argv):
    code = replay.main([str(arg) for arg in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_the_command_on_the_cluster_prints_and_exits_as_with_jobs(tmp_path, capsys, cluster):
    logs = copy_logs(tmp_path / 'logs')
    for name in ('jobs', 'dask'):
        (tmp_path / name).mkdir()
    common = ['--params-file', PARAMS, '--format', 'parquet']
    code_jobs, out_jobs, err_jobs = run_main(capsys, tmp_path / 'logs', '-j', 2, '--output-dir',
                                             tmp_path / 'jobs', '--summary',
                                             tmp_path / 'jobs.json', *common)
    code_dask, out_dask, err_dask = run_main(capsys, tmp_path / 'logs', '--dask',
                                             cluster.scheduler_address, '--output-dir',
                                             tmp_path / 'dask', '--summary',
                                             tmp_path / 'dask.json', *common)
    assert code_dask == code_jobs == 1   # the bad logs fail alone, as with -j
    assert err_dask == err_jobs.replace(str(tmp_path / 'jobs'), str(tmp_path / 'dask'))
    table_rows = len(logs) + 1
    assert ([line.rsplit(None, 1)[0] for line in out_dask.splitlines()[:table_rows]]
            == [line.rsplit(None, 1)[0] for line in out_jobs.splitlines()[:table_rows]])
    assert out_dask.splitlines()[table_rows:-1] == out_jobs.splitlines()[table_rows:-1]
    assert f'on the Dask cluster at {cluster.scheduler_address} (2 workers)' in out_dask
    rows_jobs = json.loads((tmp_path / 'jobs.json').read_text())
    rows_dask = json.loads((tmp_path / 'dask.json').read_text())
    assert [without_times(row) for row in rows_dask] == [without_times(row) for row in rows_jobs]
    assert sorted(p.name for p in (tmp_path / 'dask').iterdir()) == sorted(
        p.name for p in (tmp_path / 'jobs').iterdir()) == [
        'constant_speed_30deg_ujoint.parquet', 'encoder_4096cpr_ujoint.parquet',
        'reversal_40deg_ujoint.parquet']
    for path in (tmp_path / 'dask').iterdir():
        assert pq.read_table(path).equals(pq.read_table(tmp_path / 'jobs' / path.name))


def test_the_command_names_an_unreachable_cluster_and_replays_nothing(tmp_path, capsys):
    address = f'tcp://127.0.0.1:{free_port()}'
    logs = copy_logs(tmp_path / 'logs')
    code, stdout, stderr = run_main(capsys, tmp_path / 'logs', '--dask', address)
    assert code == 1 and address in stderr and stdout == ''
    assert not any(replay_engine.default_output_path(log).exists() for log in logs)


def test_a_scheduler_and_workers_started_as_the_readme_says(tmp_path):
    """``dask scheduler`` and ``dask worker`` as processes on 127.0.0.1, then the command."""
    dask_command = Path(sys.executable).parent / 'dask'
    if not dask_command.is_file():
        pytest.skip(f'no dask command beside {sys.executable}')
    copy_logs(tmp_path / 'logs')
    (tmp_path / 'out').mkdir()
    scheduler_file = tmp_path / 'scheduler.json'
    environment = dict(os.environ, PYTHONPATH=str(REPO))
    started = []
    try:
        started.append(subprocess.Popen(
            [dask_command, 'scheduler', '--host', '127.0.0.1', '--port', '0',
             '--no-dashboard', '--scheduler-file', scheduler_file], cwd=tmp_path,
            env=environment, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 60.0
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:')
        started.append(subprocess.Popen(
            [dask_command, 'worker', address, '--host', '127.0.0.1', '--nworkers', '2',
             '--nthreads', '1', '--no-dashboard', '--death-timeout', '60'], cwd=tmp_path,
            env=environment, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with distributed.Client(address, set_as_default=False, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        done = subprocess.run(
            [sys.executable, '-m', 'ujoint_ros.replay', tmp_path / 'logs', '--dask', address,
             '--output-dir', tmp_path / 'out', '--params-file', PARAMS,
             '--summary', tmp_path / 's.json'],
            cwd=REPO, env=environment, capture_output=True, text=True, timeout=300)
    finally:
        for process in reversed(started):
            process.terminate()
        for process in reversed(started):
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    assert done.returncode == 1, done.stderr   # the three bad logs
    assert f'on the Dask cluster at {address} (2 workers)' in done.stdout
    rows = json.loads((tmp_path / 's.json').read_text())
    assert [row['status'] for row in rows].count('ok') == 3
    for row in rows:
        if row['status'] == 'ok':
            assert len(messages(row['output'])) == row['outputs'] > 0


def test_ctrl_c_to_the_command_on_the_cluster_exits_130_with_the_summary(tmp_path, cluster):
    folder = tmp_path / 'logs'
    folder.mkdir()
    for k in range(3):
        write_long_log(folder / f'long_{k}.mcap', 600_000)
    outputs = replay_many.output_paths(replay_many.expand_logs([folder]), None)
    command = subprocess.Popen(
        [sys.executable, '-m', 'ujoint_ros.replay', folder, '--dask', cluster.scheduler_address,
         '--params-file', PARAMS, '--summary', tmp_path / 's.json'],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and sum(o.exists() for o in outputs) < 2:
            time.sleep(0.05)
        command.send_signal(signal.SIGINT)
        stdout, stderr = command.communicate(timeout=120)
    finally:
        if command.poll() is None:
            command.kill()
            command.wait()
    assert command.returncode == 130, stderr
    assert 'interrupted; every output written is complete' in stderr
    assert 'long_0.mcap' in stdout and 'interrupted' in stdout   # the table is printed
    rows = json.loads((tmp_path / 's.json').read_text())
    assert [row['status'] for row in rows].count('interrupted') >= 2
    for row in rows:
        if Path(row['output']).exists():
            assert len(messages(row['output'])) == row['outputs']
