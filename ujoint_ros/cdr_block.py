# SPDX-License-Identifier: Apache-2.0
"""
The CDR codec over blocks of messages: numpy where the layout repeats, per message elsewhere.

A publisher sends one JointState layout over and over: the same frame_id, the same names, the
same sequence lengths, so every value sits at the same byte offset of every message. Such a
block is decoded with numpy at once (:func:`decode_joint_states`): the messages of the first
message's size are viewed as one ``(n, size)`` byte array, the rows whose layout bytes (the
encapsulation header, the frame_id and names, the three counts) equal the first message's are
read column by column, and every other message goes through :func:`cdr.read_joint_state`
alone. A row is taken only where ``read_joint_state``'s own fast path would take it (same size,
same bytes 12 up to the end of the names, CDR little-endian, same counts), so both give the
same values, bit for bit, and the same :class:`cdr.JointStateLayout` object.

The encoding side (:class:`RecordLayout`) lays out, once, the MCAP message records of the
outputs one input gets (record headers and CDR bodies, back to back, in publishing order); a
block of inputs then costs one numpy structured array, whose bytes are the records as
``BagWriter.write_many`` would have written them one by one.
"""

from typing import Any, Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from ujoint_ros import cdr

#: MCAP message record header (opcode, record length, channel id, sequence, log time, publish
#: time), the fields in bytes 0..30 of every record; the CDR body follows at byte 31.
RECORD_HEADER = (('opcode', 'u1', 0), ('length', '<u8', 1), ('channel', '<u2', 9),
                 ('sequence', '<u4', 11), ('log_time', '<u8', 15), ('publish_time', '<u8', 23))
RECORD_HEADER_SIZE = 31
_OP_MESSAGE = 0x05


class JointStateBlock(NamedTuple):
    """
    A block of JointState messages, decoded.

    ``layouts[k]`` is message k's :class:`cdr.JointStateLayout`, or None when it does not decode
    (``errors[k]`` then holds its :class:`cdr.CdrError`); ``sec`` and ``nanosec`` (int64) its
    stamp (0 where it did not decode); ``values[k]`` the flat tuple of
    :func:`cdr.read_joint_state` for messages decoded alone, None for the rows of ``common``.
    ``common`` is the :class:`CommonRows` of the messages decoded by numpy, or None.
    """

    layouts: list
    errors: dict
    sec: np.ndarray
    nanosec: np.ndarray
    values: list
    common: Optional['CommonRows']


class CommonRows(NamedTuple):
    """The messages of a block that share ``layout``: their places, their bytes."""

    layout: cdr.JointStateLayout
    #: the messages' places in the block (int64)
    rows: np.ndarray
    #: their bytes, an (n, layout.size) uint8 array
    raw: np.ndarray
    #: byte offset of each double of the layout, in ``layout.unpack``'s order
    value_offsets: list

    def column(self, value_index: int) -> np.ndarray:
        """Return the float64 column of ``values[value_index]`` as read_joint_state indexes it."""
        # values: header word, sec, nanosec, position count, positions, velocity count, ...
        position_count, velocity_count, _ = self.layout.counts
        double = value_index - 4
        if double >= position_count:
            double -= 1
        if double >= position_count + velocity_count:
            double -= 1
        at = self.value_offsets[double]
        # numpy types an indexed view as Any (the ignore below)
        return self.raw[:, at:at + 8].copy().view('<f8')[:, 0]  # type: ignore[no-any-return]


def _value_offsets(layout: cdr.JointStateLayout) -> Tuple[List[int], List[int]]:
    """Return the byte offsets of the three count fields and of every double of ``layout``."""
    at = 12 + len(layout.names)
    count_offsets: List[int] = []
    value_offsets: List[int] = []
    for count in layout.counts:
        aligned = (at + 3) & -4
        pad = aligned & 4 if count else 0   # as JointStateLayout.of lays it out
        count_offsets.append(aligned)
        start = aligned + 4 + pad
        value_offsets.extend(range(start, start + 8 * count, 8))
        at = start + 8 * count
    return count_offsets, value_offsets


def decode_joint_states(datas: Sequence[bytes]) -> JointStateBlock:
    """
    Decode a list of CDR JointState buffers (bytes) into a :class:`JointStateBlock`.

    Never raises for a bad message: its layout is None and its error kept. The values are those
    :func:`cdr.read_joint_state` gives message by message.
    """
    count = len(datas)
    layouts: List[Optional[cdr.JointStateLayout]] = [None] * count
    values: List[Optional[Tuple[Any, ...]]] = [None] * count
    errors: Dict[int, cdr.CdrError] = {}
    sec = np.zeros(count, dtype=np.int64)
    nanosec = np.zeros(count, dtype=np.int64)
    common: Optional[CommonRows] = None
    first: Optional[cdr.JointStateLayout] = None
    for k, data in enumerate(datas):
        try:
            first = cdr.read_joint_state(data)[0]
        except cdr.CdrError:
            continue
        break
    rows = np.empty(0, dtype=np.int64)
    if first is not None:
        size = first.size
        sizes = np.fromiter(map(len, datas), dtype=np.int64, count=count)
        candidates = np.flatnonzero(sizes == size)
        if len(candidates) > 1:
            chosen = candidates.tolist()
            raw = np.frombuffer(b''.join([datas[k] for k in chosen]),
                                dtype=np.uint8).reshape(len(chosen), size)
            count_offsets, value_offsets = _value_offsets(first)
            names = np.frombuffer(first.names, dtype=np.uint8)
            alike = (raw[:, 0] == 0) & (raw[:, 1] == 1)   # CDR little-endian
            alike &= (raw[:, 12:12 + len(names)] == names).all(axis=1)
            for offset, expected in zip(count_offsets, first.counts):
                alike &= raw[:, offset:offset + 4].copy().view('<u4')[:, 0] == expected
            rows = candidates[alike]
        if len(rows):
            taken = raw if len(rows) == len(chosen) else raw[alike]
            sec[rows] = taken[:, 4:8].copy().view('<i4')[:, 0]
            nanosec[rows] = taken[:, 8:12].copy().view('<u4')[:, 0]
            common = CommonRows(first, rows, taken, value_offsets)
            if len(rows) == count:
                layouts = [first] * count
            else:
                for k in rows.tolist():
                    layouts[k] = first
    alone = np.ones(count, dtype=bool)
    alone[rows] = False
    for k in np.flatnonzero(alone).tolist():
        try:
            layout, stamp_sec, stamp_nanosec, flat = cdr.read_joint_state(datas[k])
        except cdr.CdrError as error:
            errors[k] = error
            continue
        layouts[k] = layout
        sec[k] = stamp_sec
        nanosec[k] = stamp_nanosec
        values[k] = flat
    return JointStateBlock(layouts, errors, sec, nanosec, values, common)


class RecordLayout:
    """
    The MCAP message records of one input's outputs, back to back, laid out once.

    ``outputs`` is a sequence of (channel id, encoder layout) in the order the records are
    written; an encoder layout is a ``cdr._Layout`` after ``finish()`` (what the encoders keep
    as ``_layout``, or ``_layouts[has_effort]`` for the one-joint JointState). Field ``name`` of
    output ``k`` is column ``f'{k}.{name}'``; each record's sequence is ``f'{k}.sequence'``, and
    all share the input's log and publish times.
    """

    def __init__(self, outputs: Sequence[Tuple[int, Any]]) -> None:
        """Lay out the records of ``outputs``; see the class docstring."""
        names: List[str] = []
        formats: List[Any] = []
        offsets: List[int] = []
        template = bytearray()
        self.record_sizes: List[int] = []
        self.channels: List[int] = []
        for k, (channel, layout) in enumerate(outputs):
            base = len(template)
            body = layout.size
            header = np.zeros(1, dtype=np.dtype({
                'names': [name for name, _, _ in RECORD_HEADER],
                'formats': [code for _, code, _ in RECORD_HEADER],
                'offsets': [at for _, _, at in RECORD_HEADER], 'itemsize': RECORD_HEADER_SIZE}))
            header['opcode'] = _OP_MESSAGE
            header['length'] = RECORD_HEADER_SIZE - 9 + body
            header['channel'] = channel
            template += header.tobytes() + layout.template
            for name, code, at in RECORD_HEADER[3:4]:
                names.append(f'{k}.{name}')
                formats.append(code)
                offsets.append(base + at)
            for name in layout.bulk_dtype.names:
                dtype, at = layout.bulk_dtype.fields[name][:2]
                names.append(f'{k}.{name}')
                formats.append(dtype)
                offsets.append(base + RECORD_HEADER_SIZE + at)
            self.record_sizes.append(RECORD_HEADER_SIZE + body)
            self.channels.append(channel)
        # The log and publish times of each record: columns of their own, one per record.
        for k, size in enumerate(self.record_sizes):
            base = sum(self.record_sizes[:k])
            for name, code, at in RECORD_HEADER[4:]:
                names.append(f'{k}.{name}')
                formats.append(code)
                offsets.append(base + at)
        self.size = len(template)
        self.template = np.frombuffer(bytes(template), dtype=np.uint8)
        self.dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                               'itemsize': self.size})

    def fill(self, count: int, stamps: Tuple[Any, Any], columns: Mapping[Tuple[int, str], Any],
             sequences: Sequence[Any], log_times: Any) -> bytes:
        """
        Return the records of ``count`` inputs as one bytes object.

        ``stamps`` (sec, nanosec) are every output's; ``columns`` maps (output k, field) to an
        array (or a number); ``sequences[k]`` are output k's sequence numbers (int64, taken
        modulo 2**32); ``log_times`` (int64 ns) every record's log and publish time.
        """
        rows = np.empty(count, dtype=self.dtype)
        rows.view(np.uint8).reshape(count, self.size)[:] = self.template
        sec, nanosec = stamps
        for k in range(len(self.channels)):
            rows[f'{k}.sequence'] = sequences[k] & 0xFFFFFFFF
            rows[f'{k}.log_time'] = log_times
            rows[f'{k}.publish_time'] = log_times
            rows[f'{k}.sec'] = sec
            rows[f'{k}.nanosec'] = nanosec
        for (k, name), column in columns.items():
            rows[f'{k}.{name}'] = column
        return rows.tobytes()
