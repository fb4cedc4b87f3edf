# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_ros.table``: the Parquet writer, read back with pandas, polars and DuckDB.

Blocks of model outputs (``CardanJoint.solve`` on random inputs, some without a torque) are
written and read back by three readers that share no code with pyarrow's writer path in
Python: every value, null and unit must come back as it went in. Many files in one folder read
as one dataset, told apart by their ``log`` column. How the replay fills the table, and that it
equals the MCAP output, is in ``test_replay_table.py``.
"""

import json

import numpy as np
import pytest
from ujoint_ros.model import CardanJoint
from ujoint_ros.urdf_joints import CrossJointState, joint_names

pa = pytest.importorskip('pyarrow')
pq = pytest.importorskip('pyarrow.parquet')
pd = pytest.importorskip('pandas')
pl = pytest.importorskip('polars')
duckdb = pytest.importorskip('duckdb')
table = pytest.importorskip('ujoint_ros.table')

PARAMETERS = {'shaft_angle_joint': '', 'base_frame': 'ujoint_base',
              'cross_frame': 'ujoint_cross', 'output_joint': 'output_shaft'}
SHAFT_ANGLE = 0.5
YOKE_PHASE = 0.2


def block(rng, count, start_ns, moving_bend=False):
    """Return the write() keywords of ``count`` random inputs, every third without a torque."""
    joint = CardanJoint(SHAFT_ANGLE, YOKE_PHASE, (2e-4, 3.8e-4, 2e-4))
    phi1 = rng.uniform(-np.pi, np.pi, count)
    omega1 = rng.uniform(-20.0, 20.0, count)
    epsilon1 = rng.uniform(-5.0, 5.0, count)
    torque1 = rng.uniform(-3.0, 3.0, count)
    has_torque = np.arange(count) % 3 != 0
    bend = None
    if moving_bend:
        bend = {'shaft_angle': rng.uniform(0.1, 0.6, count),
                'shaft_angle_rate': rng.uniform(-1.0, 1.0, count),
                'shaft_angle_acceleration': rng.uniform(-1.0, 1.0, count)}
    solution = joint.solve(phi1, omega1, epsilon1, torque1, **(bend or {}))
    position, velocity = CrossJointState(SHAFT_ANGLE, YOKE_PHASE).of(
        phi1, solution, None if bend is None else bend['shaft_angle'],
        0.0 if bend is None else bend['shaft_angle_rate'])
    stamps = start_ns + np.arange(count, dtype=np.int64) * 1_000_000
    return {'sec': stamps // 10**9, 'nanosec': stamps % 10**9, 'log_time': stamps + 5,
            'phi1': phi1, 'omega1': omega1, 'epsilon1': epsilon1, 'torque1': torque1,
            'has_torque': has_torque, 'solution': solution, 'cross_position': position,
            'cross_velocity': velocity, 'bend': bend}


def write(path, blocks, log='run_1', moving_bend=False, **keywords):
    parameters = dict(PARAMETERS, shaft_angle_joint='bend' if moving_bend else '')
    with table.TableWriter(path, log=log, parameters=parameters, shaft_angle=SHAFT_ANGLE,
                           yoke_phase=YOKE_PHASE, cross_joints=joint_names('front_'),
                           namespace='/rear', source={'input_topic': '/joint_states'},
                           **keywords) as writer:
        for values in blocks:
            writer.write(**values)
    return writer


def expected_columns(values):
    """Return {column: numpy array} of one block, NaN where the table must hold a null."""
    solution = values['solution']
    no_torque = ~values['has_torque']

    def nulled(array):
        array = np.array(array, dtype=np.float64)
        array[no_torque] = np.nan
        return array

    expected = {
        'stamp': values['sec'] * 10**9 + values['nanosec'], 'log_time': values['log_time'],
        'input_angle': values['phi1'], 'input_speed': values['omega1'],
        'input_acceleration': values['epsilon1'], 'input_torque': nulled(values['torque1']),
        'output_angle': solution.output_angle, 'output_speed': solution.output_speed,
        'output_torque': nulled(solution.output_torque),
    }
    for k, axis in enumerate('xyzw'):
        expected[f'cross_q{axis}'] = solution.cross_quaternion[:, k]
    for k, axis in enumerate('xyz'):
        expected[f'cross_moment_{axis}'] = solution.cross_moment[:, k]
        expected[f'input_shaft_moment_{axis}'] = nulled(solution.input_shaft_moment[:, k])
        expected[f'output_shaft_moment_{axis}'] = nulled(solution.output_shaft_moment[:, k])
    (gamma, eta), (gamma_rate, eta_rate) = values['cross_position'], values['cross_velocity']
    expected.update(cross_joint_position=gamma, cross_joint_velocity=gamma_rate,
                    output_pin_joint_position=eta, output_pin_joint_velocity=eta_rate)
    if values['bend'] is not None:
        expected.update(values['bend'])
    return expected


def concatenated(blocks):
    columns = [expected_columns(values) for values in blocks]
    return {name: np.concatenate([c[name] for c in columns]) for name in columns[0]}


def assert_frame_equals(columns, expected, to_numpy):
    """Every expected column equal, exactly; NaN stands for null (the inputs have no NaN)."""
    assert set(expected) <= set(columns)
    for name, values in expected.items():
        got = to_numpy(name)
        np.testing.assert_array_equal(got, values, err_msg=name)


def test_a_table_reads_back_in_pandas_polars_and_duckdb_as_written(tmp_path):
    rng = np.random.default_rng(7)
    blocks = [block(rng, 1000, 1_700_000_000 * 10**9), block(rng, 357, 1_700_000_001 * 10**9)]
    path = tmp_path / 'run_1_ujoint.parquet'
    writer = write(path, blocks)
    assert writer.rows == 1357
    expected = concatenated(blocks)
    assert pq.ParquetFile(path).metadata.num_row_groups == 2   # one per block

    frame = pd.read_parquet(path)
    assert list(frame.columns) == [column.name for column in writer.columns]
    assert (frame['log'] == 'run_1').all()
    assert str(frame['stamp'].dt.tz) == 'UTC'

    def from_pandas(name):
        series = frame[name]
        if name in ('stamp', 'log_time'):
            return series.dt.tz_convert(None).to_numpy().astype('datetime64[ns]').astype(
                np.int64)
        return series.to_numpy(dtype=np.float64, na_value=np.nan)

    assert_frame_equals(frame.columns, expected, from_pandas)

    polars_frame = pl.read_parquet(path)

    def from_polars(name):
        series = polars_frame[name]
        if name in ('stamp', 'log_time'):
            return series.dt.epoch('ns').to_numpy()
        return series.fill_null(np.nan).to_numpy()

    assert_frame_equals(polars_frame.columns, expected, from_polars)

    connection = duckdb.connect()
    names = [column.name for column in writer.columns if column.name != 'log']
    selects = ', '.join(f'epoch_ns({name})' if name in ('stamp', 'log_time') else name
                        for name in names)
    rows = connection.execute(f"SELECT {selects} FROM read_parquet('{path}')").fetchall()
    duck = {name: np.array([np.nan if row[k] is None else row[k] for row in rows])
            for k, name in enumerate(names)}
    assert_frame_equals(duck, expected, lambda name: duck[name].astype(
        np.int64 if name in ('stamp', 'log_time') else np.float64))
    # Nulls are nulls, not NaN, for SQL: the rows without an input torque.
    no_torque = connection.execute(
        f"SELECT count(*) FROM read_parquet('{path}') WHERE input_torque IS NULL AND "
        'output_torque IS NULL AND input_shaft_moment_x IS NULL').fetchone()[0]
    assert no_torque == sum(int((~values['has_torque']).sum()) for values in blocks)


def test_every_column_carries_its_unit_and_where_the_mcap_has_it(tmp_path):
    path = tmp_path / 't.parquet'
    write(path, [block(np.random.default_rng(1), 10, 0)])
    units = table.units(path)
    assert units['input_speed'] == 'rad/s' and units['input_acceleration'] == 'rad/s^2'
    assert units['output_torque'] == 'N*m' and units['cross_moment_z'] == 'N*m'
    assert units['output_angle'] == 'rad' and units['cross_qw'] == '1'
    assert units['stamp'] == 'ns'
    schema = pq.read_schema(path)
    fields = {field.name: field.metadata for field in schema}
    assert fields['output_speed'][b'topic'] == b'/rear/output_joint_states'
    assert fields['output_speed'][b'field'] == b'velocity[0]'
    assert fields['cross_moment_x'][b'frame'] == b'ujoint_cross'
    assert fields['input_shaft_moment_y'][b'frame'] == b'ujoint_base'
    assert fields['output_pin_joint_velocity'][b'joint'] == b'front_output_pin_joint'
    assert all(b'description' in metadata for metadata in fields.values())
    about = table.read_metadata(path)
    assert about['shaft_angle'] == SHAFT_ANGLE and about['yoke_phase'] == YOKE_PHASE
    assert about['input_topic'] == '/joint_states' and about['log'] == 'run_1'
    assert json.loads(schema.metadata[b'ujoint_ros']) == about
    # The bend's columns are there only when it moves.
    assert 'shaft_angle' not in schema.names


def test_a_moving_bend_adds_its_three_columns(tmp_path):
    rng = np.random.default_rng(3)
    blocks = [block(rng, 200, 0, moving_bend=True)]
    path = tmp_path / 'bend.parquet'
    write(path, blocks, moving_bend=True)
    frame = pl.read_parquet(path)
    for name in ('shaft_angle', 'shaft_angle_rate', 'shaft_angle_acceleration'):
        np.testing.assert_array_equal(frame[name].to_numpy(), blocks[0]['bend'][name])
    assert table.units(path)['shaft_angle_rate'] == 'rad/s'


def test_the_writer_refuses_an_existing_file_and_leaves_it_alone(tmp_path):
    path = tmp_path / 'kept.parquet'
    path.write_bytes(b'mine')
    with pytest.raises(FileExistsError):
        write(path, [])
    assert path.read_bytes() == b'mine'
    write(path, [block(np.random.default_rng(2), 5, 0)], overwrite=True)
    assert pq.ParquetFile(path).metadata.num_rows == 5


def test_a_file_with_no_rows_is_still_a_valid_table(tmp_path):
    path = tmp_path / 'empty.parquet'
    write(path, [])
    assert pd.read_parquet(path).shape[0] == 0
    assert 'output_speed' in pq.read_schema(path).names


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_each_compression_reads_back_the_same(tmp_path, compression):
    rng = np.random.default_rng(5)
    blocks = [block(rng, 300, 0)]
    path = tmp_path / f'{compression}.parquet'
    write(path, blocks, compression=compression)
    codecs = {pq.ParquetFile(path).metadata.row_group(0).column(k).compression
              for k in range(5)}
    # pyarrow names LZ4_RAW, the codec its 'lz4' writes, 'LZ4' in the metadata it reads back.
    assert codecs == {{'zstd': 'ZSTD', 'lz4': 'LZ4', 'none': 'UNCOMPRESSED'}[compression]}
    np.testing.assert_array_equal(pl.read_parquet(path)['output_speed'].to_numpy(),
                                  blocks[0]['solution'].output_speed)


def test_many_tables_in_one_folder_read_as_one_dataset(tmp_path):
    import pyarrow.dataset as ds
    rng = np.random.default_rng(11)
    sizes = {'left_run': 120, 'right_run': 80, 'spare': 33}
    for log, size in sizes.items():
        write(tmp_path / f'{log}_ujoint.parquet', [block(rng, size, 0)], log=log)
    folder = str(tmp_path)
    arrow = ds.dataset(folder, format='parquet').to_table()
    assert dict(zip(*np.unique(arrow['log'].to_numpy(zero_copy_only=False),
                               return_counts=True))) == sizes
    counts = (pl.scan_parquet(f'{folder}/*.parquet').group_by('log').len().collect()
              .sort('log'))
    assert dict(zip(counts['log'].to_list(), counts['len'].to_list())) == sizes
    duck = dict(duckdb.connect().execute(
        f"SELECT log, count(*) FROM read_parquet('{folder}/**/*.parquet') GROUP BY log")
        .fetchall())
    assert duck == sizes
    assert [path.name for path in table.dataset_files(tmp_path)] == [
        f'{log}_ujoint.parquet' for log in sorted(sizes)]


def test_floats_are_byte_stream_split_and_stamps_deltas(tmp_path):
    path = tmp_path / 'enc.parquet'
    write(path, [block(np.random.default_rng(4), 500, 0)])
    row_group = pq.ParquetFile(path).metadata.row_group(0)
    encodings = {row_group.column(k).path_in_schema: set(row_group.column(k).encodings)
                 for k in range(row_group.num_columns)}
    assert 'BYTE_STREAM_SPLIT' in encodings['output_speed']
    assert 'DELTA_BINARY_PACKED' in encodings['stamp']
    assert 'RLE_DICTIONARY' in encodings['log']
