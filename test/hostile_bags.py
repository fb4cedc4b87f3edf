# SPDX-License-Identifier: Apache-2.0
"""
Hostile MCAP files for the reader's guards: real decompression bombs, lying chunk headers.

Files are assembled record by record with the ``mcap`` library's record classes, so that every
field of a chunk header (declared size, CRC, compression name, data) can be set to anything,
with a summary section (the reader's indexed path) or without one (its scan).

The zstd bomb is built by hand rather than by compressing 4 GiB: a zstd frame of RLE blocks,
each 4 bytes that a decoder expands to a 128 KiB run of zeros (RFC 8878, section 3.1.1.2), is
what any zstd compressor writes for zeros. 32768 of them are a 131 kB frame of 4 GiB.
"""

import functools
import struct
import zlib

from mcap.data_stream import RecordBuilder
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message,
                          Schema, Statistics)
from ujoint_ros import cdr

MAGIC = b'\x89MCAP0\r\n'
T0 = 1_700_000_000_000_000_000
PERIOD = 1_000_000
ZSTD_MAGIC = 0xFD2FB528
ZSTD_BLOCK = 128 << 10  # the largest zstd block, bytes
GIB = 1 << 30
#: The hostile files of hostile_files(), each also without a summary (name + '_scan').
HOSTILE_NAMES = ('zstd_bomb', 'zstd_bomb_small_claim', 'zstd_frame_lies', 'lz4_bomb',
                 'huge_declared_size', 'ratio', 'zstd_zeros', 'record_bomb', 'bad_compression',
                 'garbage_compression_name', 'zeros', 'undefined_opcode')


@functools.lru_cache(maxsize=None)
def zstd_zeros_frame(size, content_size=True):
    """
    Return a zstd frame that decompresses to ``size`` zero bytes (a multiple of 128 KiB).

    ``content_size``: write the size into the frame header (as zstd's one-shot API does) or
    leave it unknown (as its streaming API does).
    """
    blocks = size // ZSTD_BLOCK
    assert blocks * ZSTD_BLOCK == size and blocks > 0
    # Frame header descriptor: a 8-byte content size field or none; not single-segment, so a
    # window descriptor follows (2^17 bytes: exponent 7, mantissa 0).
    header = struct.pack('<IB', ZSTD_MAGIC, 0xC0 if content_size else 0x00) + b'\x38'
    if content_size:
        header += struct.pack('<Q', size)
    rle = (ZSTD_BLOCK << 3) | (1 << 1)  # block size, block type 1 (RLE), not the last
    return header + (rle.to_bytes(3, 'little') + b'\0') * (blocks - 1) + (
        (rle | 1).to_bytes(3, 'little') + b'\0')


@functools.lru_cache(maxsize=None)
def lz4_zeros_frame(size, content_size=False):
    """Return an lz4 frame of ``size`` zero bytes, compressed 16 MiB at a time (about 255:1)."""
    import lz4.frame
    compressor = lz4.frame.LZ4FrameCompressor()
    pieces = [compressor.begin(source_size=size if content_size else 0)]
    zeros = bytes(16 << 20)
    left = size
    while left:
        piece = zeros[:min(left, len(zeros))]
        pieces.append(compressor.compress(piece))
        left -= len(piece)
    pieces.append(compressor.flush())
    return b''.join(pieces)


def _records(*records):
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


def joint_state_records(count, first=0):
    """Return the message records (bytes) of ``count`` one-joint JointStates on channel 1."""
    encode = cdr.JointStateEncoder('', 'input_shaft').encode
    messages = []
    for k in range(first, first + count):
        t = T0 + k * PERIOD
        messages.append(Message(channel_id=1, log_time=t, publish_time=t, sequence=k,
                                data=encode(*divmod(t, 10**9), 0.01 * k, 10.0, 1.5)))
    return _records(*messages)


def chunk(records, compression='zstd', *, declared_size=None, crc=None, data=None, first=0,
          count=0):
    """
    Return the fields of a chunk holding ``records`` (uncompressed bytes), as a dict.

    ``declared_size``, ``crc`` and ``data`` (the compressed bytes) override what the records
    give, to make a chunk that lies; ``first`` and ``count`` are its messages (time range).
    """
    if data is None:
        if compression == 'zstd':
            import zstandard
            data = zstandard.ZstdCompressor().compress(records)
        elif compression == 'lz4':
            import lz4.frame
            data = lz4.frame.compress(records)
        else:
            data = records
    return {'compression': compression, 'data': data,
            'uncompressed_size': len(records) if declared_size is None else declared_size,
            'uncompressed_crc': zlib.crc32(records) if crc is None else crc,
            'message_start_time': T0 + first * PERIOD,
            'message_end_time': T0 + (first + max(count, 1) - 1) * PERIOD,
            'count': count}


def record_bomb(size):
    """Return a chunk of ``size`` bytes of one JointState record repeated, zstd-compressed."""
    import zstandard
    record = joint_state_records(1, 150)
    records = record * (size // len(record))
    return chunk(records, 'zstd', data=zstandard.ZstdCompressor(level=19).compress(records),
                 first=150, count=size // len(record))


def good_chunk(first, count, compression='zstd'):
    """Return an intact chunk of ``count`` messages from message number ``first``."""
    return chunk(joint_state_records(count, first), compression, first=first, count=count)


def build_mcap(chunks, summary=True, topic='/joint_states', empty_topics=()):
    """
    Return an MCAP file (bytes): a JointState ``topic``, then ``chunks`` (chunk() dicts).

    ``empty_topics`` [(topic, msgtype)] are declared too, without messages.
    """
    definition = b'builtin_interfaces/Time stamp\n'  # only the name matters to the reader
    schema = Schema(id=1, name='sensor_msgs/msg/JointState', encoding='ros2msg',
                    data=definition)
    declared = [schema, Channel(id=1, topic=topic, message_encoding='cdr', schema_id=1,
                                metadata={})]
    for number, (name, msgtype) in enumerate(empty_topics, start=2):
        declared.append(Schema(id=number, name=msgtype, encoding='ros2msg', data=definition))
        declared.append(Channel(id=number, topic=name, message_encoding='cdr',
                                schema_id=number, metadata={}))
    out = bytearray(MAGIC)
    out += _records(Header(profile='ros2', library='hostile_bags'), *declared)
    indexes = []
    for spec in chunks:
        offset = len(out)
        out += _records(Chunk(**{k: v for k, v in spec.items() if k != 'count'}))
        indexes.append(ChunkIndex(
            chunk_length=len(out) - offset, chunk_start_offset=offset,
            compression=spec['compression'], compressed_size=len(spec['data']),
            message_start_time=spec['message_start_time'],
            message_end_time=spec['message_end_time'], message_index_length=0,
            message_index_offsets={}, uncompressed_size=spec['uncompressed_size']))
    out += _records(DataEnd(data_section_crc=0))
    summary_start = 0
    if summary:
        summary_start = len(out)
        count = sum(spec['count'] for spec in chunks)
        out += _records(*declared, Statistics(
            message_count=count, schema_count=len(declared) // 2,
            channel_count=len(declared) // 2, attachment_count=0,
            metadata_count=0, chunk_count=len(chunks),
            message_start_time=min(s['message_start_time'] for s in chunks),
            message_end_time=max(s['message_end_time'] for s in chunks),
            channel_message_counts={1: count}), *indexes)
    out += _records(Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0))
    out += MAGIC
    return bytes(out)


def hostile_files(topic='/joint_states', empty_topics=()):
    """
    Return {name: (MCAP bytes, a word its refusal must contain)} of the hostile files.

    Each holds 50 good messages on ``topic`` in a first chunk, then the hostile chunk, then 50
    more; the ``_scan`` variants have no summary, so the reader scans them. ``empty_topics``
    as for :func:`build_mcap`.
    """
    good_before = good_chunk(0, 50)
    good_after = good_chunk(1000, 50)
    four_gib = zstd_zeros_frame(4 * GIB)
    hostile = {
        # The bomb: 131 kB of zstd expanding to 4 GiB, the header claiming exactly that
        # and CRC 0 (no check).
        'zstd_bomb': (chunk(b'', 'zstd', declared_size=4 * GIB, crc=0, data=four_gib),
                      'limit'),
        # The same frame under a header that claims 32 MiB: within the limit, and a ratio a
        # real log can have; only decompression that stops at 32 MiB refuses it cheaply.
        'zstd_bomb_small_claim': (chunk(b'', 'zstd', declared_size=32 << 20, crc=0,
                                        data=zstd_zeros_frame(4 * GIB, content_size=False)),
                                  'zstd'),
        # A frame that says 4 GiB under a header of 32 MiB.
        'zstd_frame_lies': (chunk(b'', 'zstd', declared_size=32 << 20, crc=0, data=four_gib),
                            'frame declares'),
        # 1 GiB of zeros in lz4 (4 MB), the frame without a content size, the header 16 MiB.
        'lz4_bomb': (chunk(b'', 'lz4', declared_size=16 << 20, crc=0,
                           data=lz4_zeros_frame(GIB)), 'decompresses'),
        'huge_declared_size': (chunk(b'', 'zstd', declared_size=1 << 40, crc=0,
                                     data=zstd_zeros_frame(ZSTD_BLOCK)), 'limit'),
        # One 128 KiB RLE block (17 bytes) claimed as 60 MiB: more than zstd can expand.
        'ratio': (chunk(b'', 'zstd', declared_size=60 << 20, crc=0,
                        data=zstd_zeros_frame(ZSTD_BLOCK)), 'ratio'),
        # 60 MiB of zeros as zstd writes them (1.9 kB, 32,680:1, as far as zstd goes; an empty
        # occupancy grid reaches 29,000:1): decompressed within the limit, then no records.
        'zstd_zeros': (chunk(b'', 'zstd', declared_size=60 << 20, crc=0,
                             data=zstd_zeros_frame(60 << 20)), '0x00'),
        # 290,000 identical JointStates (32 MiB) from 2.9 kB of zstd: valid records, each of which
        # would cost the replay a message.
        'record_bomb': (record_bomb(32 << 20), 'records'),
        'bad_compression': (chunk(joint_state_records(10), 'brotli', data=b'x' * 100),
                            "'brotli'"),
        'garbage_compression_name': (chunk(joint_state_records(10), 'zs\x00td\x7f',
                                           data=b'x' * 100), 'compression'),
        # Uncompressed zeros: what a walk through garbage would take for 2 million empty
        # records; opcode 0x00 makes the chunk corrupt at its first byte.
        'zeros': (chunk(bytes(16 << 20), ''), '0x00'),
        'undefined_opcode': (chunk(b'\x42' + bytes(8) + joint_state_records(10), 'zstd'),
                             '0x42'),
    }
    assert tuple(hostile) == HOSTILE_NAMES
    files = {}
    for name, (spec, word) in hostile.items():
        spec.update(message_start_time=T0 + 100 * PERIOD, message_end_time=T0 + 200 * PERIOD)
        chunks = [good_before, spec, good_after]
        for suffix, summary in (('', True), ('_scan', False)):
            files[name + suffix] = (build_mcap(chunks, summary, topic, empty_topics), word)
    return files
