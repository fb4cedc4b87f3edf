# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay --format parquet``: the table equals the MCAP output of the same replay.

Each log is replayed twice with the same parameters, into an MCAP and into a table. The MCAP is
decoded with Foxglove's ``mcap-ros2-support`` (no code of ours); each column's field metadata
says which topic and field it is (``topic``, ``field``), and every row's value must equal, bit
for bit, that field of the message with the row's stamp, or be null where the MCAP has no such
message or an empty effort. The table is read with pandas, polars and DuckDB. The input columns
are checked against the input log (the recorded position and velocity) and against the model:
``CardanJoint.solve`` fed the table's inputs gives the MCAP's outputs.
"""

import math
from pathlib import Path
import shutil
import subprocess
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from ujoint_ros import cdr, replay, replay_engine
from ujoint_ros.bag import BagWriter
from ujoint_ros.model import CardanJoint
from ujoint_ros.replay import replay_file

pq = pytest.importorskip('pyarrow.parquet')
pd = pytest.importorskip('pandas')
pl = pytest.importorskip('polars')
duckdb = pytest.importorskip('duckdb')

FIXTURES = Path(__file__).resolve().parent / 'fixtures'
REPO = Path(__file__).resolve().parents[1]
#: (fixture, namespace): every fixture the node recorded, under its namespace
CASES = [('constant_speed_30deg', ''), ('reversal_40deg', ''), ('encoder_4096cpr', ''),
         ('steep_60deg', ''), ('multi_joint_remap', '/rear_axle'), ('moving_bend_25deg', ''),
         ('startup_braking_30deg', ''), ('aligned_0deg', '')]


def decoded_by_topic(path):
    """Return {topic: {stamp ns: decoded message}} of an MCAP, decoded by mcap-ros2-support."""
    found = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages(log_time_order=False):
            if hasattr(decoded, 'header'):
                stamp = decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
                found.setdefault(channel.topic, {})[stamp] = decoded
    return found


def field_value(message, field):
    """Return ``message``'s field by its dotted path with indices (``position[0]``), or None."""
    if field == 'header.stamp':
        return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
    value = message
    for part in field.split('.'):
        name, _, index = part.partition('[')
        value = getattr(value, name)
        if index:
            sequence = list(value)
            k = int(index.rstrip(']'))
            if k >= len(sequence):
                return None   # an empty effort: the input had none
            value = sequence[k]
    return value


def expected_from_mcap(mcap_path, schema, stamps):
    """Return {column: [value or None per stamp]} for every column the MCAP carries."""
    messages = decoded_by_topic(mcap_path)
    expected = {}
    for field in schema:
        metadata = field.metadata or {}
        if b'topic' not in metadata:
            continue
        topic, path = metadata[b'topic'].decode(), metadata[b'field'].decode()
        by_stamp = messages.get(topic, {})
        expected[field.name] = [None if stamp not in by_stamp
                                else field_value(by_stamp[stamp], path) for stamp in stamps]
    return expected


def replay_both(tmp_path, name, namespace=''):
    """Replay a fixture into an MCAP and into a table; return (mcap, table, both rows)."""
    log = FIXTURES / f'{name}.mcap'
    params = FIXTURES / f'{name}.yaml'
    mcap_row = replay_file(log, tmp_path / f'{name}.mcap', params, namespace=namespace)
    table_row = replay_file(log, tmp_path / f'{name}.parquet', params, namespace=namespace,
                            output_format='parquet')
    assert mcap_row['status'] == table_row['status'] == 'ok', (mcap_row, table_row)
    return tmp_path / f'{name}.mcap', tmp_path / f'{name}.parquet', mcap_row, table_row


def as_float_list(values):
    return [None if value is None or (isinstance(value, float) and math.isnan(value))
            else value for value in values]


@pytest.mark.parametrize('name, namespace', CASES, ids=[case[0] for case in CASES])
def test_every_column_equals_the_mcap_in_pandas_polars_and_duckdb(tmp_path, name, namespace):
    mcap_path, table_path, mcap_row, table_row = replay_both(tmp_path, name, namespace)
    schema = pq.read_schema(table_path)
    frame = pd.read_parquet(table_path)
    assert len(frame) == table_row['answered'] == mcap_row['answered']
    assert table_row['outputs'] == len(frame)   # rows, one per answered input
    stamps = (frame['stamp'].dt.tz_convert(None).to_numpy().astype('datetime64[ns]')
              .astype(np.int64).tolist())
    expected = expected_from_mcap(mcap_path, schema, stamps)
    assert len(expected) >= 20   # every output field has its column
    assert expected['stamp'] == stamps   # each row has its output_joint_states
    by_pandas = {column: as_float_list(frame[column].astype(object).where(
        frame[column].notna(), None).tolist()) for column in expected if column != 'stamp'}
    by_polars_frame = pl.read_parquet(table_path)
    by_polars = {column: by_polars_frame[column].to_list() for column in expected
                 if column != 'stamp'}
    connection = duckdb.connect()
    columns = [column for column in expected if column != 'stamp']
    duck_rows = connection.execute(
        f"SELECT {', '.join(columns)} FROM read_parquet('{table_path}') ORDER BY log_time"
    ).fetchall()
    by_duckdb = {column: [row[k] for row in duck_rows] for k, column in enumerate(columns)}
    for column in columns:
        want = expected[column]
        assert by_pandas[column] == want, column
        assert by_polars[column] == want, column
        assert by_duckdb[column] == want, column
    # Rows without an input torque are nulls in every torque column, as the MCAP has none.
    no_effort = [k for k, value in enumerate(expected['output_torque']) if value is None]
    assert all(by_polars['input_torque'][k] is None for k in no_effort)
    assert all(by_polars['input_shaft_moment_x'][k] is None for k in no_effort)


def input_messages(path, topic):
    """Return {stamp ns: decoded JointState} of a log's input topic (mcap-ros2-support)."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m
                for _, _, _, m in reader.iter_decoded_messages(topics=[topic])}


@pytest.mark.parametrize('name, namespace', [('constant_speed_30deg', ''),
                                             ('encoder_4096cpr', ''),
                                             ('multi_joint_remap', '/rear_axle'),
                                             ('moving_bend_25deg', '')])
def test_the_input_columns_are_what_the_log_holds_and_what_the_model_was_fed(
        tmp_path, name, namespace):
    mcap_path, table_path, _, table_row = replay_both(tmp_path, name, namespace)
    frame = pl.read_parquet(table_path)
    about = pq.read_schema(table_path).metadata
    assert b'ujoint_ros' in about
    inputs = input_messages(FIXTURES / f'{name}.mcap', table_row['input_topic'])
    stamps = frame['stamp'].dt.epoch('ns').to_list()
    params = replay_engine.load_parameters(FIXTURES / f'{name}.yaml', namespace)[0]
    for stamp, angle, speed, torque in zip(stamps, frame['input_angle'], frame['input_speed'],
                                           frame['input_torque']):
        message = inputs[stamp]
        names = list(message.name)
        k = names.index(params['input_joint']) if params['input_joint'] else (
            1 - names.index(params['shaft_angle_joint']) if params['shaft_angle_joint'] else 0)
        assert angle == message.position[k]
        if len(message.velocity) and math.isfinite(message.velocity[k]):
            assert speed == message.velocity[k]
        if len(message.effort) and math.isfinite(message.effort[k]):
            assert torque == message.effort[k]
        else:
            assert torque is None
    # The model, fed the table's inputs (speed and acceleration as estimated), gives the MCAP's
    # outputs: the columns hold what the replay solved with.
    joint = CardanJoint(params['shaft_angle'], params['yoke_phase'], params['cross_inertia'])
    bend = {}
    if params['shaft_angle_joint']:
        bend = {key: frame[key].to_numpy() for key in
                ('shaft_angle', 'shaft_angle_rate', 'shaft_angle_acceleration')}
    has_torque = frame['input_torque'].is_not_null().to_numpy()
    solution = joint.solve(frame['input_angle'].to_numpy(), frame['input_speed'].to_numpy(),
                           frame['input_acceleration'].to_numpy(),
                           frame['input_torque'].fill_null(0.0).to_numpy(), **bend)
    outputs = decoded_by_topic(mcap_path)
    state = outputs[f'{namespace}/output_joint_states']
    wrench = outputs[f'{namespace}/cross_wrench']
    for k, stamp in enumerate(stamps):
        np.testing.assert_allclose(solution.output_speed[k], state[stamp].velocity[0],
                                   rtol=1e-12, atol=1e-12)
        moment = wrench[stamp].wrench.torque
        np.testing.assert_allclose(solution.cross_moment[k], (moment.x, moment.y, moment.z),
                                   rtol=1e-12, atol=1e-15)
        if has_torque[k]:
            np.testing.assert_allclose(solution.output_torque[k], state[stamp].effort[0],
                                       rtol=1e-12, atol=1e-12)


def write_mixed_log(path, count=3000):
    """
    Write a log whose efforts and velocities come and go: every 7th effort NaN, every 5th speed.

    A NaN effort gives outputs without effort and without shaft wrenches; a NaN velocity an
    estimated speed (doc/inputs.md).
    """
    index = np.arange(count)
    stamps = 1_700_000_000 * 10**9 + index * 1_000_000
    speed = np.where(index % 5 == 0, np.nan, 8.0 + np.sin(index / 300.0))
    effort = np.where(index % 7 == 0, np.nan, 1.0 + 0.5 * np.cos(index / 200.0))
    datas = cdr.SingleJointStateEncoder('', 'input_shaft').encode_many(
        stamps // 10**9, stamps % 10**9, np.mod(0.008 * index, 2 * np.pi) - np.pi, speed,
        effort)
    with BagWriter(path) as bag:
        channel = bag.add_topic('/input_joint_states', 'sensor_msgs/msg/JointState')
        bag.write_many([channel] * count, datas, stamps.tolist())


def test_inputs_without_effort_are_nulls_where_the_mcap_has_no_message(tmp_path):
    log = tmp_path / 'mixed.mcap'
    write_mixed_log(log)
    mcap_row = replay_file(log, tmp_path / 'mixed_out.mcap')
    table_row = replay_file(log, tmp_path / 'mixed_out.parquet', output_format='parquet')
    assert mcap_row['repairs'] == table_row['repairs']
    assert table_row['repairs']['non_finite_effort'] == 3000 // 7 + 1
    schema = pq.read_schema(tmp_path / 'mixed_out.parquet')
    frame = pl.read_parquet(tmp_path / 'mixed_out.parquet')
    expected = expected_from_mcap(tmp_path / 'mixed_out.mcap', schema,
                                  frame['stamp'].dt.epoch('ns').to_list())
    for column, values in expected.items():
        if column != 'stamp':
            assert frame[column].to_list() == values, column
    # The first input (no velocity) is the estimator's warm-up: answered are inputs 1..2999.
    assert len(frame) == 2999
    without_effort = sum(1 for k in range(1, 3000) if k % 7 == 0)
    assert frame['output_torque'].null_count() == without_effort
    assert frame['input_shaft_moment_z'].null_count() == without_effort


def run_main(capsys, *argv):
    code = replay.main([str(arg) for arg in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_many_logs_make_one_dataset_with_the_log_a_column(tmp_path, capsys):
    import pyarrow.dataset as ds
    logs = tmp_path / 'logs'
    logs.mkdir()
    for name in ('constant_speed_30deg', 'reversal_40deg', 'encoder_4096cpr'):
        shutil.copy(FIXTURES / f'{name}.mcap', logs)
    (logs / 'notes.mcap').write_text('not a bag\n')
    out = tmp_path / 'out'
    out.mkdir()
    code, stdout, stderr = run_main(capsys, logs, '--format', 'parquet', '--output-dir', out,
                                    '-j', 2, '--params-file',
                                    FIXTURES / 'constant_speed_30deg.yaml',
                                    '--summary', tmp_path / 's.csv')
    assert code == 1 and 'notes.mcap' in stderr   # the bad log fails alone
    answered = {'constant_speed_30deg': 200, 'reversal_40deg': 200, 'encoder_4096cpr': 199}
    assert sorted(path.name for path in out.iterdir()) == sorted(
        f'{name}_ujoint.parquet' for name in answered)
    table = ds.dataset(out, format='parquet').to_table()
    logs_column = table['log'].to_pylist()
    assert {name: logs_column.count(name) for name in answered} == answered
    assert len(logs_column) == sum(answered.values())
    lazy = pl.scan_parquet(f'{out}/*.parquet').group_by('log').len().collect()
    assert dict(zip(lazy['log'].to_list(), lazy['len'].to_list())) == answered
    duck = dict(duckdb.connect().execute(
        f"SELECT log, count(*) FROM read_parquet('{out}/**/*.parquet') GROUP BY log").fetchall())
    assert duck == answered
    # The table the command prints counts what the files hold.
    for name, count in answered.items():
        assert f'{name}.mcap' in stdout
        assert pq.ParquetFile(out / f'{name}_ujoint.parquet').metadata.num_rows == count


def test_a_damaged_log_leaves_a_valid_table_of_what_came_before(tmp_path, capsys):
    log = tmp_path / 'long.mcap'
    write_mixed_log(log, count=120_000)
    data = log.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) * 2 // 3])
    code, _, stderr = run_main(capsys, cut, '--format', 'parquet')
    assert code == 1 and 'cut.mcap' in stderr
    table_path = tmp_path / 'cut_ujoint.parquet'
    rows = pq.ParquetFile(table_path).metadata.num_rows
    assert 0 < rows < 120_000
    stamps = pl.read_parquet(table_path)['stamp'].dt.epoch('ns').to_numpy()
    assert np.all(np.diff(stamps) > 0)


def test_an_unanswered_log_leaves_no_table(tmp_path, capsys):
    code, _, stderr = run_main(capsys, FIXTURES / 'multi_joint_remap.mcap', '--format',
                               'parquet', '-o', tmp_path / 'none.parquet')
    assert code == 1 and 'set input_joint to one of' in stderr
    assert not (tmp_path / 'none.parquet').exists()


def test_copy_input_has_no_place_in_a_table(tmp_path, capsys):
    code, _, stderr = run_main(capsys, FIXTURES / 'constant_speed_30deg.mcap', '--format',
                               'parquet', '--copy-input', '-o', tmp_path / 'x.parquet')
    assert code == 2 and '--copy-input' in stderr
    assert not (tmp_path / 'x.parquet').exists()
    row = replay_file(FIXTURES / 'constant_speed_30deg.mcap', tmp_path / 'y.parquet',
                      copy_input=True, output_format='parquet')
    assert row['status'] == 'failed' and '--copy-input' in row['error']


def test_an_existing_table_is_kept_without_force(tmp_path):
    target = tmp_path / 'kept.parquet'
    target.write_bytes(b'mine')
    row = replay_file(FIXTURES / 'constant_speed_30deg.mcap', target, output_format='parquet')
    assert row['status'] == 'failed' and '--force' in row['error']
    assert target.read_bytes() == b'mine'
    row = replay_file(FIXTURES / 'constant_speed_30deg.mcap', target, output_format='parquet',
                      force=True)
    assert row['status'] == 'ok' and pq.ParquetFile(target).metadata.num_rows == 200


def test_a_replay_to_mcap_never_imports_pyarrow(tmp_path):
    script = ('import sys; from ujoint_ros.replay import replay_file; '
              f'row = replay_file({str(FIXTURES / "constant_speed_30deg.mcap")!r}, '
              f'{str(tmp_path / "o.mcap")!r}); '
              "print(row['status'], 'pyarrow' in sys.modules)")
    done = subprocess.run([sys.executable, '-c', script], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert done.stdout.split() == ['ok', 'False'], done.stderr
