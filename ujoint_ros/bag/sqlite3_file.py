# SPDX-License-Identifier: Apache-2.0
"""
The sqlite3 storage reader: rosbag2's storage before Jazzy, read with ``rosbags``.

Before ``rosbags`` fetches anything, SQL checks the sizes it would load (doc/bag_reading.md).
"""

from pathlib import Path
import sqlite3
from typing import Any, Dict, Iterator, Optional

from ujoint_ros.bag.storage import (BagError, BagMessage, ChannelInfo, DEFAULT_MAX_CHUNK_SIZE,
                                    MAX_METADATA_SIZE, Wanted)

SQLITE_MAGIC = b'SQLite format 3\x00'
#: The tables of rosbag2's sqlite3 storage other than messages, whose text rosbags reads whole.
_SQLITE_SMALL_TABLES = ('topics', 'message_definitions', 'metadata', 'schema')


class Sqlite3File:
    """
    One file of rosbag2's sqlite3 storage (``.db3``), read with ``rosbags``.

    Before rosbags fetches anything, SQL checks the sizes it would load: no message larger than
    ``max_chunk_size``, no text of the other tables larger than a metadata.yaml may be
    (``length()`` of a blob reads its header, not the blob). sqlite3 storage keeps one time per
    message, the time it was received: it is the log time and the publish time alike.
    Satisfies :class:`ujoint_ros.bag.storage.StorageFile`.
    """

    def __init__(self, path: Path, max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE):
        self.path = path
        self.damage: Optional[str] = None
        self._reader: Any = None   # a rosbags.rosbag2.Reader, which ships no type hints
        if path.suffix != '.db3':
            raise BagError(path, 'an SQLite file: rosbag2 sqlite3 storage files end in .db3, '
                           'rename it so')
        offered_qos = self._check(max_chunk_size)
        from rosbags.interfaces import ConnectionExtRosbag2, MessageDefinitionFormat
        from rosbags.rosbag2 import Reader, ReaderError
        try:
            reader = Reader(path)
            reader.open()
        except (ReaderError, OSError, ValueError, KeyError) as err:
            raise BagError(path, f'cannot read it as rosbag2 sqlite3 storage: {err}') from None
        self._reader = reader
        self.channels: Dict[int, ChannelInfo] = {}
        self.counts: Dict[int, int] = {}
        for connection in reader.connections:
            definition = connection.msgdef
            ext = connection.ext
            encoding = ext.serialization_format if isinstance(ext, ConnectionExtRosbag2) else ''
            self.channels[connection.id] = ChannelInfo(
                connection.topic, connection.msgtype, encoding,
                offered_qos.get(connection.id),
                definition.data if definition.format == MessageDefinitionFormat.MSG else None)
            self.counts[connection.id] = connection.msgcount
        self.start_time: Optional[int] = None
        self.end_time: Optional[int] = None
        if reader.message_count:
            self.start_time, self.end_time = reader.start_time, reader.end_time - 1

    def _check(self, max_chunk_size: int) -> Dict[int, str]:
        """Refuse sizes no rosbag2 bag has; return the offered QoS text of each topic id."""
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
                    if largest is not None and largest > MAX_METADATA_SIZE:
                        raise BagError(self.path, f'{table}.{column} holds {largest} bytes, '
                                       f'more than the {MAX_METADATA_SIZE} rosbag2 can need; '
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
        """Close the rosbags reader."""
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

    def messages(self, wanted: Wanted) -> Iterator[BagMessage]:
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
