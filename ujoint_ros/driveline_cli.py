# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_driveline``: check a driveline design, or replay a log through the whole driveline.

``ujoint_driveline check FILE --speed 3000rpm [--plot p.png]`` prints, from the exact model
(no small-angle formula), per joint its bend ``a_i``, yoke phase ``beta_i`` and velocity
non-uniformity ``U_i = tan a_i sin a_i`` (the swing of a single joint's speed ratio,
``1/cos a - cos a``); the end shaft's speed ratio over one input turn at constant input speed
(min, max; its swing is the resultant ``U``); the peak torsional excitation (the end shaft's
angular acceleration) and inertial excitation (each intermediate shaft's), each against a limit,
each line saying within or over; and the phasing of the intermediate shafts that makes the end
shaft's swing smallest, found by search on the exact model, with the swing it leaves.

``ujoint_driveline replay LOG -o OUT.mcap --driveline FILE`` runs ``ujoint_driveline_node``'s
input rules, estimator and chain on every input of a log and writes every output topic, stamped
and timed as the inputs.
"""

import argparse
import math
from pathlib import Path
import re
import sys
from typing import Any, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ujoint_ros import cdr, model
from ujoint_ros.cli_args import error_reason
from ujoint_ros.driveline import Driveline, DrivelineError

#: Angles and ratios: float arrays (float64, or what numpy's products of them give).
Floats = NDArray[np.floating[Any]]

#: Rules of practice (Spicer, Dana, Elbe) the check holds a driveline to, by default.
MIN_OPERATING_ANGLE_DEG = 0.5
MAX_ANGLE_DIFFERENCE_DEG = 1.0
MAX_NON_UNIFORMITY = 0.0027
MAX_TORSIONAL_EXCITATION = 300.0
MAX_INERTIAL_EXCITATION = 1000.0
#: Samples of one input turn (the ratio repeats every half turn) at which the model is evaluated.
TURN_SAMPLES = 4096
#: Grid of the phasing search per intermediate shaft over [0, pi) (pins are lines).
PHASING_GRID = 72

_SPEED = re.compile(r'^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(rpm|rad/s|hz|rps)?\s*$',
                    re.IGNORECASE)
_TO_RAD_S = {'rpm': 2.0 * math.pi / 60.0, 'rad/s': 1.0, 'hz': 2.0 * math.pi,
             'rps': 2.0 * math.pi, None: 1.0}


def speed_argument(text: str) -> float:
    """Return a speed given as '3000rpm', '314rad/s', '50Hz' or '50rps' (bare: rad/s) in rad/s."""
    match = _SPEED.match(text)
    if match is None:
        raise argparse.ArgumentTypeError(
            f'{text!r} is no speed: give a number with rpm, rad/s, Hz or rps (bare: rad/s)')
    value = float(match.group(1)) * _TO_RAD_S[(match.group(2) or '').lower() or None]
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'the speed must be above 0; got {text!r}')
    return value


def turn(samples: int = TURN_SAMPLES) -> Floats:
    """Return ``samples`` input angles (rad) over one turn, [0, 2 pi)."""
    return np.arange(samples) * (2.0 * math.pi / samples)


def end_ratio(line: Driveline, phi1: Floats) -> Floats:
    """Return the end shaft's speed over the input's, at the angles ``phi1``."""
    return line.solve(phi1, 1.0).speed[..., -1]


def swing(line: Driveline, phi1: Floats) -> float:
    """Return max - min of the end shaft's speed ratio over ``phi1``: the resultant U."""
    ratio = end_ratio(line, phi1)
    return float(ratio.max() - ratio.min())


def end_ratio_with(line: Driveline, phasing: ArrayLike, phi1: Floats
                   ) -> Floats:
    """
    Return the end shaft's speed ratio for many phasings at once, shape ``(..., len(phi1))``.

    ``phasing`` shape ``(..., joints - 1)`` (rad). Each joint is the model's own
    (:func:`ujoint_ros.model.solve`, its yoke phase an array); the ratio is the product of the
    joints' speed ratios along the chain.
    """
    betas = line.yoke_phases_with(phasing)[..., None, :]
    # Arrays: model.solve of arrays gives arrays.
    angle: Any = np.broadcast_to(phi1, betas.shape[:-2] + np.shape(phi1))
    speed: Any = np.ones(angle.shape)
    for i, bend in enumerate(line.bends):
        s = model.solve(bend, betas[..., i], (0.0, 0.0, 0.0), angle, speed)
        angle, speed = s.output_angle, s.output_speed
    return speed  # type: ignore[no-any-return]  # an array, as said above


def best_phasing(line: Driveline, grid: int = PHASING_GRID, progress: bool = True
                 ) -> tuple[tuple[float, ...], float]:
    """
    Return ``(phasing, swing)``: the intermediate shafts' phasings that leave the least swing.

    Exact model, searched: a grid over [0, pi) per shaft (all combinations for up to two
    intermediate shafts, shaft by shaft in rounds for more), then Nelder-Mead from the best
    grid points, the swing taken over :data:`TURN_SAMPLES` samples of a half turn.
    """
    from scipy.optimize import minimize
    from tqdm import tqdm
    count = len(line.phasing)
    if count == 0:
        return (), swing(line, turn())
    coarse = np.arange(128) * (math.pi / 128)   # the ratio repeats every half turn
    fine = np.arange(TURN_SAMPLES // 2) * (math.pi / (TURN_SAMPLES // 2))
    values = np.arange(grid) * (math.pi / grid)

    def swings(phasings: ArrayLike, phi1: Floats) -> Floats:
        ratio = end_ratio_with(line, phasings, phi1)
        spread: Floats = ratio.max(axis=-1) - ratio.min(axis=-1)
        return spread

    tried: list[tuple[float, tuple[float, ...]]] = []
    if count <= 2:
        candidates = np.array(np.meshgrid(*([values] * count), indexing='ij')).reshape(count, -1).T
        batches = np.array_split(candidates, max(1, len(candidates) // 256))
        for batch in tqdm(batches, desc='phasing search', unit='batch', disable=not progress,
                          leave=False):
            tried += zip(swings(batch, coarse).tolist(), map(tuple, batch))
    else:
        current = np.array(line.phasing)
        for _ in tqdm(range(3), desc='phasing search (rounds)', disable=not progress,
                      leave=False):
            for k in range(count):
                candidates = np.repeat(current[None, :], grid, axis=0)
                candidates[:, k] = values
                current = candidates[int(np.argmin(swings(candidates, coarse)))]
            tried.append((float(swings(current, coarse)), tuple(current)))
    tried.sort()
    best: Optional[tuple[tuple[float, ...], float]] = None
    for _, start in tried[:4]:
        result = minimize(lambda p: float(swings(p, fine)), np.array(start),
                          method='Nelder-Mead',
                          options={'xatol': 1e-9, 'fatol': 1e-15, 'maxiter': 4000})
        if best is None or result.fun < best[1]:
            best = (tuple(float(v) % math.pi for v in result.x), float(result.fun))
    return best  # type: ignore[return-value]  # count > 0: at least one start was tried


def verdict(value: float, limit: float, above: bool = False) -> str:
    """Return 'within' or 'over' (below the limit: ``above=True`` means at least ``limit``)."""
    ok = value >= limit if above else value <= limit
    return 'within' if ok else 'over'


def check_lines(line: Driveline, speed: float, limits: argparse.Namespace,
                best: Optional[tuple[Sequence[float], float]] = None) -> list[str]:
    """
    Return the check's report, one line a finding, for ``line`` at input speed ``speed`` (rad/s).

    ``limits`` a namespace with min_angle, max_angle_difference (deg), max_non_uniformity,
    max_torsional, max_inertial (rad/s^2); ``best`` :func:`best_phasing`'s result or None.
    """
    phi1 = turn()
    s = line.solve(phi1, speed, 0.0)
    ratio = s.speed[:, -1] / speed
    resultant = float(ratio.max() - ratio.min())
    out = [f'driveline {line.source or "(given)"}: {len(line.joints)} joints, '
           f'{line.shaft_count} shafts, frame {line.frame}, phasing '
           f'[{", ".join(f"{math.degrees(p):.2f}" for p in line.phasing)}] deg; input speed '
           f'{speed:.3f} rad/s ({speed * 60 / (2 * math.pi):.0f} rpm)']
    for i, (a, b) in enumerate(zip(line.bends, line.yoke_phases)):
        u = math.tan(a) * math.sin(a)
        out.append(f'joint {i + 1}: a = {math.degrees(a):.4f} deg ({a:.6f} rad), beta = '
                   f'{math.degrees(b):.4f} deg ({b:.6f} rad), U = tan a sin a = {u:.6f}; '
                   f'operating angle >= {limits.min_angle:g} deg: '
                   f'{verdict(math.degrees(a), limits.min_angle, above=True)}')
    for k in range(1, len(line.joints)):
        difference = abs(math.degrees(line.bends[k] - line.bends[k - 1]))
        out.append(f"shaft {k + 1}: its ends' angles differ by {difference:.4f} deg (limit "
                   f'{limits.max_angle_difference:g} deg): '
                   f'{verdict(difference, limits.max_angle_difference)}')
    out.append(f'end shaft speed ratio over one input turn: min {ratio.min():.6f}, max '
               f'{ratio.max():.6f}; resultant U = max - min = {resultant:.6f} (limit '
               f'{limits.max_non_uniformity:g}): {verdict(resultant, limits.max_non_uniformity)}')
    torsional = float(np.abs(s.acceleration[:, -1]).max())
    out.append(f'torsional excitation (end shaft acceleration): peak {torsional:.1f} rad/s^2 '
               f'(limit {limits.max_torsional:g}): {verdict(torsional, limits.max_torsional)}')
    for k in range(1, len(line.joints)):
        inertial = float(np.abs(s.acceleration[:, k]).max())
        out.append(f'inertial excitation shaft {k + 1}: peak {inertial:.1f} rad/s^2 (limit '
                   f'{limits.max_inertial:g}): {verdict(inertial, limits.max_inertial)}')
    if best is not None:
        phasing, least = best
        shafts = ', '.join(f'shaft {k + 2} {math.degrees(p):.3f} deg ({p:.6f} rad)'
                           for k, p in enumerate(phasing))
        out.append(f'best phasing (exact search, modulo 180 deg): {shafts or "none to phase"}; '
                   f'it leaves a swing (resultant U) of {least:.3g} '
                   f'({verdict(least, limits.max_non_uniformity)}), '
                   f'torsional excitation {least_torsional(line, phasing, speed):.1f} rad/s^2')
    return out


def least_torsional(line: Driveline, phasing: Sequence[float], speed: float) -> float:
    """Return the end shaft's peak acceleration (rad/s^2) with ``phasing`` at ``speed``."""
    s = line.with_phasing(phasing).solve(turn(), speed, 0.0)
    return float(np.abs(s.acceleration[:, -1]).max())


def plot(line: Driveline, phasing: Sequence[float], path: Union[str, Path]) -> None:
    """Draw the end shaft's speed ratio over one input turn, as described and as phased best."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    phi1 = turn(2048)
    figure, axes = plt.subplots(figsize=(8, 4.5))
    axes.plot(np.degrees(phi1), end_ratio(line, phi1), label='as described, phasing ['
              + ', '.join(f'{math.degrees(p):.1f}' for p in line.phasing) + '] deg')
    axes.plot(np.degrees(phi1), end_ratio(line.with_phasing(phasing), phi1),
              label='phased best, [' + ', '.join(f'{math.degrees(p):.1f}' for p in phasing)
              + '] deg')
    axes.set_xlabel('input shaft angle (deg)')
    axes.set_ylabel('end shaft speed / input speed')
    axes.set_xlim(0.0, 360.0)
    axes.set_title(f'{Path(line.source).name if line.source else "driveline"}: '
                   f'{len(line.joints)} joints')
    axes.grid(True, alpha=0.3)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def run_check(arguments: argparse.Namespace) -> int:
    """Run ``check``: print the report (exit 0), or one line naming a bad file (exit 1)."""
    try:
        line = Driveline.from_file(arguments.file)
    except DrivelineError as error:
        print(f'ujoint_driveline check: {error}', file=sys.stderr)
        return 1
    best = best_phasing(line, progress=not arguments.quiet)
    for text in check_lines(line, arguments.speed, arguments, best):
        print(text)
    if arguments.plot:
        try:
            plot(line, best[0], arguments.plot)
        except (OSError, ValueError) as error:   # no such directory, a suffix of no format
            print(f'ujoint_driveline check: {arguments.plot}: cannot write it: '
                  f'{error_reason(error)}', file=sys.stderr)
            return 1
        print(f'plot: {arguments.plot}')
    return 0


def run_replay(arguments: argparse.Namespace) -> int:
    """Run ``replay``: every input of the log through the driveline, into an MCAP."""
    from tqdm import tqdm
    from ujoint_ros.bag import BagError, BagReader, BagWriter
    from ujoint_ros.driveline_outputs import DrivelineOutputs
    from ujoint_ros.driveline_parameters import defaults, load_params_file
    from ujoint_ros.pipeline import DROP_MALFORMED
    from ujoint_ros.replay_engine import check_output_path, ReplayError
    try:
        values = (load_params_file(arguments.params_file) if arguments.params_file
                  else defaults())
        values['driveline_file'] = str(arguments.driveline)
        outputs = DrivelineOutputs(values)
    except ValueError as error:
        print(f'ujoint_driveline replay: {error}', file=sys.stderr)
        return 1
    topic = arguments.input_topic
    try:
        # Before the writer is opened: its own refusal tells a Python caller to pass
        # overwrite=True, and this command line's user needs --force.
        check_output_path(arguments.output, arguments.log, arguments.force)
    except ReplayError as error:
        print(f'ujoint_driveline replay: {error}', file=sys.stderr)
        return 1
    try:
        with BagReader(arguments.log) as bag:
            if topic is None:
                joint_topics = [name for name, info in bag.topics().items()
                                if info.msgtype == 'sensor_msgs/msg/JointState']
                if len(joint_topics) != 1:
                    raise BagError(arguments.log, 'give --input-topic: its JointState topics are '
                                   f'{sorted(joint_topics) or "none"}')
                topic = joint_topics[0]
            count = bag.topics()[topic].message_count if topic in bag.topics() else 0
            messages = bag.messages([topic])
            with BagWriter(arguments.output, overwrite=arguments.force) as writer:
                prefix = arguments.output_namespace.rstrip('/')
                ids = [writer.add_topic(f'{prefix}/{name}', msgtype, depth=1000)
                       for name, msgtype in outputs.topics]
                written = 0
                for message in tqdm(messages, total=count, unit='msg', disable=arguments.quiet,
                                    desc='replay'):
                    try:
                        layout, sec, nanosec, fields = cdr.read_joint_state(message.data)
                    except cdr.CdrError:
                        outputs.pipeline.drop(DROP_MALFORMED)
                        continue
                    out = outputs.process_read(layout, sec, nanosec, fields,
                                               message.log_time)
                    if out is None:
                        continue
                    writer.write_many(ids, out, [message.log_time] * len(out))
                    written += 1
    except BagError as error:
        print(f'ujoint_driveline replay: {error}', file=sys.stderr)
        return 1
    pipeline = outputs.pipeline
    print(f'{arguments.log}: {pipeline.accepted} inputs answered on {topic}, '
          f'{sum(pipeline.drops.values())} dropped {dict(pipeline.drops)}, repaired '
          f'{dict(pipeline.repairs)}; {written * len(outputs.topics)} messages on '
          f'{len(outputs.topics)} topics in {arguments.output}')
    if pipeline.accepted == 0:
        print(f'ujoint_driveline replay: no input answered in {arguments.log}', file=sys.stderr)
        return 1
    return 0


def parser() -> argparse.ArgumentParser:
    """Return the command line's parser."""
    top = argparse.ArgumentParser(prog='ujoint_driveline', description=__doc__.split('\n\n')[0]
                                  .strip().strip('"').split('\n', 1)[-1])
    commands = top.add_subparsers(dest='command', required=True)
    check = commands.add_parser('check', help='check a driveline design against rules of '
                                'practice, with the exact model')
    check.add_argument('file', help='driveline YAML (config/driveline_example.yaml)')
    check.add_argument('--speed', type=speed_argument, required=True,
                       help="top input speed: '3000rpm', '314rad/s', '50Hz' (bare: rad/s)")
    check.add_argument('--plot', help='PNG of the end shaft speed ratio over one input turn')
    check.add_argument('--min-angle', type=float, default=MIN_OPERATING_ANGLE_DEG,
                       help='least operating angle of a joint (deg, default %(default)s)')
    check.add_argument('--max-angle-difference', type=float, default=MAX_ANGLE_DIFFERENCE_DEG,
                       help="largest difference of a shaft's two joint angles (deg, default "
                       '%(default)s)')
    check.add_argument('--max-non-uniformity', type=float, default=MAX_NON_UNIFORMITY,
                       help='largest resultant U, the end speed ratio swing (default '
                       '%(default)s)')
    check.add_argument('--max-torsional', type=float, default=MAX_TORSIONAL_EXCITATION,
                       help='largest end shaft acceleration (rad/s^2, default %(default)s)')
    check.add_argument('--max-inertial', type=float, default=MAX_INERTIAL_EXCITATION,
                       help='largest intermediate shaft acceleration (rad/s^2, default '
                       '%(default)s)')
    check.add_argument('--quiet', action='store_true', help='no progress bar')
    replay = commands.add_parser('replay', help="run a log through the driveline node's "
                                 'input rules and chain, into an MCAP')
    replay.add_argument('log', help='MCAP file, rosbag2 directory or .db3')
    replay.add_argument('-o', '--output', required=True, help='MCAP to write')
    replay.add_argument('--driveline', required=True, help='driveline YAML')
    replay.add_argument('--params-file', help="ujoint_driveline_node's ros__parameters YAML "
                        '(input_joint, estimator, inertias); its driveline_file is replaced by '
                        '--driveline')
    replay.add_argument('--input-topic', help='JointState topic of the input shaft (default: '
                        'the only JointState topic)')
    replay.add_argument('--output-namespace', default='/ujoint_driveline',
                        help='namespace of the written topics (default %(default)s)')
    replay.add_argument('--force', action='store_true', help='overwrite the output')
    replay.add_argument('--quiet', action='store_true', help='no progress bar')
    return top


def main(args: Optional[Sequence[str]] = None) -> int:
    """Run ``ujoint_driveline``; exit 0, or 1 with a line naming the bad file."""
    arguments = parser().parse_args(sys.argv[1:] if args is None else args)
    if arguments.command == 'check':
        return run_check(arguments)
    return run_replay(arguments)


if __name__ == '__main__':
    sys.exit(main())
