# SPDX-License-Identifier: Apache-2.0
"""
One MCAP chunk at a time: its header and the guards on it, its decompression, its records.

Nothing here keeps state: :class:`ujoint_ros.bag.mcap_reader.McapFile` hands in the mapped
file (or the decompressed records) and gets back what a chunk holds, or a
:class:`~ujoint_ros.bag.mcap_format.Corrupt` that says why it cannot be trusted. The guards
against hostile chunks are in :func:`check_chunk_header`: doc/bag_reading.md.
"""

import io
import mmap
import struct
from typing import Container, Dict, List, NamedTuple, Optional, Tuple, Union
import zlib

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Schema
from ujoint_ros.bag.decompress import Decompressor, DECOMPRESSORS
from ujoint_ros.bag.mcap_format import (CHUNK, CHUNK_RECORD_OPCODES, Corrupt,
                                        FIRST_PRIVATE_OPCODE, INDEX_HEADER, MESSAGE, misplaced,
                                        OP_CHANNEL, OP_CHUNK, OP_MESSAGE, OP_MESSAGE_INDEX,
                                        OP_SCHEMA, RECORD, Refused, U64)
from ujoint_ros.bag.storage import BagMessage, Wanted

#: The most a codec can expand its data, uncompressed over compressed size; a chunk declaring
#: more cannot be intact, and is refused before it is decompressed. zstd: an RLE block, 3 bytes
#: of header and 1 byte, is at most 128 KiB (RFC 8878, Block_Maximum_Size), and no block type
#: does better; lz4: a match length grows by at most 255 a byte; none: what is stored. Real logs
#: come close: an empty 4000x4000 occupancy grid compresses 29,000:1 (doc/bag_reading.md).
CODEC_MAX_RATIO = {'zstd': 32768, 'lz4': 256, '': 1}
#: Records (of any kind) a chunk may hold per byte of its compressed data. Each message's
#: times and sequence differ from the last one's: the densest stream measured (empty messages
#: 1 ns apart, zstd level 19) takes 3.1 compressed bytes a record, at 1 kHz 5.3-7.6, while
#: identical records, what a record bomb is made of, take almost none, and would each cost the
#: replay a message, or a pass of its loop (doc/bag_reading.md).
MAX_RECORDS_PER_BYTE = 4
#: The smallest record (an opcode and a length of 0), bytes. A chunk that expands less than
#: this times MAX_RECORDS_PER_BYTE cannot hold too many records, and is not counted: that
#: spares the count to every chunk of JointStates (at most 16:1).
_SMALLEST_RECORD = 9
#: The records a chunk may hold: messages, schemas, channels and private records.
_COUNTED_OPCODES = CHUNK_RECORD_OPCODES | {OP_MESSAGE} | frozenset(
    range(FIRST_PRIVATE_OPCODE, 0x100))

#: What the reader's chunk parsing is handed: the mapped file, or bytes of records.
Buffer = Union[bytes, mmap.mmap]


class ChunkHeader(NamedTuple):
    """The fixed fields of a chunk record, and where its compressed data lies in the file."""

    offset: int  # byte offset of the chunk record
    stop: int  # byte offset just past the record
    raw_size: int  # declared uncompressed size, bytes
    crc: int  # CRC-32 of the uncompressed records, 0 if not computed
    compression: str
    data_start: int  # byte offset of the compressed data
    data_length: int  # bytes of compressed data


def parse_chunk_header(buf: Buffer, offset: int, file_size: int) -> ChunkHeader:
    """Parse the chunk record at ``offset`` of the mapped file ``buf`` of ``file_size`` bytes."""
    try:
        opcode, length = RECORD.unpack_from(buf, offset)
        if opcode != OP_CHUNK:
            raise Corrupt('the index points to a record that is not a chunk')
        stop = offset + 9 + length
        _, _, raw_size, crc, name_length = CHUNK.unpack_from(buf, offset + 9)
        pos = offset + 9 + CHUNK.size
        if pos + name_length + 8 > min(stop, file_size):
            raise Corrupt(f'its compression name of {name_length} bytes overruns it')
        compression = bytes(buf[pos:pos + name_length]).decode()
        pos += name_length
        (data_length,) = U64.unpack_from(buf, pos)
        pos += 8
    except (struct.error, UnicodeDecodeError) as err:
        raise Corrupt(f'unparsable chunk header: {err}') from None
    if stop > file_size or pos + data_length > stop:
        raise Corrupt('the chunk runs past the end of the file')
    return ChunkHeader(offset, stop, raw_size, crc, compression, pos, data_length)


def indexed_counts(buf: Buffer, at: int,
                   file_size: int) -> Optional[Tuple[Dict[int, int], int]]:
    """
    Return the messages per channel that the message index records at ``at`` list, and their end.

    Writers put a chunk's message indexes, one record per channel, right after it: they say
    which channels the chunk holds without decompressing it. None when there are none, or when
    one is cut off or malformed (the chunk is then decompressed to learn what it holds).
    """
    counts: Dict[int, int] = {}
    pos = at
    while pos + INDEX_HEADER.size <= file_size:
        opcode, length, channel_id, entries_length = INDEX_HEADER.unpack_from(buf, pos)
        if opcode != OP_MESSAGE_INDEX:
            break
        if (length != 6 + entries_length or entries_length % 16 or channel_id in counts
                or pos + 9 + length > file_size):
            return None
        counts[channel_id] = entries_length // 16
        pos += 9 + length
    return (counts, pos) if counts else None


def check_chunk_header(header: ChunkHeader, max_chunk_size: int) -> Decompressor:
    """
    Refuse a chunk before anything is allocated for its records; return its decompressor.

    The guards: a declared size within ``max_chunk_size`` (what a chunk may cost in memory), a
    known compression, and a ratio of declared to compressed size that its codec can reach
    (:data:`CODEC_MAX_RATIO`).
    """
    raw_size, data_length = header.raw_size, header.data_length
    if raw_size > max_chunk_size:
        raise Refused(f'declares {raw_size} bytes uncompressed, more than the limit of '
                      f'{max_chunk_size} bytes (max_chunk_size, --max-chunk-size); '
                      'the file is damaged or hostile, or needs a higher limit')
    decompress = DECOMPRESSORS.get(header.compression)
    if decompress is None:
        raise Refused(f'uses compression {header.compression[:40]!r}; only zstd, lz4 and none '
                      '(an empty name) can be read')
    bound = CODEC_MAX_RATIO[header.compression]
    if raw_size > bound * data_length:
        codec = header.compression or 'storing it uncompressed'
        raise Corrupt(f'it declares {raw_size} bytes from {data_length} compressed, a ratio '
                      f'above the {bound}:1 that {codec} can reach')
    return decompress


def decompress_chunk(data: bytes, header: ChunkHeader, decompress: Decompressor) -> bytes:
    """Decompress a chunk's ``data`` into exactly its declared size; check its CRC."""
    raw_size = header.raw_size
    raw = decompress(data, raw_size) if raw_size else b''
    if len(raw) != raw_size:
        raise Corrupt(f'it decompresses to {len(raw)} bytes instead of {raw_size}')
    if header.crc and zlib.crc32(raw) != header.crc:
        raise Corrupt('CRC mismatch')
    if raw_size > _SMALLEST_RECORD * MAX_RECORDS_PER_BYTE * header.data_length:
        check_record_count(raw, MAX_RECORDS_PER_BYTE * header.data_length)
    return raw


def check_record_count(raw: bytes, limit: int) -> None:
    """
    Refuse a chunk whose records ``raw`` are more than ``limit``, before any is parsed.

    Walks the record lengths only, and stops at record ``limit`` + 1: what this costs is
    bounded by the chunk's compressed size. A record that overruns the chunk, or one that a
    chunk may not hold (zeros among them), ends the count: the parse says what is wrong.
    """
    unpack_record = RECORD.unpack_from
    allowed = _COUNTED_OPCODES
    pos, size, count = 0, len(raw) - RECORD.size, 0
    while pos <= size:
        opcode, length = unpack_record(raw, pos)
        if opcode not in allowed:
            return
        count += 1
        if count > limit:
            raise Corrupt(f'it holds more than {limit} records, {MAX_RECORDS_PER_BYTE} a byte '
                          'of its compressed data, which no recorder writes')
        pos += 9 + length


def scan_records(buf: Buffer, schemas: Dict[int, Schema], channels: Dict[int, Channel],
                 counts: Dict[int, int]) -> Optional[Tuple[int, int]]:
    """
    Register the schemas and channels in ``buf``; count its messages; return its time range.

    ``counts`` (channel id -> messages) is added to; the time range is that of the messages'
    log times (ns), None when ``buf`` holds no message.
    """
    first: Optional[int] = None
    last: Optional[int] = None
    pos, size = 0, len(buf)
    try:
        while pos < size:
            opcode, length = RECORD.unpack_from(buf, pos)
            body = pos + 9
            pos = body + length
            if pos > size:
                raise Corrupt(f'a record overruns its chunk by {pos - size} bytes')
            if opcode == OP_MESSAGE:
                if length < MESSAGE.size:
                    raise Corrupt(f'a message record of only {length} bytes')
                cid, _, log_time, _ = MESSAGE.unpack_from(buf, body)
                if cid not in channels:
                    raise Corrupt(f'a message refers to unknown channel {cid}')
                counts[cid] += 1
                first = log_time if first is None else min(first, log_time)
                last = log_time if last is None else max(last, log_time)
            elif opcode == OP_SCHEMA:
                schema = Schema.read(ReadDataStream(io.BytesIO(buf[body:pos])))
                schemas[schema.id] = schema
            elif opcode == OP_CHANNEL:
                channel = Channel.read(ReadDataStream(io.BytesIO(buf[body:pos])))
                channels[channel.id] = channel
            elif opcode < FIRST_PRIVATE_OPCODE:
                raise Corrupt(misplaced(opcode, pos - 9 - length))
    except Corrupt:
        raise
    except Exception as err:  # noqa: B902 - struct, unicode and mcap parse errors alike
        raise Corrupt(f'unparsable record: {err}') from None
    if first is None or last is None:
        return None
    return first, last


def chunk_messages(raw: bytes, wanted: Wanted,
                   known: Container[int]) -> Tuple[List[BagMessage], bool]:
    """
    Return the messages of the ``wanted`` channels in a chunk's records ``raw``, in file order.

    And whether they are in log-time order. ``known`` holds every channel id of the file: a
    message of another channel makes the chunk corrupt. Raises :class:`Corrupt` (or
    ``struct.error`` for a record cut short).
    """
    out: List[BagMessage] = []
    append = out.append
    unpack_record = RECORD.unpack_from
    unpack_message = MESSAGE.unpack_from
    make = tuple.__new__
    previous = -1
    ordered = True
    pos, size = 0, len(raw)
    while pos < size:
        opcode, length = unpack_record(raw, pos)
        body = pos + 9
        pos = body + length
        if opcode == OP_MESSAGE:
            if length < 22:
                raise Corrupt(f'a message record of only {length} bytes')
            cid, _, log_time, publish_time = unpack_message(raw, body)
            names = wanted.get(cid)
            if names is None:
                if cid not in known:
                    raise Corrupt(f'a message refers to unknown channel {cid}')
                continue
            if log_time < previous:
                ordered = False
            previous = log_time
            append(make(BagMessage, (names[0], names[1], raw[body + 22:pos],
                                     log_time, publish_time)))
        elif opcode not in CHUNK_RECORD_OPCODES and opcode < FIRST_PRIVATE_OPCODE:
            raise Corrupt(misplaced(opcode, body - 9))
    if pos != size:
        raise Corrupt(f'its last record overruns it by {pos - size} bytes')
    return out, ordered
