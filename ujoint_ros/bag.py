# SPDX-License-Identifier: Apache-2.0
"""
Read ROS 2 bags (MCAP and sqlite3 storage) and write them as MCAP, as ``ros2 bag record``.

All bag I/O of the package goes through this module. Messages stay raw CDR bytes here;
decoding them is the job of ``ujoint_ros.cdr``. Times are integer nanoseconds (ns) since the
epoch of the recording clock, exactly as stored in the file.

Reading (:class:`BagReader`) accepts a bare ``.mcap`` or ``.db3`` file or a rosbag2 directory
whose ``metadata.yaml`` lists its files. Messages stream out in log-time order, one chunk
at a time, so a bag never has to fit in memory. A file whose end is cut off (a power loss while
recording) or that holds a corrupt chunk still yields every message that can be trusted, and
only then raises :class:`BagError`, so a replay keeps what came before the damage. MCAP is read
by this module's own reader (measured faster than the libraries, and the only one that
recovers damaged files); sqlite3 storage by ``rosbags``. Hostile files (decompression bombs,
absurd sizes) are refused before anything is allocated for them: ``doc/bag_reading.md``.

Writing (:class:`BagWriter`) produces one ``.mcap`` file laid out like the one rosbag2's MCAP
storage plugin (``rosbag2_storage_mcap``) writes: profile ``ros2``; schemas with encoding
``ros2msg`` whose text is the ``.msg`` file followed by every dependency; channels with
encoding ``cdr`` and the metadata ``offered_qos_profiles`` and ``topic_type_hash``; and a
metadata record named ``rosbag2`` holding the serialized bag metadata (version 9, as Jazzy).
"""

import argparse
from array import array
from collections import defaultdict
import functools
import heapq
import importlib.metadata
import importlib.util
import io
import itertools
import json
import mmap
import operator
import os
from pathlib import Path
import re
import struct
import sys
from typing import Dict, FrozenSet, Iterable, Iterator, List, NamedTuple, Optional, Tuple, Union
import zlib

import lz4.frame
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)
import yaml
import zstandard

PathLike = Union[str, os.PathLike]

MESSAGE_ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'
PROFILE = 'ros2'
# rosbag2's metadata format of Jazzy; version 9 stores QoS enums as strings.
METADATA_VERSION = 9
# Written into the rosbag2 metadata record; the distro whose messages this package targets.
ROS_DISTRO = os.environ.get('ROS_DISTRO') or 'jazzy'
# The default chunk size of the MCAP C++ writer that rosbag2 uses (McapWriterOptions).
DEFAULT_CHUNK_SIZE = 768 * 1024

_MAGIC = b'\x89MCAP0\r\n'
_RECORD = struct.Struct('<BQ')  # opcode, record length
_MESSAGE = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
_CHUNK = struct.Struct('<QQQII')  # start, end, uncompressed size, CRC, compression length
_U64 = struct.Struct('<Q')
#: A message record's header and fixed fields (31 bytes), as a packed numpy record that builds
#: many at once.
_MESSAGE_HEADER_FIELDS = [('opcode', 'u1'), ('length', '<u8'), ('channel', '<u2'),
                          ('sequence', '<u4'), ('log_time', '<u8'), ('publish_time', '<u8')]
_FOOTER = struct.Struct('<QQI')  # summary start, summary offset start, summary CRC
_FOOTER_LENGTH = 9 + _FOOTER.size
_OP_FOOTER = int(Opcode.FOOTER)
_OP_SCHEMA = int(Opcode.SCHEMA)
_OP_CHANNEL = int(Opcode.CHANNEL)
_OP_MESSAGE = int(Opcode.MESSAGE)
_OP_CHUNK = int(Opcode.CHUNK)
_OP_DATA_END = int(Opcode.DATA_END)
_OP_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)
_MESSAGE_HEADER = struct.Struct('<BQHIQQ')  # record header, then the fixed fields
_INDEX_HEADER = struct.Struct('<BQHI')  # record header, channel id, length of the entries
#: The largest uncompressed chunk a reader accepts unless told otherwise (bytes), and the
#: largest single message of a sqlite3 bag. Writers cut chunks of about 1 MiB (rosbag2 768 KiB,
#: the mcap library and rosbags 1 MiB); 64 times that leaves room for big messages (a chunk
#: holds at least one whole message) while a chunk at the limit, with the messages cut out of
#: it, stays within 200 MB of memory. ``max_chunk_size`` raises it (doc/bag_reading.md).
DEFAULT_MAX_CHUNK_SIZE = 64 << 20
#: Uncompressed over compressed size above which a chunk is refused as corrupt. The most
#: compressible JointState stream (a robot standing still) reaches 16:1 with zstd; zeros reach
#: 21000:1, which is what a decompression bomb is made of (doc/bag_reading.md).
MAX_COMPRESSION_RATIO = 1000
#: metadata.yaml is a few kB (about 1 kB a topic); a larger one is not rosbag2's.
_MAX_METADATA_SIZE = 16 << 20
#: Records MCAP allows inside a chunk besides messages; opcodes from 0x80 are private records,
#: which readers skip. Anything else inside a chunk means its bytes are not records.
_CHUNK_RECORD_OPCODES = frozenset((int(Opcode.SCHEMA), int(Opcode.CHANNEL)))
_FIRST_PRIVATE_OPCODE = 0x80
#: Bytes of records outside chunks read between two releases of the file's mapped pages.
_RELEASE_EVERY = 64 << 20
#: Beyond a chunk, what a page fault in it may have mapped as well (fault_around_bytes: 64 KiB
#: by default; released up to 1 MiB to be safe, pages that are read again just come back).
_FAULT_AROUND = 1 << 20
_LAST_DEFINED_OPCODE = int(Opcode.DATA_END)
_UINT64_LIMIT = 1 << 64

# rmw's RMW_DURATION_INFINITE, which rosbag2 writes for unset deadlines and lifespans.
_INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}
_RELIABILITIES = ('reliable', 'best_effort')

#: Chunk compression by the name BagWriter takes: (the name the file records, the compressor),
#: with the compressors and levels mcap's writer uses.
_COMPRESSION = {
    'zstd': ('zstd', zstandard.compress),
    'lz4': ('lz4', lz4.frame.compress),
    'none': ('', bytes),
    '': ('', bytes),
    None: ('', bytes),
}

# rosbag2 (LocalMessageDefinitionSource) finds the dependencies of a .msg with this pattern:
# the first word of a line, optionally followed by an array suffix, then whitespace.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
# rosidl's primitive types (rosbag2's list, plus wstring which it lacks).
_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
_MSGTYPE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:msg/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_DEFINITION_SEPARATOR = '=' * 80 + '\n'

_log_time = operator.itemgetter(3)


class BagError(Exception):
    """
    A bag cannot be read or written, for a reason the user can act on.

    ``str(err)`` is one line: the file, a colon, and the problem. ``path`` and ``problem``
    hold the two parts.
    """

    def __init__(self, path: PathLike, problem: str):
        self.path = os.fspath(path)
        self.problem = ' '.join(str(problem).split())
        super().__init__(f'{self.path}: {self.problem}')


class TopicInfo(NamedTuple):
    """
    What a bag holds on one topic.

    ``offered_qos`` is the ``offered_qos_profiles`` YAML string of the channel, or None;
    ``definition`` the text of its ``ros2msg`` schema, or None; ``type_hash`` its
    ``topic_type_hash`` (RIHS01), or None. ``BagWriter.add_topic`` takes all three back, to
    copy a topic as it was recorded.
    """

    msgtype: str
    message_count: int
    offered_qos: Optional[str]
    definition: Optional[str] = None
    type_hash: Optional[str] = None


class BagMessage(NamedTuple):
    """
    One message of a bag.

    ``msgtype`` is like 'sensor_msgs/msg/JointState', ``data`` the CDR bytes, ``log_time``
    (when it was recorded) and ``publish_time`` (when it was sent) are ns.
    """

    topic: str
    msgtype: str
    data: bytes
    log_time: int
    publish_time: int


class _ChannelInfo(NamedTuple):
    topic: str
    msgtype: str
    encoding: str
    offered_qos: Optional[str]
    definition: Optional[str]
    type_hash: Optional[str] = None


class _ChunkRef(NamedTuple):
    start: int  # earliest log time in the chunk, ns
    end: int  # latest log time in the chunk, ns
    offset: int  # byte offset of the chunk record
    channel_ids: Optional[FrozenSet[int]]  # None when the file does not say


class _Corrupt(Exception):
    """A chunk cannot be trusted; the message says why."""


class _Refused(_Corrupt):
    """A chunk that may be intact but is not read: too large, or an unknown compression."""


def _chunk_problem(offset: int, err: _Corrupt) -> str:
    """Return the one-line problem of the chunk at byte ``offset``."""
    if isinstance(err, _Refused):
        return f'chunk at byte {offset} {err}'
    return f'corrupt chunk at byte {offset} ({err}); the file is damaged'


# ---------------------------------------------------------------------------------------------
# Reading


class _McapFile:
    """
    One MCAP file, memory-mapped, with what its summary (or a scan of it) says it holds.

    A file with a valid footer, summary, statistics and chunk index is read through the index.
    Any other file (truncated, damaged summary, no summary, unchunked) is scanned once from the
    start; a scan that hits damage keeps what came before and remembers the problem, which
    :meth:`messages` raises after the last good message.
    """

    def __init__(self, path: Path, max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE):
        self.path = path
        self.max_chunk_size = max_chunk_size
        self.channels: Dict[int, _ChannelInfo] = {}
        self.counts: Dict[int, int] = {}
        self.chunks: List[_ChunkRef] = []
        self.start_time: Optional[int] = None
        self.end_time: Optional[int] = None
        self.damage: Optional[str] = None
        self._loose_times = array('Q')  # messages outside chunks: log times, ns
        self._loose_offsets = array('Q')  # and their record offsets
        self._mm: Optional[mmap.mmap] = None
        self._file = None
        self._touched = 0  # bytes read outside chunks since the mapping was last released
        try:
            self._file = open(path, 'rb')
        except FileNotFoundError:
            raise BagError(path, 'no such file') from None
        except OSError as err:
            raise BagError(path, f'cannot open it: {err.strerror or err}') from None
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self._mm is not None:
            self._mm.close()
            self._mm = None
        if self._file is not None:
            self._file.close()
            self._file = None

    # -- opening ------------------------------------------------------------------------------

    def _open(self) -> None:
        try:
            self._size = os.fstat(self._file.fileno()).st_size
            head = self._file.read(len(_MAGIC))
        except OSError as err:
            raise BagError(self.path, f'cannot read it: {err.strerror or err}') from None
        if self._size == 0:
            raise BagError(self.path, 'the file is empty (0 bytes): no MCAP data was ever '
                           'written to it')
        if head != _MAGIC[:len(head)]:
            raise BagError(self.path, 'not an MCAP file: it does not start with the MCAP magic')
        if len(head) < len(_MAGIC):
            raise BagError(self.path, f'truncated: the file is only {self._size} bytes long')
        try:
            self._mm = mmap.mmap(self._file.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError) as err:
            raise BagError(self.path, f'cannot map it into memory: {err}') from None
        if self._size < len(_MAGIC) + 9:
            raise BagError(self.path, 'truncated: the file ends right after the MCAP magic')
        if self._mm[len(_MAGIC)] != int(Opcode.HEADER):
            raise BagError(self.path, 'not an MCAP file: no Header record after the magic')
        indexed, problem = self._load_summary()
        if not indexed:
            self._scan(problem)

    def _load_summary(self) -> Tuple[bool, Optional[str]]:
        """
        Take schemas, channels, counts and chunks from the summary section if it is usable.

        Returns whether it was, and what is wrong with the end of the file (None if nothing).
        """
        mm, size = self._mm, self._size
        footer_at = size - len(_MAGIC) - _FOOTER_LENGTH
        if footer_at < len(_MAGIC) or mm[size - len(_MAGIC):] != _MAGIC:
            return False, (f'truncated: the file ({size} bytes) ends without the MCAP footer, '
                           'so the recording was cut off')
        opcode, length = _RECORD.unpack_from(mm, footer_at)
        if opcode != _OP_FOOTER or length != _FOOTER.size:
            return False, f'damaged: no valid footer before the final magic at byte {footer_at}'
        summary_start, _, summary_crc = _FOOTER.unpack_from(mm, footer_at + 9)
        if summary_start == 0:
            return False, None  # a complete file without a summary section
        if not len(_MAGIC) < summary_start <= footer_at:
            return False, f'damaged: the footer points to a summary at byte {summary_start}'
        if summary_crc and zlib.crc32(mm[summary_start:footer_at + 25]) != summary_crc:
            return False, 'damaged: the summary section fails its CRC check'
        try:
            self._file.seek(0)
            summary = make_reader(self._file).get_summary()
        except Exception as err:  # noqa: B902 - any parse failure means a damaged summary
            return False, f'damaged: the summary section cannot be parsed ({err})'
        stats = summary.statistics if summary is not None else None
        if stats is None:
            return False, None
        if stats.message_count and not summary.chunk_indexes:
            return False, None  # unchunked: the scan finds where the messages are
        known = summary.channels
        if any(cid not in known for cid in stats.channel_message_counts):
            return False, None
        for index in summary.chunk_indexes:
            if any(cid not in known for cid in index.message_index_offsets):
                return False, None
        self.channels = {
            cid: self._channel_info(channel, summary.schemas) for cid, channel in known.items()}
        self.counts = {cid: stats.channel_message_counts.get(cid, 0) for cid in known}
        self.chunks = sorted(
            _ChunkRef(index.message_start_time, index.message_end_time,
                      index.chunk_start_offset,
                      frozenset(index.message_index_offsets) or None)
            for index in summary.chunk_indexes)
        if stats.message_count:
            self.start_time = stats.message_start_time
            self.end_time = stats.message_end_time
        return True, None

    @staticmethod
    def _channel_info(channel: Channel, schemas: Dict[int, Schema]) -> _ChannelInfo:
        schema = schemas.get(channel.schema_id)
        definition = None
        if schema is not None and schema.encoding == SCHEMA_ENCODING:
            definition = schema.data.decode('utf-8', 'replace')
        return _ChannelInfo(channel.topic, schema.name if schema is not None else '',
                            channel.message_encoding,
                            channel.metadata.get('offered_qos_profiles'), definition,
                            channel.metadata.get('topic_type_hash') or None)

    def _scan(self, footer_problem: Optional[str]) -> None:
        """
        Walk the data section record by record, up to its end or to the first damage.

        Chunks are decompressed once here to learn their channels and message counts; only
        log times and offsets are kept, never message data.
        """
        mm, size = self._mm, self._size
        schemas: Dict[int, Schema] = {}
        channels: Dict[int, Channel] = {}
        counts: Dict[int, int] = defaultdict(int)
        chunks = []
        problem = None
        pos = len(_MAGIC)
        while True:
            if pos + 9 > size:
                problem = footer_problem or f'truncated: the file ends at byte {size}'
                break
            opcode, length = _RECORD.unpack_from(mm, pos)
            stop = pos + 9 + length
            if opcode == 0:
                problem = (f'truncated: zero bytes where a record should start at byte {pos} '
                           '(typical of a power loss while recording)')
                break
            if stop > size:
                problem = (f'truncated: a record at byte {pos} needs {length} bytes but the '
                           f'file ends at byte {size}, so the recording was cut off')
                break
            try:
                if opcode == _OP_CHUNK:
                    record_counts: Dict[int, int] = defaultdict(int)
                    times = self._scan_records(self._chunk_data(pos), schemas, channels,
                                               record_counts)
                    if times is not None:
                        chunks.append(_ChunkRef(times[0], times[1], pos,
                                                frozenset(record_counts)))
                elif opcode in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                    self._touch(9 + length)
                    record_counts = defaultdict(int)
                    times = self._scan_records(mm[pos:stop], schemas, channels, record_counts)
                    if times is not None:
                        self._loose_times.append(times[0])
                        self._loose_offsets.append(pos)
                elif opcode in (_OP_DATA_END, _OP_FOOTER):
                    problem = footer_problem
                    break
                elif _LAST_DEFINED_OPCODE < opcode < _FIRST_PRIVATE_OPCODE:
                    raise _Corrupt(f'opcode 0x{opcode:02x}, which MCAP does not define')
                else:
                    record_counts = {}
            except _Corrupt as err:
                if opcode == _OP_CHUNK:
                    problem = _chunk_problem(pos, err)
                else:
                    problem = f'corrupt record at byte {pos} ({err}); the file is damaged'
                break
            for cid, count in record_counts.items():
                counts[cid] += count
            pos = stop
        self.damage = problem
        self.channels = {cid: self._channel_info(ch, schemas) for cid, ch in channels.items()}
        self.counts = dict(counts)
        self.chunks = sorted(chunks)
        starts = [c.start for c in chunks] + list(self._loose_times)
        ends = [c.end for c in chunks] + list(self._loose_times)
        if starts:
            self.start_time, self.end_time = min(starts), max(ends)

    @staticmethod
    def _scan_records(buf, schemas, channels, counts) -> Optional[Tuple[int, int]]:
        """Register the schemas and channels in ``buf``; count its messages; time range."""
        first = last = None
        pos, size = 0, len(buf)
        try:
            while pos < size:
                opcode, length = _RECORD.unpack_from(buf, pos)
                body = pos + 9
                pos = body + length
                if pos > size:
                    raise _Corrupt(f'a record overruns its chunk by {pos - size} bytes')
                if opcode == _OP_MESSAGE:
                    if length < _MESSAGE.size:
                        raise _Corrupt(f'a message record of only {length} bytes')
                    cid, _, log_time, _ = _MESSAGE.unpack_from(buf, body)
                    if cid not in channels:
                        raise _Corrupt(f'a message refers to unknown channel {cid}')
                    counts[cid] += 1
                    first = log_time if first is None else min(first, log_time)
                    last = log_time if last is None else max(last, log_time)
                elif opcode == _OP_SCHEMA:
                    schema = Schema.read(ReadDataStream(io.BytesIO(buf[body:pos])))
                    schemas[schema.id] = schema
                elif opcode == _OP_CHANNEL:
                    channel = Channel.read(ReadDataStream(io.BytesIO(buf[body:pos])))
                    channels[channel.id] = channel
                elif opcode < _FIRST_PRIVATE_OPCODE:
                    raise _Corrupt(_misplaced(opcode, pos - 9 - length))
        except _Corrupt:
            raise
        except Exception as err:  # noqa: B902 - struct, unicode and mcap parse errors alike
            raise _Corrupt(f'unparsable record: {err}') from None
        return None if first is None else (first, last)

    # -- chunks -------------------------------------------------------------------------------

    def _chunk_data(self, offset: int) -> bytes:
        """
        Return the decompressed, CRC-checked records of the chunk at ``offset``.

        Nothing is allocated for the records before the header passes the guards: a declared
        size within ``max_chunk_size``, a known compression, a ratio of declared to compressed
        size below :data:`MAX_COMPRESSION_RATIO`. Decompression then stops at the declared size,
        whatever the compressed data would expand to.
        """
        mm = self._mm
        if mm is None:
            raise ValueError(f'{self.path}: the BagReader is closed')
        try:
            opcode, length = _RECORD.unpack_from(mm, offset)
            if opcode != _OP_CHUNK:
                raise _Corrupt('the index points to a record that is not a chunk')
            stop = offset + 9 + length
            _, _, raw_size, crc, name_length = _CHUNK.unpack_from(mm, offset + 9)
            pos = offset + 9 + _CHUNK.size
            if pos + name_length + 8 > min(stop, self._size):
                raise _Corrupt(f'its compression name of {name_length} bytes overruns it')
            compression = mm[pos:pos + name_length].decode()
            pos += name_length
            (data_length,) = _U64.unpack_from(mm, pos)
            pos += 8
        except (struct.error, UnicodeDecodeError) as err:
            raise _Corrupt(f'unparsable chunk header: {err}') from None
        if stop > self._size or pos + data_length > stop:
            raise _Corrupt('the chunk runs past the end of the file')
        if raw_size > self.max_chunk_size:
            raise _Refused(f'declares {raw_size} bytes uncompressed, more than the limit of '
                           f'{self.max_chunk_size} bytes (max_chunk_size, --max-chunk-size); '
                           'the file is damaged or hostile, or needs a higher limit')
        decompress = _DECOMPRESSORS.get(compression)
        if decompress is None:
            raise _Refused(f'uses compression {compression[:40]!r}; only zstd, lz4 and none '
                           '(an empty name) can be read')
        if raw_size > MAX_COMPRESSION_RATIO * max(data_length, 1):
            raise _Corrupt(f'it declares {raw_size} bytes from {data_length} compressed, a ratio '
                           f'above {MAX_COMPRESSION_RATIO}:1 that no real log reaches')
        data = mm[pos:pos + data_length]
        # The kernel maps the pages around a fault too (64 KiB here): on both sides of the
        # chunk lie message indexes, which nothing reads but a fault maps all the same.
        self._release(max(offset - _FAULT_AROUND, 0), stop + _FAULT_AROUND)
        raw = decompress(data, raw_size) if raw_size else b''
        if len(raw) != raw_size:
            raise _Corrupt(f'it decompresses to {len(raw)} bytes instead of {raw_size}')
        if crc and zlib.crc32(raw) != crc:
            raise _Corrupt('CRC mismatch')
        return raw

    def _release(self, start: int, stop: int) -> None:
        """
        Drop the mapped pages of bytes [start, stop) from this process's resident memory.

        Pages of a file mapping that were read stay resident until unmapped: without this, a
        replay's memory grew by the size of its input (30 MB a million messages). The pages
        stay in the kernel's page cache, and come back on the next access.
        """
        page = mmap.PAGESIZE
        first = start // page * page
        try:
            self._mm.madvise(mmap.MADV_DONTNEED, first, min(stop, self._size) - first)
        except (AttributeError, OSError, ValueError):
            pass   # no madvise here: the pages go when the file is closed

    def _touch(self, length: int) -> None:
        """Count ``length`` bytes read outside chunks; release the mapping every 64 MiB."""
        self._touched += length
        if self._touched > _RELEASE_EVERY:
            self._touched = 0
            self._release(0, self._size)

    def _chunk_messages(self, ref: _ChunkRef, wanted: Dict[int, Tuple[str, str]]) -> list:
        """Return the wanted messages of one chunk, sorted by log time (stable)."""
        try:
            raw = self._chunk_data(ref.offset)
        except _Corrupt as err:
            raise BagError(self.path, f'{_chunk_problem(ref.offset, err)}; the messages before '
                           'it were read') from None
        known = self.channels
        out = []
        append = out.append
        unpack_record = _RECORD.unpack_from
        unpack_message = _MESSAGE.unpack_from
        make = tuple.__new__
        previous = -1
        ordered = True
        pos, size = 0, len(raw)
        try:
            while pos < size:
                opcode, length = unpack_record(raw, pos)
                body = pos + 9
                pos = body + length
                if opcode == _OP_MESSAGE:
                    if length < 22:
                        raise _Corrupt(f'a message record of only {length} bytes')
                    cid, _, log_time, publish_time = unpack_message(raw, body)
                    names = wanted.get(cid)
                    if names is None:
                        if cid not in known:
                            raise _Corrupt(f'a message refers to unknown channel {cid}')
                        continue
                    if log_time < previous:
                        ordered = False
                    previous = log_time
                    append(make(BagMessage, (names[0], names[1], raw[body + 22:pos],
                                             log_time, publish_time)))
                elif opcode not in _CHUNK_RECORD_OPCODES and opcode < _FIRST_PRIVATE_OPCODE:
                    raise _Corrupt(_misplaced(opcode, body - 9))
            if pos != size:
                raise _Corrupt(f'its last record overruns it by {pos - size} bytes')
        except (_Corrupt, struct.error) as err:
            raise BagError(self.path, f'{_chunk_problem(ref.offset, _Corrupt(err))}; the '
                           'messages before it were read') from None
        if not ordered:
            out.sort(key=_log_time)
        if out and (out[0].log_time < ref.start or out[-1].log_time > ref.end):
            raise BagError(self.path, f'corrupt chunk at byte {ref.offset} (its messages lie '
                           'outside the time range it declares); the file is damaged')
        return out

    # -- messages -----------------------------------------------------------------------------

    def messages(self, wanted: Dict[int, Tuple[str, str]]) -> Iterator[BagMessage]:
        """Yield the messages of the wanted channels in log-time order; then raise any damage."""
        refs = [ref for ref in self.chunks
                if ref.channel_ids is None or not ref.channel_ids.isdisjoint(wanted)]
        stream = self._chunked_messages(refs, wanted)
        if len(self._loose_times):
            loose = self._loose_messages(wanted)
            stream = heapq.merge(stream, loose, key=_log_time) if refs else loose
        yield from stream
        if self.damage:
            raise BagError(self.path, f'{self.damage}; the messages before the damage were read')

    def _chunked_messages(self, refs: List[_ChunkRef], wanted) -> Iterator[BagMessage]:
        """
        Merge chunks into log-time order, holding only chunks whose time ranges overlap.

        ``refs`` is sorted by start time. A message can go out once no chunk still
        unread can hold an earlier one, that is, once its log time is below the next chunk's
        start. Ties go in file order, as the mcap library orders them.
        """
        pending: list = []
        push, pop = heapq.heappush, heapq.heappop
        for k, ref in enumerate(refs):
            batch = self._chunk_messages(ref, wanted)
            following = refs[k + 1].start if k + 1 < len(refs) else None
            if not pending and (following is None or ref.end < following):
                yield from batch
                continue
            for index, message in enumerate(batch):
                push(pending, (message.log_time, ref.offset, index, message))
            while pending and (following is None or pending[0][0] < following):
                yield pop(pending)[3]

    def _loose_messages(self, wanted) -> Iterator[BagMessage]:
        """Yield messages stored outside chunks (unchunked files), in log-time order."""
        times, offsets = self._loose_times, self._loose_offsets
        order: Iterable[int] = range(len(times))
        if any(times[i] > times[i + 1] for i in range(len(times) - 1)):
            order = sorted(order, key=times.__getitem__)
        for i in order:
            mm = self._mm
            if mm is None:
                raise ValueError(f'{self.path}: the BagReader is closed')
            pos = offsets[i]
            _, length = _RECORD.unpack_from(mm, pos)
            cid, _, log_time, publish_time = _MESSAGE.unpack_from(mm, pos + 9)
            names = wanted.get(cid)
            self._touch(9 + length)
            if names is not None:
                yield BagMessage(names[0], names[1], mm[pos + 9 + 22:pos + 9 + length],
                                 log_time, publish_time)


def _misplaced(opcode: int, at: int) -> str:
    """Say why a record of ``opcode`` at byte ``at`` of a chunk's records makes it corrupt."""
    if _LAST_DEFINED_OPCODE < opcode < _FIRST_PRIVATE_OPCODE or opcode == 0:
        return f'opcode 0x{opcode:02x} at byte {at} of its records, which MCAP does not define'
    return f'a {Opcode(opcode).name} record at byte {at} of its records, where MCAP allows none'


def _decompress_zstd(data: bytes, raw_size: int) -> bytes:
    """
    Decompress one zstd frame into at most ``raw_size`` bytes.

    python-zstandard sizes its output by the frame's own content size when the frame has one,
    whatever ``max_output_size`` says: a frame declaring another size than the chunk is refused
    before that allocation.
    """
    import zstandard
    try:
        content_size = zstandard.frame_content_size(data)
        if content_size not in (-1, raw_size):
            raise _Corrupt(f'its zstd frame declares {content_size} bytes, the chunk {raw_size}')
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=raw_size)
    except zstandard.ZstdError as err:
        raise _Corrupt(f'zstd cannot decompress it within {raw_size} bytes: {err}') from None


def _decompress_lz4(data: bytes, raw_size: int) -> bytes:
    """Decompress one lz4 frame into at most ``raw_size`` + 1 bytes (one more says: too many)."""
    import lz4.frame
    try:
        content_size = lz4.frame.get_frame_info(data)['content_size']
        if content_size not in (0, raw_size):   # 0: the frame does not say
            raise _Corrupt(f'its lz4 frame declares {content_size} bytes, the chunk {raw_size}')
        return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=raw_size + 1)
    except (RuntimeError, ValueError, KeyError) as err:
        raise _Corrupt(f'lz4 cannot decompress it: {err}') from None


def _no_compression(data: bytes, raw_size: int) -> bytes:
    return data


#: Chunk compressions by MCAP name: each takes the data and the declared size, and never
#: returns more than one byte past that size.
_DECOMPRESSORS = {'': _no_compression, 'zstd': _decompress_zstd, 'lz4': _decompress_lz4}


_SQLITE_MAGIC = b'SQLite format 3\x00'
#: The tables of rosbag2's sqlite3 storage other than messages, whose text rosbags reads whole.
_SQLITE_SMALL_TABLES = ('topics', 'message_definitions', 'metadata', 'schema')


class _Sqlite3File:
    """
    One file of rosbag2's sqlite3 storage (``.db3``), read with ``rosbags``.

    Before rosbags fetches anything, SQL checks the sizes it would load: no message larger than
    ``max_chunk_size``, no text of the other tables larger than a metadata.yaml may be
    (``length()`` of a blob reads its header, not the blob). sqlite3 storage keeps one time per
    message, the time it was received: it is the log time and the publish time alike.
    """

    def __init__(self, path: Path, max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE):
        self.path = path
        self.damage: Optional[str] = None
        self._reader = None
        if path.suffix != '.db3':
            raise BagError(path, 'an SQLite file: rosbag2 sqlite3 storage files end in .db3, '
                           'rename it so')
        offered_qos = self._check(max_chunk_size)
        from rosbags.rosbag2 import Reader, ReaderError
        from rosbags.interfaces import MessageDefinitionFormat
        try:
            reader = Reader(path)
            reader.open()
        except (ReaderError, OSError, ValueError, KeyError) as err:
            raise BagError(path, f'cannot read it as rosbag2 sqlite3 storage: {err}') from None
        self._reader = reader
        self.channels: Dict[int, _ChannelInfo] = {}
        self.counts: Dict[int, int] = {}
        for connection in reader.connections:
            definition = connection.msgdef
            self.channels[connection.id] = _ChannelInfo(
                connection.topic, connection.msgtype, connection.ext.serialization_format,
                offered_qos.get(connection.id),
                definition.data if definition.format == MessageDefinitionFormat.MSG else None)
            self.counts[connection.id] = connection.msgcount
        self.start_time: Optional[int] = None
        self.end_time: Optional[int] = None
        if reader.message_count:
            self.start_time, self.end_time = reader.start_time, reader.end_time - 1

    def _check(self, max_chunk_size: int) -> Dict[int, str]:
        """Refuse sizes no rosbag2 bag has; return the offered QoS text of each topic id."""
        import sqlite3
        try:
            database = sqlite3.connect(f'file:{self.path}?mode=ro&immutable=1', uri=True)
        except sqlite3.Error as err:
            raise BagError(self.path, f'cannot open it: {err}') from None
        try:
            tables = {name for (name,) in database.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
            if not {'messages', 'topics'} <= tables:
                raise BagError(self.path, 'an SQLite file without the messages and topics '
                               'tables of rosbag2')
            (largest,) = database.execute('SELECT max(length(data)) FROM messages').fetchone()
            if largest is not None and largest > max_chunk_size:
                raise BagError(self.path, f'holds a message of {largest} bytes, more than the '
                               f'limit of {max_chunk_size} bytes (max_chunk_size, '
                               '--max-chunk-size); the file is damaged or hostile, or needs a '
                               'higher limit')
            for table in _SQLITE_SMALL_TABLES:
                if table not in tables:
                    continue
                for column in [row[1] for row in database.execute(
                        f'PRAGMA table_info({table})')]:
                    (largest,) = database.execute(
                        f'SELECT max(length("{column}")) FROM {table}').fetchone()
                    if largest is not None and largest > _MAX_METADATA_SIZE:
                        raise BagError(self.path, f'{table}.{column} holds {largest} bytes, '
                                       f'more than the {_MAX_METADATA_SIZE} rosbag2 can need; '
                                       'not read')
            columns = [row[1] for row in database.execute('PRAGMA table_info(topics)')]
            if 'offered_qos_profiles' not in columns:
                return {}
            return {topic_id: text for topic_id, text in database.execute(
                'SELECT id, offered_qos_profiles FROM topics') if isinstance(text, str)}
        except sqlite3.Error as err:
            raise BagError(self.path, f'a damaged or foreign SQLite file: {err}') from None
        finally:
            database.close()

    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

    def messages(self, wanted: Dict[int, Tuple[str, str]]) -> Iterator[BagMessage]:
        """Yield the messages of the wanted channels in log-time order."""
        reader = self._reader
        if reader is None:
            raise ValueError(f'{self.path}: the BagReader is closed')
        connections = [c for c in reader.connections if c.id in wanted]
        if not connections:
            return
        make = tuple.__new__
        stream = reader.messages(connections)
        while True:
            try:
                connection, log_time, data = next(stream)
            except StopIteration:
                return
            except Exception as err:  # noqa: B902 - apsw's and rosbags' errors alike
                raise BagError(self.path, f'cannot read a message: {err}; the messages before '
                               'it were read') from None
            names = wanted[connection.id]
            yield make(BagMessage, (names[0], names[1], data, log_time, log_time))


def _open_file(path: Path, max_chunk_size: int) -> Union[_McapFile, _Sqlite3File]:
    """Open one storage file, MCAP or sqlite3, by its first bytes."""
    try:
        with open(path, 'rb') as stream:
            head = stream.read(len(_SQLITE_MAGIC))
    except OSError:
        head = b''   # _McapFile says what is wrong
    if head == _SQLITE_MAGIC:
        return _Sqlite3File(path, max_chunk_size)
    return _McapFile(path, max_chunk_size)


def chunk_size_argument(text: str) -> int:
    """
    Parse a size for ``--max-chunk-size``: bytes, or a number with K, M or G (KiB, MiB, GiB).

    Raises ``argparse.ArgumentTypeError`` (a usage error on a command line) with the reason.
    """
    match = re.fullmatch(r'\s*(\d+)\s*([kKmMgG]?)i?[bB]?\s*', text)
    if match is None or int(match.group(1)) < 1:
        raise argparse.ArgumentTypeError(f'expected a positive size such as 268435456, 256M '
                                         f'or 1G, got {text!r}')
    return int(match.group(1)) << {'': 0, 'k': 10, 'm': 20, 'g': 30}[match.group(2).lower()]


def add_max_chunk_size_option(parser, what='log'):
    """Add ``--max-chunk-size`` to an argparse ``parser`` of a command that reads a ``what``."""
    parser.add_argument('--max-chunk-size', type=chunk_size_argument, metavar='SIZE',
                        default=DEFAULT_MAX_CHUNK_SIZE,
                        help=f'largest uncompressed chunk of the {what} to read, bytes or with '
                             f'K, M, G (default: {DEFAULT_MAX_CHUNK_SIZE >> 20}M); larger ones '
                             'are refused')


class BagReader:
    """
    Read a bag: a bare ``.mcap`` file, or a rosbag2 directory with ``metadata.yaml``.

    Use it as a context manager (or call :meth:`close`)::

        with BagReader('run1') as bag:
            for message in bag.messages(['/joint_states']):
                ...

    Every problem with the bag raises :class:`BagError`: at construction for a missing,
    unreadable or non-MCAP path or a bad ``metadata.yaml``; from :meth:`messages` for a
    truncated file or a corrupt chunk, after the messages that precede the damage.

    ``max_chunk_size`` (bytes, default :data:`DEFAULT_MAX_CHUNK_SIZE`) is the largest
    uncompressed chunk read; a chunk declaring more is refused before anything is allocated for
    it (see ``doc/bag_reading.md`` for this and the other guards against hostile files).
    """

    def __init__(self, path: PathLike, max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE):
        self.path = Path(path)
        if (isinstance(max_chunk_size, bool) or not isinstance(max_chunk_size, int)
                or max_chunk_size < 1):
            raise ValueError('max_chunk_size must be a positive number of bytes, got '
                             f'{max_chunk_size!r}')
        self.max_chunk_size = max_chunk_size
        self._files: List[Union[_McapFile, _Sqlite3File]] = []
        try:
            if self.path.is_dir():
                for file_path in self._directory_files():
                    self._files.append(_open_file(file_path, max_chunk_size))
            elif self.path.exists():
                self._files.append(_open_file(self.path, max_chunk_size))
            else:
                raise BagError(self.path, 'no such file or directory')
        except BaseException:
            self.close()
            raise
        topics: Dict[str, TopicInfo] = {}
        for bag_file in self._files:
            for cid, channel in bag_file.channels.items():
                count = bag_file.counts.get(cid, 0)
                known = topics.get(channel.topic)
                if known is None:
                    topics[channel.topic] = TopicInfo(channel.msgtype, count, channel.offered_qos,
                                                      channel.definition, channel.type_hash)
                else:
                    topics[channel.topic] = known._replace(
                        message_count=known.message_count + count,
                        offered_qos=known.offered_qos or channel.offered_qos,
                        type_hash=known.type_hash or channel.type_hash)
        self._topics = topics

    def _directory_files(self) -> List[Path]:
        """Return the storage files that the directory's ``metadata.yaml`` lists, in order."""
        metadata_path = self.path / 'metadata.yaml'
        if not metadata_path.is_file():
            found = sorted(p.name for p in self.path.glob('*.mcap'))
            found += sorted(p.name for p in self.path.glob('*.db3'))
            hint = (f'; to read a single file, pass it, e.g. {self.path / found[0]}'
                    if found else ' and holds no .mcap or .db3 file')
            raise BagError(self.path, f'a directory without metadata.yaml is not a rosbag2 '
                           f'bag{hint}')
        try:
            size = metadata_path.stat().st_size
            if size > _MAX_METADATA_SIZE:
                raise BagError(metadata_path, f'{size} bytes long, more than the '
                               f'{_MAX_METADATA_SIZE} a rosbag2 metadata.yaml can need; not '
                               'read')
            document = yaml.safe_load(metadata_path.read_text(encoding='utf-8'))
        except (OSError, UnicodeDecodeError) as err:
            raise BagError(metadata_path, f'cannot read it: {err}') from None
        except yaml.YAMLError as err:
            raise BagError(metadata_path, f'not valid YAML: {err}') from None
        info = document.get('rosbag2_bagfile_information') if isinstance(document, dict) else None
        if not isinstance(info, dict):
            raise BagError(metadata_path, 'no rosbag2_bagfile_information mapping; this is not '
                           'rosbag2 metadata')
        version = info.get('version')
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise BagError(metadata_path, f'version is {version!r}, expected an integer '
                           '(Jazzy writes 8 or 9)')
        storage = info.get('storage_identifier')
        if storage not in ('mcap', 'sqlite3'):
            raise BagError(metadata_path, f'storage_identifier is {storage!r}; only mcap and '
                           'sqlite3 bags can be read (convert others with ros2 bag convert)')
        if info.get('compression_mode') or info.get('compression_format'):
            raise BagError(metadata_path, 'the bag uses rosbag2 file or message compression; '
                           'decompress it first (ros2 bag convert), chunk compression is fine')
        names = info.get('relative_file_paths')
        if (not isinstance(names, list) or not names
                or not all(isinstance(n, str) and n for n in names)):
            raise BagError(metadata_path, 'relative_file_paths must be a non-empty list of file '
                           f'names, found {names!r}')
        files = []
        for name in names:
            candidate = self.path / name
            if not candidate.is_file():
                # Old rosbag2 versions prefixed the names with the bag directory.
                candidate = self.path / Path(name).name
            if not candidate.is_file():
                raise BagError(metadata_path, f'lists {name!r}, which does not exist in '
                               f'{self.path}')
            files.append(candidate)
        return files

    def close(self) -> None:
        """Release the files; iterators still running raise ValueError afterwards."""
        for bag_file in self._files:
            bag_file.close()

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        self.close()

    def topics(self) -> Dict[str, TopicInfo]:
        """Return the topics of the bag, with type, message count and offered QoS."""
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        """Total number of messages in the bag (in its intact part, if damaged)."""
        return sum(info.message_count for info in self._topics.values())

    def messages(self, topics: Union[str, Iterable[str], None] = None) -> Iterator[BagMessage]:
        """
        Return an iterator over the messages of ``topics`` (all if None), in log-time order.

        Messages stream out chunk by chunk. Asking for a topic the bag does not have, or one
        whose messages are not CDR, raises :class:`BagError` at once; damage in a file raises
        it after the last message that precedes the damage.
        """
        if isinstance(topics, str):
            topics = [topics]
        selected = None if topics is None else set(topics)
        if selected is not None and not selected <= self._topics.keys():
            missing = ', '.join(sorted(selected - self._topics.keys()))
            have = ', '.join(sorted(self._topics)) or 'none'
            raise BagError(self.path, f'no topic {missing} in the bag (it has: {have})')
        streams = []
        for bag_file in self._files:
            wanted = {}
            for cid, channel in bag_file.channels.items():
                if selected is not None and channel.topic not in selected:
                    continue
                if channel.encoding != MESSAGE_ENCODING:
                    raise BagError(bag_file.path, f'topic {channel.topic} is encoded as '
                                   f'{channel.encoding!r}; only {MESSAGE_ENCODING!r} (ROS 2) '
                                   'messages can be read')
                if not channel.msgtype:
                    raise BagError(bag_file.path, f'topic {channel.topic} has no schema, so '
                                   'its message type is unknown')
                wanted[cid] = (channel.topic, channel.msgtype)
            streams.append((bag_file, bag_file.messages(wanted)))
        if len(streams) == 1:
            return streams[0][1]
        timed = [(f.start_time, f.end_time) for f, _ in streams if f.start_time is not None]
        if all(earlier[1] <= later[0] for earlier, later in zip(timed, timed[1:])):
            # Split files follow each other in time: no merging needed.
            return itertools.chain.from_iterable(stream for _, stream in streams)
        return heapq.merge(*(stream for _, stream in streams), key=_log_time)


# ---------------------------------------------------------------------------------------------
# Writing


def _normalize_msgtype(msgtype: str) -> Tuple[str, str]:
    """Split ``pkg/msg/Type`` (or ``pkg/Type``) into package and type name."""
    match = _MSGTYPE.match(msgtype) if isinstance(msgtype, str) else None
    if match is None:
        raise ValueError(f'message type {msgtype!r} is not of the form pkg/msg/Type')
    return match.group(1), match.group(2)


def _share_directories(package: str) -> List[Path]:
    """
    Return the candidate ``share/<package>`` directories, most specific first.

    The ament index comes first (it honours overlays, and it is what rosbag2 uses); then the
    prefix the package's Python module is installed under (``<prefix>/lib/pythonX/
    site-packages/<package>`` next to ``<prefix>/share/<package>``), then ``sys.prefix``.
    """
    found: List[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        found.append(Path(get_package_share_directory(package)))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    for location in locations:
        for parent in Path(location).resolve().parents:
            if (parent / 'share' / package / 'msg').is_dir():
                found.append(parent / 'share' / package)
                break
    found.append(Path(sys.prefix) / 'share' / package)
    unique = []
    for directory in found:
        if directory not in unique:
            unique.append(directory)
    return unique


def _find_msg_file(package: str, name: str, suffix: str) -> Optional[Path]:
    for directory in _share_directories(package):
        candidate = directory / 'msg' / f'{name}{suffix}'
        if candidate.is_file():
            return candidate
    return None


def _msg_dependencies(text: str, package: str) -> List[str]:
    """
    Return the message types a ``.msg`` text refers to, sorted, as rosbag2 names them.

    A type without a package belongs to the package of the ``.msg`` (as rosidl resolves it):
    ``Wrench`` in geometry_msgs is ``geometry_msgs/Wrench``; qualified names stay as written.
    """
    dependencies = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(dependencies)


@functools.lru_cache(maxsize=None)
def message_definition(msgtype: str) -> Tuple[str, str]:
    """
    Return the ``ros2msg`` schema text of ``msgtype`` and its RIHS01 type hash ('' if unknown).

    The text is built as rosbag2 builds it: the type's ``.msg`` file, then for each dependency
    not yet written (depth first, sorted at each level) a line of 80 ``=``, a line
    ``MSG: <dependency as written in the .msg>`` and that dependency's ``.msg`` text.
    Raises LookupError when a ``.msg`` file cannot be found. Results are cached
    (``message_definition.cache_clear()`` forgets them).
    """
    package, name = _normalize_msgtype(msgtype)
    key = f'{package}/msg/{name}'
    written = set()

    def full_text(dep_package: str, dep_name: str, depth: int) -> str:
        if depth <= 0:
            raise LookupError(f'the definition of {key} nests too deeply')
        msg_file = _find_msg_file(dep_package, dep_name, '.msg')
        if msg_file is None:
            places = ', '.join(str(d / 'msg') for d in _share_directories(dep_package))
            raise LookupError(f'no {dep_name}.msg of {dep_package} (looked in {places})')
        text = msg_file.read_text(encoding='utf-8')
        parts = [text]
        for dependency in _msg_dependencies(text, dep_package):
            if dependency in written:
                continue
            written.add(dependency)
            sub_package, sub_name = _normalize_msgtype(dependency)
            parts.append(f'\n{_DEFINITION_SEPARATOR}MSG: {dependency}\n')
            parts.append(full_text(sub_package, sub_name, depth - 1))
        return ''.join(parts)

    text = full_text(package, name, 50)
    type_hash = ''
    hash_file = _find_msg_file(package, name, '.json')
    if hash_file is not None:
        try:
            hashes = json.loads(hash_file.read_text(encoding='utf-8'))['type_hashes']
            type_hash = next(h['hash_string'] for h in hashes if h['type_name'] == key)
        except (OSError, ValueError, KeyError, TypeError, StopIteration):
            type_hash = ''
    return text, type_hash


def _qos_profile(reliability: str, depth: int) -> dict:
    """Return one offered QoS profile as rosbag2 (metadata version 9) serializes it."""
    return {
        'history': 'keep_last',
        'depth': depth,
        'reliability': reliability,
        'durability': 'volatile',
        'deadline': dict(_INFINITE_DURATION),
        'lifespan': dict(_INFINITE_DURATION),
        'liveliness': 'automatic',
        'liveliness_lease_duration': dict(_INFINITE_DURATION),
        'avoid_ros_namespace_conventions': False,
    }


def _qos_yaml(profiles: List[dict]) -> str:
    """Emit QoS profiles as yaml-cpp's ``YAML::Dump`` does for rosbag2's channel metadata."""
    lines = []
    for profile in profiles:
        prefix = '- '
        for key, value in profile.items():
            if isinstance(value, dict):
                lines.append(f'{prefix}{key}:')
                lines.extend(f'    {k}: {v}' for k, v in value.items())
            else:
                text = ('true' if value else 'false') if isinstance(value, bool) else value
                lines.append(f'{prefix}{key}: {text}')
            prefix = '  '
    return '\n'.join(lines)


def _check_time(value, what: str) -> int:
    try:
        value = operator.index(value)
    except TypeError:
        raise TypeError(f'{what} must be an integer number of ns, got {value!r}') from None
    if not 0 <= value < _UINT64_LIMIT:
        raise ValueError(f'{what} must be in [0, 2**64) ns, got {value}')
    return value


def _library_name() -> str:
    try:
        ours = importlib.metadata.version('ujoint_ros')
    except importlib.metadata.PackageNotFoundError:
        ours = 'source'
    try:
        mcap_version = importlib.metadata.version('mcap')
    except importlib.metadata.PackageNotFoundError:
        mcap_version = 'unknown'
    return f'ujoint_ros {ours} (mcap-python {mcap_version})'


class _Topic:
    __slots__ = ('name', 'msgtype', 'channel_id', 'qos', 'type_hash', 'count')

    def __init__(self, name, msgtype, channel_id, qos, type_hash):
        self.name = name
        self.msgtype = msgtype
        self.channel_id = channel_id
        self.qos = qos
        self.type_hash = type_hash
        self.count = 0


def _record_bytes(record) -> bytes:
    """Return one record of ``mcap.records`` as it is written to a file."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


class _ChunkedWriter:
    """
    Write an indexed, chunked MCAP file from ``mcap.records`` and the MCAP specification.

    Byte for byte the file that ``mcap.writer.Writer`` (default options) writes for the same
    calls: the same records in the same places, chunks cut after the first message that takes
    the chunk past ``chunk_size`` bytes, schemas and channels inside the chunk in progress, a
    summary with schemas, channels, statistics, chunk, attachment and metadata indexes and
    summary offsets, and CRCs of the chunks and the summary. It exists because that writer
    takes messages one call each (about 4 us a message), and the replay writes millions: here
    :meth:`add_messages` appends a whole batch to the chunk with numpy, with nothing of the
    mcap package but its public record classes.
    """

    def __init__(self, stream, chunk_size: int, compression: str):
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression, self._compress = _COMPRESSION[compression]
        if self._compress is zstandard.compress:
            # One compressor for the file's chunks, the same bytes as zstandard.compress (level
            # 3) without a new context per chunk (15-20 % of its time); one per writer, as a
            # compressor is not to be shared between threads.
            self._compress = zstandard.ZstdCompressor(level=3).compress
        self._schemas: List[Schema] = []
        self._channels: List[Channel] = []
        self._metadata_indexes: List[MetadataIndex] = []
        self._chunk_indexes: List[ChunkIndex] = []
        self._channel_counts: Dict[int, int] = {}
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._new_chunk()

    def _new_chunk(self) -> None:
        self._pieces: List[bytes] = []
        self._chunk_bytes = 0
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0
        # channel id -> (log times, offsets in the chunk), in the order of first appearance;
        # with _index_arrays, the lists may hold numpy arrays of them (add_records) too
        self._indexes: Dict[int, Tuple[list, list]] = {}
        self._index_arrays = False

    def start(self, profile: str, library: str) -> None:
        self._stream.write(_MAGIC + _record_bytes(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._add_to_chunk(_record_bytes(schema))
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Dict[str, str]) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=metadata)
        self._channels.append(channel)
        self._add_to_chunk(_record_bytes(channel))
        return channel.id

    def _add_to_chunk(self, record: bytes) -> None:
        self._pieces.append(record)
        self._chunk_bytes += len(record)
        if self._chunk_bytes > self._chunk_size:
            self._finish_chunk()

    def add_metadata(self, name: str, data: Dict[str, str]) -> None:
        """Write a metadata record now, between chunks (the chunk in progress goes on)."""
        record = _record_bytes(Metadata(name=name, metadata=data))
        offset = self._stream.tell()
        self._stream.write(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record),
                                                    name=name))

    def add_messages(self, channel_ids, sequences, datas, log_times, publish_times) -> None:
        """
        Append messages in the order given; the arguments are sequences of equal length.

        ``channel_ids`` and ``sequences`` are numpy integer arrays, ``datas`` a list of bytes,
        the times lists of int (ns). Nothing is checked here.
        """
        import numpy as np   # only writers pay the import
        count = len(datas)
        header = np.dtype(_MESSAGE_HEADER_FIELDS)
        size = header.itemsize
        headers = np.empty(count, dtype=header)
        sizes = np.fromiter(map(len, datas), dtype=np.int64, count=count) + size
        headers['opcode'] = _OP_MESSAGE
        headers['length'] = sizes - 9
        headers['channel'] = channel_ids
        headers['sequence'] = sequences
        headers['log_time'] = log_times
        headers['publish_time'] = publish_times
        header_bytes = headers.tobytes()
        ends = np.cumsum(sizes)
        starts = ends - sizes
        ids = np.asarray(channel_ids)
        single = ids.min() == ids.max()
        start = 0
        while start < count:
            base = self._chunk_bytes
            # Up to and including the message that takes the chunk past chunk_size, where
            # mcap's writer cuts it.
            limit = self._chunk_size - base + int(starts[start])
            stop = max(min(int(np.searchsorted(ends, limit, side='right')) + 1, count),
                       start + 1)
            pieces = [None] * (2 * (stop - start))
            pieces[0::2] = [header_bytes[k:k + size]
                            for k in range(start * size, stop * size, size)]
            pieces[1::2] = datas[start:stop]
            self._pieces.append(b''.join(pieces))
            offsets = (starts[start:stop] - int(starts[start]) + base).tolist()
            logs = log_times[start:stop]
            if single:
                self._index(int(ids[start]), logs, offsets)
            else:
                block = ids[start:stop]
                # First appearance order, as mcap's writer makes its indexes and counts.
                _, first = np.unique(block, return_index=True)
                for channel_id in block[np.sort(first)].tolist():
                    taken = np.flatnonzero(block == channel_id).tolist()
                    self._index(channel_id, [logs[k] for k in taken],
                                [offsets[k] for k in taken])
            low, high = min(logs), max(logs)
            if self._chunk_messages == 0:
                self._chunk_start, self._chunk_end = low, high
            else:
                self._chunk_start = min(self._chunk_start, low)
                self._chunk_end = max(self._chunk_end, high)
            if self._message_count == 0:
                self._start_time, self._end_time = low, high
            else:
                self._start_time = min(self._start_time, low)
                self._end_time = max(self._end_time, high)
            self._chunk_messages += stop - start
            self._message_count += stop - start
            self._chunk_bytes = base + int(ends[stop - 1] - starts[start])
            if self._chunk_bytes > self._chunk_size:
                self._finish_chunk()
            start = stop

    def add_records(self, blob, ends, channel_ids, log_times, channels) -> None:
        """
        Append message records built by the caller: :meth:`add_messages` without building them.

        ``blob`` holds whole MCAP message records back to back (headers filled, publish times
        equal to the log times), ``ends`` (int64 array) where each ends in it, ``channel_ids``
        and ``log_times`` (int64 arrays) each record's, ``channels`` the distinct channel ids.
        Chunks are cut and indexed as :meth:`add_messages` does. Nothing is checked here.
        """
        import numpy as np   # only writers pay the import
        count = len(ends)
        starts = np.empty_like(ends)
        starts[0] = 0
        starts[1:] = ends[:-1]
        start = 0
        while start < count:
            base = self._chunk_bytes
            limit = self._chunk_size - base + int(starts[start])
            stop = max(min(int(np.searchsorted(ends, limit, side='right')) + 1, count),
                       start + 1)
            first_byte = int(starts[start])
            self._pieces.append(blob[first_byte:int(ends[stop - 1])])
            offsets = (starts[start:stop] - first_byte + base).astype('<u8')
            logs = log_times[start:stop].astype('<u8')
            block = channel_ids[start:stop]
            # First appearance order, as mcap's writer makes its indexes and counts; the
            # index entries stay numpy arrays (see _finish_chunk).
            self._index_arrays = True
            masks = [(int(np.argmax(mask)), channel_id, mask) for channel_id, mask in
                     ((channel_id, block == channel_id) for channel_id in channels)
                     if mask.any()]
            for _, channel_id, mask in sorted(masks):
                index = self._indexes.get(channel_id)
                if index is None:
                    index = self._indexes[channel_id] = ([], [])
                taken = logs[mask]
                index[0].append(taken)
                index[1].append(offsets[mask])
                self._channel_counts[channel_id] = (self._channel_counts.get(channel_id, 0)
                                                    + len(taken))
            low, high = int(logs.min()), int(logs.max())
            if self._chunk_messages == 0:
                self._chunk_start, self._chunk_end = low, high
            else:
                self._chunk_start = min(self._chunk_start, low)
                self._chunk_end = max(self._chunk_end, high)
            if self._message_count == 0:
                self._start_time, self._end_time = low, high
            else:
                self._start_time = min(self._start_time, low)
                self._end_time = max(self._end_time, high)
            self._chunk_messages += stop - start
            self._message_count += stop - start
            self._chunk_bytes = base + int(ends[stop - 1]) - first_byte
            if self._chunk_bytes > self._chunk_size:
                self._finish_chunk()
            start = stop

    def add_message(self, channel_id: int, sequence: int, data: bytes, log_time: int,
                    publish_time: int) -> None:
        """Append one message; what :meth:`add_messages` does for one, without numpy."""
        base = self._chunk_bytes
        record = _MESSAGE_HEADER.pack(_OP_MESSAGE, 22 + len(data), channel_id, sequence,
                                      log_time, publish_time)
        self._pieces.append(record)
        self._pieces.append(data)
        self._index(channel_id, [log_time], [base])
        if self._chunk_messages == 0:
            self._chunk_start = self._chunk_end = log_time
        else:
            self._chunk_start = min(self._chunk_start, log_time)
            self._chunk_end = max(self._chunk_end, log_time)
        if self._message_count == 0:
            self._start_time = self._end_time = log_time
        else:
            self._start_time = min(self._start_time, log_time)
            self._end_time = max(self._end_time, log_time)
        self._chunk_messages += 1
        self._message_count += 1
        self._chunk_bytes = base + len(record) + len(data)
        if self._chunk_bytes > self._chunk_size:
            self._finish_chunk()

    def _index(self, channel_id: int, logs: list, offsets: list) -> None:
        index = self._indexes.get(channel_id)
        if index is None:
            index = self._indexes[channel_id] = ([], [])
        index[0].extend(logs)
        index[1].extend(offsets)
        self._channel_counts[channel_id] = self._channel_counts.get(channel_id, 0) + len(logs)

    def _finish_chunk(self) -> None:
        """Write the chunk in progress and its message indexes; none without messages."""
        if self._chunk_messages == 0:
            return
        import numpy as np
        data = b''.join(self._pieces)
        compressed = self._compress(data)
        chunk = _record_bytes(Chunk(
            compression=self._compression, data=compressed,
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data)))
        stream = self._stream
        chunk_offset = stream.tell()
        stream.write(chunk)
        index_start = chunk_offset + len(chunk)
        index_offsets = {}
        indexes = []
        at = index_start
        for channel_id, (logs, offsets) in self._indexes.items():
            # A MessageIndex record packed at once (mcap.records writes two fields at a time).
            if self._index_arrays:
                logs = np.concatenate([np.asarray(x, dtype='<u8').reshape(-1) for x in logs])
                offsets = np.concatenate([np.asarray(x, dtype='<u8').reshape(-1)
                                          for x in offsets])
            entries = np.empty((len(logs), 2), dtype='<u8')
            entries[:, 0] = logs
            entries[:, 1] = offsets
            record = _INDEX_HEADER.pack(_OP_MESSAGE_INDEX, 6 + entries.nbytes, channel_id,
                                        entries.nbytes) + entries.tobytes()
            index_offsets[channel_id] = at
            at += len(record)
            indexes.append(record)
        stream.write(b''.join(indexes))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_offset, chunk_length=len(chunk),
            message_index_offsets=index_offsets, message_index_length=at - index_start,
            compression=self._compression, compressed_size=len(compressed),
            uncompressed_size=len(data)))
        self._new_chunk()

    def finish(self) -> None:
        """Write the last chunk, the data end, the summary and the footer."""
        self._finish_chunk()
        stream = self._stream
        stream.write(_record_bytes(DataEnd(data_section_crc=0)))
        summary_start = stream.tell()
        statistics = Statistics(
            message_count=self._message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time, message_end_time=self._end_time,
            channel_message_counts=self._channel_counts)
        groups = ((Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                  (Opcode.STATISTICS, [statistics]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.ATTACHMENT_INDEX, []), (Opcode.METADATA_INDEX, self._metadata_indexes))
        summary = bytearray()
        offsets = []
        for opcode, records in groups:
            group_start = len(summary)
            for record in records:
                summary += _record_bytes(record)
            offsets.append(SummaryOffset(group_opcode=opcode,
                                         group_start=summary_start + group_start,
                                         group_length=len(summary) - group_start))
        offset_start = summary_start + len(summary)
        for record in offsets:
            summary += _record_bytes(record)
        crc = zlib.crc32(struct.pack('<BQQQ', _OP_FOOTER, _FOOTER.size, summary_start,
                                     offset_start), zlib.crc32(summary))
        stream.write(bytes(summary) + _record_bytes(Footer(
            summary_start=summary_start, summary_offset_start=offset_start,
            summary_crc=crc)) + _MAGIC)


class BagWriter:
    """
    Write a bare ``.mcap`` bag that ``ros2 bag info`` and ``ros2 bag play`` accept.

    ``compression`` is 'zstd', 'lz4' or 'none' (chunk compression); ``chunk_size`` is the
    uncompressed chunk size in bytes. An existing ``path`` raises :class:`BagError` unless
    ``overwrite`` is True. Use it as a context manager: the file is finished (summary, index,
    statistics) on exit, also when the with-block raises, so whatever was written stays a
    valid MCAP.
    """

    def __init__(self, path: PathLike, compression: Optional[str] = 'zstd',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, overwrite: bool = False):
        self.path = Path(path)
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be 'zstd', 'lz4' or 'none', got {compression!r}")
        if not isinstance(chunk_size, int) or chunk_size <= 0:
            raise ValueError(f'chunk_size must be a positive number of bytes, got {chunk_size!r}')
        if self.path.is_dir():
            raise BagError(self.path, 'is a directory; BagWriter writes a single .mcap file')
        try:
            self._stream = open(self.path, 'wb' if overwrite else 'xb')
        except FileExistsError:
            raise BagError(self.path, 'already exists; refusing to overwrite it (pass '
                           'overwrite=True to replace it)') from None
        except FileNotFoundError:
            raise BagError(self.path, f'cannot create it: no directory {self.path.parent}'
                           ) from None
        except OSError as err:
            raise BagError(self.path, f'cannot create it: {err.strerror or err}') from None
        self._topics: Dict[str, _Topic] = {}
        self._channels: Dict[int, _Topic] = {}
        self._schema_ids: Dict[Tuple[str, str], int] = {}
        self._message_count = 0
        self._start_time: Optional[int] = None
        self._end_time: Optional[int] = None
        try:
            self._writer: Optional[_ChunkedWriter] = _ChunkedWriter(
                self._stream, chunk_size, compression)
            self._writer.start(profile=PROFILE, library=_library_name())
            # rosbag2 writes its metadata record on open and again on close; readers take the
            # last one, and a file cut off before the close still carries the first.
            self._write_rosbag2_metadata(self._writer)
        except OSError as err:
            self._stream.close()
            raise BagError(self.path, f'cannot write it: {err.strerror or err}') from None

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        self.close()

    def _require_open(self) -> '_ChunkedWriter':
        if self._writer is None:
            raise ValueError(f'{self.path}: the BagWriter is closed')
        return self._writer

    def add_topic(self, topic: str, msgtype: str, qos: str = 'reliable',
                  depth: int = 100, *, definition: Optional[str] = None,
                  offered_qos: Optional[List[dict]] = None,
                  type_hash: Optional[str] = None) -> int:
        """
        Declare ``topic`` of type ``msgtype`` (e.g. 'sensor_msgs/msg/JointState'); return its id.

        ``qos`` ('reliable' or 'best_effort') and ``depth`` (history depth, messages) are
        recorded as the offered QoS, which ``ros2 bag play`` offers again when replaying.
        To copy a recorded topic as it was: ``definition`` is the ``ros2msg`` schema text to
        write instead of the installed ``.msg`` files' (``TopicInfo.definition``), and
        ``offered_qos`` the offered profiles to write instead of ``qos`` and ``depth``
        (``yaml.safe_load(TopicInfo.offered_qos)``, a list of mappings), ``type_hash`` the
        RIHS01 type hash to write (``TopicInfo.type_hash``; else the installed type's, or ''
        with a ``definition``).
        """
        writer = self._require_open()
        if not isinstance(topic, str) or not topic:
            raise ValueError(f'topic must be a non-empty string, got {topic!r}')
        if qos not in _RELIABILITIES:
            raise ValueError(f"qos must be 'reliable' or 'best_effort', got {qos!r}")
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
            raise ValueError(f'depth must be a positive integer, got {depth!r}')
        package, name = _normalize_msgtype(msgtype)
        msgtype = f'{package}/msg/{name}'
        if offered_qos is not None and (not isinstance(offered_qos, list) or not all(
                isinstance(profile, dict) for profile in offered_qos)):
            raise ValueError(f'offered_qos must be a list of QoS mappings, got {offered_qos!r}')
        profiles = offered_qos if offered_qos is not None else [_qos_profile(qos, depth)]
        known = self._topics.get(topic)
        if known is not None:
            if known.msgtype != msgtype or known.qos != profiles:
                raise ValueError(f'topic {topic} was already added as {known.msgtype} with '
                                 f'other QoS: {known.qos}')
            return known.channel_id
        given_hash = type_hash
        if definition is not None:
            text, type_hash = definition, ''
        else:
            try:
                text, type_hash = message_definition(msgtype)
            except (LookupError, ValueError, OSError) as err:
                raise BagError(self.path, f'cannot find the message definition of {msgtype}: '
                               f'{err}') from None
        if given_hash:
            type_hash = given_hash
        try:
            schema_id = self._schema_ids.get((msgtype, text))
            if schema_id is None:
                schema_id = writer.register_schema(msgtype, SCHEMA_ENCODING, text.encode())
                self._schema_ids[(msgtype, text)] = schema_id
            channel_id = writer.register_channel(
                topic, MESSAGE_ENCODING, schema_id,
                {'offered_qos_profiles': _qos_yaml(profiles), 'topic_type_hash': type_hash})
        except OSError as err:
            raise BagError(self.path, f'write failed: {err.strerror or err}') from None
        record = _Topic(topic, msgtype, channel_id, profiles, type_hash)
        self._topics[topic] = record
        self._channels[channel_id] = record
        return channel_id

    def write(self, channel_id: int, data: bytes, log_time: int,
              publish_time: Optional[int] = None) -> None:
        """
        Append one CDR-serialized message to the channel ``channel_id``.

        ``log_time`` (ns) is when it was received; ``publish_time`` (ns, default: log_time)
        when it was sent. Messages need not come in time order.
        """
        writer = self._require_open()
        record = self._channels.get(channel_id)
        if record is None:
            raise ValueError(f'unknown channel id {channel_id!r}; use the ids add_topic() '
                             'returns')
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise TypeError(f'data must be bytes (serialized CDR), got {type(data).__name__}')
        log_time = _check_time(log_time, 'log_time')
        publish_time = log_time if publish_time is None else _check_time(
            publish_time, 'publish_time')
        record.count += 1
        try:
            writer.add_message(channel_id, record.count & 0xFFFFFFFF, bytes(data), log_time,
                               publish_time)
        except OSError as err:
            raise BagError(self.path, f'write failed: {err.strerror or err}') from None
        self._message_count += 1
        if self._start_time is None or log_time < self._start_time:
            self._start_time = log_time
        if self._end_time is None or log_time > self._end_time:
            self._end_time = log_time

    def write_many(self, channel_ids, datas, log_times, publish_times=None) -> None:
        """
        Append many CDR messages, in the order given: what ``write`` does for each, in bulk.

        ``channel_ids``, ``datas`` (bytes), ``log_times`` (ns) and ``publish_times`` (ns,
        default: the log times) are sequences of equal length. Everything is checked before
        anything is written. The file is the one ``write`` called for each message would give,
        at a fraction of its cost per message (numpy packs the record headers of the batch).
        """
        writer = self._require_open()
        channel_ids = list(channel_ids)
        datas = list(datas)
        log_times = list(log_times)
        publish_times = log_times if publish_times is None else list(publish_times)
        count = len(channel_ids)
        if not len(datas) == len(log_times) == len(publish_times) == count:
            raise ValueError('channel_ids, datas, log_times and publish_times must have the same '
                             'length')
        if not count:
            return
        unknown = set(channel_ids) - self._channels.keys()
        if unknown:
            raise ValueError(f'unknown channel id {min(unknown)!r}; use the ids add_topic() '
                             'returns')
        if not all(data.__class__ is bytes for data in datas):
            datas = [bytes(data) if isinstance(data, (bytearray, memoryview)) else data
                     for data in datas]
            bad = next((data for data in datas if not isinstance(data, bytes)), None)
            if bad is not None:
                raise TypeError(f'data must be bytes (serialized CDR), got {type(bad).__name__}')
        for times, what in ((log_times, 'log_time'), (publish_times, 'publish_time')):
            for value in (min(times), max(times)):
                _check_time(value, what)
        import numpy as np   # only writers of many messages pay the import
        ids = np.array(channel_ids, dtype=np.int64)
        sequences = np.empty(count, dtype=np.int64)
        for channel_id in np.unique(ids).tolist():
            record = self._channels[channel_id]
            mask = ids == channel_id
            taken = int(mask.sum())
            sequences[mask] = np.arange(record.count + 1, record.count + taken + 1) & 0xFFFFFFFF
            record.count += taken
        try:
            writer.add_messages(ids, sequences, datas, log_times, publish_times)
        except OSError as err:
            raise BagError(self.path, f'write failed: {err.strerror or err}') from None
        self._message_count += count
        low, high = min(log_times), max(log_times)
        if self._start_time is None or low < self._start_time:
            self._start_time = low
        if self._end_time is None or high > self._end_time:
            self._end_time = high

    def next_sequence(self, channel_id: int) -> int:
        """Return the sequence number the next message of ``channel_id`` gets (from 1)."""
        return self._channels[channel_id].count + 1

    def write_records(self, blob: bytes, ends, channel_ids, log_times) -> None:
        """
        Append message records the caller built: the file ``write_many`` would give for them.

        ``blob`` holds MCAP message records back to back, each with its channel id, its
        sequence (from :meth:`next_sequence` on, per channel, in order, modulo 2**32), its log
        time and a publish time equal to it; ``ends`` (int64 array) where each record ends in
        ``blob``; ``channel_ids`` and ``log_times`` (int64 arrays) each record's. For the
        replay, which builds a block's records with numpy (``ujoint_ros.cdr_block``).
        """
        writer = self._require_open()
        import numpy as np
        count = len(ends)
        if not count:
            return
        ids, counts = np.unique(channel_ids, return_counts=True)
        unknown = set(ids.tolist()) - self._channels.keys()
        if unknown:
            raise ValueError(f'unknown channel id {min(unknown)!r}; use the ids add_topic() '
                             'returns')
        low, high = int(log_times.min()), int(log_times.max())
        for value in (low, high):
            _check_time(value, 'log_time')
        for channel_id, taken in zip(ids.tolist(), counts.tolist()):
            self._channels[channel_id].count += taken
        try:
            writer.add_records(blob, ends, channel_ids, log_times, ids.tolist())
        except OSError as err:
            raise BagError(self.path, f'write failed: {err.strerror or err}') from None
        self._message_count += count
        if self._start_time is None or low < self._start_time:
            self._start_time = low
        if self._end_time is None or high > self._end_time:
            self._end_time = high

    def close(self) -> None:
        """Finish the file (summary, indexes, statistics, metadata) and close it. Idempotent."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            try:
                self._write_rosbag2_metadata(writer)
                writer.finish()
            finally:
                self._stream.close()
        except OSError as err:
            raise BagError(self.path, f'cannot finish the file: {err.strerror or err}') from None

    def _bag_metadata(self) -> dict:
        """Return the bag metadata in rosbag2's layout (``rosbag2_storage::BagMetadata``)."""
        start = self._start_time if self._start_time is not None else 0
        duration = self._end_time - start if self._end_time is not None else 0
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._message_count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t.name,
                                    'type': t.msgtype,
                                    'serialization_format': MESSAGE_ENCODING,
                                    'offered_qos_profiles': t.qos,
                                    'type_description_hash': t.type_hash},
                 'message_count': t.count}
                for t in self._topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.path.name],
            'files': [{'path': self.path.name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': self._message_count}],
            'custom_data': None,
            'ros_distro': ROS_DISTRO,
        }

    def _write_rosbag2_metadata(self, writer: '_ChunkedWriter') -> None:
        serialized = yaml.safe_dump(self._bag_metadata(), sort_keys=False,
                                    default_flow_style=False)
        writer.add_metadata('rosbag2', {'serialized_metadata': serialized,
                                        'ROS_DISTRO': ROS_DISTRO})
