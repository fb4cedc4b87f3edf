# SPDX-License-Identifier: Apache-2.0
"""
Chunk decompressors that never return more than one byte past the chunk's declared size.

Each takes the compressed data and the size the chunk declares, and raises
:class:`ujoint_ros.bag.mcap_format.Corrupt` when the data cannot give exactly that
(doc/bag_reading.md, "Decompression bounded by the declared size").
"""

from typing import Callable, Dict

import lz4.frame
from ujoint_ros.bag.mcap_format import Corrupt
import zstandard

Decompressor = Callable[[bytes, int], bytes]


def decompress_zstd(data: bytes, raw_size: int) -> bytes:
    """
    Decompress one zstd frame into at most ``raw_size`` bytes.

    python-zstandard sizes its output by the frame's own content size when the frame has one,
    whatever ``max_output_size`` says: a frame declaring another size than the chunk is refused
    before that allocation.
    """
    try:
        content_size = zstandard.frame_content_size(data)
        if content_size not in (-1, raw_size):
            raise Corrupt(f'its zstd frame declares {content_size} bytes, the chunk {raw_size}')
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=raw_size)
    except zstandard.ZstdError as err:
        raise Corrupt(f'zstd cannot decompress it within {raw_size} bytes: {err}') from None


def decompress_lz4(data: bytes, raw_size: int) -> bytes:
    """Decompress one lz4 frame into at most ``raw_size`` + 1 bytes (one more says: too many)."""
    try:
        content_size = lz4.frame.get_frame_info(data)['content_size']
        if content_size not in (0, raw_size):   # 0: the frame does not say
            raise Corrupt(f'its lz4 frame declares {content_size} bytes, the chunk {raw_size}')
        raw: bytes = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=raw_size + 1)
        return raw
    except (RuntimeError, ValueError, KeyError) as err:
        raise Corrupt(f'lz4 cannot decompress it: {err}') from None


def no_compression(data: bytes, raw_size: int) -> bytes:
    """Return the stored data as it is."""
    return data


#: Chunk compressions by MCAP name: each takes the data and the declared size, and never
#: returns more than one byte past that size.
DECOMPRESSORS: Dict[str, Decompressor] = {
    '': no_compression, 'zstd': decompress_zstd, 'lz4': decompress_lz4}
