# SPDX-License-Identifier: Apache-2.0
"""
:class:`BagReader`: a bare ``.mcap`` or ``.db3`` file, or a rosbag2 directory, as one stream.

Each storage file is opened by the reader of its format (by its first bytes), behind
:class:`ujoint_ros.bag.storage.StorageFile`; the messages of several files are merged into
log-time order.
"""

import heapq
import itertools
from pathlib import Path
from typing import Any, Dict, Iterable, Iterator, List, Optional, Set, Tuple, Union

from ujoint_ros.bag.mcap_reader import McapFile
from ujoint_ros.bag.sqlite3_file import Sqlite3File, SQLITE_MAGIC
from ujoint_ros.bag.storage import (BagError, BagMessage, DEFAULT_MAX_CHUNK_SIZE, log_time_of,
                                    MAX_METADATA_SIZE, MESSAGE_ENCODING, PathLike, StorageFile,
                                    TopicInfo, Wanted)
import yaml


def open_file(path: Path, max_chunk_size: int) -> StorageFile:
    """Open one storage file, MCAP or sqlite3, by its first bytes."""
    try:
        with open(path, 'rb') as stream:
            head = stream.read(len(SQLITE_MAGIC))
    except OSError:
        head = b''   # McapFile says what is wrong
    if head == SQLITE_MAGIC:
        return Sqlite3File(path, max_chunk_size)
    return McapFile(path, max_chunk_size)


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
        self._files: List[StorageFile] = []
        try:
            if self.path.is_dir():
                for file_path in self._directory_files():
                    self._files.append(open_file(file_path, max_chunk_size))
            elif self.path.exists():
                self._files.append(open_file(self.path, max_chunk_size))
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
            if size > MAX_METADATA_SIZE:
                raise BagError(metadata_path, f'{size} bytes long, more than the '
                               f'{MAX_METADATA_SIZE} a rosbag2 metadata.yaml can need; not '
                               'read')
            document: Any = yaml.safe_load(metadata_path.read_text(encoding='utf-8'))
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
        files: List[Path] = []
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

    def __exit__(self, *exc_info: object) -> None:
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
        selected: Optional[Set[str]] = None if topics is None else set(topics)
        if selected is not None and not selected <= self._topics.keys():
            missing = ', '.join(sorted(selected - self._topics.keys()))
            have = ', '.join(sorted(self._topics)) or 'none'
            raise BagError(self.path, f'no topic {missing} in the bag (it has: {have})')
        streams: List[Tuple[StorageFile, Iterator[BagMessage]]] = []
        for bag_file in self._files:
            wanted: Wanted = {}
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
        timed = [(f.start_time, f.end_time) for f, _ in streams
                 if f.start_time is not None and f.end_time is not None]
        if all(earlier[1] <= later[0] for earlier, later in zip(timed, timed[1:])):
            # Split files follow each other in time: no merging needed.
            return itertools.chain.from_iterable(stream for _, stream in streams)
        return heapq.merge(*(stream for _, stream in streams), key=log_time_of)
