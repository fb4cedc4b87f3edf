# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_plot BAG -o FILE.png``: one picture of what a Cardan joint bag holds.

Reads a bag (a live recording, a regression fixture or an ``ujoint_replay`` output) through
:class:`ujoint_ros.bag.BagReader` and draws six panels over a shared time axis (s from the first
message, by header stamp):

1. input and output shaft speeds omega1, omega2 (rad/s);
2. their ratio omega2 / omega1 between the Cardan bounds cos a and 1 / cos a (the ratio is left
   out where the input nearly stands still, below 2 % of its peak speed);
3. the cross roll angle gamma (deg), the turn of the cross about the input-yoke pin, from the
   cross orientation ``q = qz(theta) qx(gamma)``: ``gamma = 2 atan2(|(qx, qy)|, |(qz, qw)|)``;
   with a moving bend (``shaft_angle_joint``), the bend alpha(t) (deg) beside it;
4. the shaft torques T1 (input effort) and T2 (output effort) (N*m);
5. the cross torques, the components of ``cross_wrench`` in the cross frame (N*m);
6. the secondary couples, the components of the shaft wrenches across each shaft (N*m):
   about x1 and x2 for the input shaft (axis x3), about x1 and ``n = (0, cos a, -sin a)`` for
   the output shaft (axis ``d = (0, sin a, cos a)``).

The input speed is the input's velocity field; without one, the slope of a local quadratic fit
over 21 positions; in a bag without the input topic (an ``ujoint_replay`` output), the rate of
``theta = 2 atan2(qz, qw)`` of the cross orientation. The shaft angle a comes from the bag's
recorded parameters (``--params-file``, else ``<bag>.yaml`` beside a ``.mcap``, as the
regression fixtures have), else from ``--shaft-angle``, else it is estimated from the ratio's
extremes (``cos^2 a = min / max``) and the title says so.

Exit status 0 on success, 1 with one line naming the file when the bag cannot be read or holds
no ``ujoint_node`` outputs, 2 for a bad command line.
"""

import argparse
import math
import os
from pathlib import Path
import sys
from typing import (Any, Dict, Iterable, List, Mapping, NamedTuple, Optional, Sequence, Tuple,
                    Union)

import numpy as np
from numpy.typing import ArrayLike

from ujoint_ros import cdr
from ujoint_ros.bag import BagError, BagReader, DEFAULT_MAX_CHUNK_SIZE, PathLike
from ujoint_ros.cli_args import add_max_chunk_size_option
from ujoint_ros.parameters import (add_params_file_option, load_params_file, params_paths,
                                   ParamsPath)
from ujoint_ros.topics import (CROSS_ORIENTATION, CROSS_WRENCH, find_input_topic,
                               INPUT_SHAFT_WRENCH, JOINT_STATE, normalize_namespace,
                               OUTPUT_JOINT_STATES, output_namespaces, OUTPUT_SHAFT_WRENCH,
                               output_topics)

#: Size of the picture: 10 x 12 in at 100 dpi, 1000 x 1200 pixels.
FIGURE_SIZE = (10.0, 12.0)
DPI = 100
#: Below this share of the peak input speed the ratio is not drawn (0 / 0 at a reversal).
STANDSTILL = 0.02
#: Positions in the local fit that gives the input speed when the input has no velocity.
FIT_WINDOW = 21


class PlotError(Exception):
    """A bag that cannot be plotted; ``str()`` is one line that names the file."""


class Series(NamedTuple):
    """One topic decoded into arrays; ``stamps`` are header stamps (int ns)."""

    stamps: np.ndarray
    values: np.ndarray


class JointData(NamedTuple):
    """What the plot draws, decoded from one bag."""

    bag: Path
    namespace: str
    input_topic: Optional[str]
    #: input speed (rad/s) at the output stamps, and how it was obtained
    omega1: np.ndarray
    omega1_source: str
    #: output stamps (int ns) and columns: angle (rad), speed (rad/s), torque (N*m or NaN)
    output: Series
    #: input torque T1 (N*m) at the output stamps, or None
    torque1: Optional[np.ndarray]
    #: cross orientation (x, y, z, w) at the output stamps
    quaternion: np.ndarray
    cross_moment: Series
    input_shaft: Optional[Series]
    output_shaft: Optional[Series]
    #: first stamp of the bag's input and outputs (ns)
    start_ns: int
    #: a moving bend alpha (rad) at the output stamps (the input's shaft_angle_joint), or None
    alpha: Optional[np.ndarray] = None


#: A decoded message with a header stamp.
Stamped = Union[cdr.JointStateFields, cdr.QuaternionStampedFields, cdr.WrenchStampedFields]
#: A bag's topics: {name: (message type, message count)}.
Topics = Mapping[str, Tuple[str, int]]


def _stamp(fields: Stamped) -> int:
    return fields.sec * 1_000_000_000 + fields.nanosec


def _find_namespace(bag: Path, topics: Topics, namespace: Optional[str]) -> str:
    """Return the node's namespace: the one given, or the only one with outputs in the bag."""
    msgtypes = {topic: info[0] for topic, info in topics.items()}
    if namespace is not None:
        try:
            namespace = normalize_namespace(namespace)
        except ValueError as error:
            raise PlotError(f'{bag}: {error}') from None
        state = output_topics(namespace)[OUTPUT_JOINT_STATES]
        if msgtypes.get(state) != JOINT_STATE:
            raise PlotError(f'{bag}: no ujoint_node outputs under namespace {namespace or "/"} '
                            f'(no {state}); it has: {", ".join(sorted(topics)) or "no topics"}')
        return namespace
    found = output_namespaces(msgtypes)
    if not found:
        raise PlotError(f'{bag}: no ujoint_node outputs (no <namespace>/{OUTPUT_JOINT_STATES} '
                        f'with {CROSS_ORIENTATION}); it has: '
                        f'{", ".join(sorted(topics)) or "no topics"}')
    if len(found) > 1:
        raise PlotError(f'{bag}: outputs of several nodes ({", ".join(n or "/" for n in found)}'
                        '); choose one with --namespace')
    return found[0]


def _find_input_topic(bag: Path, topics: Topics, namespace: str,
                      input_topic: Optional[str]) -> Optional[str]:
    """
    Return the input topic: the one given, else the one the replay would take, else None.

    None when the bag holds no input (an ``ujoint_replay`` output without ``--copy-input``):
    the node's outputs are never taken for it (:func:`ujoint_ros.topics.find_input_topic`).
    """
    try:
        return find_input_topic({topic: info[0] for topic, info in topics.items()}, namespace,
                                input_topic)
    except ValueError as error:
        raise PlotError(f'{bag}: {error}') from None


def _read(bag: Path, topics_wanted: Iterable[str], max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE
          ) -> Dict[str, List[bytes]]:
    """Return {topic: [CDR bytes]} of the wanted topics, in log-time order."""
    data: Dict[str, List[bytes]] = {topic: [] for topic in topics_wanted}
    with BagReader(bag, max_chunk_size) as reader:
        for message in reader.messages(list(topics_wanted)):
            data[message.topic].append(message.data)
    return data


def _decode_wrenches(raws: Sequence[bytes]) -> Series:
    fields = [cdr.decode_wrench_stamped(raw) for raw in raws]
    return Series(np.array([_stamp(f) for f in fields], dtype=np.int64),
                  np.array([f.torque for f in fields], dtype=float).reshape(-1, 3))


def _at(stamps: np.ndarray, series_stamps: np.ndarray, values: np.ndarray, what: str,
        bag: Path) -> np.ndarray:
    """Return ``values`` at ``stamps``, which must all be among ``series_stamps``."""
    order = np.argsort(series_stamps, kind='stable')
    rows = np.searchsorted(series_stamps[order], stamps)
    rows = np.clip(rows, 0, max(len(order) - 1, 0))
    if len(order) == 0 or not np.array_equal(series_stamps[order][rows], stamps):
        raise PlotError(f'{bag}: {what} does not carry the stamps of output_joint_states')
    return values[order][rows]


def _fitted_speed(t: np.ndarray, angle: np.ndarray, window: int = FIT_WINDOW) -> np.ndarray:
    """Return the slope (rad/s) of a quadratic fit over ``window`` positions around each one."""
    count = len(t)
    half = min(window, count if count % 2 else count - 1) // 2
    speed = np.full(count, np.nan)
    if half < 1:
        return speed
    for k in range(count):
        start = min(max(k - half, 0), count - 2 * half - 1)
        window_t = t[start:start + 2 * half + 1] - t[k]
        speed[k] = np.polyfit(window_t, angle[start:start + 2 * half + 1], 2)[1]
    return speed


def load(bag: PathLike, namespace: Optional[str] = None, input_topic: Optional[str] = None,
         input_joint: Optional[str] = None, shaft_angle_joint: Optional[str] = None,
         max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE) -> JointData:
    """
    Decode what :func:`draw` needs from ``bag``; raise :class:`PlotError` if it cannot.

    ``namespace`` and ``input_topic`` default to what the bag holds (see the module docstring);
    ``input_joint`` names the joint within multi-joint input messages, ``shaft_angle_joint``
    the one that carries a moving bend; ``max_chunk_size`` (bytes) is the reader's limit on a
    chunk (:class:`ujoint_ros.bag.BagReader`).
    """
    bag = Path(bag)
    try:
        with BagReader(bag, max_chunk_size) as reader:
            topics = {topic: (info.msgtype, info.message_count)
                      for topic, info in reader.topics().items()}
    except BagError as error:
        raise PlotError(str(error)) from None
    namespace = _find_namespace(bag, topics, namespace)
    input_topic = _find_input_topic(bag, topics, namespace, input_topic)
    names = output_topics(namespace)
    wanted = [topic for topic in names.values() if topic in topics]
    if input_topic is not None:
        wanted.append(input_topic)
    try:
        raws = _read(bag, wanted, max_chunk_size)
    except BagError as error:
        raise PlotError(str(error)) from None
    except cdr.CdrError as error:
        raise PlotError(f'{bag}: {error}') from None
    try:
        return _assemble(bag, namespace, input_topic, input_joint, names, raws,
                         shaft_angle_joint)
    except cdr.CdrError as error:
        raise PlotError(f'{bag}: {error}') from None


def _assemble(bag: Path, namespace: str, input_topic: Optional[str], input_joint: Optional[str],
              names: Mapping[str, str], raws: Mapping[str, List[bytes]],
              shaft_angle_joint: Optional[str] = None) -> JointData:
    states = [cdr.decode_joint_state(raw) for raw in raws[names[OUTPUT_JOINT_STATES]]]
    if not states:
        raise PlotError(f'{bag}: {names[OUTPUT_JOINT_STATES]} holds no messages')
    stamps = np.array([_stamp(f) for f in states], dtype=np.int64)
    output = Series(stamps, np.array([
        (f.position[0] if f.position else math.nan, f.velocity[0] if f.velocity else math.nan,
         f.effort[0] if f.effort else math.nan) for f in states], dtype=float))
    orientation = [cdr.decode_quaternion_stamped(raw)
                   for raw in raws.get(names[CROSS_ORIENTATION], [])]
    quaternion = _at(stamps, np.array([_stamp(f) for f in orientation], dtype=np.int64),
                     np.array([(f.x, f.y, f.z, f.w) for f in orientation]).reshape(-1, 4),
                     names[CROSS_ORIENTATION], bag)
    cross = _decode_wrenches(raws.get(names[CROSS_WRENCH], []))
    shafts = []
    for relative in (INPUT_SHAFT_WRENCH, OUTPUT_SHAFT_WRENCH):
        series = _decode_wrenches(raws.get(names[relative], []))
        shafts.append(series if len(series.stamps) else None)
    starts = [int(stamps.min())]

    torque1 = alpha = None
    if input_topic is not None and raws.get(input_topic):
        inputs = [cdr.decode_joint_state(raw) for raw in raws[input_topic]]
        inputs = [f for f in inputs if f.name and f.position]
        if shaft_angle_joint:
            inputs = [f for f in inputs if shaft_angle_joint in f.name]
            if not inputs:
                raise PlotError(f'{bag}: no joint {shaft_angle_joint!r} in {input_topic}')
        joint_names = {tuple(f.name) for f in inputs}
        if input_joint:
            inputs = [f for f in inputs if input_joint in f.name]
            if not inputs:
                raise PlotError(f'{bag}: no joint {input_joint!r} in {input_topic}')
            index = [f.name.index(input_joint) for f in inputs]
        elif shaft_angle_joint and all(len(names_) == 2 for names_ in joint_names):
            index = [1 - f.name.index(shaft_angle_joint) for f in inputs]
        elif all(len(names_) == 1 for names_ in joint_names):
            index = [0] * len(inputs)
        else:
            raise PlotError(f'{bag}: {input_topic} holds several joints; name the input one '
                            'with --input-joint (or give the --params-file)')
        input_stamps = np.array([_stamp(f) for f in inputs], dtype=np.int64)
        starts.append(int(input_stamps.min()))
        position = np.array([f.position[k] for f, k in zip(inputs, index)])
        with_velocity = all(len(f.velocity) > k for f, k in zip(inputs, index))
        if with_velocity:
            speed = np.array([f.velocity[k] for f, k in zip(inputs, index)])
            source = f'velocity of {input_topic}'
        else:
            speed = _fitted_speed((input_stamps - input_stamps[0]) * 1e-9, np.unwrap(position))
            source = f'slope of {input_topic}\npositions, {FIT_WINDOW}-sample fit'
        omega1 = _at(stamps, input_stamps, speed, input_topic, bag)
        if shaft_angle_joint:
            alpha = _at(stamps, input_stamps, np.array(
                [f.position[f.name.index(shaft_angle_joint)] for f in inputs]), input_topic, bag)
        if all(len(f.effort) > k for f, k in zip(inputs, index)):
            torque1 = _at(stamps, input_stamps,
                          np.array([f.effort[k] for f, k in zip(inputs, index)]),
                          input_topic, bag)
    else:
        # theta = phi1 + beta is the cross's turn about x3: its rate is the input speed.
        theta = np.unwrap(2.0 * np.arctan2(quaternion[:, 2], quaternion[:, 3]))
        omega1 = _fitted_speed((stamps - stamps[0]) * 1e-9, theta)
        source = 'rate of the cross\norientation: no input\ntopic in the bag'
        if shafts[0] is not None:
            torque1 = -_at(stamps, shafts[0].stamps, shafts[0].values[:, 2],
                           names[INPUT_SHAFT_WRENCH], bag)
    return JointData(bag, namespace, input_topic, omega1, source, output, torque1, quaternion,
                     cross, shafts[0], shafts[1], min(starts), alpha)


def speed_ratio(data: JointData) -> np.ndarray:
    """Return omega2 / omega1, NaN where the input nearly stands still."""
    omega1 = data.omega1
    peak = np.nanmax(np.abs(omega1)) if np.isfinite(omega1).any() else 0.0
    moving = np.isfinite(omega1) & (np.abs(omega1) > STANDSTILL * peak) & (peak > 0.0)
    ratio = np.full(len(omega1), np.nan)
    ratio[moving] = data.output.values[moving, 1] / omega1[moving]
    return ratio


def estimate_shaft_angle(ratio: np.ndarray) -> Optional[float]:
    """
    Estimate the shaft angle (rad) from the extremes of the speed ratio, or None.

    ``min = cos a`` and ``max = 1 / cos a``, so ``cos^2 a = min / max``; the 0.5 and 99.5
    percentiles stand for the extremes so that a stray sample does not decide.
    """
    finite = ratio[np.isfinite(ratio) & (ratio > 0.0)]
    if len(finite) < 3:
        return None
    low, high = np.percentile(finite, [0.5, 99.5])
    return math.acos(min(1.0, math.sqrt(low / high)))


def cross_roll(quaternion: ArrayLike) -> np.ndarray:
    """Return the cross roll gamma (rad, in [0, pi]) of quaternions (x, y, z, w), ``(n, 4)``."""
    x, y, z, w = np.asarray(quaternion, dtype=float).T
    gamma: np.ndarray = 2.0 * np.arctan2(np.hypot(x, y), np.hypot(z, w))
    return gamma


def recorded_parameters(bag: PathLike, namespace: Optional[str],
                        params_file: Optional[ParamsPath] = None
                        ) -> Tuple[Optional[Dict[str, Any]], Optional[str]]:
    """
    Return ``(values, label)`` of the bag's recorded parameters, or ``(None, None)``.

    ``params_file`` is one file or several, merged in order, later values winning (as ROS
    merges repeated ``--params-file``); without it, ``<bag>.yaml`` beside a ``.mcap`` if there
    is one. Raises :class:`PlotError` for a file given that is missing or no parameters file.
    """
    if params_file:
        paths = params_paths(params_file)
        for path in paths:
            if not path.is_file():
                raise PlotError(f'{path}: no such parameters file')
    else:
        beside = Path(bag).with_suffix('.yaml')
        if Path(bag).suffix != '.mcap' or not beside.is_file():
            return None, None
        paths = (beside,)
    try:
        values = load_params_file(paths, namespace=namespace or '')
    except ValueError as error:
        raise PlotError(str(error)) from None
    return values, ' + '.join(path.name for path in paths)


def shaft_angle_from(data: JointData, params_file: Optional[ParamsPath] = None,
                     shaft_angle: Optional[float] = None) -> Tuple[Optional[float], str]:
    """
    Return ``(a (rad), where it came from)`` by the order of the module docstring.

    The recorded parameters are ``params_file`` (one or several) or ``<bag>.yaml`` beside a
    ``.mcap`` (:func:`recorded_parameters`).
    """
    values, label = recorded_parameters(data.bag, data.namespace, params_file)
    if values is not None:
        return float(values['shaft_angle']), f'recorded parameters {label}'
    if shaft_angle is not None:
        return float(shaft_angle), '--shaft-angle'
    estimate = estimate_shaft_angle(speed_ratio(data))
    if estimate is None:
        return None, 'unknown: no speed ratio to estimate it from'
    return estimate, 'ESTIMATED from the speed-ratio extremes'


def input_joint_from(data_bag: PathLike, namespace: Optional[str],
                     params_file: Optional[ParamsPath], name: str = 'input_joint') -> str:
    """Return the input_joint (or ``name``) parameter of the recorded parameters, or ''."""
    values, _ = recorded_parameters(data_bag, namespace, params_file)
    if values is None:
        return ''
    joint: str = values[name]   # a string parameter of the node (parameters.SPECS)
    return joint


def draw(data: JointData, shaft_angle: Optional[float], angle_source: str) -> Any:
    """Return the matplotlib Figure (Agg canvas) of ``data``; ``shaft_angle`` a (rad) or None."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=FIGURE_SIZE, dpi=DPI, layout='constrained')
    FigureCanvasAgg(figure)
    axes = figure.subplots(6, 1, sharex=True,
                           gridspec_kw={'height_ratios': [1.1, 1.0, 0.8, 0.9, 1.0, 1.0]})
    t = (data.output.stamps - data.start_ns) * 1e-9

    if shaft_angle is None:
        angle_text = 'shaft angle unknown'
    else:
        angle_text = f'shaft angle a = {math.degrees(shaft_angle):.2f} deg'
    node = f'node {data.namespace}/ujoint' if data.namespace else 'node /ujoint'
    figure.suptitle(f'{data.bag.name}\n{node}, {angle_text} ({angle_source})', fontsize=12)

    speeds = axes[0]
    speeds.plot(t, data.omega1, color='tab:blue', lw=1.6,
                label=r'$\omega_1$ input' + f'\n({data.omega1_source})')
    speeds.plot(t, data.output.values[:, 1], color='tab:orange', lw=1.6,
                label=r'$\omega_2$ output')
    speeds.set_ylabel('speed (rad/s)')
    speeds.set_title('Shaft speeds', loc='left', fontsize=10)

    ratio_axes = axes[1]
    ratio = speed_ratio(data)
    ratio_axes.plot(t, ratio, color='tab:purple', lw=1.6, label=r'$\omega_2 / \omega_1$')
    if shaft_angle is not None:
        cos_a = math.cos(shaft_angle)
        ratio_axes.axhline(1.0 / cos_a, color='black', ls=':', lw=1.4,
                           label=f'1 / cos a = {1.0 / cos_a:.4f}')
        ratio_axes.axhline(cos_a, color='black', ls='--', lw=1.0,
                           label=f'cos a = {cos_a:.4f}')
        margin = 0.08 * max(1.0 / cos_a - cos_a, 0.02)
        ratio_axes.set_ylim(cos_a - margin, 1.0 / cos_a + margin)
    ratio_axes.set_ylabel('ratio (1)')
    ratio_axes.set_title(f'Speed ratio (left out below {STANDSTILL:.0%} of the peak input '
                         'speed)', loc='left', fontsize=10)

    roll = axes[2]
    roll.plot(t, np.degrees(cross_roll(data.quaternion)), color='tab:green', lw=1.6,
              label=r'$\gamma$ about the' + '\ninput-yoke pin')
    if data.alpha is not None:
        roll.plot(t, np.degrees(data.alpha), color='tab:brown', lw=1.6,
                  label=r'$\alpha$ bend' + '\n(shaft_angle_joint)')
    roll.set_ylabel('angle (deg)')
    roll.set_title('Cross roll angle' + (' and the moving bend' if data.alpha is not None
                                         else ''), loc='left', fontsize=10)

    torques = axes[3]
    if data.torque1 is not None:
        torques.plot(t, data.torque1, color='tab:blue', lw=1.6, label=r'$T_1$ input'
                     + ('' if data.input_topic else '\n(from input_shaft_wrench)'))
    if np.isfinite(data.output.values[:, 2]).any():
        torques.plot(t, data.output.values[:, 2], color='tab:orange', lw=1.6,
                     label='$T_2$ output')
    torques.set_ylabel('torque (N·m)')
    torques.set_title('Shaft torques', loc='left', fontsize=10)

    cross = axes[4]
    if len(data.cross_moment.stamps):
        tc = (data.cross_moment.stamps - data.start_ns) * 1e-9
        labels = ('$M_1$ about $x_1$\n(input-yoke pin)', '$M_2$ about $x_2$\n(cross normal)',
                  '$M_3$ about $x_3$\n(output-yoke pin)')
        for k, (label, color) in enumerate(zip(labels, ('tab:red', 'tab:green', 'tab:blue'))):
            cross.plot(tc, data.cross_moment.values[:, k], color=color, lw=1.4, label=label)
    cross.set_ylabel('moment (N·m)')
    cross.set_title('Cross torques (cross_wrench, cross frame)', loc='left', fontsize=10)

    couples = axes[5]
    if data.input_shaft is not None:
        ti = (data.input_shaft.stamps - data.start_ns) * 1e-9
        couples.plot(ti, data.input_shaft.values[:, 0], color='tab:blue', lw=1.4,
                     label='input, about $x_1$')
        couples.plot(ti, data.input_shaft.values[:, 1], color='tab:cyan', lw=1.4, ls='--',
                     label='input, about $x_2$')
    if data.output_shaft is not None and shaft_angle is not None:
        to = (data.output_shaft.stamps - data.start_ns) * 1e-9
        normal = np.array([0.0, math.cos(shaft_angle), -math.sin(shaft_angle)])
        if data.alpha is not None:   # the output shaft moves with the bend
            bend = _at(data.output_shaft.stamps, data.output.stamps, data.alpha,
                       'output_joint_states', data.bag)
            normal = np.stack([0.0 * bend, np.cos(bend), -np.sin(bend)], axis=-1)
        couples.plot(to, data.output_shaft.values[:, 0], color='tab:red', lw=1.4,
                     label='output, about $x_1$')
        couples.plot(to, np.sum(data.output_shaft.values * normal, axis=-1), color='tab:orange',
                     lw=1.4,
                     ls='--', label='output, about\nn = (0, cos a, -sin a)')
    couples.set_ylabel('moment (N·m)')
    couples.set_title('Secondary couples (shaft wrench components across each shaft, base '
                      'frame)', loc='left', fontsize=10)
    couples.set_xlabel('time from the first message (s, header stamps)')

    for ax in axes:
        ax.grid(True, alpha=0.35)
        if ax.get_lines():
            # Beside the panel, never over the curves.
            ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=9,
                      frameon=False, borderaxespad=0.0)
        else:
            ax.text(0.5, 0.5, 'not in the bag (the input carried no effort)',
                    transform=ax.transAxes, ha='center', va='center', color='gray')
    axes[0].set_xlim(0.0, t[-1] if t[-1] > 0.0 else 1.0)
    return figure


def save_png(figure: Any, path: PathLike) -> None:
    """
    Write ``figure`` as a PNG of 256 colours (about 100 KiB instead of 250 KiB).

    The curves use a dozen colours; an adaptive palette keeps them and their anti-aliasing.
    """
    from PIL import Image

    figure.canvas.draw()
    image = Image.fromarray(np.asarray(figure.canvas.buffer_rgba())[..., :3])
    image.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
        path, format='PNG', optimize=True)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``ujoint_plot``."""
    parser = argparse.ArgumentParser(
        prog='ujoint_plot',
        description='Plot the speeds, speed ratio, cross roll and torques of a Cardan joint '
        'bag into a PNG.')
    parser.add_argument('bag', type=Path, help='the bag: a .mcap file or a rosbag2 directory')
    parser.add_argument('-o', '--output', type=Path, required=True, metavar='FILE.png',
                        help='the PNG to write (1000 x 1200 pixels)')
    parser.add_argument('--namespace', help="the node's namespace (default: the only one with "
                        'outputs in the bag)')
    parser.add_argument('--input-topic', help='the input JointState topic (default: '
                        '<namespace>/input_joint_states or /joint_states if in the bag)')
    parser.add_argument('--input-joint', help='the input joint within multi-joint messages '
                        '(default: input_joint of the recorded parameters)')
    parser.add_argument('--shaft-angle-joint', help='the input joint that carries a moving '
                        'bend (default: shaft_angle_joint of the recorded parameters)')
    add_params_file_option(parser, 'the parameters the bag was recorded with (default: '
                                   '<bag>.yaml beside a .mcap, if there is one)')
    parser.add_argument('--shaft-angle', type=float, metavar='RAD',
                        help='shaft angle a (rad) when the bag has no recorded parameters')
    add_max_chunk_size_option(parser, 'bag')
    return parser


def plot(bag: PathLike, output: PathLike, namespace: Optional[str] = None,
         input_topic: Optional[str] = None, input_joint: Optional[str] = None,
         params_file: Optional[ParamsPath] = None, shaft_angle: Optional[float] = None,
         shaft_angle_joint: Optional[str] = None,
         max_chunk_size: int = DEFAULT_MAX_CHUNK_SIZE) -> Optional[float]:
    """Draw ``bag`` into the PNG ``output``; return the shaft angle (rad) used, or None."""
    if input_joint is None:
        input_joint = input_joint_from(bag, namespace, params_file)
    if shaft_angle_joint is None:
        shaft_angle_joint = input_joint_from(bag, namespace, params_file, 'shaft_angle_joint')
    data = load(bag, namespace, input_topic, input_joint, shaft_angle_joint, max_chunk_size)
    angle, source = shaft_angle_from(data, params_file, shaft_angle)
    figure = draw(data, angle, source)
    try:
        save_png(figure, output)
    except OSError as error:
        raise PlotError(f'{output}: cannot write the picture: {error.strerror or error}'
                        ) from None
    return angle


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``ujoint_plot``; return the exit code."""
    args = build_parser().parse_args(argv)
    if args.shaft_angle is not None and not 0.0 <= args.shaft_angle < 0.5 * math.pi:
        print(f'ujoint_plot: --shaft-angle must be in [0, pi/2) rad, got {args.shaft_angle}',
              file=sys.stderr)
        return 2
    try:
        plot(args.bag, args.output, args.namespace, args.input_topic, args.input_joint,
             args.params_file, args.shaft_angle, args.shaft_angle_joint, args.max_chunk_size)
    except PlotError as error:
        print(f'ujoint_plot: {error}', file=sys.stderr)
        return 1
    print(f'{os.fspath(args.output)}: {args.bag.name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
