# SPDX-License-Identifier: Apache-2.0
"""
The replay's block path: a block of inputs decoded, ruled, solved, encoded and written at once.

The per-message path of ``replay_engine._Replayer`` spends most of its time in Python per
message: decoding, the input rules, the estimator, and handing the writer one bytes object per
output. Here a block of ``block_size`` read messages goes through

1. :func:`ujoint_ros.cdr_block.decode_joint_states` (numpy over the repeating layout);
2. :class:`ujoint_ros.block_pipeline.BlockPipeline` (layout rules as masks, the value rules and
   the estimator in one loop on floats, its state carried from block to block);
3. ``CardanJoint.solve`` on the block's accepted inputs, as the per-message path calls it;
4. :class:`ujoint_ros.cdr_block.RecordLayout`: the MCAP records of each input's outputs in the
   node's publishing order, headers and CDR bodies, filled as one numpy structured array, and
   ``BagWriter.write_records`` cutting them into chunks.

The blocks are the per-message path's (``block_size`` messages read), so the model sees the
very same arrays, and the output file is the same, byte for byte
(test/test_replay_blocks.py). Taken when the replay copies no input topic, identifies nothing
and has a fixed bend (:func:`supported`); the per-message path does the rest.
"""

import collections
from itertools import islice
from typing import Any, Callable, Dict, Iterable, List, Optional

import numpy as np
from ujoint_ros import cdr, topics
from ujoint_ros.bag import BagError
from ujoint_ros.block_pipeline import BlockPipeline, supports
from ujoint_ros.cdr_block import decode_joint_states, RecordLayout
from ujoint_ros.model import empty_solution, JointSolution


def progress_asks_stop(progress: Any, done: int, stop: Optional[Callable[[], Any]]) -> bool:
    """Move ``progress`` (a tqdm bar, or None) to ``done`` messages; return what stop() says."""
    if progress is not None:
        progress.update(done - progress.n)
    return stop is not None and bool(stop())


def supported(replayer: Any) -> bool:
    """Return whether ``replayer`` (a ``replay_engine._Replayer``) can take the block path."""
    return (not replayer.copy and replayer.identification is None
            and supports(replayer.pipeline))


class BlockReplay:
    """The block path of one replay, around its ``_Replayer`` (channels, encoders, summary)."""

    def __init__(self, replayer: Any, block_size: int, progress_step: int) -> None:
        """Wrap ``replayer``; lay out its records (none for a table output)."""
        self.replayer = replayer
        self.block_size = block_size
        self.progress_step = progress_step
        self.block_pipeline = BlockPipeline(replayer.pipeline)
        # None only for a table output, which never lays out nor uses them (the ignores).
        self.plain: RecordLayout = None  # type: ignore[assignment]
        self.torque: RecordLayout = None  # type: ignore[assignment]
        if replayer.table is None:
            self._lay_out_records(replayer)

    def _lay_out_records(self, replayer: Any) -> None:
        """Lay out the MCAP records of an input with and without torque."""
        # The replayer's outputs (topics.OUTPUTS' order: the node's publishing order, the
        # per-message path's order keys 1..6), each with its channel and bulk encoder.
        by_name = {output.name: (channel, encode.__self__)
                   for output, channel, encode in replayer.outputs}
        state, state_encoder = by_name[topics.OUTPUT_JOINT_STATES]
        orientation, orientation_encoder = by_name[topics.CROSS_ORIENTATION]
        cross, cross_encoder = by_name[topics.CROSS_WRENCH]
        self.channel_input, input_encoder = by_name[topics.INPUT_SHAFT_WRENCH]
        self.channel_output, output_encoder = by_name[topics.OUTPUT_SHAFT_WRENCH]
        cross_states, cross_states_encoder = by_name[topics.CROSS_JOINT_STATES]
        self.plain = RecordLayout([
            (state, state_encoder._layouts[False]), (orientation, orientation_encoder._layout),
            (cross, cross_encoder._layout), (cross_states, cross_states_encoder._layout)])
        self.torque = RecordLayout([
            (state, state_encoder._layouts[True]), (orientation, orientation_encoder._layout),
            (cross, cross_encoder._layout), (self.channel_input, input_encoder._layout),
            (self.channel_output, output_encoder._layout),
            (cross_states, cross_states_encoder._layout)])
        self.joint_count = len(cross_states_encoder.joint_names)

    def run(self, messages: Iterable[Any], progress: Any = None,
            stop: Optional[Callable[[], Any]] = None) -> Optional[BaseException]:
        """``_Replayer.run`` for the block path: same returns, counts, progress and stops."""
        summary = self.replayer.summary
        iterator = iter(messages)
        # BagMessage tuples of the block; list.extend keeps what a damaged input yielded
        # before its BagError.
        block: List[Any] = []
        read = 0
        next_progress = 1 if stop is not None else self.progress_step   # a stop asked at once
        error: Optional[BaseException] = None
        try:
            while True:
                wanted = min(self.block_size - len(block), next_progress - read - len(block))
                before = len(block)
                # Only the input topic is read on this path (no --copy-input).
                block.extend(islice(iterator, wanted))
                ended = len(block) - before < wanted
                if len(block) >= self.block_size:
                    read += len(block)
                    summary.read = read
                    self._flush(block)
                    block.clear()
                if ended:
                    break
                if read + len(block) >= next_progress:
                    next_progress += self.progress_step
                    if progress_asks_stop(progress, read + len(block), stop):
                        error = KeyboardInterrupt()
                        break
        except BagError as bag_error:
            error = bag_error
        except KeyboardInterrupt:
            error = KeyboardInterrupt()
        read += len(block)
        summary.read = read
        self._flush(block)
        if progress is not None:
            progress.update(read - progress.n)
        return error

    def _flush(self, block: List[Any]) -> None:
        """Decode, rule, solve, encode and write one block of messages; update the summary."""
        datas = [message[2] for message in block]
        log_times = [message[3] for message in block]
        replayer = self.replayer
        summary = replayer.summary
        pipeline = replayer.pipeline
        summary.inputs += len(datas)
        if datas:
            accepted = self.block_pipeline.accept(decode_joint_states(datas), log_times)
        summary.accepted = pipeline.accepted
        summary.drops = collections.Counter(pipeline.drops)
        summary.repairs = collections.Counter(pipeline.repairs)
        if datas and len(accepted.index):
            times = np.array(log_times, dtype=np.int64)[accepted.index]
            self._write(accepted, times)

    def _write(self, accepted: Any, log_times: np.ndarray) -> None:
        """Solve the accepted inputs and write their outputs, as ``_solve_block`` does."""
        replayer = self.replayer
        count = len(accepted.index)
        sec, nanosec = cdr.check_stamp_columns(accepted.sec, accepted.nanosec, count)
        phi1, omega1, torque = accepted.phi1, accepted.omega1, accepted.torque1
        has_torque = accepted.has_torque
        arrays = replayer._solution_arrays
        if arrays is None or len(arrays.output_angle) < count:
            arrays = replayer._solution_arrays = empty_solution(max(count, self.block_size))
        solution = replayer.joint.solve(phi1, omega1, accepted.epsilon1, torque, check=False,
                                        out=JointSolution(*(v[:count] for v in arrays)))
        replayer.summary.add_solutions(omega1, torque, has_torque, solution)
        position, velocity = replayer.cross_joints.of(phi1, solution, None, 0.0)
        if replayer.table is not None:   # --format parquet: the block's row group, no messages
            replayer.table.write(sec=sec, nanosec=nanosec, log_time=log_times.tolist(),
                                 phi1=phi1, omega1=omega1, epsilon1=accepted.epsilon1,
                                 torque1=torque, has_torque=has_torque, solution=solution,
                                 cross_position=position, cross_velocity=velocity, bend=None)
            replayer.summary.table_rows += count
            return
        position = np.stack(position, axis=-1)
        velocity = np.stack(velocity, axis=-1)
        writer = replayer.writer
        sequence_base: Dict[int, int] = {}
        for channel in self.torque.channels:
            sequence_base[channel] = writer.next_sequence(channel)
        torque_rows = np.flatnonzero(has_torque)
        plain_rows = np.flatnonzero(~has_torque)
        blobs: Dict[RecordLayout, bytes] = {}
        for layout, rows in ((self.plain, plain_rows), (self.torque, torque_rows)):
            if not len(rows):
                continue
            columns = {(0, 'position'): solution.output_angle[rows],
                       (0, 'velocity'): solution.output_speed[rows]}
            if layout is self.torque:
                columns[(0, 'effort')] = solution.output_torque[rows]
            columns.update(((1, name), solution.cross_quaternion[rows, axis])
                           for axis, name in enumerate('xyzw'))
            # The forces stay the template's zeros.
            columns.update(((2, name), solution.cross_moment[rows, axis])
                           for axis, name in enumerate(('tx', 'ty', 'tz')))
            if layout is self.torque:
                for k, moment in ((3, solution.input_shaft_moment),
                                  (4, solution.output_shaft_moment)):
                    columns.update(((k, name), moment[rows, axis])
                                   for axis, name in enumerate(('tx', 'ty', 'tz')))
            last = len(layout.channels) - 1
            for index in range(self.joint_count):
                columns[(last, f'position{index}')] = position[rows, index]
                columns[(last, f'velocity{index}')] = velocity[rows, index]
            # Channels every input has are numbered over all inputs, the shaft wrenches over
            # the inputs with a torque.
            sequences = [sequence_base[channel] + (
                np.arange(len(rows)) if channel in (self.channel_input, self.channel_output)
                else rows)
                         for channel in layout.channels]
            blobs[layout] = layout.fill(len(rows), (sec[rows], nanosec[rows]), columns,
                                        sequences, log_times[rows])
        self._hand_over(blobs, has_torque, log_times)
        # Each layout's inputs wrote one message on each of its channels.
        for layout, rows in ((self.plain, plain_rows), (self.torque, torque_rows)):
            for channel in layout.channels:
                replayer.summary.written[replayer.channel_topics[channel]] += len(rows)

    def _hand_over(self, blobs: Dict[RecordLayout, bytes], has_torque: np.ndarray,
                   log_times: np.ndarray) -> None:
        """Interleave the two layouts' records in input order and give them to the writer."""
        writer = self.replayer.writer
        plain, torque = self.plain, self.torque
        records_per_input = np.where(has_torque, len(torque.channels), len(plain.channels))
        if len(blobs) == 1:
            (layout, blob), = blobs.items()
            count = len(has_torque)
            sizes = np.tile(np.array(layout.record_sizes, dtype=np.int64), count)
            channels = np.tile(np.array(layout.channels, dtype=np.int64), count)
        else:
            # Both kinds: scatter each kind's bytes (and records) where its inputs are.
            input_bytes = np.where(has_torque, torque.size, plain.size)
            torque_bytes = np.repeat(has_torque, input_bytes)
            joined = np.empty(len(torque_bytes), dtype=np.uint8)
            joined[torque_bytes] = np.frombuffer(blobs[torque], dtype=np.uint8)
            joined[~torque_bytes] = np.frombuffer(blobs[plain], dtype=np.uint8)
            blob = joined.tobytes()
            torque_records = np.repeat(has_torque, records_per_input)
            sizes = np.empty(len(torque_records), dtype=np.int64)
            channels = np.empty(len(torque_records), dtype=np.int64)
            torque_count = int(has_torque.sum())
            plain_count = len(has_torque) - torque_count
            sizes[torque_records] = np.tile(torque.record_sizes, torque_count)
            sizes[~torque_records] = np.tile(plain.record_sizes, plain_count)
            channels[torque_records] = np.tile(torque.channels, torque_count)
            channels[~torque_records] = np.tile(plain.channels, plain_count)
        writer.write_records(blob, np.cumsum(sizes), channels,
                             np.repeat(log_times, records_per_input))
