# SPDX-License-Identifier: Apache-2.0
"""
The MCAP storage reader: one file, memory-mapped, read through its summary or scanned.

Measured faster than the libraries, and the only reader that recovers what precedes the damage
in a cut-off or corrupt file (doc/bag_reading.md). A chunk goes through the guards of
:mod:`ujoint_ros.bag.mcap_chunks` before anything is allocated for its records.
"""

from array import array
from collections import defaultdict
import heapq
import mmap
import os
from pathlib import Path
from struct import error as struct_error
from typing import (BinaryIO, DefaultDict, Dict, FrozenSet, Iterable, Iterator, List,
                    NamedTuple, Optional, Tuple)
import zlib

from mcap.reader import make_reader
from mcap.records import Channel, Schema
from ujoint_ros.bag.mcap_chunks import (check_chunk_header, chunk_messages, decompress_chunk,
                                        indexed_counts, parse_chunk_header, scan_records)
from ujoint_ros.bag.mcap_format import (CHUNK, chunk_problem, Corrupt, FIRST_PRIVATE_OPCODE,
                                        FOOTER,
                                        FOOTER_LENGTH, LAST_DEFINED_OPCODE, MAGIC, MESSAGE,
                                        OP_CHANNEL, OP_CHUNK, OP_DATA_END, OP_FOOTER, OP_HEADER,
                                        OP_MESSAGE, OP_SCHEMA, RECORD)
from ujoint_ros.bag.storage import (BagError, BagMessage, ChannelInfo, DEFAULT_MAX_CHUNK_SIZE,
                                    log_time_of, SCHEMA_ENCODING, Wanted)

#: Bytes of records outside chunks read between two releases of the file's mapped pages.
_RELEASE_EVERY = 64 << 20
#: Beyond a chunk, what a page fault in it may have mapped as well (fault_around_bytes: 64 KiB
#: by default; released up to 1 MiB to be safe, pages that are read again just come back).
_FAULT_AROUND = 1 << 20


class ChunkRef(NamedTuple):
    """Where a chunk is and what it holds, as the summary (or a scan) says."""

    start: int  # earliest log time in the chunk, ns
    end: int  # latest log time in the chunk, ns
    offset: int  # byte offset of the chunk record
    channel_ids: Optional[FrozenSet[int]]  # None when the file does not say


def channel_info(channel: Channel, schemas: Dict[int, Schema]) -> ChannelInfo:
    """Return what the reader keeps of an MCAP channel and its schema."""
    schema = schemas.get(channel.schema_id)
    definition = None
    if schema is not None and schema.encoding == SCHEMA_ENCODING:
        definition = schema.data.decode('utf-8', 'replace')
    return ChannelInfo(channel.topic, schema.name if schema is not None else '',
                       channel.message_encoding,
                       channel.metadata.get('offered_qos_profiles'), definition,
                       channel.metadata.get('topic_type_hash') or None)


class McapFile:
    """
    One MCAP file, memory-mapped, with what its summary (or a scan of it) says it holds.

    A file with a valid footer, summary, statistics and chunk index is read through the index.
    Any other file (truncated, damaged summary, no summary, unchunked) is scanned once from the
    start; a scan that hits damage keeps what came before and remembers the problem, which
    :meth:`messages` raises after the last good message. Satisfies
    :class:`ujoint_ros.bag.storage.StorageFile`.
    """

    def __init__(self, path: Path, max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE):
        self.path = path
        self.max_chunk_size = max_chunk_size
        self.channels: Dict[int, ChannelInfo] = {}
        self.counts: Dict[int, int] = {}
        self.chunks: List[ChunkRef] = []
        self.start_time: Optional[int] = None
        self.end_time: Optional[int] = None
        self.damage: Optional[str] = None
        self._loose_times = array('Q')  # messages outside chunks: log times, ns
        self._loose_offsets = array('Q')  # and their record offsets
        self._mm: Optional[mmap.mmap] = None
        self._file: Optional[BinaryIO] = None
        self._size = 0
        self._touched = 0  # bytes read outside chunks since the mapping was last released
        try:
            self._file = open(path, 'rb')
        except FileNotFoundError:
            raise BagError(path, 'no such file') from None
        except OSError as err:
            raise BagError(path, f'cannot open it: {err.strerror or err}') from None
        try:
            self._open(self._file)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Unmap and close the file."""
        if self._mm is not None:
            self._mm.close()
            self._mm = None
        if self._file is not None:
            self._file.close()
            self._file = None

    def _mapped(self) -> mmap.mmap:
        mm = self._mm
        if mm is None:
            raise ValueError(f'{self.path}: the BagReader is closed')
        return mm

    # -- opening ------------------------------------------------------------------------------

    def _open(self, stream: BinaryIO) -> None:
        try:
            self._size = os.fstat(stream.fileno()).st_size
            head = stream.read(len(MAGIC))
        except OSError as err:
            raise BagError(self.path, f'cannot read it: {err.strerror or err}') from None
        if self._size == 0:
            raise BagError(self.path, 'the file is empty (0 bytes): no MCAP data was ever '
                           'written to it')
        if head != MAGIC[:len(head)]:
            raise BagError(self.path, 'not an MCAP file: it does not start with the MCAP magic')
        if len(head) < len(MAGIC):
            raise BagError(self.path, f'truncated: the file is only {self._size} bytes long')
        try:
            self._mm = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError) as err:
            raise BagError(self.path, f'cannot map it into memory: {err}') from None
        if self._size < len(MAGIC) + 9:
            raise BagError(self.path, 'truncated: the file ends right after the MCAP magic')
        if self._mm[len(MAGIC)] != OP_HEADER:
            raise BagError(self.path, 'not an MCAP file: no Header record after the magic')
        indexed, problem = self._load_summary(stream, self._mm)
        if not indexed:
            self._scan(problem)

    def _load_summary(self, stream: BinaryIO, mm: mmap.mmap) -> Tuple[bool, Optional[str]]:
        """
        Take schemas, channels, counts and chunks from the summary section if it is usable.

        Returns whether it was, and what is wrong with the end of the file (None if nothing).
        """
        size = self._size
        footer_at = size - len(MAGIC) - FOOTER_LENGTH
        if footer_at < len(MAGIC) or mm[size - len(MAGIC):] != MAGIC:
            return False, (f'truncated: the file ({size} bytes) ends without the MCAP footer, '
                           'so the recording was cut off')
        opcode, length = RECORD.unpack_from(mm, footer_at)
        if opcode != OP_FOOTER or length != FOOTER.size:
            return False, f'damaged: no valid footer before the final magic at byte {footer_at}'
        summary_start, _, summary_crc = FOOTER.unpack_from(mm, footer_at + 9)
        if summary_start == 0:
            return False, None  # a complete file without a summary section
        if not len(MAGIC) < summary_start <= footer_at:
            return False, f'damaged: the footer points to a summary at byte {summary_start}'
        if summary_crc and zlib.crc32(mm[summary_start:footer_at + 25]) != summary_crc:
            return False, 'damaged: the summary section fails its CRC check'
        try:
            stream.seek(0)
            summary = make_reader(stream).get_summary()
        except Exception as err:  # noqa: B902 - any parse failure means a damaged summary
            return False, f'damaged: the summary section cannot be parsed ({err})'
        stats = summary.statistics if summary is not None else None
        if summary is None or stats is None:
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
            cid: channel_info(channel, summary.schemas) for cid, channel in known.items()}
        self.counts = {cid: stats.channel_message_counts.get(cid, 0) for cid in known}
        self.chunks = sorted(
            ChunkRef(index.message_start_time, index.message_end_time,
                     index.chunk_start_offset,
                     frozenset(index.message_index_offsets) or None)
            for index in summary.chunk_indexes)
        if stats.message_count:
            self.start_time = stats.message_start_time
            self.end_time = stats.message_end_time
        return True, None

    def _scan(self, footer_problem: Optional[str]) -> None:
        """
        Walk the data section record by record, up to its end or to the first damage.

        A chunk followed by message indexes that name only channels already known is not
        decompressed: the indexes give its channels and counts, its header its time range, and
        it is read (through the guards) only if its channels are asked for. Any other chunk is
        decompressed once here to learn what it holds; only log times and offsets are kept,
        never message data.
        """
        mm, size = self._mapped(), self._size
        schemas: Dict[int, Schema] = {}
        channels: Dict[int, Channel] = {}
        counts: DefaultDict[int, int] = defaultdict(int)
        chunks = []
        problem = None
        pos = len(MAGIC)
        while True:
            if pos + 9 > size:
                problem = footer_problem or f'truncated: the file ends at byte {size}'
                break
            opcode, length = RECORD.unpack_from(mm, pos)
            stop = pos + 9 + length
            if opcode == 0:
                problem = (f'truncated: zero bytes where a record should start at byte {pos} '
                           '(typical of a power loss while recording)')
                break
            if stop > size:
                problem = (f'truncated: a record at byte {pos} needs {length} bytes but the '
                           f'file ends at byte {size}, so the recording was cut off')
                break
            record_counts: Dict[int, int] = defaultdict(int)
            try:
                indexed = indexed_counts(mm, stop, size) if opcode == OP_CHUNK else None
                if indexed is not None and indexed[0].keys() <= channels.keys() and any(
                        indexed[0].values()) and length >= CHUNK.size:
                    self._touch(indexed[1] - stop)
                    start_time, end_time = CHUNK.unpack_from(mm, pos + 9)[:2]
                    chunks.append(ChunkRef(start_time, end_time, pos, frozenset(indexed[0])))
                    record_counts.update(indexed[0])
                elif opcode == OP_CHUNK:
                    times = scan_records(self._chunk_data(pos), schemas, channels,
                                         record_counts)
                    if times is not None:
                        chunks.append(ChunkRef(times[0], times[1], pos,
                                               frozenset(record_counts)))
                elif opcode in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                    self._touch(9 + length)
                    times = scan_records(mm[pos:stop], schemas, channels, record_counts)
                    if times is not None:
                        self._loose_times.append(times[0])
                        self._loose_offsets.append(pos)
                elif opcode in (OP_DATA_END, OP_FOOTER):
                    problem = footer_problem
                    break
                elif LAST_DEFINED_OPCODE < opcode < FIRST_PRIVATE_OPCODE:
                    raise Corrupt(f'opcode 0x{opcode:02x}, which MCAP does not define')
            except Corrupt as err:
                if opcode == OP_CHUNK:
                    problem = chunk_problem(pos, err)
                else:
                    problem = f'corrupt record at byte {pos} ({err}); the file is damaged'
                break
            for cid, count in record_counts.items():
                counts[cid] += count
            pos = stop
        self.damage = problem
        self.channels = {cid: channel_info(ch, schemas) for cid, ch in channels.items()}
        self.counts = dict(counts)
        self.chunks = sorted(chunks)
        starts = [c.start for c in chunks] + list(self._loose_times)
        ends = [c.end for c in chunks] + list(self._loose_times)
        if starts:
            self.start_time, self.end_time = min(starts), max(ends)

    # -- chunks -------------------------------------------------------------------------------

    def _chunk_data(self, offset: int) -> bytes:
        """
        Return the decompressed, CRC-checked records of the chunk at ``offset``.

        Nothing is allocated for the records before the header passes the guards
        (:func:`~ujoint_ros.bag.mcap_chunks.check_chunk_header`). Decompression then stops at
        the declared size, whatever the compressed data would expand to.
        """
        mm = self._mapped()
        header = parse_chunk_header(mm, offset, self._size)
        decompress = check_chunk_header(header, self.max_chunk_size)
        data = mm[header.data_start:header.data_start + header.data_length]
        # The kernel maps the pages around a fault too (64 KiB here): on both sides of the
        # chunk lie message indexes, which nothing reads but a fault maps all the same.
        self._release(max(offset - _FAULT_AROUND, 0), header.stop + _FAULT_AROUND)
        return decompress_chunk(data, header, decompress)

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
            self._mapped().madvise(mmap.MADV_DONTNEED, first, min(stop, self._size) - first)
        except (AttributeError, OSError, ValueError):
            pass   # no madvise here: the pages go when the file is closed

    def _touch(self, length: int) -> None:
        """Count ``length`` bytes read outside chunks; release the mapping every 64 MiB."""
        self._touched += length
        if self._touched > _RELEASE_EVERY:
            self._touched = 0
            self._release(0, self._size)

    def _chunk_messages(self, ref: ChunkRef, wanted: Wanted) -> List[BagMessage]:
        """Return the wanted messages of one chunk, sorted by log time (stable)."""
        try:
            raw = self._chunk_data(ref.offset)
        except Corrupt as err:
            raise BagError(self.path, f'{chunk_problem(ref.offset, err)}; the messages before '
                           'it were read') from None
        try:
            out, ordered = chunk_messages(raw, wanted, self.channels)
        except (Corrupt, struct_error) as err:
            raise BagError(self.path, f'{chunk_problem(ref.offset, Corrupt(err))}; the '
                           'messages before it were read') from None
        if not ordered:
            out.sort(key=log_time_of)
        if out and (out[0].log_time < ref.start or out[-1].log_time > ref.end):
            raise BagError(self.path, f'corrupt chunk at byte {ref.offset} (its messages lie '
                           'outside the time range it declares); the file is damaged')
        return out

    # -- messages -----------------------------------------------------------------------------

    def messages(self, wanted: Wanted) -> Iterator[BagMessage]:
        """Yield the messages of the wanted channels in log-time order; then raise any damage."""
        refs = [ref for ref in self.chunks
                if ref.channel_ids is None or not ref.channel_ids.isdisjoint(wanted)]
        stream = self._chunked_messages(refs, wanted)
        if len(self._loose_times):
            loose = self._loose_messages(wanted)
            stream = heapq.merge(stream, loose, key=log_time_of) if refs else loose
        yield from stream
        if self.damage:
            raise BagError(self.path, f'{self.damage}; the messages before the damage were read')

    def _chunked_messages(self, refs: List[ChunkRef], wanted: Wanted) -> Iterator[BagMessage]:
        """
        Merge chunks into log-time order, holding only chunks whose time ranges overlap.

        ``refs`` is sorted by start time. A message can go out once no chunk still
        unread can hold an earlier one, that is, once its log time is below the next chunk's
        start. Ties go in file order, as the mcap library orders them.
        """
        pending: List[Tuple[int, int, int, BagMessage]] = []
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

    def _loose_messages(self, wanted: Wanted) -> Iterator[BagMessage]:
        """Yield messages stored outside chunks (unchunked files), in log-time order."""
        times, offsets = self._loose_times, self._loose_offsets
        order: Iterable[int] = range(len(times))
        if any(times[i] > times[i + 1] for i in range(len(times) - 1)):
            order = sorted(order, key=times.__getitem__)
        for i in order:
            mm = self._mapped()
            pos = offsets[i]
            _, length = RECORD.unpack_from(mm, pos)
            cid, _, log_time, publish_time = MESSAGE.unpack_from(mm, pos + 9)
            names = wanted.get(cid)
            self._touch(9 + length)
            if names is not None:
                yield BagMessage(names[0], names[1], mm[pos + 9 + 22:pos + 9 + length],
                                 log_time, publish_time)
