# SPDX-License-Identifier: Apache-2.0
"""
ROS 2 CDR codec for the three message types the node exchanges, without rclpy.

The live node subscribes with ``raw=True`` and publishes pre-encoded bytes, because building
rclpy message objects costs too much CPU at 1 kHz; the offline replay uses the same encoders to
fill MCAP files in bulk. Types handled: ``sensor_msgs/msg/JointState`` (decode and encode),
``geometry_msgs/msg/QuaternionStamped`` and ``geometry_msgs/msg/WrenchStamped`` (decode and
encode).

Wire format (what rmw_fastrtps_cpp writes and reads)
----------------------------------------------------
- A 4-byte encapsulation header: representation ``00 01`` (CDR, little-endian), then two option
  bytes, written as ``00 00`` and ignored on decode (DDS-XTypes lets a writer note its trailing
  padding there).
- Alignment is relative to the byte after the header: an ``n``-byte primitive starts at a body
  offset that is a multiple of ``n``. Padding is written as zeros (rclpy leaves it
  uninitialised, so compare decoded fields, never bytes).
- ``builtin_interfaces/Time``: int32 ``sec`` then uint32 ``nanosec``.
- A string: uint32 length counting the terminating NUL, the UTF-8 bytes, the NUL.
- A sequence: uint32 count, then the elements, each aligned to its size. An empty sequence of
  float64 is not followed by padding (Fast CDR and rosbags align only before a first element).
- Bytes after the last field are ignored: Fast DDS hands out buffers with trailing slack.

Byte offsets in :class:`CdrError` messages count from the start of the buffer (header
included), so they can be read off a hex dump directly.
"""

import struct
from typing import Any, Dict, List, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

#: What a decoder takes: a CDR buffer as bytes, bytearray or memoryview.
Buffer = Union[bytes, bytearray, memoryview]
#: What :func:`_joint_state_names` keeps: bytes 12.. up to the end of the names, frame_id,
#: name, offset after them.
NamesEntry = Tuple[bytes, str, Tuple[str, ...], int]

#: Encapsulation header this module writes: CDR little-endian, options zero.
CDR_LE_HEADER = b'\x00\x01\x00\x00'

_HEADER_SIZE = 4
#: The first 4 header bytes read as a little-endian uint32, masked to the representation id.
_CDR_LE_REPRESENTATION = 0x0100
#: Largest sequence count whose float64 unpacker is kept (the node sees a handful of joints).
_CACHED_COUNT_LIMIT = 64
_INT32_MIN = -2 ** 31
_INT32_MAX = 2 ** 31 - 1
_UINT32_MAX = 2 ** 32 - 1

# Header word, Time (sec, nanosec) and the frame_id length: the fixed start of every Header.
_unpack_stamped_start = struct.Struct('<IiII').unpack_from
_unpack_uint32 = struct.Struct('<I').unpack_from
_pack_uint32 = struct.Struct('<I').pack
_unpack_wrench = struct.Struct('<6d').unpack_from
_unpack_quaternion = struct.Struct('<4d').unpack_from
_float64_unpackers = {count: struct.Struct(f'<{count}d').unpack_from
                      for count in range(1, _CACHED_COUNT_LIMIT + 1)}


#: A NamedTuple's tuple made without its generated ``__new__``, which is slower (measured:
#: benchmarks/NOTES.md).
_new_tuple = tuple.__new__


class CdrError(ValueError):
    """A buffer that is not a valid CDR encoding of the expected message type."""


class JointStateFields(NamedTuple):
    """
    The fields of one ``sensor_msgs/msg/JointState``.

    The three arrays may each have any length, also one that differs from ``name``; the caller
    decides what such a message means.
    """

    #: header.stamp.sec (s), int32
    sec: int
    #: header.stamp.nanosec (ns), uint32
    nanosec: int
    #: header.frame_id
    frame_id: str
    #: joint names
    name: list
    #: joint positions (rad or m), a tuple of floats
    position: tuple
    #: joint velocities (rad/s or m/s), a tuple of floats
    velocity: tuple
    #: joint efforts (N*m or N), a tuple of floats
    effort: tuple


class QuaternionStampedFields(NamedTuple):
    """The fields of one ``geometry_msgs/msg/QuaternionStamped``, quaternion in (x, y, z, w)."""

    #: header.stamp.sec (s), int32
    sec: int
    #: header.stamp.nanosec (ns), uint32
    nanosec: int
    #: header.frame_id
    frame_id: str
    #: quaternion x
    x: float
    #: quaternion y
    y: float
    #: quaternion z
    z: float
    #: quaternion w (scalar part)
    w: float


class WrenchStampedFields(NamedTuple):
    """The fields of one ``geometry_msgs/msg/WrenchStamped``."""

    #: header.stamp.sec (s), int32
    sec: int
    #: header.stamp.nanosec (ns), uint32
    nanosec: int
    #: header.frame_id
    frame_id: str
    #: force (fx, fy, fz) (N)
    force: tuple
    #: torque (tx, ty, tz) (N*m)
    torque: tuple


# --------------------------------------------------------------------------------------------
# Decoding
# --------------------------------------------------------------------------------------------

def _as_bytes(buf: object) -> bytes:
    """Return ``buf`` as bytes; only bytes-like objects are accepted (bytes(5) is 5 zeros)."""
    if isinstance(buf, (bytearray, memoryview)):
        return bytes(buf)
    raise TypeError(f'expected a bytes-like CDR buffer, got {type(buf).__name__}')


def _stamped_start(buf: bytes, type_name: str) -> Tuple[int, int, int]:
    """
    Check the encapsulation header and read the stamp and the frame_id length.

    Returns ``(sec, nanosec, frame_id_length)``; the frame_id length field is at byte 12.
    """
    if len(buf) < 16:
        raise CdrError(
            f'{type_name}: buffer of {len(buf)} bytes ends before byte 16, where the'
            ' encapsulation header, the stamp and the frame_id length end')
    header_word, sec, nanosec, length = _unpack_stamped_start(buf, 0)
    if header_word & 0xFFFF != _CDR_LE_REPRESENTATION:
        raise CdrError(
            f'{type_name}: encapsulation header {buf[:4].hex(" ")} at byte 0 is not'
            ' CDR little-endian (00 01 xx xx)')
    return sec, nanosec, length


def _string_at(buf: bytes, offset: int, length: int, type_name: str,
               field: str) -> Tuple[str, int]:
    """
    Decode the string whose uint32 length (``length``, NUL included) sits at ``offset``.

    Returns ``(text, offset just past the NUL)``.
    """
    start = offset + 4
    stop = start + length
    if not length:
        raise CdrError(
            f'{type_name}: {field} has length 0 at byte {offset}; a CDR string counts its NUL')
    if stop > len(buf):
        raise CdrError(
            f'{type_name}: {field} of length {length} at byte {offset} runs past the end of'
            f' the {len(buf)}-byte buffer')
    if buf[stop - 1]:
        raise CdrError(
            f'{type_name}: {field} at byte {offset} does not end with a NUL (byte {stop - 1})')
    raw = buf[start:stop - 1]
    if b'\x00' in raw:
        raise CdrError(
            f'{type_name}: {field} at byte {offset} holds a NUL before its end (byte'
            f' {start + raw.index(0)})')
    try:
        return raw.decode(), stop
    except UnicodeDecodeError as exc:
        raise CdrError(
            f'{type_name}: {field} at byte {offset} is not UTF-8 (byte {start + exc.start})'
        ) from None


def _uint32_at(buf: bytes, offset: int, type_name: str, field: str) -> Tuple[int, int]:
    """Read a uint32 (a count or a length) due at ``offset``; returns (value, its offset)."""
    offset = (offset + 3) & -4
    if offset + 4 > len(buf):
        raise CdrError(
            f'{type_name}: buffer of {len(buf)} bytes ends before the {field} at byte {offset}')
    return _unpack_uint32(buf, offset)[0], offset


def _float64_sequence_at(buf: bytes, offset: int, type_name: str,
                         field: str) -> Tuple[Tuple[float, ...], int]:
    """Decode a float64 sequence whose count is due at ``offset``; returns (values, next)."""
    offset = (offset + 3) & -4
    if offset + 4 > len(buf):
        raise CdrError(
            f'{type_name}: buffer of {len(buf)} bytes ends before the {field} count at byte'
            f' {offset}')
    count = _unpack_uint32(buf, offset)[0]
    if not count:
        return (), offset + 4
    # 8-alignment relative to the body, which starts at byte 4: pad after a count at 4 mod 8.
    start = offset + 4 + (offset & 4)
    stop = start + 8 * count
    if stop > len(buf):
        raise CdrError(
            f'{type_name}: {field} count {count} at byte {offset} needs {8 * count} bytes from'
            f' byte {start}; the buffer has {len(buf)}')
    unpack = _float64_unpackers.get(count)
    if unpack is None:
        unpack = struct.Struct(f'<{count}d').unpack_from
    return unpack(buf, start), stop


def _joint_state_names(buf: bytes, frame_id_length: int) -> NamesEntry:
    """
    Decode frame_id and name of a JointState; return and remember them with their bytes.

    Returns ``(bytes 12.. up to the end of the names, frame_id, name as a tuple, offset after
    them)``, which it also keeps as :data:`_last_joint_state_names` for the next message (see
    :func:`read_joint_state`).
    """
    global _last_joint_state_names
    frame_id, offset = _string_at(buf, 12, frame_id_length, 'JointState', 'header.frame_id')
    count, offset = _uint32_at(buf, offset, 'JointState', 'name count')
    # Each string takes at least 5 bytes: reject an absurd count before looping over it.
    if offset + 4 + 5 * count > len(buf):
        raise CdrError(
            f'JointState: name count {count} at byte {offset} needs at least {5 * count} bytes'
            f' after it; the buffer has {len(buf)}')
    offset += 4
    name: List[str] = []
    for index in range(count):
        length, offset = _uint32_at(buf, offset, 'JointState', f'name[{index}] length')
        text, offset = _string_at(buf, offset, length, 'JointState', f'name[{index}]')
        name.append(text)
    _last_joint_state_names = entry = (buf[12:offset], frame_id, tuple(name), offset)
    return entry


#: ``(bytes 12.. of the last decoded JointState up to the end of its names, frame_id, name,
#: offset after them)``, or None. A publisher sends the same frame_id and names every time.
_last_joint_state_names: Optional[NamesEntry] = None


def decode_joint_state(buf: Buffer) -> JointStateFields:
    """
    Decode a CDR ``sensor_msgs/msg/JointState`` into a :class:`JointStateFields`.

    ``buf`` is bytes (what rclpy hands a ``raw=True`` subscription), bytearray or memoryview.
    Raises :class:`CdrError` for anything that is not a valid encoding. Messages laid out as the
    one before cost one struct unpack (see :func:`read_joint_state`).
    """
    layout, sec, nanosec, values = read_joint_state(buf)
    v, e = layout.velocity_count_at, layout.effort_count_at
    return _new_tuple(JointStateFields, (sec, nanosec, layout.frame_id, list(layout.name),
                                         values[4:v], values[v + 1:e], values[e + 1:]))


def read_joint_state(buf: Buffer) -> Tuple['JointStateLayout', int, int, Tuple[Any, ...]]:
    """
    Decode a CDR ``sensor_msgs/msg/JointState`` as ``(layout, sec, nanosec, values)``.

    ``layout`` is its :class:`JointStateLayout`: frame_id, names and sequence lengths. For a
    stream from one publisher it is one object while the messages keep their layout, so the
    caller can work out once what the names mean. ``values`` is a flat tuple holding the
    positions, velocities and efforts, where :meth:`JointStateLayout.value_indices` says.
    ``buf`` and errors as :func:`decode_joint_state`.

    The strings are the slow part, and a publisher repeats them: when the bytes from the
    frame_id up to the end of the names equal those of the previous call, their decoded values
    are reused (those bytes alone determine them, padding included). The three sequences then
    usually repeat their lengths too: when the buffer also has the size of the last message
    decoded in full, the layout's struct reads the header, the stamp, the counts and the
    values at once, and only if the header is CDR little-endian and the three counts it read
    are the layout's are they taken (else the general path decodes the message, and raises
    for a bad one).
    """
    if buf.__class__ is not bytes:
        buf = _as_bytes(buf)
    layout = _last_joint_state_layout
    if layout is not None and len(buf) == layout.size and buf.startswith(layout.names, 12):
        values = layout.unpack(buf)
        if (values[0] & 0xFFFF == _CDR_LE_REPRESENTATION and (
                values[3], values[layout.velocity_count_at], values[layout.effort_count_at])
                == layout.counts):
            return layout, values[1], values[2], values
    layout = _read_layout(buf)
    values = layout.unpack(buf)
    return layout, values[1], values[2], values


def _read_layout(buf: bytes) -> 'JointStateLayout':
    """Check a whole JointState and return its layout, kept for the next call."""
    global _last_joint_state_layout
    _, _, frame_id_length = _stamped_start(buf, 'JointState')
    names_entry = _last_joint_state_names
    if names_entry is None or not buf.startswith(names_entry[0], 12):
        names_entry = _joint_state_names(buf, frame_id_length)
    offset = names_entry[3]
    counts: List[int] = []
    for field in ('position', 'velocity', 'effort'):
        values, offset = _float64_sequence_at(buf, offset, 'JointState', field)
        counts.append(len(values))
    # Kept also for a buffer with trailing bytes (rclpy serializes a JointState without
    # velocities or efforts with 8 of them): the size says the next buffer is long enough for
    # the layout's struct, and the names and counts, checked there, fix every offset.
    _last_joint_state_layout = layout = JointStateLayout.of(len(buf), names_entry,
                                                            tuple(counts))
    return layout


class JointStateLayout(NamedTuple):
    """
    The layout of a whole JointState of ``size`` bytes whose frame_id and names are ``names``.

    ``names`` are the bytes from 12 (the frame_id length) to the end of the names, which decode
    to ``frame_id`` and ``name`` (a tuple); ``counts`` the lengths of the position, velocity and
    effort sequences. ``unpack(buf)`` returns, in order, the encapsulation header word, sec,
    nanosec, the position count (index 3), the positions, the velocity count (at index
    ``velocity_count_at``), the velocities, the effort count (at ``effort_count_at``), the
    efforts; padding as in :func:`_float64_sequence_at`.
    """

    size: int
    names: bytes
    frame_id: str
    name: tuple
    counts: tuple
    unpack: Any
    velocity_count_at: int
    effort_count_at: int

    @classmethod
    def of(cls, size: int, names_entry: NamesEntry,
           counts: Tuple[int, ...]) -> 'JointStateLayout':
        """Lay out a message from its names (as :func:`_joint_state_names` keeps them)."""
        names, frame_id, name, at = names_entry
        layout = ['<IiI', f'{len(names)}x']
        for count in counts:
            aligned = (at + 3) & -4
            pad = aligned & 4 if count else 0   # 8-alignment relative to the body at byte 4
            layout.append(f'{aligned - at}xI{pad}x{count}d')
            at = aligned + 4 + pad + 8 * count
        position_count, velocity_count, _ = counts
        velocity_count_at = 4 + position_count
        return cls(size, names, frame_id, name, counts,
                   struct.Struct(''.join(layout)).unpack_from, velocity_count_at,
                   velocity_count_at + 1 + velocity_count)

    def value_indices(self, joint: int) -> Tuple[int, Optional[int], Optional[int]]:
        """
        Return where joint ``joint``'s position, velocity and effort are in ``values``.

        Three indices into what :func:`read_joint_state` returns; the velocity's or the
        effort's is None when the message has no such sequence.
        """
        _, velocity_count, effort_count = self.counts
        return (4 + joint,
                self.velocity_count_at + 1 + joint if velocity_count else None,
                self.effort_count_at + 1 + joint if effort_count else None)


#: The :class:`JointStateLayout` of the last JointState decoded in full, or None.
_last_joint_state_layout: Optional[JointStateLayout] = None


def _fixed_float64_start(buf: bytes, offset: int, count: int, type_name: str,
                         field: str) -> int:
    """Return the 8-aligned offset of ``count`` float64 from ``offset``, checking the end."""
    start = ((offset - _HEADER_SIZE + 7) & -8) + _HEADER_SIZE
    if start + 8 * count > len(buf):
        raise CdrError(
            f'{type_name}: buffer of {len(buf)} bytes ends before the {field} at bytes'
            f' {start}..{start + 8 * count - 1}')
    return start


def decode_quaternion_stamped(buf: Buffer) -> QuaternionStampedFields:
    """
    Decode a CDR ``geometry_msgs/msg/QuaternionStamped`` into a :class:`QuaternionStampedFields`.

    Raises :class:`CdrError` for anything that is not a valid encoding.
    """
    sec, nanosec, frame_id, buf, start = _stamped_doubles(buf, 'QuaternionStamped',
                                                          'quaternion', 4)
    x, y, z, w = _unpack_quaternion(buf, start)
    return QuaternionStampedFields(sec, nanosec, frame_id, x, y, z, w)


def decode_wrench_stamped(buf: Buffer) -> WrenchStampedFields:
    """
    Decode a CDR ``geometry_msgs/msg/WrenchStamped`` into a :class:`WrenchStampedFields`.

    Raises :class:`CdrError` for anything that is not a valid encoding.
    """
    sec, nanosec, frame_id, buf, start = _stamped_doubles(buf, 'WrenchStamped', 'wrench', 6)
    fx, fy, fz, tx, ty, tz = _unpack_wrench(buf, start)
    return WrenchStampedFields(sec, nanosec, frame_id, (fx, fy, fz), (tx, ty, tz))


def _stamped_doubles(buf: Buffer, type_name: str, field: str,
                     count: int) -> Tuple[int, int, str, bytes, int]:
    """Read the header of a stamped message whose body is ``count`` float64; find the body."""
    if buf.__class__ is not bytes:
        buf = _as_bytes(buf)
    sec, nanosec, length = _stamped_start(buf, type_name)
    frame_id, offset = _string_at(buf, 12, length, type_name, 'header.frame_id')
    start = _fixed_float64_start(buf, offset, count, type_name, field)
    return sec, nanosec, frame_id, buf, start


# --------------------------------------------------------------------------------------------
# Encoding
# --------------------------------------------------------------------------------------------

def _encode_text(text: object, field: str) -> bytes:
    """Return the UTF-8 bytes of a string field, refusing a NUL (it would end the string)."""
    if not isinstance(text, str):
        raise TypeError(f'{field} must be a str, got {type(text).__name__}')
    if '\x00' in text:
        raise ValueError(f'{field} {text!r} contains a NUL character')
    return text.encode()


class _Layout:
    """
    A CDR message laid out once: runs of constant bytes and numeric fields at fixed offsets.

    ``parts`` alternates constant ``bytes`` runs and ``(name, code, offset)`` fields; from it
    come a ``struct`` format (constants as ``s`` items) and a numpy structured dtype (fields
    only) that share the same offsets.
    """

    def __init__(self) -> None:
        self.parts: List[Union[bytes, Tuple[str, str, int]]] = [CDR_LE_HEADER]
        self.size = _HEADER_SIZE

    def constant(self, data: bytes) -> None:
        """Append constant bytes, merged with a constant run before them."""
        if not data:
            return
        if isinstance(self.parts[-1], bytes):
            self.parts[-1] += data
        else:
            self.parts.append(bytes(data))
        self.size += len(data)

    def align(self, alignment: int) -> None:
        """Pad with zeros to a body offset that is a multiple of ``alignment``."""
        self.constant(bytes(-(self.size - _HEADER_SIZE) % alignment))

    def uint32(self, value: int) -> None:
        """Append a constant 4-byte unsigned count or length."""
        self.align(4)
        self.constant(_pack_uint32(value))

    def string(self, encoded: bytes) -> None:
        """Append a constant string given as its UTF-8 bytes (without NUL)."""
        self.uint32(len(encoded) + 1)
        self.constant(encoded + b'\x00')

    def float64_sequence(self, values: Sequence[float]) -> None:
        """Append a constant float64 sequence (count, padding only if non-empty, values)."""
        values = [float(value) for value in values]
        self.uint32(len(values))
        if values:
            self.align(8)
            self.constant(struct.pack(f'<{len(values)}d', *values))

    def field(self, name: str, code: str) -> None:
        """Append a numeric field filled per message: 'i' int32, 'I' uint32, 'd' float64."""
        size = struct.calcsize('<' + code)
        self.align(size)
        self.parts.append((name, code, self.size))
        self.size += size

    def constants(self) -> List[bytes]:
        """Return the constant runs in order."""
        return [part for part in self.parts if isinstance(part, bytes)]

    def finish(self) -> '_Layout':
        """
        Build what ``encode`` and ``encode_many`` use; returns the layout.

        ``packer``: a ``struct.Struct`` whose arguments are the parts in order (constants as
        ``s`` items). ``bulk_dtype``: a structured dtype of the numeric fields at their offsets.
        ``template``: the message with every numeric field zero.
        """
        items = [f'{len(part)}s' if isinstance(part, bytes) else part[1] for part in self.parts]
        self.packer = struct.Struct('<' + ''.join(items))
        self.bulk_dtype = self._dtype()
        self.template = self.packer.pack(
            *[part if isinstance(part, bytes) else 0 for part in self.parts])
        return self

    def _dtype(self) -> np.dtype[Any]:
        """Return a numpy structured dtype holding the numeric fields at their offsets."""
        fields = [part for part in self.parts if not isinstance(part, bytes)]
        return np.dtype({
            'names': [name for name, _, _ in fields],
            'formats': ['<' + {'i': 'i4', 'I': 'u4', 'd': 'f8'}[code] for _, code, _ in fields],
            'offsets': [offset for _, _, offset in fields],
            'itemsize': self.size,
        })

    def tobytes(self) -> bytes:
        """Return the message when every part is constant."""
        return b''.join(self.constants())


def _stamped_layout(frame_id: str) -> _Layout:
    """Start a layout with a std_msgs/Header: stamp fields 'sec', 'nanosec', then frame_id."""
    layout = _Layout()
    layout.field('sec', 'i')
    layout.field('nanosec', 'I')
    layout.string(_encode_text(frame_id, 'frame_id'))
    return layout


def _encode_failed(exc: struct.error, type_name: str) -> ValueError:
    """Turn a ``struct.error`` (out-of-range stamp, non-number) into a ValueError."""
    return ValueError(
        f'cannot encode {type_name}: {exc} (sec must be int32, nanosec uint32, values floats)')


def check_stamp_columns(sec: ArrayLike, nanosec: ArrayLike,
                        count: int) -> Tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """
    Check the stamp columns of an ``encode_many`` call; return them as numpy arrays.

    ``sec`` and ``nanosec`` must each hold ``count`` integers, ``sec`` within int32 and
    ``nanosec`` within uint32 (the two fields of ``builtin_interfaces/Time``); else a
    ValueError names the column and what is wrong with it. Whoever encodes stamps in bulk
    outside this module (the block replay) checks them through this, with the same words.
    """
    sec_column = np.asarray(sec)
    nanosec_column = np.asarray(nanosec)
    for column, name, low, high in ((sec_column, 'sec', _INT32_MIN, _INT32_MAX),
                                    (nanosec_column, 'nanosec', 0, _UINT32_MAX)):
        if column.shape != (count,):
            raise ValueError(f'{name} has shape {column.shape}, expected ({count},)')
        if column.dtype.kind not in 'iu':
            raise ValueError(f'{name} must be an integer array, got dtype {column.dtype}')
        if count and (int(column.min()) < low or int(column.max()) > high):
            raise ValueError(f'{name} has values outside [{low}, {high}]')
    return sec_column, nanosec_column


def _float_column(values: ArrayLike, name: str, count: int) -> np.ndarray[Any, Any]:
    """Return a float64 column of ``count`` values."""
    column = np.asarray(values, dtype=np.float64)
    if column.shape != (count,):
        raise ValueError(f'{name} has shape {column.shape}, expected ({count},)')
    return column


def _bulk_encode(layout: _Layout, columns: Dict[str, Any]) -> List[bytes]:
    """
    Encode one message per row: fill a structured array from ``columns`` and slice its bytes.

    ``columns`` maps the layout's field names to arrays of equal length.
    """
    count = len(columns['sec'])
    template = np.frombuffer(layout.template, dtype=np.uint8)
    rows = np.empty(count, dtype=layout.bulk_dtype)
    rows.view(np.uint8).reshape(count, layout.size)[:] = template
    for name, column in columns.items():
        rows[name] = column
    blob = rows.tobytes()
    size = layout.size
    return [blob[start:start + size] for start in range(0, count * size, size)]


class SingleJointStateEncoder:
    """
    Encode ``sensor_msgs/msg/JointState`` messages of a single joint, with or without effort.

    For the node's ``output_joint_states``: one position, one velocity and one effort or none
    per message (:class:`MultiJointStateEncoder` is several joints, never an effort). The
    strings and counts are laid out once; each message costs one ``struct.pack``.
    """

    def __init__(self, frame_id: str, joint_name: str) -> None:
        """Lay out messages with this ``frame_id`` and the single joint ``joint_name``."""
        self.frame_id = frame_id
        self.joint_name = joint_name
        self._layouts = {has_effort: self._layout(has_effort).finish()
                         for has_effort in (False, True)}
        without, with_effort = self._layouts[False], self._layouts[True]
        # Parts: header, sec, nanosec, run, position, run, velocity, run[, effort].
        self._pack_without_effort = without.packer.pack
        self._pack_with_effort = with_effort.packer.pack
        self._header, self._before_position, self._before_velocity, self._no_effort = (
            without.constants())
        self._before_effort = with_effort.constants()[3]

    def _layout(self, has_effort: bool) -> _Layout:
        layout = _stamped_layout(self.frame_id)
        layout.uint32(1)
        layout.string(_encode_text(self.joint_name, 'joint_name'))
        layout.uint32(1)
        layout.field('position', 'd')
        layout.uint32(1)
        layout.field('velocity', 'd')
        layout.uint32(1 if has_effort else 0)
        if has_effort:
            layout.field('effort', 'd')
        return layout

    def encode(self, sec: int, nanosec: int, position: float, velocity: float,
               effort: Optional[float] = None) -> bytes:
        """
        Return the CDR bytes of one message.

        ``sec`` (s, int32) and ``nanosec`` (ns, uint32) are the stamp; ``position`` (rad),
        ``velocity`` (rad/s) and ``effort`` (N*m) the joint's state. ``effort=None`` sends an
        empty effort array.
        """
        try:
            if effort is None:
                return self._pack_without_effort(
                    self._header, sec, nanosec, self._before_position, position,
                    self._before_velocity, velocity, self._no_effort)
            return self._pack_with_effort(
                self._header, sec, nanosec, self._before_position, position,
                self._before_velocity, velocity, self._before_effort, effort)
        except struct.error as exc:
            raise _encode_failed(exc, 'JointState') from None

    def encode_many(self, sec: ArrayLike, nanosec: ArrayLike, position: Any, velocity: ArrayLike,
                    effort: Optional[ArrayLike] = None) -> List[bytes]:
        """
        Return one message per row of the columns (numpy arrays of equal length N).

        ``sec`` int, ``nanosec`` uint32, ``position``/``velocity``/``effort`` float64; ``effort``
        None gives every message an empty effort array.
        """
        count = len(position)
        sec, nanosec = check_stamp_columns(sec, nanosec, count)
        columns = {'sec': sec, 'nanosec': nanosec,
                   'position': _float_column(position, 'position', count),
                   'velocity': _float_column(velocity, 'velocity', count)}
        if effort is not None:
            columns['effort'] = _float_column(effort, 'effort', count)
        return _bulk_encode(self._layouts[effort is not None], columns)


class QuaternionStampedEncoder:
    """Encode ``geometry_msgs/msg/QuaternionStamped`` messages for a fixed frame id."""

    def __init__(self, frame_id: str) -> None:
        """Lay out messages with this ``frame_id``."""
        self.frame_id = frame_id
        layout = _stamped_layout(frame_id)
        for name in ('x', 'y', 'z', 'w'):
            layout.field(name, 'd')
        self._layout = layout.finish()
        self._pack = self._layout.packer.pack
        self._header, self._frame = self._layout.constants()

    def encode(self, sec: int, nanosec: int, x: float, y: float, z: float, w: float) -> bytes:
        """Return the CDR bytes of one message: stamp (s int32, ns uint32), quaternion."""
        try:
            return self._pack(self._header, sec, nanosec, self._frame, x, y, z, w)
        except struct.error as exc:
            raise _encode_failed(exc, 'QuaternionStamped') from None

    def encode_many(self, sec: ArrayLike, nanosec: ArrayLike, x: Any, y: ArrayLike,
                    z: ArrayLike, w: ArrayLike) -> List[bytes]:
        """Return one message per row of the columns (numpy arrays of equal length N)."""
        count = len(x)
        sec, nanosec = check_stamp_columns(sec, nanosec, count)
        columns = {'sec': sec, 'nanosec': nanosec}
        for name, values in (('x', x), ('y', y), ('z', z), ('w', w)):
            columns[name] = _float_column(values, name, count)
        return _bulk_encode(self._layout, columns)


class WrenchStampedEncoder:
    """Encode ``geometry_msgs/msg/WrenchStamped`` messages for a fixed frame id."""

    _FIELDS = ('fx', 'fy', 'fz', 'tx', 'ty', 'tz')

    def __init__(self, frame_id: str) -> None:
        """Lay out messages with this ``frame_id``."""
        self.frame_id = frame_id
        layout = _stamped_layout(frame_id)
        for name in self._FIELDS:
            layout.field(name, 'd')
        self._layout = layout.finish()
        self._pack = self._layout.packer.pack
        self._header, self._frame = self._layout.constants()

    def encode(self, sec: int, nanosec: int, fx: float, fy: float, fz: float, tx: float,
               ty: float, tz: float) -> bytes:
        """
        Return the CDR bytes of one message.

        Stamp ``sec`` (s, int32) and ``nanosec`` (ns, uint32), force (N), torque (N*m).
        """
        try:
            return self._pack(self._header, sec, nanosec, self._frame, fx, fy, fz, tx, ty, tz)
        except struct.error as exc:
            raise _encode_failed(exc, 'WrenchStamped') from None

    def encode_torque(self, sec: int, nanosec: int, tx: float, ty: float, tz: float) -> bytes:
        """Return the CDR bytes of one message of torque (N*m) alone, its force zero."""
        try:
            return self._pack(self._header, sec, nanosec, self._frame, 0.0, 0.0, 0.0, tx, ty, tz)
        except struct.error as exc:
            raise _encode_failed(exc, 'WrenchStamped') from None

    def encode_many(self, sec: ArrayLike, nanosec: ArrayLike, fx: Any, fy: ArrayLike,
                    fz: ArrayLike, tx: ArrayLike, ty: ArrayLike, tz: ArrayLike) -> List[bytes]:
        """Return one message per row of the columns (numpy arrays of equal length N)."""
        count = len(fx)
        sec, nanosec = check_stamp_columns(sec, nanosec, count)
        columns = {'sec': sec, 'nanosec': nanosec}
        for name, values in zip(self._FIELDS, (fx, fy, fz, tx, ty, tz)):
            columns[name] = _float_column(values, name, count)
        return _bulk_encode(self._layout, columns)


def encode_joint_state(sec: int, nanosec: int, frame_id: str, names: Sequence[str],
                       position: Sequence[float], velocity: Sequence[float],
                       effort: Sequence[float]) -> bytes:
    """
    Return the CDR bytes of a ``sensor_msgs/msg/JointState`` with any number of joints.

    ``sec`` (s, int32), ``nanosec`` (ns, uint32), ``names`` a sequence of str; ``position``,
    ``velocity`` and ``effort`` sequences of floats of any lengths (also empty, also lengths
    that differ from ``names``).
    """
    if not (_INT32_MIN <= sec <= _INT32_MAX and 0 <= nanosec <= _UINT32_MAX):
        raise ValueError(f'stamp ({sec}, {nanosec}) outside int32 sec / uint32 nanosec')
    layout = _Layout()
    layout.constant(struct.pack('<iI', sec, nanosec))
    layout.string(_encode_text(frame_id, 'frame_id'))
    layout.uint32(len(names))
    for index, text in enumerate(names):
        layout.string(_encode_text(text, f'names[{index}]'))
    layout.float64_sequence(position)
    layout.float64_sequence(velocity)
    layout.float64_sequence(effort)
    return layout.tobytes()


class MultiJointStateEncoder:
    """
    Encode ``sensor_msgs/msg/JointState`` messages of several fixed joints, without effort.

    For the node's ``cross_joint_states``: the frame id and the joint names are laid out once;
    each message has one position and one velocity per joint and an empty effort array
    (:class:`SingleJointStateEncoder` is one joint, with an effort when there is one).
    """

    def __init__(self, frame_id: str, joint_names: Sequence[str]) -> None:
        """Lay out messages with this ``frame_id`` and the joints ``joint_names`` (in order)."""
        self.frame_id = frame_id
        self.joint_names = tuple(joint_names)
        count = len(self.joint_names)
        layout = _stamped_layout(frame_id)
        layout.uint32(count)
        for index, name in enumerate(self.joint_names):
            layout.string(_encode_text(name, f'joint_names[{index}]'))
        for sequence in ('position', 'velocity'):
            layout.uint32(count)
            for index in range(count):
                layout.field(f'{sequence}{index}', 'd')
        layout.uint32(0)
        self._layout = layout.finish()
        self._pack = self._layout.packer.pack
        # The packer's arguments: constants where they are, the fields (sec, nanosec, the
        # positions, the velocities) at these places.
        self._arguments: List[Any] = [part if isinstance(part, bytes) else None
                                      for part in layout.parts]
        self._slots = [k for k, part in enumerate(layout.parts) if not isinstance(part, bytes)]

    def encode(self, sec: int, nanosec: int, positions: Sequence[float],
               velocities: Sequence[float]) -> bytes:
        """
        Return the CDR bytes of one message.

        ``sec`` (s, int32), ``nanosec`` (ns, uint32); ``positions`` (rad) and ``velocities``
        (rad/s) one float per joint.
        """
        arguments = self._arguments[:]
        for slot, value in zip(self._slots, (sec, nanosec, *positions, *velocities)):
            arguments[slot] = value
        try:
            return self._pack(*arguments)
        except struct.error as exc:
            raise _encode_failed(exc, 'JointState') from None

    def encode_many(self, sec: Any, nanosec: ArrayLike, positions: ArrayLike,
                    velocities: ArrayLike) -> List[bytes]:
        """Return one message per row: ``positions``, ``velocities`` of shape (N, joints)."""
        count = len(sec)
        sec, nanosec = check_stamp_columns(sec, nanosec, count)
        columns = {'sec': sec, 'nanosec': nanosec}
        for sequence, values in (('position', positions), ('velocity', velocities)):
            values = np.asarray(values, dtype=np.float64)
            if values.shape != (count, len(self.joint_names)):
                raise ValueError(f'{sequence}s have shape {values.shape}, expected '
                                 f'({count}, {len(self.joint_names)})')
            for index in range(len(self.joint_names)):
                columns[f'{sequence}{index}'] = values[:, index]
        return _bulk_encode(self._layout, columns)
