# SPDX-License-Identifier: Apache-2.0
"""
The replay's block path against the per-message path, bit for bit.

``cdr_block.decode_joint_states`` plus ``block_pipeline.BlockPipeline.accept`` must give, for any
stream of messages cut into any blocks, what ``cdr.read_joint_state`` plus
``JointPipeline.accept_read`` give message by message: the same accepted inputs (stamps, angle,
speed, acceleration, torque, bit for bit), the same counts by reason, and the same estimator
state after the stream. Checked on the recorded fixtures and on generated streams with gaps,
backward stamps, duplicates, zero stamps, malformed and multi-joint messages, NaNs and
out-of-range values.
"""

import math
from pathlib import Path
import struct

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from ujoint_ros import cdr
from ujoint_ros.bag import BagReader
from ujoint_ros.block_pipeline import _STATE, BlockPipeline
from ujoint_ros.cdr_block import decode_joint_states
from ujoint_ros.estimator import EstimatorSettings
from ujoint_ros.model import CardanJoint
from ujoint_ros.parameters import check_parameters, load_params_file, NODE_NAME, SPEC_BY_NAME
from ujoint_ros.pipeline import DROP_MALFORMED, JointPipeline
import yaml

FIXTURES = Path(__file__).resolve().parent / 'fixtures'
MANIFEST = yaml.safe_load((FIXTURES / 'manifest.yaml').read_text(encoding='utf-8'))
T0 = 1_700_000_000 * 10**9


def bits(value):
    """Return a float's bytes, so that equality is bit for bit (and -0.0 != 0.0)."""
    return struct.pack('<d', value)


def per_message(pipeline, datas, log_times):
    """Return [(sec, nanosec, bits of phi1, omega1, epsilon1, torque or None)] per message."""
    rows = []
    for data, log_time in zip(datas, log_times):
        try:
            read = cdr.read_joint_state(data)
        except cdr.CdrError:
            pipeline.drop(DROP_MALFORMED)
            continue
        out = pipeline.accept_read(*read, log_time)
        if out is not None:
            rows.append((out.sec, out.nanosec, bits(out.phi1), bits(out.omega1),
                         bits(out.epsilon1), None if out.torque1 is None else bits(out.torque1)))
    return rows


def by_blocks(pipeline, datas, log_times, cuts):
    """Return per_message's rows through the block path, the stream cut at ``cuts``."""
    block = BlockPipeline(pipeline)
    rows = []
    bounds = [0, *sorted({c for c in cuts if 0 < c < len(datas)}), len(datas)]
    for start, stop in zip(bounds, bounds[1:]):
        accepted = block.accept(decode_joint_states(datas[start:stop]), log_times[start:stop])
        for k in range(len(accepted.index)):
            rows.append((int(accepted.sec[k]), int(accepted.nanosec[k]),
                         bits(accepted.phi1[k]), bits(accepted.omega1[k]),
                         bits(accepted.epsilon1[k]),
                         bits(accepted.torque1[k]) if accepted.has_torque[k] else None))
    return rows


def state(pipeline):
    """Return everything of the pipeline that carries from one message to the next."""
    estimator = pipeline.estimator
    # Floats by their bits: a state that overflowed holds NaNs, and NaN != NaN.
    return ({name: bits(value) if isinstance(value, float) else value
             for name, value in ((name, getattr(estimator, name)) for name in _STATE)},
            estimator.last_reset_reason, pipeline._last_stamp_ns, pipeline._origin_ns,
            dict(+pipeline.drops), dict(+pipeline.repairs), pipeline.accepted)


def same_both_ways(make_pipeline, datas, log_times, cuts):
    """Run both paths on fresh pipelines; assert equal rows, counts and state; return rows."""
    first, second = make_pipeline(), make_pipeline()
    expected = per_message(first, datas, log_times)
    got = by_blocks(second, datas, log_times, cuts)
    assert got == expected
    assert state(second) == state(first)
    return expected


def fixture_pipeline(name):
    """Return a factory of the JointPipeline the replay makes for fixture ``name``."""
    values = load_params_file(FIXTURES / f'{name}.yaml', NODE_NAME, '')
    values = {key: value for key, value in values.items() if key in SPEC_BY_NAME}
    joint, settings_ = check_parameters(values)
    return lambda: JointPipeline(joint, settings_, values['input_joint'],
                                 values['shaft_angle_joint']), values


@pytest.mark.parametrize('entry', list(MANIFEST['fixtures']), ids=lambda e: e['name'])
def test_fixture_streams_give_the_same_accepted_inputs(entry):
    make, values = fixture_pipeline(entry['name'])
    if values['shaft_angle_joint']:
        pytest.skip('a moving bend takes the per-message path')
    with BagReader(FIXTURES / entry['bag']) as bag:
        messages = list(bag.messages([entry['input_topic']]))
    datas = [m.data for m in messages]
    log_times = [m.log_time for m in messages]
    assert len(same_both_ways(make, datas, log_times, [])) > 0
    same_both_ways(make, datas, log_times, [1, 7, 50, 51, len(datas) - 1])


def test_a_scale_log_stream_is_decoded_by_numpy_and_matches():
    # The shape of tools/scale_logs.py's log: three joints, velocities, no efforts.
    names = ['input_shaft', 'wheel_left', 'wheel_right']
    datas = [cdr.encode_joint_state(*divmod(T0 + k * 10**6, 10**9), '', names,
                                    [10.0 * k * 1e-3, 0.001 * k, -0.001 * k], [10.0, 0.0, 0.0],
                                    []) for k in range(3000)]
    log_times = [T0 + k * 10**6 for k in range(3000)]
    block = decode_joint_states(datas)
    assert block.common is not None and len(block.common.rows) == 3000 and not block.errors
    joint = CardanJoint(0.5)

    def make():
        return JointPipeline(joint, EstimatorSettings(), 'input_shaft')
    rows = same_both_ways(make, datas, log_times, [1000, 2500])
    assert len(rows) == 3000


def test_layouts_that_do_not_repeat_go_message_by_message():
    joint = CardanJoint(0.3)
    datas = []
    for k in range(40):
        names = ['a'] if k % 3 else ['b', 'a']
        frame = '' if k % 5 else 'base'
        datas.append(cdr.encode_joint_state(1, k * 10**6, frame, names,
                                            [0.01 * k] * len(names),
                                            [1.0] * len(names) if k % 2 else [],
                                            [0.5] * len(names) if k % 7 else []))
    datas[5] = datas[5][:-3]            # truncated
    datas[9] = b'\x01\x00' + datas[9][2:]   # big-endian header: not read as CDR LE
    log_times = [T0 + k for k in range(40)]

    def make():
        return JointPipeline(joint, EstimatorSettings(), 'a')
    same_both_ways(make, datas, log_times, [3, 17])


# -- generated streams -------------------------------------------------------------------------

@st.composite
def streams(draw):
    """Draw a stream of (CDR bytes, log time) with every kind of input the rules handle."""
    count = draw(st.integers(1, 60))
    finite = st.floats(-1e3, 1e3, allow_nan=False)
    odd = st.sampled_from([math.nan, math.inf, -math.inf, 1e150, 1.5e308, -1.5e308])
    value = st.one_of(finite, finite, finite, finite, odd)
    stamp = T0
    datas, log_times = [], []
    shape = draw(st.sampled_from(['steady', 'mixed']))
    for k in range(count):
        step = draw(st.sampled_from([10**6] * 6 + [0, -3 * 10**6, 10**9, 1]))
        stamp += step
        zero = draw(st.integers(0, 30)) == 0
        sec, nanosec = (0, 0) if zero else divmod(stamp, 10**9)
        if shape == 'steady':
            names = ['in', 'other']
            position = [draw(value), 0.0]
            velocity = [draw(value), 0.0]
            effort = []
        else:
            names = draw(st.sampled_from([['in'], ['in', 'other'], ['other'], [], ['in', 'in']]))
            position = [draw(value) for _ in names]
            velocity = draw(st.sampled_from([[], [draw(value) for _ in names]]))
            effort = draw(st.sampled_from([[], [draw(value) for _ in names], [1.0]]))
        data = cdr.encode_joint_state(sec, nanosec, '', names, position, velocity, effort)
        kind = draw(st.integers(0, 25))
        if kind == 0:
            data = data[:draw(st.integers(0, len(data) - 1))]
        elif kind == 1:
            data = draw(st.binary(max_size=80))
        datas.append(data)
        log_times.append(stamp + 5000)
    cuts = draw(st.lists(st.integers(0, count), max_size=4))
    return datas, log_times, cuts


# Hypothesis: 150 generated streams, each run through both pipelines.
@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(streams(), st.sampled_from(['', 'in']), st.booleans(),
       st.sampled_from([0.25, 0.002]))
def test_generated_streams_give_the_same_accepted_inputs(stream, input_joint, constant, gap):
    datas, log_times, cuts = stream
    joint = CardanJoint(0.4)
    settings_ = EstimatorSettings(max_gap=gap, assume_constant_speed=constant)

    def make():
        return JointPipeline(joint, settings_, input_joint)
    same_both_ways(make, datas, log_times, cuts)


def test_state_carries_between_the_paths():
    # Half the stream message by message, the rest in blocks: the same as all of it either way.
    joint = CardanJoint(0.4)
    datas = [cdr.encode_joint_state(*divmod(T0 + k * 10**6, 10**9), '', ['in'],
                                    [math.sin(0.01 * k)], [], []) for k in range(200)]
    log_times = [T0 + k * 10**6 for k in range(200)]
    whole = JointPipeline(joint, EstimatorSettings(), '')
    expected = per_message(whole, datas, log_times)
    mixed = JointPipeline(joint, EstimatorSettings(), '')
    got = per_message(mixed, datas[:90], log_times[:90])
    got += by_blocks(mixed, datas[90:], log_times[90:], [33])
    assert got == expected
    assert state(mixed) == state(whole)
    assert np.isfinite([struct.unpack('<d', row[3])[0] for row in got]).all()
