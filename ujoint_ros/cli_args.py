# SPDX-License-Identifier: Apache-2.0
"""
Command-line helpers shared by the executables.

``--help`` wherever it stands beside ``--ros-args`` (every node), the options of the
commands that read logs (replay, plot, identify), and the reason a file could not be written.
"""

import argparse
import os
import re
import sys
from typing import Sequence

from ujoint_ros.bag.storage import DEFAULT_MAX_CHUNK_SIZE


def chunk_size_argument(text: str) -> int:
    """
    Parse a size for ``--max-chunk-size``: bytes, or a number with K, M or G (KiB, MiB, GiB).

    Raises ``argparse.ArgumentTypeError`` (a usage error on a command line) with the reason.
    """
    match = re.fullmatch(r'\s*(\d+)\s*([kKmMgG]?)i?[bB]?\s*', text)
    if match is None or int(match.group(1)) < 1:
        raise argparse.ArgumentTypeError(f'expected a positive size such as 268435456, 256M '
                                         f'or 1G, got {text!r}')
    return int(match.group(1)) << {'': 0, 'k': 10, 'm': 20, 'g': 30}[match.group(2).lower()]


def add_max_chunk_size_option(parser: argparse.ArgumentParser, what: str = 'log') -> None:
    """Add ``--max-chunk-size`` to an argparse ``parser`` of a command that reads a ``what``."""
    parser.add_argument('--max-chunk-size', type=chunk_size_argument, metavar='SIZE',
                        default=DEFAULT_MAX_CHUNK_SIZE,
                        help=f'largest uncompressed chunk of the {what} to read, bytes or with '
                             f'K, M, G (default: {DEFAULT_MAX_CHUNK_SIZE >> 20}M); larger ones '
                             'are refused')


def print_to_a_reader(text: str) -> None:
    """
    Print ``text`` to stdout; when the reader has gone (``--help | head``), drop the rest quietly.

    Python ignores SIGPIPE, so a write into a pipe whose reader exited raises BrokenPipeError,
    and the flush at exit raises it once more; as Python's documentation of SIGPIPE advises,
    stdout then goes to /dev/null. The exit code stays the caller's.
    """
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def wants_help(argv: Sequence[str]) -> bool:
    """Return whether ``argv`` (``sys.argv`` style) asks for ``--help`` or ``-h``, anywhere."""
    # rcl knows no --help among --ros-args (it refused it: "cannot start: ['--help']"), and
    # none of its own options is spelt -h or --help, so either is the user's, wherever it is.
    return any(word in ('--help', '-h') for word in argv[1:])


def error_reason(error: BaseException) -> str:
    """
    Return why a file operation failed, on one line, for the user of a command line.

    An OSError gives the system's words (``No such file or directory``), not Python's
    ``[Errno 2] No such file or directory: 'x'``; the message names the file itself. Any other
    error gives its message, its lines joined.
    """
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    return ' '.join(str(error).split())
