# SPDX-License-Identifier: Apache-2.0
"""
Where the replay's CPU goes, stage by stage, on one log: each stage run alone, in one process.

``.venv/bin/python benchmarks/replay_stages.py LOG`` (a log of ``tools/scale_logs.py``, its
parameters file beside it as ``LOG.yaml``; ``benchmarks/replay_speed.py --log LOG`` writes one)
runs the per-message path's stages one after the other over the whole log, each timed with
``time.process_time``, and prints CPU seconds per stage and per message:

- ``read``: ``BagReader.messages`` on the input topic (decompression and MCAP records included);
- ``decode``: ``cdr.read_joint_state`` of every message;
- ``rules``: the input rules and the estimator together (``JointPipeline.accept_read``);
  ``estimator`` alone is the same samples through ``InputEstimator.step``;
- ``model``: ``CardanJoint.solve`` over each block of accepted inputs;
- ``encode``: the outputs' ``encode_many`` (their CDR bytes);
- ``write``: ordering the outputs and ``BagWriter.write_many`` (MCAP records, zstd, indexes).

These stages are the replay's, not the replay itself (``benchmarks/replay_speed.py`` times
that): their sum differs from it by the replay's own loop and bookkeeping. ``--block`` times
the block path's stages inside one real replay instead (see :func:`block_stages`).
"""

import argparse
import gc
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from ujoint_ros import cdr  # noqa: E402
from ujoint_ros.bag import BagReader, BagWriter  # noqa: E402
from ujoint_ros.estimator import InputEstimator  # noqa: E402
from ujoint_ros.model import empty_solution, JointSolution  # noqa: E402
from ujoint_ros.pipeline import JointPipeline  # noqa: E402
from ujoint_ros.replay_engine import BLOCK_SIZE, load_parameters  # noqa: E402
from ujoint_ros.urdf_joints import CrossJointState, joint_names  # noqa: E402


class Clock:
    """CPU seconds by stage."""

    def __init__(self):
        self.seconds = {}
        self._started = None

    def __call__(self, stage):
        now = time.process_time()
        if self._started is not None:
            name, since = self._started
            self.seconds[name] = self.seconds.get(name, 0.0) + now - since
        self._started = (stage, now) if stage else None


def block_stages(log):
    """
    Time the block path's stages inside one real replay of ``log``; print them.

    Each per-block call is wrapped (a few hundred calls, so the wrappers cost nothing):
    ``decode_joint_states``, ``BlockPipeline.accept`` (of which the estimator loop ``_run``),
    the model, the records (``RecordLayout.fill``), zstd and the rest of ``write_records``;
    ``read`` is what remains of the replay's CPU (the reader, the block loop, set-up).
    """
    from types import SimpleNamespace

    from ujoint_ros import bag, block_pipeline, cdr_block, replay_blocks, replay_engine
    from ujoint_ros.bag import mcap_writer
    from ujoint_ros.model import CardanJoint
    seconds = {}

    def timed(name, function):
        def wrapper(*arguments, **keywords):
            started = time.process_time()
            try:
                return function(*arguments, **keywords)
            finally:
                seconds[name] = seconds.get(name, 0.0) + time.process_time() - started
        return wrapper

    replay_blocks.decode_joint_states = timed('decode', cdr_block.decode_joint_states)
    block_pipeline.BlockPipeline.accept = timed('rules', block_pipeline.BlockPipeline.accept)
    block_pipeline.BlockPipeline._run = timed('estimator', block_pipeline.BlockPipeline._run)
    CardanJoint.solve = timed('model', CardanJoint.solve)
    cdr_block.RecordLayout.fill = timed('encode', cdr_block.RecordLayout.fill)
    bag.BagWriter.write_records = timed('write', bag.BagWriter.write_records)
    compressor = mcap_writer.zstandard.ZstdCompressor

    class TimedCompressor:
        def __init__(self, **keywords):
            self.compress = timed('zstd', compressor(**keywords).compress)
    mcap_writer.zstandard = SimpleNamespace(compress=mcap_writer.zstandard.compress,
                                            ZstdCompressor=TimedCompressor)
    gc.disable()
    with tempfile.TemporaryDirectory() as folder:
        started = time.process_time()
        summary = replay_engine.replay(replay_engine.ReplaySettings(
            input_path=log, output_path=Path(folder) / 'out.mcap',
            params_file=log.with_suffix('.yaml')))
        total = time.process_time() - started
    count = summary.read
    seconds['write'] -= seconds['zstd']
    seconds['rules'] -= seconds['estimator']
    seconds['read'] = total - sum(seconds.values())
    print(f'{count} messages, block path, one replay: {total:.3f} CPU s; CPU s (us per message)')
    for stage in ('read', 'decode', 'rules', 'estimator', 'model', 'encode', 'write', 'zstd'):
        print(f'  {stage:<10} {seconds[stage]:7.3f} s ({seconds[stage] / count * 1e6:6.2f} us)')
    return 0


def main(argv=None):
    """Run the stages over the log; print one line per stage."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('log', type=Path)
    parser.add_argument('--topic', default='/joint_states')
    parser.add_argument('--block', action='store_true',
                        help='the block path, timed inside one replay, instead')
    args = parser.parse_args(argv)
    if args.block:
        return block_stages(args.log)
    values, (joint, estimator_settings), _ = load_parameters(args.log.with_suffix('.yaml'))
    # As the replay does: no cyclic collector over the millions of objects of the pass.
    gc.disable()
    clock = Clock()
    clock('read')
    with BagReader(args.log) as bag:
        messages = [(m.data, m.log_time) for m in bag.messages([args.topic])]
    clock(None)
    count = len(messages)
    datas = [data for data, _ in messages]
    log_times = [log_time for _, log_time in messages]
    pipeline = JointPipeline(joint, estimator_settings, values['input_joint'],
                             values['shaft_angle_joint'])
    blocks = []   # (sec, nanosec, phi1, omega1, epsilon1, log times) of accepted inputs
    clock('decode')
    reads = [cdr.read_joint_state(data) for data in datas]
    clock('rules')
    rows = [pipeline.accept_read(*read, log_time)
            for read, log_time in zip(reads, log_times)]
    clock(None)
    kept = [(row, log_time) for row, log_time in zip(rows, log_times) if row is not None]
    estimator = InputEstimator(estimator_settings)
    at = reads[0][0].value_indices(reads[0][0].name.index(values['input_joint']))
    samples = [((values[1] - reads[0][1]) + (values[2] - reads[0][2]) * 1e-9,
                values[at[0]], values[at[1]]) for _, _, _, values in reads]
    clock('estimator')
    for sample in samples:
        estimator.step(*sample)
    clock(None)
    for start in range(0, len(kept), BLOCK_SIZE):
        part = kept[start:start + BLOCK_SIZE]
        sec, nanosec, phi1, omega1, epsilon1 = (np.array(c) for c in zip(
            *[row[:5] for row, _ in part]))
        blocks.append((sec, nanosec, phi1, omega1, epsilon1, [t for _, t in part]))
    encode_state = cdr.JointStateEncoder('', values['output_joint']).encode_many
    encode_orientation = cdr.QuaternionStampedEncoder(values['base_frame']).encode_many
    encode_cross = cdr.WrenchStampedEncoder(values['cross_frame']).encode_many
    encode_cross_states = cdr.JointStatesEncoder(
        '', joint_names(values['urdf_prefix'])).encode_many
    cross_joints = CrossJointState(joint.shaft_angle, joint.yoke_phase)
    arrays = empty_solution(BLOCK_SIZE)
    with tempfile.TemporaryDirectory() as folder, BagWriter(Path(folder) / 'out.mcap') as writer:
        channels = [writer.add_topic(f'/t{k}', msgtype) for k, msgtype in enumerate((
            'sensor_msgs/msg/JointState', 'geometry_msgs/msg/QuaternionStamped',
            'geometry_msgs/msg/WrenchStamped', 'sensor_msgs/msg/JointState'))]
        for sec, nanosec, phi1, omega1, epsilon1, times in blocks:
            n = len(phi1)
            clock('model')
            solution = joint.solve(phi1, omega1, epsilon1, np.zeros(n), check=False,
                                   out=JointSolution(*(v[:n] for v in arrays)))
            position, velocity = cross_joints.of(phi1, solution, None, 0.0)
            clock('encode')
            zeros = np.zeros(n)
            pieces = [
                encode_state(sec, nanosec, solution.output_angle, solution.output_speed),
                encode_orientation(sec, nanosec, *solution.cross_quaternion.T),
                encode_cross(sec, nanosec, zeros, zeros, zeros, *solution.cross_moment.T),
                encode_cross_states(sec, nanosec, np.stack(position, axis=-1),
                                    np.stack(velocity, axis=-1))]
            clock('write')
            datas_out = [None] * (4 * n)
            ids = [None] * (4 * n)
            for k, piece in enumerate(pieces):
                datas_out[k::4] = piece
                ids[k::4] = [channels[k]] * n
            writer.write_many(ids, datas_out, [t for t in times for _ in range(4)])
            clock(None)
        clock('write')
    clock(None)
    total = sum(seconds for stage, seconds in clock.seconds.items() if stage != 'estimator')
    print(f'{count} messages, {"block" if args.block else "per-message"} path; CPU s '
          f'(us per message)')
    for stage, seconds in clock.seconds.items():
        print(f'  {stage:<10} {seconds:7.3f} s ({seconds / count * 1e6:6.2f} us)')
    print(f'  {"sum":<10} {total:7.3f} s ({total / count * 1e6:6.2f} us), estimator within '
          'rules')
    return 0


if __name__ == '__main__':
    sys.exit(main())
