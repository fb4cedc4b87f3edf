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

Hostile files (issue 24): real zstd and lz4 decompression bombs of 1 and 4 GiB, huge declared
sizes, unknown compressions, zeros and undefined opcodes inside a chunk (``hostile_bags.py``),
each replayed and plotted in a child process whose address space is limited
(``RLIMIT_AS``), so that a reader expanding a bomb fails the test, not the machine. Chunk headers
are also mutated field by field (declared size, CRC, compression name, data, bombs) under a
lowered limit in this process.
"""

import functools
import itertools
import os
from pathlib import Path
import struct
import subprocess
import sys
import tempfile

from hostile_bags import (build_mcap, chunk, GIB, hostile_files, HOSTILE_NAMES,
                          joint_state_records, lz4_zeros_frame, zstd_zeros_frame)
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


# ---------------------------------------------------------------------------------------------
# Hostile files: decompression bombs and lying chunk headers (issue 24)

#: Address space a reader process may take (bytes). The replay of an intact bag peaks at about
#: 160 MB of it (numpy included), the plot at 250 MB; every bomb here expands to 1 or 4 GiB,
#: so a reader that decompresses one fails under this limit instead of taking the machine.
ADDRESS_SPACE_LIMIT = 768 << 20

LIMITED_MAIN = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit}))
from ujoint_ros.{module} import main
sys.exit(main(sys.argv[1:]))
"""


@functools.lru_cache(maxsize=None)
def hostile(topic, *empty_topics):
    return hostile_files(topic, empty_topics)


def run_limited(module, args):
    """Run ``ujoint_ros.<module>.main(args)`` in a child under ADDRESS_SPACE_LIMIT."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', MPLBACKEND='Agg')
    code = LIMITED_MAIN.format(limit=ADDRESS_SPACE_LIMIT, module=module)
    return subprocess.run([sys.executable, '-c', code, *map(str, args)], capture_output=True,
                          text=True, timeout=300, env=env,
                          cwd=Path(__file__).resolve().parent.parent)


def _hostile_names():
    return [name + suffix for name in HOSTILE_NAMES for suffix in ('', '_scan')]


@pytest.mark.parametrize('name', _hostile_names())
def test_replay_refuses_a_hostile_file_in_one_line_and_keeps_what_came_before(tmp_path, name):
    data, word = hostile('/joint_states')[name]
    path = tmp_path / f'{name}.mcap'
    path.write_bytes(data)
    output = tmp_path / 'out.mcap'
    done = run_limited('replay', [path, '-o', output, '--quiet'])
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1, done.stderr[-3000:]
    assert len(lines) == 1, done.stderr[-3000:]
    assert str(path) in lines[0] and word in lines[0], lines[0]
    # The 50 messages of the good chunk before the hostile one were replayed and written.
    with BagReader(output) as bag:
        assert bag.topics()['/output_joint_states'].message_count == 50


@pytest.mark.parametrize('name', _hostile_names())
def test_plot_refuses_a_hostile_file_in_one_line(tmp_path, name):
    # What the plot needs to find the node's outputs; the messages are all on the first.
    cross = ('/cross_orientation', 'geometry_msgs/msg/QuaternionStamped')
    data, word = hostile('/output_joint_states', cross)[name]
    path = tmp_path / f'{name}.mcap'
    path.write_bytes(data)
    done = run_limited('plot', [path, '-o', tmp_path / 'out.png', '--shaft-angle', '0.5'])
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1, done.stderr[-3000:]
    assert len(lines) == 1, done.stderr[-3000:]
    assert str(path) in lines[0] and word in lines[0], lines[0]
    assert not (tmp_path / 'out.png').exists()


@pytest.mark.parametrize('name', _hostile_names())
def test_identify_refuses_a_hostile_file_in_one_line(tmp_path, name):
    data, word = hostile('/joint_states')[name]
    path = tmp_path / f'{name}.mcap'
    path.write_bytes(data)
    done = run_limited('identify_cli', [path, '--input-topic', '/joint_states',
                                        '--input-joint', 'a', '--output-joint', 'b'])
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1, done.stderr[-3000:]
    assert len(lines) == 1, done.stderr[-3000:]
    assert str(path) in lines[0] and word in lines[0], lines[0]


# Decompresses the bombs (gigabytes) to show their sizes are real.
@pytest.mark.slow
def test_the_bombs_are_real():
    import lz4.frame
    import zstandard
    frame = zstd_zeros_frame(4 * GIB)
    assert len(frame) < 160_000 and zstandard.frame_content_size(frame) == 4 * GIB
    total = 0
    for piece in zstandard.ZstdDecompressor().read_to_iter(frame, write_size=64 << 20):
        assert piece.count(0) == len(piece)
        total += len(piece)
    assert total == 4 * GIB
    decompressor = lz4.frame.LZ4FrameDecompressor()
    frame = lz4_zeros_frame(GIB)
    total = len(decompressor.decompress(frame, max_length=64 << 20))
    while not decompressor.eof:
        total += len(decompressor.decompress(b'', max_length=64 << 20))
    assert len(frame) < 5_000_000 and total == GIB


def test_a_higher_max_chunk_size_reads_a_chunk_above_the_default(tmp_path):
    records = joint_state_records(1000) + joint_state_records(1, 1000)
    path = tmp_path / 'big_chunk.mcap'
    path.write_bytes(build_mcap([chunk(records, 'zstd', count=1001)]))
    with BagReader(path, max_chunk_size=len(records) - 1) as bag:
        with pytest.raises(BagError, match='more than the limit'):
            list(bag.messages())
    with BagReader(path, max_chunk_size=len(records)) as bag:
        assert len(list(bag.messages())) == 1001
    with pytest.raises(ValueError):
        BagReader(path, max_chunk_size=0)


def test_the_max_chunk_size_option_parses_sizes():
    from ujoint_ros.replay import build_parser
    parse = build_parser().parse_args
    assert parse(['in.mcap']).max_chunk_size == 64 << 20
    assert parse(['in.mcap', '--max-chunk-size', '256M']).max_chunk_size == 256 << 20
    assert parse(['in.mcap', '--max-chunk-size', '1G']).max_chunk_size == 1 << 30
    assert parse(['in.mcap', '--max-chunk-size', '5000']).max_chunk_size == 5000
    with pytest.raises(SystemExit):
        parse(['in.mcap', '--max-chunk-size', '-1'])


def chunk_records(data):
    """Return [(offset, length)] of the top-level chunk records of an intact MCAP."""
    return [(offset, 9 + int.from_bytes(data[offset + 1:offset + 9], 'little'))
            for offset in record_offsets(data) if data[offset] == 0x06]


def rebuild_chunk(record, declared=None, crc=None, compression=None, payload=None):
    """Return a chunk record (bytes) with some header fields or the data replaced."""
    start, end, size, old_crc, name_length = struct.unpack_from('<QQQII', record, 9)
    name = record[9 + 32:9 + 32 + name_length]
    (data_length,) = struct.unpack_from('<Q', record, 9 + 32 + name_length)
    data = record[9 + 40 + name_length:9 + 40 + name_length + data_length]
    name = name if compression is None else compression
    data = data if payload is None else payload
    body = (struct.pack('<QQQI', start, end, size if declared is None else declared,
                        old_crc if crc is None else crc)
            + struct.pack('<I', len(name)) + name + struct.pack('<Q', len(data)) + data)
    return struct.pack('<BQ', 0x06, len(body)) + body


def _bombs():
    return [zstd_zeros_frame(GIB), zstd_zeros_frame(GIB, content_size=False),
            lz4_zeros_frame(GIB)]


#: Declared sizes: the edges of the limit, powers of two, anything a u64 holds.
SIZES = st.one_of(st.sampled_from([0, 1, 700, 1 << 20, (64 << 20) - 1, 64 << 20, 1 << 30,
                                   1 << 32, (1 << 64) - 1]),
                  st.integers(0, (1 << 64) - 1))
NAMES = st.one_of(st.sampled_from([b'', b'zstd', b'lz4', b'ZSTD', b'brotli', b'zstd\x00',
                                   b'\xff\xfe']), st.binary(max_size=12))


@st.composite
def chunk_header_mutations(draw):
    """Draw (bag name, mutated bytes): chunk headers rewritten field by field, or bombed."""
    name = draw(st.sampled_from(['zstd', 'lz4', 'none']))
    data, _ = base_bags()[name]
    chunks = chunk_records(data)
    offset, length = draw(st.sampled_from(chunks))
    record = data[offset:offset + length]
    changes = draw(st.fixed_dictionaries({}, optional={
        'declared': SIZES, 'crc': st.sampled_from([0, 1, 0xFFFFFFFF]),
        'compression': NAMES,
        'payload': st.one_of(st.integers(0, 2).map(lambda k: ('bomb', k)),
                             st.binary(max_size=64))}))
    if isinstance(changes.get('payload'), tuple):
        changes['payload'] = _bombs()[changes['payload'][1]]
    rebuilt = rebuild_chunk(record, **changes)
    return name, data[:offset] + rebuilt + data[offset + length:]


class address_space_limit:
    """Lower this process's RLIMIT_AS to its current size plus ``headroom`` bytes, meanwhile."""

    def __init__(self, headroom):
        self.headroom = headroom

    def __enter__(self):
        import resource
        with open('/proc/self/statm') as statm:
            pages = int(statm.read().split()[0])
        self.previous = resource.getrlimit(resource.RLIMIT_AS)
        limit = pages * resource.getpagesize() + self.headroom
        resource.setrlimit(resource.RLIMIT_AS, (limit, self.previous[1]))

    def __exit__(self, *exc):
        import resource
        resource.setrlimit(resource.RLIMIT_AS, self.previous)


@settings(derandomize=True, max_examples=150, deadline=None, database=None,
          phases=(Phase.explicit, Phase.generate, Phase.shrink),
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.data_too_large])
@given(example=chunk_header_mutations())
def test_mutated_chunk_header_yields_messages_or_raises_bag_error(tmp_path, example):
    name, data = example
    path = tmp_path / 'mutated.mcap'
    path.write_bytes(data)
    # A bomb is about 1 GiB: a reader that expanded one would hit this limit (MemoryError),
    # and no more than a 64 MiB chunk fits beside the messages within it.
    try:
        with address_space_limit(400 << 20):
            read, _ = run_with_line_budget(read_everything, budget_for(data), path)
    except BagError as error:
        text = str(error)
        assert text.startswith(str(path)) and '\n' not in text, text
        return
    assert len(read) <= len(data)
