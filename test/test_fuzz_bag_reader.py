# SPDX-License-Identifier: Apache-2.0
"""
BagReader on mutated bags: it yields messages and ends, or raises BagError; nothing else.

Hypothesis (derandomized, a bounded number of examples) flips bits, deletes, inserts and
overwrites bytes and truncates small bags, written four ways (zstd, lz4 and uncompressed chunks,
and no chunks at all), with mutations aimed at the records' headers as well as anywhere. Every
example opens the result, lists its topics and reads every message, all of them and one topic.

"Never a hang" is checked without a clock: the reader runs under a trace function that counts
the Python lines it executes, and an example may execute at most a budget proportional to the
size of its input. An endless loop exceeds any such budget; a clock would only make the test
depend on the machine's load.
"""

import functools
import itertools
from pathlib import Path
import sys
import tempfile

from hypothesis import given, HealthCheck, Phase, settings, strategies as st
from mcap.writer import Writer
import numpy as np
import pytest
from ujoint_ros import cdr
from ujoint_ros.bag import BagError, BagMessage, BagReader, BagWriter

T0 = 1_700_000_000_000_000_000
#: Python lines the reader may execute per byte of input, and for any input at all. The intact
#: bags take about 5 lines per byte (see test_budget_is_ample_for_intact_bags).
LINES_PER_BYTE = 20
LINES_BASE = 50_000


class LineBudgetExceeded(BaseException):
    """
    The reader executed more Python lines than its input's size allows: it may hang.

    A BaseException, so that no ``except Exception`` in the reader can swallow it.
    """


def _messages():
    """Return [(topic, msgtype, data, log_time)] of a small bag over three topics."""
    encode_wrench = cdr.WrenchStampedEncoder('base').encode
    encode_quaternion = cdr.QuaternionStampedEncoder('base').encode
    rng = np.random.default_rng(41)
    messages = []
    for k in range(24):
        t = T0 + k * 1_000_000
        sec, nanosec = divmod(t, 1_000_000_000)
        messages.append(('/joint_states', 'sensor_msgs/msg/JointState', cdr.encode_joint_state(
            sec, nanosec, '', ['a', 'b'], rng.normal(size=2).tolist(), [1.0, 2.0], []), t))
        if k % 2:
            messages.append(('/wrench', 'geometry_msgs/msg/WrenchStamped',
                             encode_wrench(sec, nanosec, *rng.normal(size=6).tolist()), t + 1))
        if k % 3 == 0:
            messages.append(('/orientation', 'geometry_msgs/msg/QuaternionStamped',
                             encode_quaternion(sec, nanosec, 0.0, 0.0, 0.0, 1.0), t + 2))
    return messages


@functools.lru_cache(maxsize=None)
def base_bags():
    """Return {name: (bytes, interesting offsets)} of the intact bags the examples mutate."""
    bags = {}
    with tempfile.TemporaryDirectory() as directory:
        for compression in ('zstd', 'lz4', 'none'):
            path = Path(directory) / f'{compression}.mcap'
            with BagWriter(path, compression=compression, chunk_size=700) as writer:
                channels = {}
                for topic, msgtype, data, log_time in _messages():
                    if topic not in channels:
                        channels[topic] = writer.add_topic(topic, msgtype)
                    writer.write(channels[topic], data, log_time)
            bags[compression] = path.read_bytes()
        path = Path(directory) / 'unchunked.mcap'
        with open(path, 'wb') as stream:
            writer = Writer(stream, use_chunking=False)
            writer.start(profile='ros2', library='test')
            channels = {}
            for topic, msgtype, data, log_time in _messages():
                if topic not in channels:
                    schema = writer.register_schema(msgtype, 'ros2msg', b'# test\n')
                    channels[topic] = writer.register_channel(topic, 'cdr', schema)
                writer.add_message(channels[topic], log_time, data, log_time)
            writer.finish()
        bags['unchunked'] = path.read_bytes()
    return {name: (data, record_offsets(data)) for name, data in bags.items()}


def record_offsets(data):
    """Return the offset of every top-level record of an intact MCAP, and of its footer."""
    offsets = []
    position = 8
    while position + 9 <= len(data) - 8:
        offsets.append(position)
        position += 9 + int.from_bytes(data[position + 1:position + 9], 'little')
    return offsets


def mutate(data, mutations):
    """Apply ``mutations`` [(kind, position, argument)] in order; positions wrap the length."""
    data = bytearray(data)
    for kind, position, argument in mutations:
        if not data:
            break
        position %= len(data)
        if kind == 'flip':
            data[position] ^= 1 << argument
        elif kind == 'delete':
            del data[position:position + argument]
        elif kind == 'insert':
            data[position:position] = argument
        elif kind == 'overwrite':
            data[position:position + len(argument)] = argument
        elif kind == 'truncate':
            del data[position:]
    return bytes(data)


def read_everything(path):
    """Open ``path`` with BagReader and read all it offers; return the messages read."""
    read = []
    with BagReader(path) as bag:
        topics = bag.topics()
        assert bag.message_count == sum(info.message_count for info in topics.values())
        for message in bag.messages():
            assert isinstance(message, BagMessage)
            assert isinstance(message.data, bytes) and message.topic in topics
            read.append(message)
        if topics:
            for message in bag.messages(sorted(topics)[0]):
                assert message.topic == sorted(topics)[0]
    return read


def run_with_line_budget(function, budget, *args):
    """Call ``function(*args)``; raise LineBudgetExceeded once it executes ``budget`` lines."""
    executed = 0

    def count_lines(frame, event, arg):
        nonlocal executed
        if event == 'line':
            executed += 1
            if executed > budget:
                raise LineBudgetExceeded(f'more than {budget} lines executed')
        return count_lines

    def start_frame(frame, event, arg):
        return count_lines

    previous = sys.gettrace()
    sys.settrace(start_frame)
    try:
        return function(*args), executed
    finally:
        sys.settrace(previous)


def budget_for(data):
    """Return the line budget of an input of ``data`` bytes."""
    return LINES_BASE + LINES_PER_BYTE * len(data)


position = st.integers(min_value=0, max_value=2 ** 20)
mutation = st.one_of(
    st.tuples(st.just('flip'), position, st.integers(0, 7)),
    st.tuples(st.just('delete'), position, st.integers(1, 48)),
    st.tuples(st.just('insert'), position, st.binary(min_size=1, max_size=24)),
    st.tuples(st.just('overwrite'), position, st.binary(min_size=1, max_size=16)),
    st.tuples(st.just('truncate'), position, st.just(None)),
)


@st.composite
def mutated_bags(draw):
    """Draw (name, mutated bytes): 1-3 mutations, half of them at or just after a record."""
    name = draw(st.sampled_from(sorted(base_bags())))
    data, offsets = base_bags()[name]
    mutations = []
    for _ in range(draw(st.integers(1, 3))):
        kind, where, argument = draw(mutation)
        if draw(st.booleans()):
            # Record headers (opcode, length), chunk headers and the footer hold the fields
            # a reader trusts most: aim there.
            where = draw(st.sampled_from(offsets + [len(data) - 28])) + draw(st.integers(0, 40))
        mutations.append((kind, where, argument))
    return name, mutate(data, mutations)


def test_intact_bags_read_back_completely(tmp_path):
    expected = sorted((t, d, lt) for t, _, d, lt in _messages())
    for name, (data, _) in base_bags().items():
        path = tmp_path / f'{name}.mcap'
        path.write_bytes(data)
        read = read_everything(path)
        assert sorted((m.topic, m.data, m.log_time) for m in read) == expected, name
        assert [m.log_time for m in read] == sorted(m.log_time for m in read)


def test_budget_is_ample_for_intact_bags(tmp_path):
    for name, (data, _) in base_bags().items():
        path = tmp_path / f'{name}.mcap'
        path.write_bytes(data)
        _, executed = run_with_line_budget(read_everything, budget_for(data), path)
        # A tenth of the budget at most, so that a mutated file has room to cost more.
        assert executed < budget_for(data) / 10, (name, executed, len(data))


@settings(derandomize=True, max_examples=200, deadline=None, database=None,
          phases=(Phase.explicit, Phase.generate, Phase.shrink),
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(example=mutated_bags())
def test_mutated_bag_yields_messages_or_raises_bag_error(tmp_path, example):
    name, data = example
    path = tmp_path / 'mutated.mcap'
    path.write_bytes(data)
    try:
        read, _ = run_with_line_budget(read_everything, budget_for(data), path)
    except BagError as error:
        text = str(error)
        assert text.startswith(str(path)) or 'metadata.yaml' in text, text
        assert '\n' not in text
        return
    # A message record takes 31 bytes at least, and these small bags compress little: a reader
    # yielding more messages than the file has bytes would be inventing them.
    assert len(read) <= len(data)


@pytest.mark.parametrize('cut', [0, 1, 7, 8, 9, 20])
def test_a_file_cut_off_right_at_the_start_raises_bag_error(tmp_path, cut):
    data, _ = base_bags()['zstd']
    path = tmp_path / 'cut.mcap'
    path.write_bytes(data[:cut])
    with pytest.raises(BagError) as raised:
        read_everything(path)
    assert str(path) in str(raised.value)


def test_line_budget_stops_an_endless_loop():
    def endless():
        for _ in itertools.count():
            pass

    with pytest.raises(LineBudgetExceeded):
        run_with_line_budget(endless, 1000)
