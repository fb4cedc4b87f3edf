# SPDX-License-Identifier: Apache-2.0
"""
The MCAP layout both the reader and the writer need: magic, record structs, opcodes.

And what makes a chunk unreadable (:class:`Corrupt`, :class:`Refused`), with the one-line
problems the reader reports for them.
"""

import struct

from mcap.opcode import Opcode

MAGIC = b'\x89MCAP0\r\n'
RECORD = struct.Struct('<BQ')  # opcode, record length
MESSAGE = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
CHUNK = struct.Struct('<QQQII')  # start, end, uncompressed size, CRC, compression length
U64 = struct.Struct('<Q')
#: A message record's header and fixed fields (31 bytes), as a packed numpy record that builds
#: many at once.
MESSAGE_HEADER_FIELDS = [('opcode', 'u1'), ('length', '<u8'), ('channel', '<u2'),
                         ('sequence', '<u4'), ('log_time', '<u8'), ('publish_time', '<u8')]
FOOTER = struct.Struct('<QQI')  # summary start, summary offset start, summary CRC
FOOTER_LENGTH = 9 + FOOTER.size
OP_HEADER = int(Opcode.HEADER)
OP_FOOTER = int(Opcode.FOOTER)
OP_SCHEMA = int(Opcode.SCHEMA)
OP_CHANNEL = int(Opcode.CHANNEL)
OP_MESSAGE = int(Opcode.MESSAGE)
OP_CHUNK = int(Opcode.CHUNK)
OP_DATA_END = int(Opcode.DATA_END)
OP_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)
MESSAGE_HEADER = struct.Struct('<BQHIQQ')  # record header, then the fixed fields
INDEX_HEADER = struct.Struct('<BQHI')  # record header, channel id, length of the entries
#: Records MCAP allows inside a chunk besides messages; opcodes from 0x80 are private records,
#: which readers skip. Anything else inside a chunk means its bytes are not records.
CHUNK_RECORD_OPCODES = frozenset((OP_SCHEMA, OP_CHANNEL))
FIRST_PRIVATE_OPCODE = 0x80
LAST_DEFINED_OPCODE = int(Opcode.DATA_END)


class Corrupt(Exception):
    """A chunk cannot be trusted; the message says why."""


class Refused(Corrupt):
    """A chunk that may be intact but is not read: too large, or an unknown compression."""


def chunk_problem(offset: int, err: Corrupt) -> str:
    """Return the one-line problem of the chunk at byte ``offset``."""
    if isinstance(err, Refused):
        return f'chunk at byte {offset} {err}'
    return f'corrupt chunk at byte {offset} ({err}); the file is damaged'


def misplaced(opcode: int, at: int) -> str:
    """Say why a record of ``opcode`` at byte ``at`` of a chunk's records makes it corrupt."""
    if LAST_DEFINED_OPCODE < opcode < FIRST_PRIVATE_OPCODE or opcode == 0:
        return f'opcode 0x{opcode:02x} at byte {at} of its records, which MCAP does not define'
    return f'a {Opcode(opcode).name} record at byte {at} of its records, where MCAP allows none'
