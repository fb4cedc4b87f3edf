# SPDX-License-Identifier: Apache-2.0
"""
What every layer of the bag package shares: the records, the error, and the storage protocol.

A storage file reader (:class:`ujoint_ros.bag.mcap_reader.McapFile`, :class:`ujoint_ros.bag.
sqlite3_file.Sqlite3File`) is whatever satisfies :class:`StorageFile`: :class:`ujoint_ros.bag.
reader.BagReader` merges the messages of one or more of them into one log-time stream.
"""

import operator
import os
from pathlib import Path
from typing import Callable, Dict, Iterator, NamedTuple, Optional, Protocol, Tuple, Union

PathLike = Union[str, 'os.PathLike[str]']

MESSAGE_ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'
#: The largest uncompressed chunk a reader accepts unless told otherwise (bytes), and the
#: largest single message of a sqlite3 bag. Writers cut chunks of about 1 MiB (rosbag2 768 KiB,
#: the mcap library and rosbags 1 MiB); 64 times that leaves room for big messages (a chunk
#: holds at least one whole message) while a chunk at the limit, with the messages cut out of
#: it, stays within 200 MB of memory. ``max_chunk_size`` raises it (doc/bag_reading.md).
DEFAULT_MAX_CHUNK_SIZE = 64 << 20
#: metadata.yaml is a few kB (about 1 kB a topic); a larger one is not rosbag2's.
MAX_METADATA_SIZE = 16 << 20

#: Channel id -> (topic, message type) of the channels a caller wants the messages of.
Wanted = Dict[int, Tuple[str, str]]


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


class ChannelInfo(NamedTuple):
    """One channel of a storage file: its topic, type, message encoding and recorded extras."""

    topic: str
    msgtype: str
    encoding: str
    offered_qos: Optional[str]
    definition: Optional[str]
    type_hash: Optional[str] = None


#: The log time (ns) of a BagMessage, as a sort or merge key.
log_time_of: Callable[[BagMessage], int] = operator.itemgetter(3)


class StorageFile(Protocol):
    """
    One storage file of a bag, open for reading, as :class:`BagReader` uses it.

    ``channels`` and ``counts`` (messages per channel id) are known once it is open;
    ``start_time`` and ``end_time`` (ns) bound its log times (None when it holds no message);
    ``damage`` is the problem found while opening it (a cut-off end), which :meth:`messages`
    raises after the last message it can trust, or None.
    """

    path: Path
    channels: Dict[int, ChannelInfo]
    counts: Dict[int, int]
    start_time: Optional[int]
    end_time: Optional[int]
    damage: Optional[str]

    def messages(self, wanted: Wanted) -> Iterator[BagMessage]:
        """Yield the messages of the ``wanted`` channels in log-time order; then any damage."""
        ...

    def close(self) -> None:
        """Release the file; running iterators raise ValueError afterwards."""
        ...
