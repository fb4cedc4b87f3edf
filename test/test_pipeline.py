# SPDX-License-Identifier: Apache-2.0
"""
The pipeline's two doors agree: decoded fields (process, accept) and read layouts (process_read).

The node and the replay hand the pipeline what ``cdr.read_joint_state`` returns, and the pipeline
works out once per layout which joint is the input; ``process`` takes the decoded sequences and
applies the same rules message by message. A stream that changes its layout, names and values
at random must give the same outputs and the same counts through both.
"""

import math
import random

import pytest
from ujoint_ros import cdr
from ujoint_ros.estimator import EstimatorSettings
from ujoint_ros.model import CardanJoint
from ujoint_ros.pipeline import JointPipeline

JOINT = CardanJoint(0.4, 0.2, (0.01, 0.02, 0.03))
SETTINGS = EstimatorSettings(max_gap=0.05)
NAMES = [[], ['drive'], ['x'], ['drive', 'x'], ['x', 'drive'], ['drive', 'drive']]
ODD_VALUES = [math.nan, math.inf, -math.inf, 1e200]


def _stream(seed, count=600):
    """Return encoded JointStates of random layouts, stamps and values (some bad)."""
    rng = random.Random(seed)
    stamp_ns = 1_700_000_000 * 10 ** 9
    messages = []
    names = ['drive']
    for _ in range(count):
        if rng.random() < 0.05:
            names = rng.choice(NAMES)
        step = rng.choice([1_000_000] * 20 + [0, -3_000_000, 80_000_000])
        stamp_ns += step
        sec, nanosec = divmod(stamp_ns, 10 ** 9)
        if rng.random() < 0.02:
            sec = nanosec = 0

        def values(length):
            return [rng.choice(ODD_VALUES) if rng.random() < 0.03 else rng.uniform(-4, 4)
                    for _ in range(length)]
        n = len(names)
        position = values(n if rng.random() < 0.95 else n + 1)
        velocity = values(n) if rng.random() < 0.7 else []
        effort = values(n) if rng.random() < 0.7 else ([] if rng.random() < 0.9 else values(3))
        messages.append(cdr.encode_joint_state(sec, nanosec, 'base', names, position, velocity,
                                               effort))
    return messages


def _same(a, b):
    """Return whether two outputs are equal field by field, nan equal to nan (a repair)."""
    if a is None or b is None:
        return a is b
    return all(x == y or (x != x and y != y) for x, y in zip(a[:6], b[:6])) and (
        a.solution == b.solution)


@pytest.mark.parametrize('input_joint', ['', 'drive'])
@pytest.mark.parametrize('state_only', [False, True])
@pytest.mark.parametrize('seed', range(4))
def test_read_layouts_give_what_decoded_fields_give(seed, state_only, input_joint):
    by_fields = JointPipeline(JOINT, SETTINGS, input_joint)
    by_read = JointPipeline(JOINT, SETTINGS, input_joint)
    answered = 0
    for k, data in enumerate(_stream(seed)):
        receive_ns = 1_800_000_000 * 10 ** 9 + k * 1_000_000
        fields = cdr.decode_joint_state(data)
        expected = by_fields.process(fields.sec, fields.nanosec, fields.name, fields.position,
                                     fields.velocity, fields.effort, receive_ns, state_only)
        got = by_read.process_read(*cdr.read_joint_state(data), receive_ns, state_only)
        assert _same(got, expected), (k, fields)
        answered += expected is not None
    assert (by_read.drops, by_read.repairs, by_read.accepted) == (
        by_fields.drops, by_fields.repairs, by_fields.accepted)
    # The stream reached every rule, or the agreement proves little.
    assert answered > 100
    reasons = set(by_fields.drops) | set(by_fields.repairs)
    assert {'length_mismatch', 'duplicate_stamp', 'non_finite_position', 'non_finite_velocity',
            'non_finite_effort', 'zero_stamp', 'stamp_backwards', 'gap'} <= reasons
    assert ('not_single_joint' if not input_joint else 'joint_missing') in reasons


def test_accept_read_counts_as_accept():
    by_fields = JointPipeline(JOINT, SETTINGS, 'drive')
    by_read = JointPipeline(JOINT, SETTINGS, 'drive')
    for k, data in enumerate(_stream(9)):
        fields = cdr.decode_joint_state(data)
        expected = by_fields.accept(fields.sec, fields.nanosec, fields.name, fields.position,
                                    fields.velocity, fields.effort, k)
        assert _same(by_read.accept_read(*cdr.read_joint_state(data), k), expected)
    assert (by_read.drops, by_read.repairs) == (by_fields.drops, by_fields.repairs)


def test_a_layout_is_one_object_while_messages_keep_it():
    first = cdr.encode_joint_state(1, 0, 'f', ['a', 'b'], [1.0, 2.0], [3.0, 4.0], [])
    second = cdr.encode_joint_state(1, 5, 'f', ['a', 'b'], [5.0, 6.0], [7.0, 8.0], [])
    layout, sec, nanosec, values = cdr.read_joint_state(first)
    again, _, nanosec_again, values_again = cdr.read_joint_state(second)
    assert again is layout and (sec, nanosec, nanosec_again) == (1, 0, 5)
    assert layout.name == ('a', 'b') and layout.counts == (2, 2, 0)
    position_at, velocity_at, effort_at = layout.value_indices(1)
    assert (values[position_at], values[velocity_at], effort_at) == (2.0, 4.0, None)
    assert (values_again[position_at], values_again[velocity_at]) == (6.0, 8.0)
    other = cdr.encode_joint_state(1, 6, 'f', ['a', 'c'], [5.0, 6.0], [7.0, 8.0], [])
    assert cdr.read_joint_state(other)[0] is not layout
    # Trailing bytes (rclpy leaves 8 after a JointState without velocities or efforts): a
    # layout of their own, kept for the buffers of their size, never for the exact ones.
    trailing, *_ = cdr.read_joint_state(second + b'\0' * 8)
    assert trailing.counts == (2, 2, 0) and cdr.read_joint_state(second)[0] is not trailing
    padded = cdr.encode_joint_state(1, 7, 'f', ['a', 'b'], [9.0, 10.0], [], []) + b'\0' * 8
    kept, _, _, values = cdr.read_joint_state(padded)
    assert cdr.read_joint_state(padded)[0] is kept and values[kept.value_indices(1)[0]] == 10.0
    assert cdr.decode_joint_state(padded) == (1, 7, 'f', ['a', 'b'], (9.0, 10.0), (), ())
