# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_identify``: fit the bend angle and yoke phase to a log of the two shafts' encoders.

``ujoint_identify BAG --input-topic T --input-joint A --output-joint B [--output-topic T2]
[--start S] [--end E] [-o params.yaml] [--plot fit.png]``; the joint names may come from the
node's ``--params-file`` (``input_joint``, ``identify_output_joint``; repeated files merge in
order, later values winning, as ROS merges them).

Reads the log with :class:`ujoint_ros.bag.BagReader` (what ``ujoint_replay`` reads), decodes
``sensor_msgs/JointState`` with :mod:`ujoint_ros.cdr` and fits with
:func:`ujoint_ros.identify.identify` (see there for the law and the refusals).

- Both joints in one message (``--output-topic`` left out, or the same topic): each message
  gives one sample of both. On two topics, each output sample is paired with the input sample
  whose stamp is nearest, if it is within ``--stamp-tolerance`` (default 0.1 ms: a skew of
  ``dt`` shifts the output by ``omega dt``, which a 4096-count encoder at 2 rev/s sees from
  0.12 ms on); unpaired samples are left out and counted.
- Time is the header stamp (the log time when a message's stamp is zero); ``--start`` and
  ``--end`` are seconds from the first input sample.
- Speeds enter the fit when both joints carry one (``--no-velocity`` leaves them out).
- ``-o`` writes ``/**: ros__parameters: {shaft_angle, yoke_phase}``, which ``ujoint_node
  --params-file`` and ``ujoint_replay --params-file`` take as it is.

Exit status: 0 identified, 1 a problem with the log or data that cannot identify the joint
(one line on stderr), 2 a usage error.
"""

import argparse
import json
import math
from pathlib import Path
import sys
import time
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Set, Tuple, Union

import numpy as np

from ujoint_ros import cdr
from ujoint_ros.bag import (add_max_chunk_size_option, BagError, BagReader,
                            DEFAULT_MAX_CHUNK_SIZE)
from ujoint_ros.cli_args import error_reason
from ujoint_ros.identify import Identification, identify, IdentifyError, output_angle, wrap
from ujoint_ros.parameters import add_params_file_option, load_params_file

PROG = 'ujoint_identify'

#: Default largest difference (s) between the stamps of an input and an output sample paired
#: from two topics.
DEFAULT_STAMP_TOLERANCE = 1.0e-4


class LogError(Exception):
    """The log lacks what the fit needs; the message says what, on one line."""


def _joint_samples(reader: Any, topic: str, joints: Iterable[str]
                   ) -> Tuple[Dict[str, Tuple[np.ndarray, np.ndarray, np.ndarray]], int, Set[str]]:
    """
    Return ``{joint: (stamps_ns, positions, velocities)}`` of the messages on ``topic``.

    Velocities are NaN where a message has none for the joint. Also returns the count of
    messages that could not be decoded and the names seen.
    """
    found: Dict[str, Tuple[List[int], List[float], List[float]]] = {
        joint: ([], [], []) for joint in joints}
    bad = 0
    seen: Set[str] = set()
    for message in reader.messages([topic]):
        try:
            fields = cdr.decode_joint_state(message.data)
        except cdr.CdrError:
            bad += 1
            continue
        stamp = fields.sec * 1_000_000_000 + fields.nanosec or message.log_time
        names = fields.name
        seen.update(names)
        for joint in joints:
            if joint not in names:
                continue
            index = names.index(joint)
            if index >= len(fields.position):
                continue
            stamps, positions, velocities = found[joint]
            stamps.append(stamp)
            positions.append(fields.position[index])
            velocities.append(fields.velocity[index] if len(fields.velocity) == len(names)
                              else math.nan)
    arrays = {joint: (np.array(s, dtype=np.int64), np.array(p, dtype=float),
                      np.array(v, dtype=float)) for joint, (s, p, v) in found.items()}
    return arrays, bad, seen


def _missing(joint: str, topic: str, seen: Iterable[str]) -> str:
    have = ', '.join(sorted(seen)) or 'none'
    return f'joint {joint!r} is in no message on {topic} (joints seen there: {have})'


def load_samples(bag_path: Union[str, Path], input_topic: str, input_joint: str,
                 output_joint: str, output_topic: Optional[str] = None,
                 stamp_tolerance: float = DEFAULT_STAMP_TOLERANCE,
                 max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE) -> Tuple[Any, ...]:
    """
    Return ``(t, phi1, phi2, omega1, omega2, notes)`` read from the log at ``bag_path``.

    ``t`` (s from the first input sample), positions (rad), speeds (rad/s, NaN where absent);
    ``notes`` lines about what was left out. Raises :class:`LogError` or ``BagError``.
    """
    notes = []
    with BagReader(bag_path, max_chunk_size) as reader:
        topics = reader.topics()
        for topic in {input_topic, output_topic or input_topic}:
            if topic not in topics:
                have = ', '.join(sorted(topics)) or 'none'
                raise LogError(f'{bag_path}: no topic {topic} in the log (it has: {have})')
            if topics[topic].msgtype != 'sensor_msgs/msg/JointState':
                raise LogError(f'{bag_path}: {topic} holds {topics[topic].msgtype}, not '
                               'sensor_msgs/msg/JointState')
        same = output_topic is None or output_topic == input_topic
        if same:
            samples, bad, seen = _joint_samples(reader, input_topic, (input_joint, output_joint))
            stamps, phi1, omega1 = samples[input_joint]
            if stamps.size == 0:
                raise LogError(_missing(input_joint, input_topic, seen))
            out_stamps, phi2, omega2 = samples[output_joint]
            if out_stamps.size == 0:
                raise LogError(_missing(output_joint, input_topic, seen))
            if out_stamps.size != stamps.size or np.any(out_stamps != stamps):
                # Messages that carry one of the two joints only: pair them by stamp.
                same = False
        else:
            samples, bad, seen = _joint_samples(reader, input_topic, (input_joint,))
            stamps, phi1, omega1 = samples[input_joint]
            if stamps.size == 0:
                raise LogError(_missing(input_joint, input_topic, seen))
            # Here output_topic is given (not same); mypy does not follow that (the ignores).
            samples, bad_out, seen = _joint_samples(
                reader, output_topic, (output_joint,))  # type: ignore[arg-type]
            bad += bad_out
            out_stamps, phi2, omega2 = samples[output_joint]
            if out_stamps.size == 0:
                raise LogError(
                    _missing(output_joint, output_topic, seen))  # type: ignore[arg-type]
    if bad:
        notes.append(f'{bad} messages could not be decoded and were left out')
    origin = int(stamps.min())
    if not same:
        order = np.argsort(stamps, kind='stable')
        stamps, phi1, omega1 = stamps[order], phi1[order], omega1[order]
        index = np.clip(np.searchsorted(stamps, out_stamps), 1, stamps.size - 1)
        before = index - 1
        closer_before = (np.abs(stamps[before] - out_stamps)
                         <= np.abs(stamps[index] - out_stamps))
        nearest = np.where(closer_before, before, index)
        paired = np.abs(stamps[nearest] - out_stamps) <= stamp_tolerance * 1e9
        if np.count_nonzero(~paired):
            notes.append(f'{np.count_nonzero(~paired)} of {out_stamps.size} output samples had '
                         f'no input sample within {stamp_tolerance * 1e3:g} ms and were left out')
        nearest = nearest[paired]
        stamps, phi1, omega1 = stamps[nearest], phi1[nearest], omega1[nearest]
        phi2, omega2 = phi2[paired], omega2[paired]
    t = (stamps - origin) * 1e-9
    return t, phi1, phi2, omega1, omega2, notes


def write_params(path: Union[str, Path], result: Identification, input_joint: str,
                 input_topic: str, source: Union[str, Path]) -> None:
    """
    Write a ``ros__parameters`` file that ``ujoint_node`` and ``ujoint_replay`` take as it is.

    ``shaft_angle`` and ``yoke_phase`` as identified, and ``input_joint``: without it a node or
    a replay given the log's multi-joint messages (motor and wheel in one JointState) drops
    every one as ``not_single_joint`` and answers nothing. The input topic is no parameter of
    the node (it is a remap, or the replay's ``--input-topic``): a comment names it.
    """
    text = (
        f'# Identified by {PROG} from {input_topic} of {source}: a = '
        f'{math.degrees(result.shaft_angle):.4f} deg +- '
        f'{math.degrees(result.shaft_angle_sigma):.4f}, beta = '
        f'{math.degrees(result.yoke_phase):.4f} deg +- '
        f'{math.degrees(result.yoke_phase_sigma):.4f} (1 sigma; beta modulo 180 deg).\n'
        f'# Input shaft: joint {input_joint} on {input_topic} (ujoint_replay --input-topic '
        f'{input_topic}; ujoint_node -r input_joint_states:={input_topic}).\n'
        '/**:\n'
        '  ros__parameters:\n'
        f'    shaft_angle: {result.shaft_angle!r}\n'
        f'    yoke_phase: {result.yoke_phase!r}\n'
        f'    input_joint: {json.dumps(input_joint)}\n')
    Path(path).write_text(text, encoding='utf-8')


def plot_fit(path: Union[str, Path], phi1: np.ndarray, phi2: np.ndarray,
             result: Identification) -> None:
    """Draw the measured and fitted output-minus-input angle (deg) over the input angle."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    measured = wrap(result.output_sign * (phi2 - result.output_offset) - phi1)
    input_deg = np.degrees(np.mod(phi1, 2.0 * math.pi))
    grid = np.linspace(0.0, 2.0 * math.pi, 721)
    fitted = output_angle(grid, result.shaft_angle, result.yoke_phase) - grid
    figure, axes = pyplot.subplots(figsize=(8, 4.5), layout='constrained')
    axes.plot(input_deg, np.degrees(measured), '.', markersize=1.5, alpha=0.4,
              label='measured')
    axes.plot(np.degrees(grid), np.degrees(fitted), '-', color='C3', linewidth=1.5,
              label=f'fit: a = {math.degrees(result.shaft_angle):.3f} deg, beta = '
                    f'{math.degrees(result.yoke_phase):.3f} deg')
    axes.set_xlabel('input angle phi1 mod 360 (deg)')
    axes.set_ylabel('output - input, phi2 - phi1 (deg)')
    axes.set_xlim(0.0, 360.0)
    axes.grid(True, alpha=0.3)
    axes.legend(loc='upper center')
    figure.savefig(path, dpi=110)
    pyplot.close(figure)


def seconds_at_least_zero(text: str) -> float:
    """
    Parse a ``--stamp-tolerance``: a finite number of seconds, >= 0.

    Raises ``argparse.ArgumentTypeError`` (a usage error naming the flag, exit 2): a negative
    tolerance pairs no sample at all, and the fit would then refuse "too few samples: 0".
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number of seconds, got {text!r}') from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite number >= 0, got {text!r}')
    return value


def build_parser() -> argparse.ArgumentParser:
    """Return the argparse parser of ``ujoint_identify``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Identify the bend angle and yoke phase of a Cardan joint from a log of '
                    "its input and output shafts' positions.")
    parser.add_argument('bag', type=Path, help='the log: a .mcap file or a rosbag2 directory')
    parser.add_argument('--input-topic', required=True, help='JointState topic of the input')
    parser.add_argument('--input-joint',
                        help='joint name of the input shaft (default: input_joint of the '
                             '--params-file)')
    parser.add_argument('--output-joint',
                        help='joint name of the output shaft (default: identify_output_joint '
                             'of the --params-file)')
    add_params_file_option(parser, "the node's ros__parameters YAML, for the joint names left "
                                   'out')
    parser.add_argument('--output-topic',
                        help='JointState topic of the output (default: the input topic)')
    parser.add_argument('--start', type=float, default=None,
                        help='first second to fit, from the first input sample')
    parser.add_argument('--end', type=float, default=None,
                        help='last second to fit, from the first input sample')
    parser.add_argument('--stamp-tolerance', type=seconds_at_least_zero,
                        default=DEFAULT_STAMP_TOLERANCE,
                        help='largest stamp difference (s) of an input and output sample paired '
                             'from two topics (default: %(default)g)')
    parser.add_argument('--counts', type=int, default=None,
                        help='encoder counts per turn (default: found from the data; 0 for '
                             'unquantized positions)')
    parser.add_argument('--no-velocity', action='store_true',
                        help='fit the positions only, even where the messages carry speeds')
    parser.add_argument('-o', '--output', type=Path,
                        help='write shaft_angle and yoke_phase to this parameters YAML')
    parser.add_argument('--plot', type=Path, help='draw the fit into this image (png, svg)')
    add_max_chunk_size_option(parser, 'log')
    return parser


#: The joint options and the node parameter each defaults to.
JOINT_PARAMETERS = (('input_joint', '--input-joint', 'input_joint'),
                    ('output_joint', '--output-joint', 'identify_output_joint'))


def joints_from_params(args: argparse.Namespace) -> str:
    """
    Fill ``args.input_joint`` and ``args.output_joint`` left out from ``args.params_file``.

    The files merge in order, later values winning (:func:`ujoint_ros.parameters.
    load_params_file`, as ``ujoint_replay`` and the node read them). Returns the option still
    missing ('' if none); raises ValueError naming a file that cannot be read.
    """
    values = load_params_file(args.params_file) if args.params_file else {}
    for attribute, option, parameter in JOINT_PARAMETERS:
        if not getattr(args, attribute):
            setattr(args, attribute, values.get(parameter) or None)
        if not getattr(args, attribute):
            return option
    return ''


def run(args: argparse.Namespace) -> Tuple[Identification, List[str], Tuple[Any, Any]]:
    """Identify from parsed ``args``; return the result. Raises LogError, BagError, ..."""
    t, phi1, phi2, omega1, omega2, notes = load_samples(
        args.bag, args.input_topic, args.input_joint, args.output_joint, args.output_topic,
        args.stamp_tolerance, args.max_chunk_size)
    keep = np.ones(t.size, dtype=bool)
    if args.start is not None:
        keep &= t >= args.start
    if args.end is not None:
        keep &= t <= args.end
    phi1, phi2, omega1, omega2 = phi1[keep], phi2[keep], omega1[keep], omega2[keep]
    with_speeds = (not args.no_velocity and phi1.size > 0
                   and np.all(np.isfinite(omega1)) and np.all(np.isfinite(omega2)))
    resolution = None
    if args.counts is not None:
        resolution = 2.0 * math.pi / args.counts if args.counts > 0 else 0.0
    result = identify(phi1, phi2, omega1 if with_speeds else None,
                      omega2 if with_speeds else None, resolution=resolution)
    return result, notes, (phi1, phi2)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``ujoint_identify``; return 0, 1 when the log cannot identify the joint, 2 usage."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:
        return done.code if isinstance(done.code, int) else 0
    if args.counts is not None and args.counts < 0:
        print(f'{PROG}: --counts must be >= 0; got {args.counts}', file=sys.stderr)
        return 2
    if args.start is not None and args.end is not None and args.start > args.end:
        # The window would be empty, and the fit refuse it as "too few samples: 0".
        parser.print_usage(sys.stderr)
        print(f'{PROG}: error: argument --start: {args.start:g} is after --end {args.end:g}',
              file=sys.stderr)
        return 2
    try:
        missing = joints_from_params(args)
    except ValueError as error:   # a params file that cannot be read: it names the file
        print(f'{PROG}: {" ".join(str(error).split())}', file=sys.stderr)
        return 1
    if missing:
        parser.print_usage(sys.stderr)
        print(f'{PROG}: error: {missing} is required (or its parameter in a --params-file)',
              file=sys.stderr)
        return 2
    started = time.perf_counter()
    try:
        result, notes, (phi1, phi2) = run(args)
    except (LogError, BagError, IdentifyError) as error:
        print(f'{PROG}: {" ".join(str(error).split())}', file=sys.stderr)
        return 1
    for note in notes:
        print(f'note: {note}')
    print(result.report())
    print(f'fitted in {time.perf_counter() - started:.2f} s')
    writers: Tuple[Tuple[Optional[Path], Callable[[Path], None]], ...] = (
        (args.output, lambda path: write_params(path, result, args.input_joint,
                                                args.input_topic, args.bag)),
        (args.plot, lambda path: plot_fit(path, phi1, phi2, result)))
    for path, write in writers:
        if path is None:
            continue
        try:
            write(path)
        except (OSError, ValueError) as error:
            print(f'{PROG}: {path}: cannot write it: {error_reason(error)}', file=sys.stderr)
            return 1
        print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
