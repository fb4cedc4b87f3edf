# SPDX-License-Identifier: Apache-2.0
"""
:class:`BagWriter`: a bare ``.mcap`` bag laid out as rosbag2's MCAP storage plugin writes it.

Profile ``ros2``; schemas with encoding ``ros2msg`` whose text is the ``.msg`` file followed by
every dependency; channels with encoding ``cdr`` and the metadata ``offered_qos_profiles`` and
``topic_type_hash``; and a metadata record named ``rosbag2`` holding the serialized bag
metadata (version 9, as Jazzy).
"""

import dataclasses
import importlib.metadata
import operator
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from ujoint_ros.bag.definitions import message_definition, normalize_msgtype
from ujoint_ros.bag.mcap_writer import ChunkedWriter, COMPRESSION
from ujoint_ros.bag.metadata import (bag_metadata, qos_profile, qos_yaml, QosProfile,
                                     RELIABILITIES, ROS_DISTRO)
from ujoint_ros.bag.storage import BagError, MESSAGE_ENCODING, PathLike, SCHEMA_ENCODING
import yaml

PROFILE = 'ros2'
# The default chunk size of the MCAP C++ writer that rosbag2 uses (McapWriterOptions).
DEFAULT_CHUNK_SIZE = 768 * 1024
_UINT64_LIMIT = 1 << 64


def _check_time(value: int, what: str) -> int:
    """Return ``value`` if it is an integer number of ns that MCAP can store; else raise."""
    try:
        checked = operator.index(value)
    except TypeError:
        raise TypeError(f'{what} must be an integer number of ns, got {value!r}') from None
    if not 0 <= checked < _UINT64_LIMIT:
        raise ValueError(f'{what} must be in [0, 2**64) ns, got {checked}')
    return checked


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


@dataclasses.dataclass
class _Topic:
    """A topic written: what the bag metadata says of it, and its message count so far."""

    name: str
    msgtype: str
    channel_id: int
    qos: List[QosProfile]
    type_hash: str
    count: int = 0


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
        if compression not in COMPRESSION:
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
            self._writer: Optional[ChunkedWriter] = ChunkedWriter(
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

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _require_open(self) -> ChunkedWriter:
        if self._writer is None:
            raise ValueError(f'{self.path}: the BagWriter is closed')
        return self._writer

    def add_topic(self, topic: str, msgtype: str, qos: str = 'reliable',
                  depth: int = 100, *, definition: Optional[str] = None,
                  offered_qos: Optional[List[QosProfile]] = None,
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
        if qos not in RELIABILITIES:
            raise ValueError(f"qos must be 'reliable' or 'best_effort', got {qos!r}")
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
            raise ValueError(f'depth must be a positive integer, got {depth!r}')
        package, name = normalize_msgtype(msgtype)
        msgtype = f'{package}/msg/{name}'
        if offered_qos is not None and (not isinstance(offered_qos, list) or not all(
                isinstance(profile, dict) for profile in offered_qos)):
            raise ValueError(f'offered_qos must be a list of QoS mappings, got {offered_qos!r}')
        profiles = offered_qos if offered_qos is not None else [qos_profile(qos, depth)]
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
                {'offered_qos_profiles': qos_yaml(profiles), 'topic_type_hash': type_hash})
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

    def write_many(self, channel_ids: Sequence[int], datas: Sequence[bytes],
                   log_times: Sequence[int],
                   publish_times: Optional[Sequence[int]] = None) -> None:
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

    def write_records(self, blob: bytes, ends: Any, channel_ids: Any, log_times: Any) -> None:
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

    def _write_rosbag2_metadata(self, writer: ChunkedWriter) -> None:
        metadata = bag_metadata(self.path.name, self._topics.values(), self._message_count,
                                self._start_time, self._end_time)
        serialized = yaml.safe_dump(metadata, sort_keys=False, default_flow_style=False)
        writer.add_metadata('rosbag2', {'serialized_metadata': serialized,
                                        'ROS_DISTRO': ROS_DISTRO})
