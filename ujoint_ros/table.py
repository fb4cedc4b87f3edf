# SPDX-License-Identifier: Apache-2.0
"""
The replay's outputs as a table: one Parquet row per answered input (``--format parquet``).

The MCAP output suits ``ros2 bag play`` and Foxglove; a fleet's analysts want a table they can
query. :class:`TableWriter` takes what the replay computes for a block of answered inputs (the
arrays it hands the message encoders) and appends it to a Parquet file as one row group, so
memory stays bounded by one block whatever the log's length.

Columns (one row per answered input, in the input's log-time order; float64 unless said):

==============================  =========  ===================================================
column                          unit       what (topic and field of the MCAP output)
==============================  =========  ===================================================
``log``                         -          the log's name (its file stem), the same in a file
``stamp``                       ns, UTC    the outputs' header stamp (the input's, or its log
                                           time for a zero stamp), timestamp[ns, tz=UTC]
``log_time``                    ns, UTC    the input's log time, as the outputs are logged
``input_angle``                 rad        phi1, the input shaft's position
``input_speed``                 rad/s      omega1, measured or estimated
``input_acceleration``          rad/s^2    epsilon1, estimated (0 with assume_constant_speed)
``input_torque``                N*m        T1 from the input's effort; null without one
``output_angle``                rad        phi2: output_joint_states position
``output_speed``                rad/s      omega2: output_joint_states velocity
``output_torque``               N*m        T2: output_joint_states effort; null without T1
``cross_qx`` .. ``cross_qw``    1          cross_orientation quaternion (x, y, z, w)
``cross_moment_x`` .. ``_z``    N*m        cross_wrench torque, in cross_frame
``input_shaft_moment_x`` ..     N*m        input_shaft_wrench torque, in base_frame; null
                                           without T1
``output_shaft_moment_x`` ..    N*m        output_shaft_wrench torque, in base_frame; null
                                           without T1
``shaft_angle``                 rad        the bend alpha, only when shaft_angle_joint moves it
``shaft_angle_rate``            rad/s      alpha-dot, likewise
``shaft_angle_acceleration``    rad/s^2    alpha-double-dot, likewise
``cross_joint_position``        rad        cross_joint_states position of the cross joint
``cross_joint_velocity``        rad/s      its velocity
``output_pin_joint_position``   rad        cross_joint_states position of the output pin
``output_pin_joint_velocity``   rad/s      its velocity
==============================  =========  ===================================================

Each field's metadata holds ``unit`` and ``description``, and where the MCAP carries the value
``topic`` (the full output topic name) and ``field`` (its place in the message, e.g.
``position[0]``, ``wrench.torque.x``), plus ``frame`` or ``joint`` where one applies. The file's
metadata key ``ujoint_ros`` holds, as JSON, the joint's geometry, the frames and names, and the
input log and topic. pyarrow is imported by this module only, so a replay to MCAP never pays for
it.

Many logs written into one folder (one file per log, ``<stem>_ujoint.parquet``) read as one
dataset, the ``log`` column telling them apart: ``pyarrow.dataset.dataset(folder)``,
``polars.scan_parquet(folder + '/*.parquet')``, DuckDB's ``read_parquet('folder/*.parquet')``.
"""

import json
from pathlib import Path
from typing import Any, BinaryIO, Dict, Iterable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

#: File suffix of a table output, after the ``_ujoint`` of the replay's outputs.
SUFFIX = '.parquet'
#: Parquet column compressions for the replay's ``--compression`` choices.
PARQUET_COMPRESSION = {'zstd': 'zstd', 'lz4': 'lz4', 'none': 'none'}
#: Format version of the file's ``ujoint_ros`` metadata.
METADATA_VERSION = 1

_NS_UTC = pa.timestamp('ns', tz='UTC')
_AXES = ('x', 'y', 'z')


class Column:
    """One column of the table: its name, unit, description and where the MCAP carries it."""

    __slots__ = ('name', 'unit', 'description', 'topic', 'field', 'frame', 'joint', 'nullable',
                 'type')

    def __init__(self, name: str, unit: str, description: str, *, topic: Optional[str] = None,
                 field: Optional[str] = None, frame: Optional[str] = None,
                 joint: Optional[str] = None, nullable: bool = False,
                 type_: pa.DataType = pa.float64()):
        """Describe a column; ``topic`` is the output's name relative to the namespace."""
        self.name = name
        self.unit = unit
        self.description = description
        self.topic = topic
        self.field = field
        self.frame = frame
        self.joint = joint
        self.nullable = nullable
        self.type = type_

    def arrow_field(self, namespace: str = '') -> pa.Field:
        """Return the pyarrow field, its metadata the unit, description, topic and field."""
        metadata: Dict[str, Optional[str]] = {'unit': self.unit,
                                              'description': self.description}
        # A column with a topic names its field too (every one in columns() does).
        if self.topic is not None:
            metadata['topic'] = f'{namespace.rstrip("/")}/{self.topic}'
            metadata['field'] = self.field
        if self.frame is not None:
            metadata['frame'] = self.frame
        if self.joint is not None:
            metadata['joint'] = self.joint
        return pa.field(self.name, self.type, nullable=self.nullable,
                        metadata={key.encode(): value.encode()  # type: ignore[union-attr]
                                  for key, value in metadata.items()})


def columns(*, moving_bend: bool, base_frame: str, cross_frame: str, output_joint: str,
            cross_joints: Sequence[str]) -> Tuple[Column, ...]:
    """
    Return the table's columns, in order, for a replay's parameters.

    ``moving_bend``: shaft_angle_joint is set, so the bend columns are there. ``cross_joints``:
    the two joint names of cross_joint_states (cross, output pin).
    """
    state = 'output_joint_states'
    cross_states = 'cross_joint_states'
    cross_joint, pin_joint = cross_joints
    table = [
        Column('log', '', "the log's name (its file stem)", type_=pa.string()),
        Column('stamp', 'ns', "header stamp of every output: the input's, or its log time "
                              'for a zero stamp (UTC)', topic=state, field='header.stamp',
               type_=_NS_UTC),
        Column('log_time', 'ns', "the input's log time, under which the outputs are logged "
                                 '(UTC)', type_=_NS_UTC),
        Column('input_angle', 'rad', 'phi1: position of the input shaft'),
        Column('input_speed', 'rad/s', 'omega1: speed of the input shaft, measured or '
                                       'estimated'),
        Column('input_acceleration', 'rad/s^2', 'epsilon1: acceleration of the input shaft, '
                                                'estimated'),
        Column('input_torque', 'N*m', "T1: the input shaft's torque on the joint about +x3, "
                                      "from the input's effort; null without one",
               nullable=True),
        Column('output_angle', 'rad', 'phi2: angle of the output shaft about +d', topic=state,
               field='position[0]', joint=output_joint),
        Column('output_speed', 'rad/s', 'omega2: speed of the output shaft', topic=state,
               field='velocity[0]', joint=output_joint),
        Column('output_torque', 'N*m', "T2: the joint's torque on the output shaft about +d; "
                                       'null without an input torque', topic=state,
               field='effort[0]', joint=output_joint, nullable=True),
    ]
    for axis in _AXES + ('w',):
        table.append(Column(f'cross_q{axis}', '1', f'{axis} of the quaternion (x, y, z, w) of '
                                                   'the cross frame in the base frame',
                            topic='cross_orientation', field=f'quaternion.{axis}',
                            frame=base_frame))
    moments = (
        ('cross_moment', 'cross_wrench', cross_frame, False,
         'Euler moment the yokes apply to the cross'),
        ('input_shaft_moment', 'input_shaft_wrench', base_frame, True,
         'moment the joint applies to the input shaft (secondary couple across, -T1 along); '
         'null without an input torque'),
        ('output_shaft_moment', 'output_shaft_wrench', base_frame, True,
         'moment the joint applies to the output shaft (secondary couple across, +T2 along); '
         'null without an input torque'),
    )
    for name, topic, frame, nullable, description in moments:
        for axis in _AXES:
            table.append(Column(f'{name}_{axis}', 'N*m', f'{axis} of the {description}',
                                topic=topic, field=f'wrench.torque.{axis}', frame=frame,
                                nullable=nullable))
    if moving_bend:
        table += [
            Column('shaft_angle', 'rad', 'alpha: the bend between the shafts, from '
                                         'shaft_angle_joint'),
            Column('shaft_angle_rate', 'rad/s', 'alpha-dot: its rate, measured or estimated'),
            Column('shaft_angle_acceleration', 'rad/s^2', 'alpha-double-dot: its '
                                                          'acceleration, estimated'),
        ]
    for name, joint, index in (('cross_joint', cross_joint, 0),
                               ('output_pin_joint', pin_joint, 1)):
        table.append(Column(f'{name}_position', 'rad', f'position of joint {joint} of the '
                                                       'URDF macro', topic=cross_states,
                            field=f'position[{index}]', joint=joint))
        table.append(Column(f'{name}_velocity', 'rad/s', f'velocity of joint {joint} of the '
                                                         'URDF macro', topic=cross_states,
                            field=f'velocity[{index}]', joint=joint))
    return tuple(table)


def log_name(input_path: Union[str, Path]) -> str:
    """Return a log's name for the ``log`` column: the stem of a file, a directory's name."""
    path = Path(input_path)
    return path.name if path.is_dir() else path.stem


class TableWriter:
    """
    Write the replay's per-input values to a Parquet file, one row group per :meth:`write`.

    Use it as a context manager, or call :meth:`close`: the file is valid once closed (the
    footer is written last), also after an error in between. Nothing is held across calls but
    pyarrow's writer, so memory stays that of one block.
    """

    def __init__(self, path: Union[str, Path], *, log: str, parameters: Mapping[str, object],
                 shaft_angle: float, yoke_phase: float, cross_joints: Sequence[str],
                 namespace: str = '',
                 source: Optional[Mapping[str, object]] = None, compression: str = 'zstd',
                 overwrite: bool = False) -> None:
        """
        Open ``path`` for writing.

        ``parameters`` are the node's parameter values (``shaft_angle_joint``, ``base_frame``,
        ``cross_frame``, ``output_joint`` are read); ``shaft_angle`` and ``yoke_phase`` (rad)
        the joint's; ``cross_joints`` the names of cross_joint_states; ``namespace`` that of the
        output topics the metadata names; ``source`` more facts for the file's metadata (the
        input log, its topic). Refuses an existing file unless ``overwrite`` (FileExistsError).
        """
        self.path = Path(path)
        self.log = log
        self.moving_bend = bool(parameters['shaft_angle_joint'])
        self.columns = columns(moving_bend=self.moving_bend,
                               base_frame=str(parameters['base_frame']),
                               cross_frame=str(parameters['cross_frame']),
                               output_joint=str(parameters['output_joint']),
                               cross_joints=cross_joints)
        about = {
            'version': METADATA_VERSION, 'log': log, 'namespace': namespace,
            'shaft_angle': shaft_angle, 'yoke_phase': yoke_phase,
            'shaft_angle_joint': parameters['shaft_angle_joint'] or None,
            'base_frame': parameters['base_frame'], 'cross_frame': parameters['cross_frame'],
            'output_joint': parameters['output_joint'], 'cross_joints': list(cross_joints),
        }
        about.update(source or {})
        self.schema = pa.schema([column.arrow_field(namespace) for column in self.columns],
                                metadata={b'ujoint_ros': json.dumps(about).encode()})
        self.rows = 0
        # Opened exclusively, as BagWriter opens its MCAP: an existing file is never truncated
        # by mistake; pyarrow writes into the stream it is given.
        self._stream: Optional[BinaryIO] = open(self.path, 'wb' if overwrite else 'xb')
        # Floats as BYTE_STREAM_SPLIT (their bytes regrouped by place: the exponents and high
        # mantissa bytes of neighbouring samples compress together), the stamps as deltas (a
        # steady rate is a run of equal numbers): 25 % smaller than PLAIN under zstd for 1 M
        # inputs (doc/table.md). Every reader tested (pyarrow, polars, DuckDB) reads both.
        encodings = {column.name: ('DELTA_BINARY_PACKED' if column.type == _NS_UTC
                                   else 'BYTE_STREAM_SPLIT')
                     for column in self.columns if column.name != 'log'}
        try:
            self._writer = pq.ParquetWriter(self._stream, self.schema,
                                            compression=PARQUET_COMPRESSION[compression],
                                            use_dictionary=['log'], column_encoding=encodings,
                                            write_statistics=True)
        except BaseException:
            self._stream.close()
            raise

    def __enter__(self) -> 'TableWriter':
        """Return the writer."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the file (see :meth:`close`)."""
        self.close()

    def write(self, *, sec: Any, nanosec: Any, log_time: Any, phi1: Any, omega1: Any,
              epsilon1: Any, torque1: Any, has_torque: Any, solution: Any,
              cross_position: Any, cross_velocity: Any,
              bend: Optional[Mapping[str, np.ndarray]] = None) -> None:
        """
        Append one block of answered inputs as a row group; every argument is an array (n,).

        ``sec``, ``nanosec``: the outputs' stamp; ``log_time`` (ns); the model's inputs
        ``phi1``, ``omega1``, ``epsilon1`` and ``torque1`` (any value where ``has_torque`` is
        false); ``solution`` the :class:`ujoint_ros.model.JointSolution` of the block (arrays
        of at least n rows; the first n are taken); ``cross_position`` and ``cross_velocity``
        the (cross, output pin) pairs of cross_joint_states; ``bend`` the model's
        ``shaft_angle``, ``shaft_angle_rate``, ``shaft_angle_acceleration`` with a moving bend.
        The arrays are read before this returns: the caller may reuse them.
        """
        count = len(phi1)
        if not count:
            return
        no_torque = ~np.asarray(has_torque, dtype=bool)
        mask = no_torque if no_torque.any() else None
        stamp = np.asarray(sec, dtype=np.int64) * 1_000_000_000 + np.asarray(nanosec,
                                                                             dtype=np.int64)
        data: Dict[str, object] = {
            'log': pa.repeat(pa.scalar(self.log, pa.string()), count),
            'stamp': pa.array(stamp, _NS_UTC),
            'log_time': pa.array(np.asarray(log_time, dtype=np.int64), _NS_UTC),
            'input_angle': phi1, 'input_speed': omega1, 'input_acceleration': epsilon1,
            'input_torque': pa.array(np.asarray(torque1, dtype=np.float64), mask=mask),
            'output_angle': solution.output_angle[:count],
            'output_speed': solution.output_speed[:count],
            'output_torque': pa.array(np.asarray(solution.output_torque[:count]), mask=mask),
        }
        quaternion = solution.cross_quaternion[:count]
        for k, axis in enumerate(_AXES + ('w',)):
            data[f'cross_q{axis}'] = quaternion[:, k]
        for name, values, nullable in (
                ('cross_moment', solution.cross_moment, False),
                ('input_shaft_moment', solution.input_shaft_moment, True),
                ('output_shaft_moment', solution.output_shaft_moment, True)):
            for k, axis in enumerate(_AXES):
                column = np.asarray(values[:count, k])
                data[f'{name}_{axis}'] = pa.array(column, mask=mask) if nullable else column
        if self.moving_bend:
            for name in ('shaft_angle', 'shaft_angle_rate', 'shaft_angle_acceleration'):
                data[name] = bend[name]  # type: ignore[index]  # given with a moving bend
        (gamma, eta), (gamma_rate, eta_rate) = cross_position, cross_velocity
        data.update(cross_joint_position=gamma, cross_joint_velocity=gamma_rate,
                    output_pin_joint_position=eta, output_pin_joint_velocity=eta_rate)
        arrays = [_column_array(data[column.name], column.type, count)
                  for column in self.columns]
        self._writer.write_table(pa.Table.from_arrays(arrays, schema=self.schema),
                                 row_group_size=count)
        self.rows += count

    def close(self) -> None:
        """Write the footer and close the file; idempotent."""
        if self._stream is None:
            return
        try:
            self._writer.close()
        finally:
            self._stream.close()
            self._stream = None

    def discard(self) -> None:
        """Close the file and remove it (a replay that answered nothing leaves no output)."""
        self.close()
        self.path.unlink(missing_ok=True)


def _column_array(values: Any, type_: pa.DataType, count: int) -> pa.Array:
    """Return ``values`` (a numpy array, a scalar or a pyarrow array) as a column of ``count``."""
    if isinstance(values, (pa.Array, pa.ChunkedArray)):
        return values
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 0:
        values = np.full(count, float(values))
    # pyarrow may take a contiguous float64 array without copying; the writer encodes it before
    # write() returns, and the model reuses its arrays for the next block only after that.
    return pa.array(np.ascontiguousarray(values[:count]), type_)


def read_metadata(path: Union[str, Path]) -> Dict[str, Any]:
    """Return the ``ujoint_ros`` metadata of a table written here (the joint, frames, log)."""
    metadata = pq.read_schema(path).metadata or {}
    try:
        return json.loads(metadata[b'ujoint_ros'])  # type: ignore[no-any-return]  # an object
    except (KeyError, ValueError):
        raise ValueError(f'{path}: no ujoint_ros metadata; not a table ujoint_replay '
                         'wrote') from None


def units(path: Union[str, Path]) -> Dict[str, str]:
    """Return ``{column: unit}`` of a table written here, from its field metadata."""
    schema = pq.read_schema(path)
    return {field.name: (field.metadata or {}).get(b'unit', b'').decode()
            for field in schema}


def dataset_files(folder: Union[str, Path]) -> Iterable[Path]:
    """Return the tables ujoint_replay wrote into ``folder``, sorted."""
    return sorted(Path(folder).glob(f'*_ujoint{SUFFIX}'))
