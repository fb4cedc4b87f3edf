# SPDX-License-Identifier: Apache-2.0
"""
The replay's block path writes the very file the per-message path writes, byte for byte.

Each case replays one input twice, with ``_Replayer.block_path`` on and off, into outputs of
the same name in two folders (the name is inside the file's rosbag2 metadata), and compares the
files' bytes and the summaries (counts by topic and reason, extremes, peaks). Inputs: the
recorded fixtures, logs with every kind of bad input, efforts on some inputs only (both kinds
of output record in one block), small blocks and chunks (records cut across chunk and block
boundaries), a damaged input and a stop asked mid-way.
"""

import math
from pathlib import Path

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from replay_helpers import joint_state, params_file, shaft_motion, T0, write_bag
from ujoint_ros import replay_engine
import yaml

FIXTURES = Path(__file__).resolve().parent / 'fixtures'
MANIFEST = yaml.safe_load((FIXTURES / 'manifest.yaml').read_text(encoding='utf-8'))


def both_paths(folder, bag, params=None, **options):
    """Replay ``bag`` on both paths; assert equal files and summaries; return the summary."""
    results = []
    for path in ('block', 'message'):
        out = Path(folder) / path / 'out.mcap'
        out.parent.mkdir(parents=True, exist_ok=True)
        replay_engine._Replayer.block_path = path == 'block'
        try:
            summary = replay_engine.replay_file(bag, out, params, force=True, **options)
        finally:
            replay_engine._Replayer.block_path = True
        summary = {key: value for key, value in summary.items()
                   if key not in ('elapsed', 'output')}
        results.append((summary, out.read_bytes() if out.exists() else None))
    (block_summary, block_bytes), (message_summary, message_bytes) = results
    assert block_summary == message_summary
    assert block_bytes == message_bytes
    return block_summary


@pytest.mark.parametrize('entry', MANIFEST['fixtures'], ids=lambda entry: entry['name'])
def test_fixtures_give_the_same_file(tmp_path, entry):
    summary = both_paths(tmp_path, FIXTURES / entry['bag'],
                         FIXTURES / entry['params_file'], input_topic=entry['input_topic'],
                         namespace=entry['namespace'])
    assert summary['status'] == 'ok' and summary['answered'] > 0


def mixed_log(path, count, rng, **writer_options):
    """Write a log with efforts on some inputs and every kind of input the rules handle."""
    stamps, phi, omega, torque = shaft_motion(count, rng)
    messages = []
    for k, (t, p, w, m) in enumerate(zip(stamps, phi, omega, torque)):
        if k % 97 == 5:
            t = stamps[k - 2]                    # backwards
        if k % 131 == 7:
            t += 400_000_000                     # a gap (and every later stamp stays behind)
        names, position = ['input_shaft'], [p]
        velocity = [w] if k % 3 else []
        effort = [m] if k % 7 else []
        if k % 53 == 1:
            effort = [math.nan]
        if k % 61 == 2:
            velocity = [math.inf]
        if k % 71 == 3:
            position = [math.nan]
        if k % 89 == 4:
            names, position = ['input_shaft', 'other'], [p, 0.0]
            velocity, effort = [], []
        data = joint_state(t if k % 113 != 9 else 0, names, position, velocity, effort)
        if k % 127 == 11:
            data = data[:9]                      # malformed
        messages.append(('/joint_states', data, t + 1000))
        if k % 83 == 6:
            messages.append(('/joint_states', data, t + 2000))   # duplicate
    return write_bag(path, messages, **writer_options)


@pytest.mark.parametrize('block_size', [97, 50_000])
def test_mixed_inputs_give_the_same_file(tmp_path, monkeypatch, block_size):
    monkeypatch.setattr(replay_engine, 'BLOCK_SIZE', block_size)
    bag = mixed_log(tmp_path / 'in.mcap', 3000, np.random.default_rng(3), chunk_size=4096)
    summary = both_paths(tmp_path, bag, chunk_size=2048)
    assert summary['drops'] and summary['repairs'] and summary['answered'] > 2000
    assert summary['outputs'] > 4 * summary['answered']   # some inputs with shaft wrenches


def test_multi_joint_input_and_constant_speed_give_the_same_file(tmp_path, monkeypatch):
    monkeypatch.setattr(replay_engine, 'BLOCK_SIZE', 500)
    stamps, phi, omega, torque = shaft_motion(2000, np.random.default_rng(4))
    messages = [('/joint_states', joint_state(t, ['a', 'motor', 'b'], [0.0, p, 1.0], [],
                                              [0.0, m, 0.0]), t)
                for t, p, m in zip(stamps, phi, torque)]
    bag = write_bag(tmp_path / 'in.mcap', messages)
    params = params_file(tmp_path / 'p.yaml', input_joint='motor', assume_constant_speed=True)
    assert both_paths(tmp_path, bag, params)['answered'] == 1999   # the first warms up


def test_a_damaged_input_and_a_stop_give_the_same_file(tmp_path, monkeypatch):
    monkeypatch.setattr(replay_engine, 'BLOCK_SIZE', 300)
    monkeypatch.setattr(replay_engine, 'PROGRESS_STEP', 128)
    bag = mixed_log(tmp_path / 'in.mcap', 2000, np.random.default_rng(5), chunk_size=4096)
    damaged = tmp_path / 'damaged.mcap'
    data = bytearray(bag.read_bytes())
    data[len(data) // 2:len(data) // 2 + 64] = bytes(64)   # a corrupt chunk mid-way
    damaged.write_bytes(bytes(data))
    summary = both_paths(tmp_path / 'damaged', damaged)
    assert summary['status'] == 'damaged' and 0 < summary['messages'] < 2000
    asked = []

    def stop():
        asked.append(1)
        return len(asked) % 6 == 0   # the sixth question of each run
    summary = both_paths(tmp_path / 'stopped', bag, stop=stop)
    assert summary['status'] == 'interrupted' and 0 < summary['messages'] < 2000


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.sampled_from([1_000_000, 1_000_000, 0, -2_000_000, 300_000_000]),
                          st.booleans(), st.booleans(),
                          st.sampled_from([0.5, -1.0, math.nan, 1e120, 20.0])),
                min_size=1, max_size=120),
       st.integers(1, 40))
def test_generated_logs_give_the_same_file(tmp_path_factory, steps, block_size):
    folder = tmp_path_factory.mktemp('generated')
    replay_engine.BLOCK_SIZE, saved = block_size, replay_engine.BLOCK_SIZE
    try:
        t, messages = T0, []
        for k, (step, has_velocity, has_effort, value) in enumerate(steps):
            t += step
            messages.append(('/joint_states', joint_state(
                t, ['input_shaft'], [0.01 * k * value if k % 5 else value],
                [value] if has_velocity else [], [value] if has_effort else []), T0 + k))
        bag = write_bag(folder / 'in.mcap', messages, chunk_size=1024)
        both_paths(folder, bag, chunk_size=1024)
    finally:
        replay_engine.BLOCK_SIZE = saved


def test_a_table_output_is_the_same_on_both_paths(tmp_path, monkeypatch):
    pyarrow_parquet = pytest.importorskip('pyarrow.parquet')
    monkeypatch.setattr(replay_engine, 'BLOCK_SIZE', 700)
    bag = mixed_log(tmp_path / 'in.mcap', 2000, np.random.default_rng(6))
    tables = []
    for path in ('block', 'message'):
        out = tmp_path / path / 'out.parquet'
        out.parent.mkdir()
        monkeypatch.setattr(replay_engine._Replayer, 'block_path', path == 'block')
        summary = replay_engine.replay_file(bag, out, output_format='parquet')
        assert summary['status'] == 'ok', summary
        tables.append(pyarrow_parquet.read_table(out))
    assert tables[0].num_rows > 1500
    assert tables[0].equals(tables[1])
