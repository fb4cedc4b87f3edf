# SPDX-License-Identifier: Apache-2.0
"""
Read ROS 2 bags (MCAP and sqlite3 storage) and write them as MCAP, as ``ros2 bag record``.

All bag I/O of the package goes through this package. Messages stay raw CDR bytes here;
decoding them is the job of ``ujoint_ros.cdr``. Times are integer nanoseconds (ns) since the
epoch of the recording clock, exactly as stored in the file.

Reading (:class:`BagReader`) accepts a bare ``.mcap`` or ``.db3`` file or a rosbag2 directory
whose ``metadata.yaml`` lists its files. Messages stream out in log-time order, one chunk
at a time, so a bag never has to fit in memory. A file whose end is cut off (a power loss while
recording) or that holds a corrupt chunk still yields every message that can be trusted, and
only then raises :class:`BagError`, so a replay keeps what came before the damage. MCAP is read
by this package's own reader (measured faster than the libraries, and the only one that
recovers damaged files); sqlite3 storage by ``rosbags``. Hostile files (decompression bombs,
absurd sizes) are refused before anything is allocated for them: ``doc/bag_reading.md``.

Writing (:class:`BagWriter`) produces one ``.mcap`` file laid out like the one rosbag2's MCAP
storage plugin (``rosbag2_storage_mcap``) writes.

One layer a module, each importing only those below it:

- ``storage``: the records (:class:`BagMessage`, :class:`TopicInfo`), :class:`BagError`, and
  the :class:`~ujoint_ros.bag.storage.StorageFile` protocol both storage readers satisfy;
- ``mcap_format``: the MCAP layout; ``decompress``: the bounded decompressors;
- ``mcap_chunks``: one chunk, its guards and records; ``mcap_reader``: an MCAP file, read
  through its index or scanned; ``sqlite3_file``: a ``.db3`` file, read with ``rosbags``;
- ``reader``: :class:`BagReader`, over the files of a bag;
- ``definitions``: message definitions from the ament index; ``metadata``: QoS and rosbag2
  metadata; ``mcap_writer``: the chunked MCAP writer; ``writer``: :class:`BagWriter`.
"""

from typing import Any

from ujoint_ros.bag.definitions import message_definition
from ujoint_ros.bag.mcap_chunks import CODEC_MAX_RATIO, MAX_RECORDS_PER_BYTE
from ujoint_ros.bag.metadata import METADATA_VERSION, ROS_DISTRO
from ujoint_ros.bag.reader import BagReader
from ujoint_ros.bag.storage import (BagError, BagMessage, DEFAULT_MAX_CHUNK_SIZE,
                                    MESSAGE_ENCODING, PathLike, SCHEMA_ENCODING, StorageFile,
                                    TopicInfo)
from ujoint_ros.bag.writer import BagWriter, DEFAULT_CHUNK_SIZE, PROFILE

__all__ = [
    'add_max_chunk_size_option', 'BagError', 'BagMessage', 'BagReader', 'BagWriter',
    'chunk_size_argument', 'CODEC_MAX_RATIO', 'DEFAULT_CHUNK_SIZE', 'DEFAULT_MAX_CHUNK_SIZE',
    'MAX_RECORDS_PER_BYTE', 'message_definition', 'MESSAGE_ENCODING', 'METADATA_VERSION',
    'PathLike', 'PROFILE',
    'ROS_DISTRO', 'SCHEMA_ENCODING', 'StorageFile', 'TopicInfo',
]

#: Command-line helpers that live in ujoint_ros.cli_args, still importable from here for the
#: commands that import them from here (cli_args imports this package, hence lazily).
_CLI_NAMES = frozenset(('add_max_chunk_size_option', 'chunk_size_argument'))


def __getattr__(name: str) -> Any:
    if name in _CLI_NAMES:
        from ujoint_ros import cli_args
        return getattr(cli_args, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
