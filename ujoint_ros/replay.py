# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay``: the joint's outputs for recorded bags, offline and faster than real time.

The command line only: it parses the options, runs one log through the engine
(:func:`ujoint_ros.replay_engine.replay`) or many through :mod:`ujoint_ros.replay_many`, and
prints or writes the summary (:mod:`ujoint_ros.replay_summary`). What a replay computes and
writes is said in :mod:`ujoint_ros.replay_engine`. Exit status: 0; 1 for a problem with a file
(one line naming it; a damaged input keeps the outputs of what came before the damage, an input
of which nothing is answered leaves no output); 2 for a usage error; 130 when interrupted.

:func:`replay_file` (the engine's, importable from here as before) replays one log as a function
returning a plain dict: ``client.map(replay_file, paths)`` runs a fleet on Dask.
"""

import argparse
import os
from pathlib import Path
import sys
import time
from typing import Any, Dict, Optional, Sequence

from ujoint_ros import replay_many
from ujoint_ros.bag import BagError, DEFAULT_CHUNK_SIZE
from ujoint_ros.cli_args import add_max_chunk_size_option
from ujoint_ros.parameters import add_params_file_option
from ujoint_ros.replay_engine import (COMPRESSIONS, default_output_path, failed_summary,
                                      FORMATS, one_line, replay, replay_file, ReplayError,
                                      ReplaySettings)
from ujoint_ros.replay_summary import INTERRUPTED, PROG, summary_format, table, write_summary
from ujoint_ros.topics import normalize_namespace

#: Exit status of an interrupted replay (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130
#: The engine's function of one log, named here too: ``ujoint_ros.replay.replay_file``.
__all__ = ['build_parser', 'main', 'replay_file']


# -- command line ------------------------------------------------------------------------------

def _namespace_argument(text: str) -> str:
    try:
        return normalize_namespace(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f'{text!r} is not a positive integer')
    return value


def build_parser() -> argparse.ArgumentParser:
    """Return the argparse parser of ``ujoint_replay``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Compute offline, from a recorded bag, the outputs ujoint_node would have '
                    'published for its JointState input, and write them to a new MCAP bag '
                    '(or, with --format parquet, a table of one row per answered input). '
                    'Exit 1, with one line saying why and no output file, if no input is '
                    'answered (for one, input_joint names no joint of the input).')
    parser.add_argument('input', type=Path, nargs='+', metavar='LOG',
                        help='the recorded bags: .mcap files, rosbag2 directories, or folders '
                             'holding them (each .mcap and rosbag2 directory directly in it, '
                             'outputs *_ujoint.mcap skipped)')
    parser.add_argument('-o', '--output', type=Path,
                        help='the .mcap (.parquet) to write, for one log (default: <input '
                             'stem>_ujoint.mcap beside the input, or in --output-dir)')
    parser.add_argument('--output-dir', type=Path,
                        help='write each output, <input stem>_ujoint.mcap (.parquet), into this '
                             'directory (made, with its parents, if missing)')
    parser.add_argument('-j', '--jobs', type=_positive_int, default=os.cpu_count() or 1,
                        help='worker processes for many logs (default: the number of CPUs, '
                             f'{os.cpu_count() or 1} here)')
    parser.add_argument('--dask', metavar='ADDRESS',
                        help='replay the logs on the Dask cluster whose scheduler is at '
                             'ADDRESS (e.g. tcp://127.0.0.1:8786) instead of in -j worker '
                             'processes; the paths must be the same on every worker')
    parser.add_argument('--summary', type=Path, metavar='FILE',
                        help='also write the summary, one row per log, to FILE (.csv or .json)')
    parser.add_argument('--format', choices=FORMATS, default=FORMATS[0], dest='output_format',
                        help="the output: the node's messages as an MCAP bag, or a Parquet "
                             'table of one row per answered input, <input stem>_ujoint.parquet '
                             '(default: %(default)s)')
    parser.add_argument('--compression', choices=COMPRESSIONS, default=COMPRESSIONS[0],
                        help='chunk compression of the output, or column compression of the '
                             'table (default: %(default)s)')
    parser.add_argument('--chunk-size', type=_positive_int, default=DEFAULT_CHUNK_SIZE,
                        metavar='BYTES',
                        help='uncompressed chunk size of the output (default: %(default)s, '
                             "rosbag2's)")
    add_params_file_option(parser, "ros__parameters YAML of the node (default: the package's "
                                   'config/ujoint.yaml)')
    parser.add_argument('--input-topic',
                        help='the input JointState topic (default: the only JointState topic, '
                             'else /input_joint_states, else /joint_states)')
    parser.add_argument('--namespace', default='', type=_namespace_argument,
                        help='namespace of the node whose outputs are written, e.g. /rear_axle '
                             '(default: none)')
    parser.add_argument('--copy-input', action='store_true',
                        help='copy every topic of the input bag into the output too')
    parser.add_argument('--force', action='store_true',
                        help='replace the output if it exists (never the input)')
    parser.add_argument('--quiet', action='store_true',
                        help='print neither the progress bar nor the summary')
    add_max_chunk_size_option(parser, 'input')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``ujoint_replay``; return 0, 1 for a problem with a file, 2 for a usage error."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:   # --help, or a usage error argparse has printed
        return done.code if isinstance(done.code, int) else 0
    if args.summary is not None:
        try:
            summary_format(args.summary)
        except ValueError as error:
            return _usage_error(parser, str(error))
    if args.output_dir is not None:
        try:   # made with its parents when missing, as ros2 bag record -o does
            args.output_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:   # a file of that name, or no permission
            print(f'{PROG}: {args.output_dir}: cannot make the directory (--output-dir): '
                  f'{error.strerror or error}', file=sys.stderr)
            return 1
    if args.output_format != 'mcap' and args.copy_input:
        return _usage_error(parser, f'--copy-input writes into an MCAP; not with --format '
                                    f'{args.output_format}')
    if len(args.input) > 1 or replay_many.is_folder_of_logs(args.input[0]) or args.dask:
        if args.output is not None:
            return _usage_error(parser, '-o/--output names the output of one log; with many '
                                        'use --output-dir')
        return _main_many(args)
    output = args.output
    if output is None and args.output_dir is not None:
        output = args.output_dir / default_output_path(args.input[0], args.output_format).name
    settings = ReplaySettings(
        input_path=args.input[0], output_path=output, params_file=args.params_file,
        input_topic=args.input_topic, namespace=args.namespace, copy_input=args.copy_input,
        force=args.force, progress=not args.quiet and sys.stderr.isatty(),
        compression=args.compression, chunk_size=args.chunk_size,
        max_chunk_size=args.max_chunk_size, output_format=args.output_format)
    started = time.monotonic()
    try:
        summary = replay(settings)
    except (ReplayError, BagError) as error:
        print(f'{PROG}: {one_line(error)}', file=sys.stderr)
        if args.summary is not None:
            write_summary(args.summary, [failed_summary(
                settings, one_line(error), time.monotonic() - started)])
        return 1
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED
    if args.summary is not None:
        write_summary(args.summary, [summary.as_dict()])
    if not args.quiet:
        print(summary.report())
    if summary.error is not None:
        print(f'{PROG}: {one_line(summary.error)}', file=sys.stderr)
        return EXIT_INTERRUPTED if summary.error == INTERRUPTED else 1
    return 0


def _usage_error(parser: argparse.ArgumentParser, text: str) -> int:
    parser.print_usage(sys.stderr)
    print(f'{PROG}: error: {text}', file=sys.stderr)
    return 2


def _main_many(args: argparse.Namespace) -> int:
    """Replay many logs (``main`` with several LOGs or a folder); return the exit status."""
    logs = replay_many.expand_logs(args.input)
    try:
        outputs = replay_many.output_paths(logs, args.output_dir, args.output_format)
    except ValueError as error:
        print(f'{PROG}: {error}', file=sys.stderr)
        return 1
    options: Dict[str, Any] = {
        'params': args.params_file, 'input_topic': args.input_topic,
        'namespace': args.namespace, 'copy_input': args.copy_input,
        'force': args.force, 'compression': args.compression,
        'chunk_size': args.chunk_size, 'max_chunk_size': args.max_chunk_size,
        'output_format': args.output_format}
    started = time.monotonic()
    if args.dask:
        from ujoint_ros import replay_dask   # distributed is imported for --dask only
        try:
            with replay_dask.connect(args.dask) as client:
                where = (f'on the Dask cluster at {args.dask} '
                         f'({replay_dask.workers(client)} workers)')
                rows, interrupted = replay_dask.replay_on_cluster(args.dask, logs, outputs,
                                                                  options, client=client)
        except replay_dask.ClusterError as error:
            print(f'{PROG}: {error}', file=sys.stderr)
            return 1
    else:
        where = f'with {min(args.jobs, len(logs))} worker processes'
        rows, interrupted = replay_many.replay_many(logs, outputs, options, args.jobs)
    elapsed = time.monotonic() - started
    if args.summary is not None:
        write_summary(args.summary, rows)
    if not args.quiet:
        print(table(rows))
        print(f'{PROG}: {len(rows)} logs in {elapsed:.2f} s {where}')
    failed = [row for row in rows if row['status'] in ('failed', 'damaged')]
    for row in failed:
        print(f'{PROG}: {row["error"]}', file=sys.stderr)
    if interrupted:
        print(f'{PROG}: interrupted; every output written is complete', file=sys.stderr)
        return EXIT_INTERRUPTED
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
