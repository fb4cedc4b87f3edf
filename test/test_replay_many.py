# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay LOG [LOG ...]``, ``-j``, ``--summary``, ``--compression``, and ``replay_file``.

The logs are the recorded fixtures of ``test/fixtures`` copied into ``tmp_path``, beside a
truncated copy and a file that is no MCAP. A replay of many logs must give, log by log, what
the replay of that log alone gives (the same messages, read back with the mcap reader with
CRCs); the summary rows must say what the outputs hold (counted with the mcap reader). Outputs
of each compression are read back with rosbags, mcap-ros2-support and the mcap reader.
"""

import csv
import json
import os
from pathlib import Path
import pickle
import shutil
import signal
import subprocess
import sys
import time

from log_helpers import messages, without_times, write_long_log
from mcap.reader import make_reader
import numpy as np
import pytest
from replay_helpers import assert_three_decoders_agree, plain_fields, read_with_mcap_ros2
from rosbags.highlevel import AnyReader
from ujoint_ros import replay, replay_many
from ujoint_ros.bag import BagReader
from ujoint_ros.replay import replay_file
from ujoint_ros.topics import OUTPUT_NAMES

FIXTURES = Path(__file__).resolve().parent / 'fixtures'
PARAMS = FIXTURES / 'constant_speed_30deg.yaml'
GOOD = ('constant_speed_30deg', 'reversal_40deg', 'encoder_4096cpr')
#: A log none of whose inputs the default parameters answer (input_joint '' and three joints):
#: it fails alone with the reason, and its row keeps the counts of what was dropped.
UNANSWERED = 'multi_joint_remap'
REPO = Path(__file__).resolve().parents[1]


def copy_logs(folder, names=GOOD + (UNANSWERED,), bad=True):
    """Copy fixtures into ``folder``; with ``bad`` also a truncated copy and a non-MCAP file."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        shutil.copy(FIXTURES / f'{name}.mcap', folder / f'{name}.mcap')
    if bad:
        data = (FIXTURES / 'steep_60deg.mcap').read_bytes()
        (folder / 'cut.mcap').write_bytes(data[:len(data) // 2])
        (folder / 'notes.mcap').write_text('not a bag\n')
    return folder


def run_main(capsys, *argv):
    code = replay.main([str(arg) for arg in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_many_logs_each_give_what_they_give_alone_and_a_bad_one_fails_alone(tmp_path, capsys):
    logs = copy_logs(tmp_path / 'logs')
    out = tmp_path / 'out'
    out.mkdir()
    code, stdout, stderr = run_main(capsys, logs, '--output-dir', out, '-j', 2,
                                    '--params-file', PARAMS, '--summary', tmp_path / 's.json')
    assert code == 1, stderr
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler   # given back
    rows = {Path(row['input']).stem: row for row in json.loads((tmp_path / 's.json').read_text())}
    assert sorted(rows) == sorted(GOOD + (UNANSWERED, 'cut', 'notes'))
    for name in ('cut', 'notes', UNANSWERED):
        assert rows[name]['status'] == 'failed'
        assert str(logs / f'{name}.mcap') in rows[name]['error']
        assert '\n' not in rows[name]['error']
        assert f'{name}.mcap' in stdout   # its row and its reason in the table
        assert not (out / f'{name}_ujoint.mcap').exists()
    # stderr: one line per failed log, and the exit status says so.
    assert sorted(line.split(': ')[1] for line in stderr.splitlines()) == sorted(
        str(logs / f'{name}.mcap') for name in ('cut', 'notes', UNANSWERED))
    for name in GOOD:
        row = rows[name]
        assert row['status'] == 'ok' and row['error'] is None
        alone = tmp_path / 'alone' / name
        alone.mkdir(parents=True)
        assert run_main(capsys, logs / f'{name}.mcap', '--output-dir', alone,
                        '--params-file', PARAMS)[0] == 0
        assert messages(out / f'{name}_ujoint.mcap') == messages(alone / f'{name}_ujoint.mcap')
        with BagReader(logs / f'{name}.mcap') as bag:
            assert row['messages'] == bag.topics()[row['input_topic']].message_count
        assert row['outputs'] == len(messages(out / f'{name}_ujoint.mcap'))
        assert f'{name}.mcap' in stdout
    assert rows[UNANSWERED]['answered'] == 0   # input_joint '' and three joints
    assert rows[UNANSWERED]['drops'] == {'not_single_joint': 160}
    assert 'set input_joint to one of:' in rows[UNANSWERED]['error']
    assert rows['encoder_4096cpr']['drops'] == {'warmup': 1}   # positions only: warm-up


def test_summary_csv_has_one_row_per_log_with_reasons_as_columns(tmp_path, capsys):
    logs = copy_logs(tmp_path / 'logs', names=(GOOD[2], UNANSWERED))
    code, _, stderr = run_main(capsys, *sorted(logs.iterdir()), '-j', 1, '--quiet',
                               '--params-file', PARAMS, '--summary', tmp_path / 's.csv')
    assert code == 1, stderr
    with open(tmp_path / 's.csv', newline='') as stream:
        rows = {Path(row['input']).stem: row for row in csv.DictReader(stream)}
    assert sorted(rows) == ['cut', 'encoder_4096cpr', 'multi_joint_remap', 'notes']
    assert rows['multi_joint_remap']['drop_not_single_joint'] == '160'
    assert rows['multi_joint_remap']['dropped'] == '160'
    assert rows['encoder_4096cpr']['drop_warmup'] == '1'
    assert rows['notes']['status'] == 'failed' and 'not an MCAP file' in rows['notes']['error']
    output = Path(rows['encoder_4096cpr']['output'])
    assert int(rows['encoder_4096cpr']['outputs']) == len(messages(output))
    assert float(rows['encoder_4096cpr']['cos_a']) == pytest.approx(np.cos(np.radians(30.0)))


def test_folder_scan_skips_outputs_and_one_output_for_many_is_a_usage_error(tmp_path, capsys):
    logs = copy_logs(tmp_path / 'logs', names=GOOD[:2], bad=False)
    assert run_main(capsys, logs, '--params-file', PARAMS, '--quiet')[0] == 0
    assert sorted(p.name for p in replay_many.logs_in_folder(logs)) == [
        f'{name}.mcap' for name in sorted(GOOD[:2])]
    assert (logs / f'{GOOD[0]}_ujoint.mcap').exists()
    code, _, stderr = run_main(capsys, logs, '-o', tmp_path / 'x.mcap')
    assert code == 2 and '--output-dir' in stderr
    code, _, stderr = run_main(capsys, logs, '--summary', tmp_path / 'x.txt')
    assert code == 2 and '.csv or .json' in stderr


def test_jobs_default_to_the_cpu_count():
    assert replay.build_parser().parse_args(['x.mcap']).jobs == os.cpu_count()


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_each_compression_decodes_identically_in_three_readers(tmp_path, capsys, compression):
    log = FIXTURES / 'startup_braking_30deg.mcap'
    params = FIXTURES / 'startup_braking_30deg.yaml'
    plain_out = tmp_path / 'plain.mcap'
    out = tmp_path / f'{compression}.mcap'
    assert run_main(capsys, log, '-o', plain_out, '--params-file', params,
                    '--compression', 'none')[0] == 0
    assert run_main(capsys, log, '-o', out, '--params-file', params,
                    '--compression', compression, '--chunk-size', 4096)[0] == 0
    with open(out, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) > 1   # --chunk-size was taken
    assert {c.compression for c in chunks} == {'' if compression == 'none' else compression}
    # The mcap reader (CRCs) and mcap-ros2-support agree with rosbags, message by message...
    assert_three_decoders_agree(out)
    # ...and every reader finds in it what it finds in the uncompressed one.
    assert messages(out) == messages(plain_out)
    assert read_with_mcap_ros2(out) == read_with_mcap_ros2(plain_out)
    with AnyReader([out]) as reader, AnyReader([plain_out]) as plain:
        decoded = [(c.topic, t, plain_fields(reader.deserialize(raw, c.msgtype)))
                   for c, t, raw in reader.messages()]
        assert decoded == [(c.topic, t, plain_fields(plain.deserialize(raw, c.msgtype)))
                           for c, t, raw in plain.messages()]
    assert len(decoded) == 200 * len(OUTPUT_NAMES)   # 200 inputs, each answered on every output


def test_the_default_compression_is_zstd(tmp_path, capsys):
    out = tmp_path / 'out.mcap'
    assert run_main(capsys, FIXTURES / 'steep_60deg.mcap', '-o', out, '--quiet')[0] == 0
    with open(out, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert chunks and {c.compression for c in chunks} == {'zstd'}


def test_replay_file_returns_a_plain_picklable_summary_and_fails_softly(tmp_path):
    log = FIXTURES / 'reversal_40deg.mcap'
    row = replay_file(log, tmp_path / 'out.mcap', FIXTURES / 'reversal_40deg.yaml')
    assert pickle.loads(pickle.dumps(row)) == row
    assert json.loads(json.dumps(row)) == row   # plain values only
    assert row['status'] == 'ok' and row['messages'] == 200 and row['answered'] == 200
    assert row['outputs'] == len(messages(tmp_path / 'out.mcap'))
    assert row['ratio_min'] >= row['cos_a'] - 1e-12 and row['ratio_max'] <= row['inv_cos_a']
    bad = replay_file(tmp_path / 'missing.mcap', tmp_path / 'missing_out.mcap')
    assert bad['status'] == 'failed' and 'missing.mcap' in bad['error']
    assert not (tmp_path / 'missing_out.mcap').exists()
    again = replay_file(log, tmp_path / 'out.mcap', FIXTURES / 'reversal_40deg.yaml')
    assert again['status'] == 'failed' and '--force' in again['error']


# Starts a Dask cluster of worker processes.
@pytest.mark.slow
def test_replay_file_on_a_dask_cluster_equals_the_sequential_replays(tmp_path):
    distributed = pytest.importorskip('distributed')
    logs = sorted(copy_logs(tmp_path / 'logs', bad=True).iterdir())
    (tmp_path / 'seq').mkdir()
    (tmp_path / 'dask').mkdir()
    sequential = [replay_file(log, tmp_path / 'seq' / log.name, PARAMS) for log in logs]
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        futures = client.map(replay_file, logs, [tmp_path / 'dask' / log.name for log in logs],
                             [PARAMS] * len(logs))
        clustered = client.gather(futures)
    assert [without_times(row) for row in clustered] == [
        without_times(row) for row in sequential]
    assert [row['status'] for row in clustered].count('failed') == 3   # cut, notes, unanswered
    for log, row in zip(logs, sequential):
        if row['status'] == 'ok':
            assert messages(tmp_path / 'dask' / log.name) == messages(tmp_path / 'seq' / log.name)


@pytest.mark.parametrize('to_group, jobs', [(True, 2), (False, 2), (True, 1)],
                         ids=['terminal', 'parent_only', 'one_process'])
def test_ctrl_c_stops_every_worker_and_leaves_every_output_valid(tmp_path, to_group, jobs):
    """SIGINT to the process group (a terminal's Ctrl-C) or to the command alone."""
    logs = tmp_path / 'logs'
    logs.mkdir()
    for k in range(3):
        write_long_log(logs / f'long{k}.mcap', 300_000)
    out = tmp_path / 'out'
    out.mkdir()
    summary = tmp_path / 'summary.json'
    command = [sys.executable, '-m', 'ujoint_ros.replay', str(logs), '--output-dir', str(out),
               '-j', str(jobs), '--summary', str(summary), '--quiet']
    env = dict(os.environ, PYTHONPATH=str(REPO))
    process = subprocess.Popen(command, cwd=tmp_path, env=env, start_new_session=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120.0
        while len(list(out.glob('*.mcap'))) < jobs:   # every worker is replaying
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, f'waited 120 s for {jobs} outputs to appear'
            time.sleep(0.05)
        if to_group:
            os.killpg(process.pid, signal.SIGINT)
        else:
            process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=300)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, stderr
    assert 'Traceback' not in stderr
    rows = json.loads(summary.read_text())
    assert len(rows) == 3
    assert 'interrupted' in [row['status'] for row in rows]
    for row in rows:
        output = Path(row['output'])
        if row['error'] == replay_many.NOT_STARTED:
            assert not output.exists()
            continue
        # Finished or stopped: a complete MCAP (summary, CRCs) holding what its row says.
        assert row['status'] in ('ok', 'interrupted'), row
        found = messages(output)
        assert len(found) == row['outputs']
        with BagReader(output) as bag:
            assert sum(1 for _ in bag.messages()) == row['outputs']
        if row['status'] == 'interrupted':
            assert row['messages'] < 300_000


def test_one_log_with_summary_and_output_dir_keeps_the_single_log_report(tmp_path, capsys):
    out = tmp_path / 'out'
    out.mkdir()
    code, stdout, stderr = run_main(capsys, FIXTURES / 'steep_60deg.mcap', '--output-dir', out,
                                    '--params-file', FIXTURES / 'steep_60deg.yaml',
                                    '--summary', tmp_path / 'one.json')
    assert code == 0, stderr
    assert stdout.startswith('ujoint_replay: ')   # the single log's report, not the table
    [row] = json.loads((tmp_path / 'one.json').read_text())
    assert row['status'] == 'ok' and row['output'] == str(out / 'steep_60deg_ujoint.mcap')
    assert row['outputs'] == len(messages(out / 'steep_60deg_ujoint.mcap'))
    code, _, stderr = run_main(capsys, tmp_path / 'missing.mcap', '--summary',
                               tmp_path / 'bad.csv')
    assert code == 1 and len(stderr.splitlines()) == 1
    with open(tmp_path / 'bad.csv', newline='') as stream:
        [bad] = list(csv.DictReader(stream))
    assert bad['status'] == 'failed' and 'missing.mcap' in bad['error']


def test_output_dir_that_does_not_exist_is_made_with_its_parents(tmp_path, capsys):
    """``-j 2 --output-dir out/deeper/`` where neither exists (issue 28): made, as rosbag2 does."""
    logs = copy_logs(tmp_path / 'logs', names=GOOD[:2], bad=False)
    out = tmp_path / 'out' / 'deeper'
    code, stdout, stderr = run_main(capsys, logs / f'{GOOD[0]}.mcap', logs / f'{GOOD[1]}.mcap',
                                    '-j', 2, '--output-dir', out, '--params-file', PARAMS)
    assert code == 0, stderr
    assert sorted(path.name for path in out.iterdir()) == sorted(
        f'{name}_ujoint.mcap' for name in GOOD[:2])
    # One log into a missing directory too; a file where the directory should be: one line.
    single = tmp_path / 'single' / 'out'
    assert run_main(capsys, logs / f'{GOOD[0]}.mcap', '--output-dir', single,
                    '--params-file', PARAMS, '--quiet')[0] == 0
    assert (single / f'{GOOD[0]}_ujoint.mcap').is_file()
    blocker = tmp_path / 'a_file'
    blocker.write_text('')
    code, _, stderr = run_main(capsys, logs / f'{GOOD[0]}.mcap', '--output-dir', blocker / 'x',
                               '--params-file', PARAMS)
    assert code == 1 and stderr.count('\n') == 1 and str(blocker / 'x') in stderr
