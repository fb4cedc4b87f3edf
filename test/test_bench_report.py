# SPDX-License-Identifier: Apache-2.0
"""
The benchmark suite's verdicts (``benchmarks/run.py``), without running a benchmark.

The dds section is fed made-up driver results: a subject whose driver sent late is a run on a
busy machine, and a target it misses says so; one whose driver sent on time says "MISSED".
"""

import importlib

import pytest


@pytest.fixture(scope='module')
def run():
    return importlib.import_module('benchmarks.run')


def test_row_verdicts(run):
    assert run.row('s', 'f', 9.0, '%', 'b', 8.0, 10.0, lower=True)['verdict'] == 'met'
    assert run.row('s', 'f', 11.0, '%', 'b', 8.0, 10.0, lower=True)['verdict'] == 'MISSED'
    assert run.row('s', 'f', 11.0, '%', 'b', 8.0, 10.0, lower=True,
                   busy=True)['verdict'] == 'MISSED (busy machine)'
    # A target met on a busy machine is met.
    assert run.row('s', 'f', 9.0, '%', 'b', 8.0, 10.0, lower=True, busy=True)['verdict'] == 'met'
    assert run.row('s', 'f', 3.0, 'x', 'b', 8.0, 0.5, lower=False,
                   target_is_ratio=True)['verdict'] == 'MISSED'
    assert run.row('s', 'f', 5.0, 'x', 'b', 8.0, None, lower=True)['verdict'] == ''


def _driver_results(cpu_percent, send_late_ms):
    window = {'subject_cpu_percent': cpu_percent, 'p50_us': 400.0, 'p99_us': 1200.0,
              'over_1500us': 0.0, 'send_late_p99_us': send_late_ms * 1e3,
              'driver_cpu_percent': 20.0}
    return {'windows': [dict(window) for _ in range(3)],
            'rates': {'1000': {'missing': 0, 'sent_rate': 1000.0, 'sent': 3000,
                               'p50_us': 400.0, 'p99_us': 1200.0,
                               'subject_cpu_percent': cpu_percent}},
            'flood': {'publish_rate': 50000.0},
            'subject_threads_cpu_percent': {'python': cpu_percent / 2, 'dds.ev.0': 1.0}}


def _dds_section(run, monkeypatch, late_ms):
    """Run bench_dds with every subject's driver results made up; return {figure: verdict}."""
    def fake_drive(name, args, workdir, rates):
        return _driver_results(25.0, late_ms[name])

    monkeypatch.setattr(run, 'drive', fake_drive)
    rows, raw = run.bench_dds(type('Args', (), {'rates': [1000.0]})())
    return {r['figure']: r['verdict'] for r in rows}, raw


SUBJECTS = ('relay', 'node', 'relay_executor', 'relay_events', 'relay_profile', 'node_profile',
            'node_pinned')


def test_a_late_driver_marks_the_subjects_run_busy(run, monkeypatch):
    late = dict.fromkeys(SUBJECTS, 0.2)
    late['node'] = 1.2   # only the node's run had a late driver
    verdicts, raw = _dds_section(run, monkeypatch, late)
    assert verdicts['node CPU at 1 kHz'] == 'MISSED (busy machine)'
    assert verdicts['with the Fast DDS profile: node CPU at 1 kHz'] == 'MISSED'
    assert verdicts['with pin_to_cpu:=1 (every thread on one core): node CPU at 1 kHz'] == \
        'MISSED'
    assert raw['node']['busy'] and not raw['relay']['busy']
    text = run.machine_state([n for n in raw if raw[n]['busy']], list(raw))
    assert 'busy in the runs of node of the dds section' in text


def test_on_time_drivers_leave_plain_verdicts(run, monkeypatch):
    verdicts, raw = _dds_section(run, monkeypatch, dict.fromkeys(SUBJECTS, 0.2))
    assert verdicts['node CPU at 1 kHz'] == 'MISSED'
    assert verdicts['highest rate without a lost output'] == 'MISSED'   # 1 kHz < 5k target
    assert not any(results['busy'] for results in raw.values())
    assert run.machine_state([], list(raw)).startswith('No run of the dds section stalled')
    assert 'busy in every run' in run.machine_state(list(raw), list(raw))


def test_results_md_says_which_runs_were_busy(run, monkeypatch):
    late = dict.fromkeys(SUBJECTS, 0.2)
    late['relay'] = late['node'] = 0.9
    _, raw = _dds_section(run, monkeypatch, late)
    report = {'date': '2026-12-13T09:00:00+00:00', 'command': 'python -m benchmarks.run',
              'duration_s': 1.0, 'load_average': [0.0, 0.0], 'rows': [], 'raw': {'dds': raw},
              'machine': {'nproc': 2, 'cpu': 'x', 'python': '3', 'numpy': '2'}}
    text = run.markdown(report)
    assert ('The machine was busy in the runs of relay, node of the dds section: the '
            "driver's own 1 kHz sends more than 0.5 ms late at p99") in text
    # The relay's CPU says what the stack cost on this host, stalls or not.
    assert 'The bare relay, which computes nothing, took 25.0 % of a core at 1 kHz' in text
