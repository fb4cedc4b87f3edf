# SPDX-License-Identifier: Apache-2.0
"""
The chunked MCAP writer: the records of ``mcap.records``, laid out as ``mcap.writer`` lays them.

:class:`ChunkedWriter` writes byte for byte what ``mcap.writer.Writer`` (default options) writes
for the same calls, but takes a whole batch of messages at once (numpy packs their headers).
"""

import struct
from typing import Any, BinaryIO, Callable, Dict, List, Optional, Sequence, Tuple
import zlib

import lz4.frame
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, McapRecord,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)
from ujoint_ros.bag.mcap_format import (FOOTER, INDEX_HEADER, MAGIC, MESSAGE_HEADER,
                                        MESSAGE_HEADER_FIELDS, OP_FOOTER, OP_MESSAGE,
                                        OP_MESSAGE_INDEX)
import zstandard

#: Chunk compression by the name BagWriter takes: (the name the file records, the compressor),
#: with the compressors and levels mcap's writer uses.
COMPRESSION: Dict[Optional[str], Tuple[str, Callable[[bytes], bytes]]] = {
    'zstd': ('zstd', zstandard.compress),
    'lz4': ('lz4', lz4.frame.compress),
    'none': ('', bytes),
    '': ('', bytes),
    None: ('', bytes),
}


def record_bytes(record: McapRecord) -> bytes:
    """Return one record of ``mcap.records`` as it is written to a file."""
    builder = RecordBuilder()
    record.write(builder)
    data: bytes = builder.end()
    return data


class ChunkedWriter:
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

    def __init__(self, stream: BinaryIO, chunk_size: int, compression: Optional[str]):
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression, self._compress = COMPRESSION[compression]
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
        self._stream.write(MAGIC + record_bytes(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._add_to_chunk(record_bytes(schema))
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Dict[str, str]) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=metadata)
        self._channels.append(channel)
        self._add_to_chunk(record_bytes(channel))
        return channel.id

    def _add_to_chunk(self, record: bytes) -> None:
        self._pieces.append(record)
        self._chunk_bytes += len(record)
        if self._chunk_bytes > self._chunk_size:
            self._finish_chunk()

    def add_metadata(self, name: str, data: Dict[str, str]) -> None:
        """Write a metadata record now, between chunks (the chunk in progress goes on)."""
        record = record_bytes(Metadata(name=name, metadata=data))
        offset = self._stream.tell()
        self._stream.write(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record),
                                                    name=name))

    def add_messages(self, channel_ids: Any, sequences: Any, datas: List[bytes],
                     log_times: Sequence[int], publish_times: Sequence[int]) -> None:
        """
        Append messages in the order given; the arguments are sequences of equal length.

        ``channel_ids`` and ``sequences`` are numpy integer arrays, ``datas`` a list of bytes,
        the times lists of int (ns). Nothing is checked here.
        """
        import numpy as np   # only writers pay the import
        count = len(datas)
        header = np.dtype(MESSAGE_HEADER_FIELDS)
        size = header.itemsize
        headers = np.empty(count, dtype=header)
        sizes = np.fromiter(map(len, datas), dtype=np.int64, count=count) + size
        headers['opcode'] = OP_MESSAGE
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
            stop = self._chunk_stop(starts, ends, start)
            pieces = [b''] * (2 * (stop - start))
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
            self._count_messages(stop - start, low, high)
            self._chunk_bytes = base + int(ends[stop - 1] - starts[start])
            if self._chunk_bytes > self._chunk_size:
                self._finish_chunk()
            start = stop

    def add_message(self, channel_id: int, sequence: int, data: bytes, log_time: int,
                    publish_time: int) -> None:
        """Append one message; what :meth:`add_messages` does for one, without numpy."""
        base = self._chunk_bytes
        record = MESSAGE_HEADER.pack(OP_MESSAGE, 22 + len(data), channel_id, sequence,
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

    def add_records(self, blob: bytes, ends: Any, channel_ids: Any, log_times: Any,
                    channels: Sequence[int]) -> None:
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
            stop = self._chunk_stop(starts, ends, start)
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
            for _, channel_id, mask in sorted(masks, key=lambda found: found[0]):
                index = self._indexes.get(channel_id)
                if index is None:
                    index = self._indexes[channel_id] = ([], [])
                taken = logs[mask]
                index[0].append(taken)
                index[1].append(offsets[mask])
                self._channel_counts[channel_id] = (self._channel_counts.get(channel_id, 0)
                                                    + len(taken))
            low, high = int(logs.min()), int(logs.max())
            self._count_messages(stop - start, low, high)
            self._chunk_bytes = base + int(ends[stop - 1]) - first_byte
            if self._chunk_bytes > self._chunk_size:
                self._finish_chunk()
            start = stop

    def _chunk_stop(self, starts: Any, ends: Any, start: int) -> int:
        """
        Return where the chunk in progress ends among the messages from ``start`` on.

        ``starts`` and ``ends`` are where each message's record starts and ends (int64 arrays).

        The chunk takes up to and including the message that takes it past chunk_size, where
        mcap's writer cuts it; at least one message.
        """
        import numpy as np
        limit = self._chunk_size - self._chunk_bytes + int(starts[start])
        return max(min(int(np.searchsorted(ends, limit, side='right')) + 1, len(ends)),
                   start + 1)

    def _count_messages(self, count: int, low: int, high: int) -> None:
        """Count ``count`` messages added to the chunk, log times from ``low`` to ``high``."""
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
        self._chunk_messages += count
        self._message_count += count

    def _index(self, channel_id: int, logs: Sequence[int], offsets: Sequence[int]) -> None:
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
        chunk = record_bytes(Chunk(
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
            columns: Sequence[Any] = (logs, offsets)
            if self._index_arrays:
                columns = [np.concatenate([np.asarray(x, dtype='<u8').reshape(-1)
                                           for x in column]) for column in columns]
            entries = np.empty((len(columns[0]), 2), dtype='<u8')
            entries[:, 0] = columns[0]
            entries[:, 1] = columns[1]
            record = INDEX_HEADER.pack(OP_MESSAGE_INDEX, 6 + entries.nbytes, channel_id,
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
        stream.write(record_bytes(DataEnd(data_section_crc=0)))
        summary_start = stream.tell()
        statistics = Statistics(
            message_count=self._message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time, message_end_time=self._end_time,
            channel_message_counts=self._channel_counts)
        groups: Tuple[Tuple[Opcode, Sequence[McapRecord]], ...] = (
            (Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [statistics]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, []), (Opcode.METADATA_INDEX, self._metadata_indexes))
        summary = bytearray()
        offsets = []
        for opcode, records in groups:
            group_start = len(summary)
            for record in records:
                summary += record_bytes(record)
            offsets.append(SummaryOffset(group_opcode=opcode,
                                         group_start=summary_start + group_start,
                                         group_length=len(summary) - group_start))
        offset_start = summary_start + len(summary)
        for record in offsets:
            summary += record_bytes(record)
        crc = zlib.crc32(struct.pack('<BQQQ', OP_FOOTER, FOOTER.size, summary_start,
                                     offset_start), zlib.crc32(summary))
        stream.write(bytes(summary) + record_bytes(Footer(
            summary_start=summary_start, summary_offset_start=offset_start,
            summary_crc=crc)) + MAGIC)
