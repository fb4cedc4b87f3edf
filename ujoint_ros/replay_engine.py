# SPDX-License-Identifier: Apache-2.0
"""
The replay engine: one recorded log in, the joint's outputs for it out, as the live node would.

What it offers (the command line ``ujoint_replay`` is :mod:`ujoint_ros.replay`, many logs at once
:mod:`ujoint_ros.replay_many`; both build on this and nothing here imports them):

- :func:`replay_file` ``(input_path, output_path=None, params=None, **options)``: replay one log
  into one ``.mcap`` given a parameters file; return the summary as a plain, picklable dict
  (never raises for a bad log; Dask's ``client.map(replay_file, paths)`` runs a fleet).
- :func:`replay` ``(settings, warn=None, stop=None)``: the same from a :class:`ReplaySettings`,
  returning the :class:`ujoint_ros.replay_summary.ReplaySummary` and raising
  :class:`ReplayError` (a problem found before anything is written) or
  :class:`NoAnswerError` (no input answered; no output left).
- :func:`load_parameters`, :func:`choose_input_topic`, :func:`output_topics`,
  :func:`normalize_namespace`, :func:`default_output_path`, :func:`check_output_path`: the
  set-up steps, each usable alone.

What a replay does: it reads the input shaft's sensor_msgs/JointState from a bag that ``ros2
bag record`` wrote (a bare ``.mcap``, a rosbag2 directory or an sqlite3 ``.db3``) and writes,
into a new ``.mcap``, what the live ``ujoint_node`` would have published for it:
``output_joint_states``, ``cross_orientation``, ``cross_wrench``, ``cross_joint_states`` and,
for inputs with an effort, ``input_shaft_wrench`` and ``output_shaft_wrench`` (not markers nor
diagnostics), under the node's namespace, with its frames and QoS. Every output carries the
input's header stamp (its log time for a zero stamp, as the node uses its receive time) and the
input's log time.

The numbers are the node's: the same parameters file (``load_params_file`` and
``check_parameters``), the same input rules and estimator (:class:`JointPipeline`, message by
message, in log-time order). Only the model runs differently: vectorized over blocks of inputs
(``CardanJoint.solve`` on arrays), which differs from the node's float path by rounding alone.
Outputs are encoded in bulk (``encode_many``) and written in log-time order, block by block, so
memory stays bounded on long bags.

A damaged input (truncated, a corrupt chunk) keeps what came before the damage: the outputs of
every input read up to there are written, the output file is finished as a valid MCAP, and the
summary's ``error`` names the file and the problem.

An input of which no message is answered (every one dropped: a joint that is not there, or
messages that are no JointState) is no result: :class:`NoAnswerError` says why and names the
joints the input holds, and no output file is left.

With ``output_format`` 'parquet' (``--format parquet``) the same values go, instead of
messages, into a Parquet table of one row per answered input
(:class:`ujoint_ros.table.TableWriter`, a row group per block); the rules above hold for it too.
"""

import collections
import gc
import os
from pathlib import Path
import sys
import time
from typing import (Any, Callable, Dict, Iterable, List, Mapping, NamedTuple,
                    Optional, Sequence, Set, Tuple, TYPE_CHECKING, Union)

import numpy as np
from numpy.typing import NDArray
from ujoint_ros import cdr, replay_blocks
from ujoint_ros.bag import (BagError, BagMessage, BagReader, BagWriter, DEFAULT_CHUNK_SIZE,
                            DEFAULT_MAX_CHUNK_SIZE, message_definition, PathLike, TopicInfo)
from ujoint_ros.estimator import EstimatorSettings
from ujoint_ros.model import CardanJoint, empty_solution, JointSolution
from ujoint_ros.parameters import (check_parameters, config_path, load_params_file, NODE_NAME,
                                   params_files_label, params_paths, ParamsPath, SPEC_BY_NAME)
from ujoint_ros.pipeline import DROP_MALFORMED, JointPipeline, no_answer_reason, PipelineOutput
from ujoint_ros.replay_summary import INTERRUPTED, PROG, ReplaySummary
from ujoint_ros.topics import (find_input_topic, input_candidates, JOINT_STATE, make_encoder,
                               normalize_namespace, Output, output_topics, OUTPUTS, WITH_EFFORT)
from ujoint_ros.urdf_joints import CrossJointState, joint_names
import yaml

if TYPE_CHECKING:   # imported where used, to keep their cost off a replay that needs neither
    from ujoint_ros.live_identify import ReplayIdentification
    from ujoint_ros.table import TableWriter

#: Inputs per block of the vectorized model: large enough that numpy's per-call cost vanishes,
#: small enough that a block's messages take tens of MB at most.
BLOCK_SIZE = 50_000
#: Messages read between two updates of the progress bar.
PROGRESS_STEP = 8192
#: Output chunk compressions, the default first (the mcap library's and Foxglove's default).
COMPRESSIONS = ('zstd', 'lz4', 'none')

#: What every output file's name ends in (``<input stem>_ujoint.mcap``).
OUTPUT_SUFFIX = '_ujoint.mcap'
#: Output formats, the default first: the node's messages as an MCAP bag, or a Parquet table of
#: one row per answered input (:mod:`ujoint_ros.table`); each with the suffix of its file.
OUTPUT_SUFFIXES = {'mcap': OUTPUT_SUFFIX, 'parquet': '_ujoint.parquet'}
FORMATS = tuple(OUTPUT_SUFFIXES)

#: The node's parameter values by name (``load_params_file``, ``check_parameters``).
Values = Dict[str, Any]
#: What ``replay_file`` returns: ``ReplaySummary.as_dict``'s plain values.
SummaryDict = Dict[str, Any]
#: The asked-between-blocks callable of :func:`replay` (true: stop as an interruption does).
Stop = Callable[[], Any]
#: One output piece of a block (see ``_Replayer._flush``): (datas, order keys, channel ids,
#: log times, publish times).
Piece = Tuple[Sequence[bytes], NDArray[np.int64], List[int], List[int], List[int]]
#: The rows of a block that an output takes: all (``slice(None)``) or their places.
Rows = Union[slice, NDArray[np.intp]]


class ReplayError(Exception):
    """A problem that stops the replay before any output is written; one line, naming a file."""


class NoAnswerError(ReplayError):
    """No input of the log was answered; ``summary`` (a ``ReplaySummary``) says what came."""

    def __init__(self, message: str, summary: ReplaySummary) -> None:
        super().__init__(message)
        self.summary = summary


def default_output_path(input_path: PathLike, output_format: str = 'mcap') -> Path:
    """
    Return ``<input stem>_ujoint.mcap`` beside the input (a file or a rosbag2 directory).

    ``<input stem>_ujoint.parquet`` for the ``output_format`` 'parquet'.
    """
    path = Path(input_path)
    resolved = path.resolve()
    stem = resolved.name if path.is_dir() else path.stem
    return resolved.parent / f'{stem}{OUTPUT_SUFFIXES[output_format]}'


class ReplaySettings(NamedTuple):
    """What one replay is asked to do (the command line, parsed)."""

    input_path: Path
    output_path: Optional[Path] = None
    #: the node's parameters files, merged in order (None: the package's config/ujoint.yaml)
    params_file: Optional[ParamsPath] = None
    input_topic: Optional[str] = None
    namespace: str = ''
    copy_input: bool = False
    force: bool = False
    progress: bool = False
    #: chunk compression of the output ('zstd', 'lz4' or 'none') and its chunk size (bytes)
    compression: str = 'zstd'
    chunk_size: int = DEFAULT_CHUNK_SIZE
    max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE
    #: 'mcap' (the node's messages) or 'parquet' (a table, one row per answered input)
    output_format: str = 'mcap'


# -- set-up: parameters, input, output ---------------------------------------------------------

def load_parameters(params_file: ParamsPath, namespace: str = ''
                    ) -> Tuple[Values, Tuple[CardanJoint, EstimatorSettings], List[str]]:
    """
    Return the node's parameter values from ``params_file`` and the (joint, settings) they give.

    ``params_file`` is one file or a sequence of them, merged in order (later values win, as
    ROS merges repeated ``--params-file``). Raises ReplayError naming the file. Keys the node
    does not declare are left out, as the node ignores them; they are returned as the third
    item so the caller can warn.
    """
    try:
        values = load_params_file(params_file, NODE_NAME, namespace)
    except ValueError as error:
        raise ReplayError(str(error)) from None
    ignored = sorted(name for name in values if name not in SPEC_BY_NAME)
    values = {name: value for name, value in values.items() if name in SPEC_BY_NAME}
    try:
        joint, settings = check_parameters(values)
    except ValueError as error:
        raise ReplayError(f'{params_files_label(params_file)}: {error}') from None
    return values, (joint, settings), ignored


def choose_input_topic(bag_path: PathLike, topics: Mapping[str, TopicInfo],
                       requested: Optional[str] = None, namespace: str = '') -> str:
    """
    Return the input topic of a bag whose ``topics`` are its :class:`TopicInfo` by name.

    ``requested`` if given (it must be a JointState topic of the bag), else what
    :func:`ujoint_ros.topics.find_input_topic` finds: the bag's only JointState topic that is
    no node output, else ``<namespace>/input_joint_states``, else /joint_states. Raises
    ReplayError naming the bag otherwise.
    """
    msgtypes = {name: info.msgtype for name, info in topics.items()}
    try:
        topic = find_input_topic(msgtypes, namespace, requested)
    except ValueError as error:
        raise ReplayError(f'{bag_path}: {error}') from None
    if topic is not None:
        return topic
    candidates = input_candidates(msgtypes)
    if candidates:
        raise ReplayError(f'{bag_path}: several JointState topics ({", ".join(candidates)}); '
                          'choose one with --input-topic')
    outputs = sorted(name for name, msgtype in msgtypes.items() if msgtype == JOINT_STATE)
    if outputs:   # a replay's own output, say: no input in it
        raise ReplayError(f'{bag_path}: its JointState topics ({", ".join(outputs)}) are '
                          'ujoint_node outputs, not an input; name one with --input-topic')
    raise ReplayError(f'{bag_path}: no {JOINT_STATE} topic in the bag (it has: '
                      f'{", ".join(sorted(topics)) or "no topics"}); name one with '
                      '--input-topic')


def input_files(input_path: PathLike) -> List[Path]:
    """Return the resolved paths of the input: the file, or the directory and its files."""
    path = Path(input_path).resolve()
    if path.is_dir():
        return [path] + sorted(child.resolve() for child in path.iterdir() if child.is_file())
    return [path]


def check_output_path(output_path: PathLike, input_path: PathLike, force: bool) -> None:
    """
    Raise ReplayError unless ``output_path`` can be written.

    Never the input (a file, or any file of a rosbag2 directory; resolved paths and hard links
    compared), even with ``force``; an existing file only with ``force``.
    """
    output = Path(output_path)
    resolved = output.resolve()
    for existing in input_files(input_path):
        same = resolved == existing
        if not same and output.exists():
            try:
                same = os.path.samefile(output, existing)
            except OSError:
                same = False
        if same:
            raise ReplayError(f'{output}: is the input ({existing}); refusing to overwrite it, '
                              'even with --force; choose another output with -o')
    if output.is_dir():
        raise ReplayError(f'{output}: is a directory; the output is a single .mcap file')
    if (output.exists() or output.is_symlink()) and not force:
        raise ReplayError(f'{output}: already exists; pass --force to replace it')
    if not resolved.parent.is_dir():
        raise ReplayError(f'{output}: cannot create it: no directory {resolved.parent}')


def offered_qos(profile_yaml: Optional[str]) -> Optional[Tuple[str, int]]:
    """
    Return (reliability, depth) of a channel's ``offered_qos_profiles`` YAML, or None.

    Older rosbag2 metadata stores the reliability as a number (1 reliable, 2 best effort);
    an unset or zero depth (keep-all) becomes 1, the least BagWriter records.
    """
    if not profile_yaml:
        return None
    try:
        profiles = yaml.safe_load(profile_yaml)
    except yaml.YAMLError:
        return None
    if not isinstance(profiles, list) or not profiles or not isinstance(profiles[0], dict):
        return None
    profile = profiles[0]
    reliability = profile.get('reliability')
    reliability = 'best_effort' if reliability in ('best_effort', 2) else 'reliable'
    depth = profile.get('depth')
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
        depth = 1
    return reliability, depth


def copy_plan(input_path: PathLike, topics: Mapping[str, TopicInfo], outputs: Iterable[str]
              ) -> List[Tuple[str, str, Dict[str, Any]]]:
    """
    Return [(topic, msgtype, add_topic keywords)] to copy every topic of the input as it is.

    Each topic keeps its own schema text and offered QoS profiles. Raises ReplayError for a
    topic that the outputs would share, or that has no schema text and whose message definition
    BagWriter cannot find either.
    """
    clashes = sorted(set(topics) & set(outputs))
    if clashes:
        raise ReplayError(
            f'{input_path}: the bag already has {", ".join(clashes)}, where the replay writes; '
            'with --copy-input, pass --namespace to put the outputs elsewhere')
    plan = []
    for topic, info in topics.items():
        if info.definition is None:
            try:
                message_definition(info.msgtype)
            except (LookupError, ValueError, OSError) as error:
                raise ReplayError(f'{input_path}: cannot copy topic {topic}: no message '
                                  f'definition of {info.msgtype!r} here ({error})') from None
        keywords: Dict[str, Any] = {'definition': info.definition, 'type_hash': info.type_hash}
        try:
            profiles = yaml.safe_load(info.offered_qos) if info.offered_qos else None
        except yaml.YAMLError:
            profiles = None
        if isinstance(profiles, list) and all(isinstance(p, dict) for p in profiles):
            keywords['offered_qos'] = profiles
        plan.append((topic, info.msgtype, keywords))
    return plan


# -- the replay itself -------------------------------------------------------------------------

class _Replayer:
    """One pass over the input: the pipeline message by message, the model per block."""

    #: whether :meth:`run` may take the block path (tests compare it with the per-message one)
    block_path = True

    def __init__(self, writer: Optional[BagWriter], summary: ReplaySummary, joint: CardanJoint,
                 settings: EstimatorSettings, values: Values, input_topic: str,
                 copy_topics: Sequence[Tuple[str, str, Dict[str, Any]]],
                 table: Optional['TableWriter'] = None) -> None:
        # None only with a table (--format parquet), which never writes messages (the ignore).
        self.writer: BagWriter = writer  # type: ignore[assignment]
        #: a ujoint_ros.table.TableWriter that takes each block's values instead of the
        #: writer's messages (--format parquet); the writer is then None
        self.table = table
        self.summary = summary
        self.joint = joint
        self.input_topic = input_topic
        # The pipeline applies every input rule and runs the estimator as in the node; accept()
        # leaves the model to the replay, which solves a block of accepted inputs at once.
        self.pipeline = JointPipeline(joint, settings, values['input_joint'],
                                      values['shaft_angle_joint'])
        # The model's outputs, kept from block to block (out=): taking 10 MB fresh for each
        # block of 50,000 inputs costs the model time (benchmarks/NOTES.md).
        self._solution_arrays: Optional[JointSolution] = None
        self.cross_joints = CrossJointState(joint.shaft_angle, joint.yoke_phase)
        #: (output, its channel id, its encoder's encode_many), in topics.OUTPUTS' order
        self.outputs: List[Tuple[Output, int, Callable[..., List[bytes]]]] = []
        self.channel_topics: Dict[int, str] = {}
        self.copy_channels: Dict[str, int] = {}
        self.copy = False
        self.identification: Optional['ReplayIdentification'] = None
        summary.identification = None
        if writer is not None:
            self._add_channels(writer, values, copy_topics)
        # identify_output_joint: what the node reports of it, on /diagnostics (live_identify).
        if values['identify_output_joint']:
            # Imported here: live_identify imports scipy.optimize, 1.0-1.4 s of every replay's
            # start-up (a fifth of a 100k-message replay) that a replay without it never uses.
            from ujoint_ros import live_identify
            status_name = summary.topics[0].rsplit('/', 1)[0] + '/' + NODE_NAME
            self.identification = summary.identification = live_identify.ReplayIdentification(
                values, status_name)
            if writer is not None:
                self.channel_diagnostics = writer.add_topic(
                    '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'reliable', 10)

    def _add_channels(self, writer: BagWriter, values: Values,
                      copy_topics: Sequence[Tuple[str, str, Dict[str, Any]]]) -> None:
        """Add the output topics, their encoders and the copied topics to the MCAP writer."""
        qos, depth = values['qos_reliability'], values['qos_depth']
        # One channel and one bulk encoder per output of topics.OUTPUTS, in its order (the
        # node's publishing order, and the order of the channels in the file).
        for output, topic in zip(OUTPUTS, self.summary.topics):
            channel = writer.add_topic(topic, output.msgtype, qos, depth)
            self.outputs.append((output, channel, make_encoder(output, values).encode_many))
            self.channel_topics[channel] = topic
        # Copied topics keep their names; their channels come from the same writer.
        self.copy_channels = {topic: writer.add_topic(topic, msgtype, **keywords)
                              for topic, msgtype, keywords in copy_topics}
        self.copy = bool(copy_topics)

    def run(self, messages: Iterable[BagMessage], progress: Any = None,
            stop: Optional[Stop] = None) -> Optional[BaseException]:
        """
        Replay ``messages`` (BagMessage, log-time order); return what ended them early, or None.

        That is the BagError of a damaged input, or a KeyboardInterrupt (also when ``stop``, a
        callable asked every PROGRESS_STEP messages, returns true). Everything read before
        it is answered and written; it is returned, not raised, so that the caller reports it
        after finishing the output.

        A replay that copies nothing, identifies nothing and has a fixed bend takes the block
        path (:mod:`ujoint_ros.replay_blocks`): the same output, bytes and counts, at a
        fraction of the cost; ``block_path=False`` keeps it message by message.
        """
        if self.block_path and replay_blocks.supported(self):
            return replay_blocks.BlockReplay(self, BLOCK_SIZE, PROGRESS_STEP).run(
                messages, progress, stop)
        summary = self.summary
        pipeline = self.pipeline
        process = pipeline.accept_read
        read_message = cdr.read_joint_state
        malformed = cdr.CdrError
        input_topic = self.input_topic
        copy = self.copy
        rows: List[PipelineOutput] = []
        positions: List[int] = []
        log_times: List[int] = []
        copied: List[BagMessage] = []
        append_row, append_position, append_log = rows.append, positions.append, log_times.append
        append_copied = copied.append
        index = 0
        read = 0
        next_progress = 1 if stop is not None else PROGRESS_STEP   # a stop asked at once
        error: Optional[BaseException] = None
        try:
            for message in messages:
                if message.topic == input_topic:
                    summary.inputs += 1
                    try:
                        layout, sec, nanosec, values = read_message(message.data)
                    except malformed:
                        pipeline.drop(DROP_MALFORMED)
                    else:
                        if self.identification is not None:
                            self._identify(layout, sec, nanosec, values, message.log_time)
                        out = process(layout, sec, nanosec, values, message.log_time)
                        if out is not None:
                            append_row(out)
                            append_position(index)
                            append_log(message.log_time)
                if copy:
                    append_copied(message)
                index += 1
                if index >= BLOCK_SIZE:
                    read += index
                    summary.read = read
                    self._flush(rows, positions, log_times, copied)
                    rows.clear()
                    positions.clear()
                    log_times.clear()
                    copied.clear()
                    index = 0
                if read + index >= next_progress:
                    next_progress += PROGRESS_STEP
                    if replay_blocks.progress_asks_stop(progress, read + index, stop):
                        error = KeyboardInterrupt()
                        break
        except BagError as bag_error:
            error = bag_error
        except KeyboardInterrupt:
            error = KeyboardInterrupt()
        read += index
        summary.read = read
        self._flush(rows, positions, log_times, copied)
        if progress is not None:
            progress.update(read - progress.n)
        return error

    def _identify(self, layout: Any, sec: int, nanosec: int, values: Sequence[float],
                  log_time: int) -> None:
        due = self.identification.record_read(  # type: ignore[union-attr]  # called when set
            layout, sec, nanosec, values, log_time)
        if due is not None and self.writer is not None:
            self.writer.write(self.channel_diagnostics, due[1], due[0])

    def _flush(self, rows: List[PipelineOutput], positions: List[int], log_times: List[int],
               copied: List[BagMessage]) -> None:
        """Solve, encode and write one block, in log-time order; update the counts."""
        summary = self.summary
        pipeline = self.pipeline
        summary.accepted = pipeline.accepted
        summary.drops = collections.Counter(pipeline.drops)
        summary.repairs = collections.Counter(pipeline.repairs)
        # Pieces: (datas, order keys, channel ids, log times, publish times), one per output
        # topic (two for the JointState: with and without effort) and one for copied messages.
        pieces: List[Piece] = []
        if rows:
            pieces.extend(self._solve_block(rows, positions, log_times))
        if copied:
            pieces.append(self._copied_piece(copied))
        if not pieces:
            return
        datas: List[bytes] = []
        channels: List[int] = []
        logs: List[int] = []
        publishes: List[int] = []
        for piece_datas, _, piece_channels, piece_logs, piece_publishes in pieces:
            datas.extend(piece_datas)
            channels.extend(piece_channels)
            logs.extend(piece_logs)
            publishes.extend(piece_publishes)
        # Keys are 8 * (the input's place in the block) + (0 for the input itself, 1..6 for
        # its outputs in the node's publishing order): sorted, every message follows the input
        # it answers, and the log times come out in the reader's (log-time) order.
        order = np.argsort(np.concatenate([piece[1] for piece in pieces]), kind='stable')
        order = order.tolist()
        self.writer.write_many([channels[k] for k in order], [datas[k] for k in order],
                               [logs[k] for k in order], [publishes[k] for k in order])
        counts = collections.Counter(channels)
        for channel, topic in self.channel_topics.items():
            summary.written[topic] += counts.get(channel, 0)
        for topic, channel in self.copy_channels.items():
            summary.written[topic] += counts.get(channel, 0)
        summary.copied += len(copied)

    def _solve_block(self, accepted: List[PipelineOutput], positions: List[int],
                     log_times: List[int]) -> List[Piece]:
        """Return the output pieces of one block of accepted inputs (see :meth:`_flush`)."""
        count = len(accepted)
        # The inputs' fields as tuples; each becomes the array of the same name.
        sec_, nanosec_, phi1_, omega1_, epsilon1_, torque1, _, bends = zip(*accepted)
        phi1 = np.array(phi1_, dtype=np.float64)
        sec = np.array(sec_, dtype=np.int64)
        nanosec = np.array(nanosec_, dtype=np.int64)
        has_torque = np.fromiter((t is not None for t in torque1), dtype=bool, count=count)
        torque = np.fromiter((0.0 if t is None else t for t in torque1), dtype=np.float64,
                             count=count)
        omega1 = np.array(omega1_, dtype=np.float64)
        # Any: empty_solution's fields are all arrays (JointSolution's say float or array).
        arrays: Any = self._solution_arrays
        if arrays is None or len(arrays.output_angle) < count:
            arrays = self._solution_arrays = empty_solution(max(count, BLOCK_SIZE))
        # A moving bend (shaft_angle_joint): every row has its (alpha, rate, acceleration).
        bend: Dict[str, NDArray[np.float64]] = {} if bends[0] is None else dict(zip(
            ('shaft_angle', 'shaft_angle_rate', 'shaft_angle_acceleration'),
            np.array(bends, dtype=np.float64).T))
        epsilon1 = np.array(epsilon1_, dtype=np.float64)
        solution = self.joint.solve(phi1, omega1, epsilon1, torque, check=False,
                                    out=JointSolution(*(v[:count] for v in arrays)),
                                    **bend)
        self.summary.add_solutions(omega1, torque, has_torque, solution)
        if self.table is not None:   # --format parquet: the block's row group, no messages
            position, velocity = self.cross_joints.of(phi1, solution, bend.get('shaft_angle'),
                                                      bend.get('shaft_angle_rate', 0.0))
            self.table.write(sec=sec, nanosec=nanosec, log_time=log_times, phi1=phi1,
                             omega1=omega1, epsilon1=epsilon1, torque1=torque,
                             has_torque=has_torque, solution=solution,
                             cross_position=position, cross_velocity=velocity,
                             bend=bend or None)
            self.summary.table_rows += count  # type: ignore[operator]  # 0 for a table
            return []
        keys = np.array(positions, dtype=np.int64) * 8
        angle, speed = solution.output_angle, solution.output_speed
        zeros = np.zeros(count)
        every = slice(None)

        def piece(datas: Sequence[bytes], sub_order: int, channel: int,
                  taken: Rows = every) -> Piece:
            if taken is every:
                times = log_times
            else:   # the places: an array (mypy does not narrow by `is every`)
                times = [log_times[k] for k in taken.tolist()]  # type: ignore[union-attr]
            return datas, keys[taken] + sub_order, [channel] * len(times), times, times

        # Rows with an input torque get an effort and the two shaft wrenches, as in the node.
        torque_rows: Optional[Rows]
        plain_rows: Optional[Rows]
        if has_torque.all():
            torque_rows, plain_rows = every, None
        elif not has_torque.any():
            torque_rows, plain_rows = None, every
        else:
            torque_rows, plain_rows = np.flatnonzero(has_torque), np.flatnonzero(~has_torque)
        cross_joints: Optional[Tuple[NDArray[np.float64], NDArray[np.float64]]] = None
        pieces: List[Piece] = []
        for sub_order, (output, channel, encode) in enumerate(self.outputs, start=1):
            if output.encoder is cdr.SingleJointStateEncoder:
                # The output state: with its torque where the input had one, else without.
                angle, speed, torque2 = (getattr(solution, name) for name in output.carries)
                for rows, effort in ((torque_rows, torque2), (plain_rows, None)):
                    if rows is not None:
                        pieces.append(piece(encode(
                            sec[rows], nanosec[rows], angle[rows], speed[rows],
                            None if effort is None else effort[rows]), sub_order, channel, rows))
                continue
            rows = torque_rows if output.when == WITH_EFFORT else every
            if rows is None:
                continue
            field, = output.carries
            if output.encoder is cdr.QuaternionStampedEncoder:
                columns = getattr(solution, field)[rows].T
            elif output.encoder is cdr.WrenchStampedEncoder:   # the moment, with a zero force
                z = zeros[rows]
                columns = (z, z, z, *getattr(solution, field)[rows].T)
            else:   # cross_joints: the URDF macro's joints, moved as the solution says
                if cross_joints is None:
                    position, velocity = self.cross_joints.of(
                        phi1, solution, bend.get('shaft_angle'),
                        bend.get('shaft_angle_rate', 0.0))
                    cross_joints = (np.stack(position, axis=-1), np.stack(velocity, axis=-1))
                columns = (cross_joints[0][rows], cross_joints[1][rows])
            pieces.append(piece(encode(sec[rows], nanosec[rows], *columns), sub_order, channel,
                                rows))
        return pieces

    def _copied_piece(self, copied: List[BagMessage]) -> Piece:
        """Return the piece of one block's copied input messages (see :meth:`_flush`)."""
        channels = self.copy_channels
        return ([message.data for message in copied],
                np.arange(len(copied), dtype=np.int64) * 8,
                [channels[message.topic] for message in copied],
                [message.log_time for message in copied],
                [message.publish_time for message in copied])


def replay(settings: ReplaySettings, warn: Optional[Callable[[str], Any]] = None,
           stop: Optional[Stop] = None) -> ReplaySummary:
    """
    Run one replay; return its :class:`ReplaySummary` (``error`` set if it ended early).

    Everything that can be checked before writing is checked first: a problem there raises
    ReplayError (or BagError) and no output file is created. A pass that answers no input
    raises ReplayError too (:func:`ujoint_ros.pipeline.no_answer_reason`) and removes the
    output it began. ``warn`` is called with one-line warnings (default: print them on
    stderr). ``stop``, if given, is asked between blocks of messages whether to end as an
    interruption does (the output then holds what was read).
    """
    warn = warn or (lambda text: print(f'{PROG}: warning: {text}', file=sys.stderr))
    params_file = params_paths(settings.params_file or config_path())
    namespace = settings.namespace
    values, (joint, estimator), ignored = load_parameters(params_file, namespace)
    if ignored:
        warn(f'{params_files_label(params_file)}: ignoring parameters the node does not '
             f'declare: {", ".join(ignored)}')
    input_path = Path(settings.input_path)
    output_format = settings.output_format
    if output_format not in FORMATS:
        raise ReplayError(f'unknown output format {output_format!r}; one of: '
                          f'{", ".join(FORMATS)}')
    if output_format == 'parquet':
        try:
            import pyarrow.parquet  # noqa: F401 - only to say now, not half-way, if it is missing
        except ImportError as missing:
            raise ReplayError(f'--format parquet needs pyarrow ({missing}); pip install '
                              'pyarrow') from None
    if output_format != 'mcap' and settings.copy_input:
        raise ReplayError('--copy-input copies the input messages into the output MCAP; a '
                          f'{output_format} table has no place for them')
    output_path = Path(settings.output_path or default_output_path(input_path, output_format))
    topics_out = output_topics(namespace)
    with BagReader(input_path, settings.max_chunk_size) as bag:
        topics = bag.topics()
        if not any(info.message_count for info in topics.values()):
            # A bag cut off before its first chunk holds no message that can be trusted: say so
            # rather than call it empty.
            for _ in bag.messages():
                break
            raise ReplayError(f'{input_path}: the bag holds no messages')
        input_topic = choose_input_topic(input_path, topics, settings.input_topic, namespace)
        if not topics[input_topic].message_count:
            raise ReplayError(f'{input_path}: topic {input_topic} holds no messages')
        copy_topics = (copy_plan(input_path, topics, topics_out.values()) if settings.copy_input
                       else [])
        check_output_path(output_path, input_path, settings.force)
        selected = None if settings.copy_input else [input_topic]
        total = sum(info.message_count for name, info in topics.items()
                    if selected is None or name in selected)
        messages = bag.messages(selected)
        summary = ReplaySummary(input_path, output_path, input_topic, list(topics_out.values()),
                                joint)
        started = time.monotonic()
        progress = _progress_bar(total) if settings.progress else None
        gc_was_enabled = gc.isenabled()
        # The pass creates millions of short-lived objects and no reference cycles: the cyclic
        # collector would only rescan the block held in memory, again and again.
        gc.disable()
        try:
            if output_format == 'mcap':
                with BagWriter(output_path, compression=settings.compression,
                               chunk_size=settings.chunk_size,
                               overwrite=settings.force) as writer:
                    replayer = _Replayer(writer, summary, joint, estimator, values,
                                         input_topic, copy_topics)
                    error = replayer.run(messages, progress, stop)
            else:
                summary.table_rows = 0
                with _open_table(output_path, settings, values, joint, input_topic) as table:
                    replayer = _Replayer(None, summary, joint, estimator, values, input_topic,
                                         copy_topics, table=table)
                    error = replayer.run(messages, progress, stop)
        finally:
            if gc_was_enabled:
                gc.enable()
            if progress is not None:
                progress.close()
            summary.elapsed = time.monotonic() - started
    if isinstance(error, KeyboardInterrupt):
        summary.error = INTERRUPTED
    elif error is not None:
        summary.error = str(error)
    elif not summary.accepted:
        # Nothing answered: an empty output would pass for a result. Say why, name the joints
        # the input holds, and leave no output file.
        reason = no_answer_reason(summary.drops, input_topic, values['input_joint'],
                                  _joint_names(input_path, input_topic, settings.max_chunk_size))
        output_path.unlink(missing_ok=True)
        raise NoAnswerError(f'{input_path}: {reason}; no output written', summary)
    return summary


def _open_table(output_path: Path, settings: ReplaySettings, values: Values, joint: CardanJoint,
                input_topic: str) -> 'TableWriter':
    """Return the TableWriter of a --format parquet replay (pyarrow is imported only here)."""
    from ujoint_ros import table
    try:
        return table.TableWriter(
            output_path, log=table.log_name(settings.input_path), parameters=values,
            shaft_angle=joint.shaft_angle, yoke_phase=joint.yoke_phase,
            cross_joints=joint_names(values['urdf_prefix']), namespace=settings.namespace,
            source={'input': str(settings.input_path), 'input_topic': input_topic},
            compression=settings.compression, overwrite=settings.force)
    except OSError as error:   # appeared since check_output_path, or cannot be created
        raise ReplayError(f'{output_path}: cannot write the table: '
                          f'{error.strerror or error}') from None


def replay_file(input_path: PathLike, output_path: Optional[PathLike] = None,
                params: Optional[ParamsPath] = None, *, input_topic: Optional[str] = None,
                namespace: str = '', copy_input: bool = False, force: bool = False,
                compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
                max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE, stop: Optional[Stop] = None,
                output_format: str = 'mcap') -> SummaryDict:
    """
    Replay one log; return its summary as a plain dict (:meth:`ReplaySummary.as_dict`).

    ``input_path`` is a ``.mcap`` file or a rosbag2 directory; ``output_path`` the ``.mcap`` to
    write (default: ``<input stem>_ujoint.mcap`` beside the input); ``params`` a
    ``ros__parameters`` YAML file of the node, or a list of them merged in order, later values
    winning (default: the package's ``config/ujoint.yaml``). The keywords are the command
    line's options (``output_format`` is ``--format``: 'mcap' or 'parquet', whose default
    output is ``<input stem>_ujoint.parquet``); ``stop``: see :func:`replay`.

    Never raises for a bad log: a log that cannot be replayed gives a dict with ``status``
    'failed', ``error`` its one-line reason (naming the file) and no output; a damaged one
    gives 'damaged' with the outputs of what came before the damage. The value pickles, so the
    function can run in worker processes or on a cluster (Dask's ``client.map(replay_file,
    paths)``), one log per call. Warnings (parameters the node does not declare) are in its
    ``warnings`` list instead of on stderr.
    """
    settings = ReplaySettings(
        input_path=Path(input_path),
        output_path=Path(output_path) if output_path is not None else None,
        params_file=params_paths(params) if params is not None else None,
        input_topic=input_topic,
        namespace=normalize_namespace(namespace), copy_input=copy_input, force=force,
        compression=compression, chunk_size=chunk_size, max_chunk_size=max_chunk_size,
        output_format=output_format)
    started = time.monotonic()
    warnings: List[str] = []
    try:
        summary = replay(settings, warn=warnings.append, stop=stop).as_dict()
    except NoAnswerError as error:   # a row with what was read and dropped, and no output
        summary = error.summary.as_dict()
        summary.update(status='failed', error=one_line(error), outputs=0, copied=0)
    except (ReplayError, BagError, ValueError) as error:
        summary = failed_summary(settings, one_line(error), time.monotonic() - started)
    summary['warnings'] = warnings
    return summary


def failed_summary(settings: ReplaySettings, reason: str, elapsed: float = 0.0,
                   status: str = 'failed') -> SummaryDict:
    """Return the :func:`replay_file` dict of a log that gave no output, for ``reason``."""
    output = settings.output_path or default_output_path(settings.input_path,
                                                         settings.output_format)
    return {
        'input': str(settings.input_path), 'output': str(output), 'input_topic': None,
        'status': status, 'error': reason, 'messages': 0, 'inputs': 0, 'answered': 0,
        'outputs': 0, 'copied': 0, 'drops': {}, 'repairs': {}, 'ratio_min': None,
        'ratio_max': None, 'cos_a': None, 'inv_cos_a': None, 'shaft_angle': None,
        'peaks': {}, 'elapsed': elapsed,
    }


#: Input messages read, at most, for the joint names an unanswered input holds.
_NAMES_SCAN_LIMIT = 100_000


def _joint_names(input_path: PathLike, input_topic: str,
                 max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE) -> List[str]:
    """Return the sorted joint names of the first messages of ``input_topic`` that decode."""
    names: Set[str] = set()
    with BagReader(input_path, max_chunk_size) as bag:
        for count, message in enumerate(bag.messages([input_topic])):
            if count >= _NAMES_SCAN_LIMIT:
                break
            try:
                layout = cdr.read_joint_state(message.data)[0]
            except cdr.CdrError:
                continue
            names.update(layout.name)
    return sorted(names)


def _progress_bar(total: int) -> Any:
    from tqdm import tqdm   # only a run that draws it pays the import
    return tqdm(total=total, unit='msg', unit_scale=True, file=sys.stderr, desc=PROG,
                dynamic_ncols=True, leave=False)


def one_line(error: object) -> str:
    """Return an error message on one line (YAML errors, for one, span several)."""
    return ' '.join(str(error).split())
