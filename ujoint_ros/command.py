# SPDX-License-Identifier: Apache-2.0
"""
Commands through the joint: what to ask of the motor (the input) for a wanted output motion.

Pure numpy, no ROS: the ``ujoint_command`` node (:mod:`ujoint_ros.command_node`) and offline
callers use the same functions. Built on :meth:`ujoint_ros.model.CardanJoint.solve_input`, the
exact inverse of the joint.

Trajectories are interpolated as ros2_control's ``joint_trajectory_controller`` does between
two points (``interpolation_method: splines``): linear with positions alone, a cubic Hermite
polynomial with positions and velocities, a quintic one with accelerations too; efforts
linearly. A trajectory for the output shaft is the spline through its points; its image
through the inverse joint is no such spline, so :func:`input_trajectory` converts each point
exactly and adds points (at whole nanoseconds, as ``time_from_start`` holds them) until the
input's spline, mapped forward through the joint, stays within ``tolerance`` (rad) of the
output's spline at :data:`CHECKS_PER_SEGMENT` evenly spread instants of every segment.

Turns: the joint maps ``phi2 + 2 pi n`` to ``phi1 + 2 pi n``. A converted position takes the
multiple of 2 pi that puts the first point within pi of a reference (the motor's measured
angle, or the last command), and every later point the same multiple: the motor's turn count
carries on, never wrapped.

Units: rad, rad/s, rad/s^2, N*m, s.
"""

import math
from typing import Any, Callable, NamedTuple, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ujoint_ros.model import CardanJoint, FloatArray

#: A moving bend: a function of times (s, an array) giving (alpha, alpha-dot, alpha-double-dot).
BendFunction = Callable[[FloatArray], tuple[ArrayLike, ArrayLike, ArrayLike]]

#: Instants at which each segment of a converted trajectory is checked (evenly spread, ends
#: excluded: the points themselves are exact).
CHECKS_PER_SEGMENT = 64
#: Most points a converted trajectory may have before the conversion gives up.
MAX_POINTS = 200000
#: Interpolations of joint_trajectory_controller, by the fields a trajectory's points have.
LINEAR, CUBIC, QUINTIC = 'linear', 'cubic', 'quintic'
_TWO_PI = 2.0 * math.pi


class Trajectory(NamedTuple):
    """
    One joint's trajectory: arrays of shape ``(n,)``, times strictly increasing.

    ``velocities``, ``accelerations`` and ``efforts`` may be None (not given); accelerations
    need velocities, as joint_trajectory_controller requires.
    """

    #: time_from_start of each point (s)
    times: np.ndarray
    #: positions (rad)
    positions: np.ndarray
    #: velocities (rad/s), or None
    velocities: Optional[np.ndarray] = None
    #: accelerations (rad/s^2), or None
    accelerations: Optional[np.ndarray] = None
    #: efforts (N*m), or None
    efforts: Optional[np.ndarray] = None


def trajectory(times: ArrayLike, positions: ArrayLike, velocities: Optional[ArrayLike] = None,
               accelerations: Optional[ArrayLike] = None,
               efforts: Optional[ArrayLike] = None) -> 'Trajectory':
    """Return a checked :class:`Trajectory` of float arrays; ValueError names a bad field."""
    times_ = _array('times', times)
    n = times_.size
    if n == 0:
        raise ValueError('a trajectory needs at least one point')
    if np.any(np.diff(times_) <= 0.0):
        k = int(np.argmax(np.diff(times_) <= 0.0)) + 1
        raise ValueError(f'times must increase strictly; point {k} is at {times_[k]!r} s after '
                         f'{times_[k - 1]!r} s')
    given = {'positions': positions, 'velocities': velocities,
             'accelerations': accelerations, 'efforts': efforts}
    fields: dict[str, Optional[FloatArray]] = dict.fromkeys(given)
    for name, value in given.items():
        if value is None:
            continue
        array = fields[name] = _array(name, value)
        if array.size != n:
            raise ValueError(f'{name} has {array.size} values for {n} points')
    if fields['positions'] is None:
        raise ValueError('a trajectory needs positions')
    if fields['accelerations'] is not None and fields['velocities'] is None:
        raise ValueError('accelerations need velocities (as joint_trajectory_controller does)')
    return Trajectory(times_, **fields)  # type: ignore[arg-type]  # positions: not None


def _array(name: str, values: ArrayLike) -> FloatArray:
    array = np.array(values, dtype=float).reshape(-1)
    bad = ~np.isfinite(array)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f'{name} must be finite; got {array[k]!r} at point {k}')
    return array


def interpolation(trajectory: 'Trajectory') -> str:
    """Return how joint_trajectory_controller interpolates it: linear, cubic or quintic."""
    if trajectory.velocities is None:
        return LINEAR
    return CUBIC if trajectory.accelerations is None else QUINTIC


def _coefficients(kind: str, h: FloatArray, p0: FloatArray, p1: FloatArray,
                  v0: Any = None, v1: Any = None, a0: Any = None,
                  a1: Any = None) -> FloatArray:
    """
    Return ``(m, 6)`` polynomial coefficients in tau in [0, h] of each segment, low order first.

    Linear: ``p0 + (p1 - p0) tau / h``. Cubic Hermite: position and velocity at both ends.
    Quintic Hermite: position, velocity and acceleration at both ends. These are the
    polynomials joint_trajectory_controller's ``interpolate_between_points`` builds.
    """
    c = np.zeros((h.size, 6))
    c[:, 0] = p0
    if kind == LINEAR:
        c[:, 1] = (p1 - p0) / h
        return c
    dp = p1 - p0
    if kind == CUBIC:
        c[:, 1] = v0
        c[:, 2] = (3.0 * dp - (2.0 * v0 + v1) * h) / h ** 2
        c[:, 3] = (-2.0 * dp + (v0 + v1) * h) / h ** 3
        return c
    c[:, 1] = v0
    c[:, 2] = 0.5 * a0
    c[:, 3] = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h) / (
        2.0 * h ** 3)
    c[:, 4] = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h * h) / (
        2.0 * h ** 4)
    c[:, 5] = (12.0 * dp - 6.0 * (v1 + v0) * h + (a1 - a0) * h * h) / (2.0 * h ** 5)
    return c


def _poly(c: FloatArray, tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return position, velocity, acceleration of polynomials ``c`` (rows) at ``tau``."""
    p = np.zeros_like(tau)
    v = np.zeros_like(tau)
    a = np.zeros_like(tau)
    for k in range(5, -1, -1):
        a = a * tau + 2.0 * v
        v = v * tau + p
        p = p * tau + c[..., k]
    return p, v, a


class _Spline:
    """A trajectory as joint_trajectory_controller interpolates it, between its first and last."""

    def __init__(self, trajectory: 'Trajectory') -> None:
        self.trajectory = trajectory
        self.kind = interpolation(trajectory)
        t, p = trajectory.times, trajectory.positions
        v, a = trajectory.velocities, trajectory.accelerations
        if t.size < 2:
            self.coefficients = np.zeros((0, 6))
            return
        h = np.diff(t)
        args: tuple[FloatArray, ...] = (p[:-1], p[1:])
        if v is not None:
            args += (v[:-1], v[1:])
        if a is not None:
            args += (a[:-1], a[1:])
        self.coefficients = _coefficients(self.kind, h, *args)

    def segment(self, times: ArrayLike) -> NDArray[np.intp]:
        """Return the segment index of each time (the last segment holds the last point)."""
        t = self.trajectory.times
        return np.clip(np.searchsorted(t, times, side='right') - 1, 0, max(t.size - 2, 0))

    def __call__(self, times: ArrayLike, segment: Optional[NDArray[np.intp]] = None
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return position, velocity, acceleration at ``times`` (within the trajectory)."""
        traj = self.trajectory
        at = np.asarray(times, dtype=float)
        if traj.times.size < 2:
            zero = np.zeros_like(at)
            v0 = 0.0 if traj.velocities is None else traj.velocities[0]
            a0 = 0.0 if traj.accelerations is None else traj.accelerations[0]
            return zero + traj.positions[0], zero + v0, zero + a0
        k = self.segment(at) if segment is None else segment
        return _poly(self.coefficients[k], at - traj.times[k])

    def effort(self, times: FloatArray) -> Optional[FloatArray]:
        """Return the linearly interpolated effort at ``times``, or None without efforts."""
        traj = self.trajectory
        if traj.efforts is None:
            return None
        effort: FloatArray = np.interp(times, traj.times, traj.efforts)
        return effort


def turn_offset(first_input_angle: float, reference_angle: Optional[float]) -> float:
    """Return the multiple of 2 pi (rad) that brings ``first_input_angle`` within pi of it."""
    if reference_angle is None:
        return 0.0
    return _TWO_PI * round((reference_angle - first_input_angle) / _TWO_PI)


def _bend_at(bend: Optional[BendFunction], times: FloatArray) -> dict[str, Any]:
    """Return solve's moving-bend keywords at ``times``: ``bend(times)`` gives (a, a', a'')."""
    if bend is None:
        return {}
    alpha, rate, acceleration = (np.broadcast_to(np.asarray(v, dtype=float), times.shape)
                                 for v in bend(times))
    return {'shaft_angle': alpha, 'shaft_angle_rate': rate,
            'shaft_angle_acceleration': acceleration}


def input_trajectory(joint: CardanJoint, output: Union['Trajectory', Sequence[Any]],
                     tolerance: float = 1e-4, reference_angle: Optional[float] = None,
                     bend: Optional[BendFunction] = None,
                     checks_per_segment: int = CHECKS_PER_SEGMENT,
                     max_points: int = MAX_POINTS) -> tuple['Trajectory', float, float]:
    """
    Convert an output shaft's trajectory into the input's (the motor's), points added.

    ``joint`` a :class:`ujoint_ros.model.CardanJoint`; ``output`` a :class:`Trajectory` (or a
    tuple of its fields) of the output shaft; ``tolerance`` (rad) the largest difference,
    at any checked instant, between the output's spline and the input's spline mapped through
    the joint; ``reference_angle`` (rad) the motor's angle now, for the turn count (None: no
    offset); ``bend`` None for a fixed bend, or a function of times (s, array) returning the
    moving bend's ``(alpha, alpha-dot, alpha-double-dot)`` there.

    Each point of the result is :meth:`~ujoint_ros.model.CardanJoint.solve_input` of the
    output's spline at its time: the input has the same fields as the output (its
    interpolation is the same kind), efforts through the inverse with the cross's inertia.
    A segment that misses the tolerance at one of ``checks_per_segment`` instants is split at
    its middle (rounded to a nanosecond), until none misses. Returns ``(input, offset,
    error)``: the input :class:`Trajectory`, the turn offset (rad) added, and the largest
    error found at the checked instants (rad). Raises ValueError when more than
    ``max_points`` points would be needed, or for a bad trajectory.
    """
    if not isinstance(output, Trajectory):
        output = trajectory(*output)
    if not tolerance > 0.0:
        raise ValueError(f'tolerance must be > 0 rad; got {tolerance!r}')
    spline = _Spline(output)
    kind = spline.kind
    times = output.times.copy()
    first = joint.solve_input(float(output.positions[0]), 0.0, **{
        k: float(v[0]) for k, v in _bend_at(bend, times[:1]).items()})
    offset = turn_offset(float(first.input_angle), reference_angle)
    grid = (np.arange(1, checks_per_segment + 1) / (checks_per_segment + 1.0))

    states = _input_states(joint, spline, times, offset, bend)
    while True:
        if times.size < 2:
            error = 0.0
            break
        errors = _segment_errors(joint, spline, kind, times, states, offset, bend, grid)
        error = float(errors.max())
        bad = np.flatnonzero(errors > tolerance)
        if bad.size == 0:
            break
        middles = np.round(0.5e9 * (times[bad] + times[bad + 1])) * 1e-9
        splittable = (middles > times[bad]) & (middles < times[bad + 1])
        if not splittable.all() or times.size + bad.size > max_points:
            raise ValueError(
                f'the converted trajectory misses the tolerance of {tolerance!r} rad by '
                f'{error!r} rad with {times.size} points; a larger trajectory_tolerance, or '
                'denser output points, would do')
        new_states = _input_states(joint, spline, middles, offset, bend)
        order = np.argsort(np.concatenate([times, middles]), kind='stable')
        times = np.concatenate([times, middles])[order]
        states = [None if old is None else np.concatenate([old, new])[order]
                  for old, new in zip(states, new_states)]
    positions, velocities, accelerations, efforts = states
    result = Trajectory(times, positions,
                        velocities if kind != LINEAR else None,
                        accelerations if kind == QUINTIC else None, efforts)
    return result, offset, error


def _input_states(joint: CardanJoint, spline: _Spline, times: FloatArray, offset: float,
                  bend: Optional[BendFunction]) -> list[Any]:
    """Return the input's positions, velocities, accelerations, efforts at ``times``."""
    p, v, a = spline(times)
    if spline.kind == LINEAR:
        # A line's speed, and no acceleration, inside each segment: the speed of the segment
        # that starts at the time (the last point takes the last segment's).
        v = np.zeros_like(p) if spline.coefficients.size == 0 else (
            spline.coefficients[spline.segment(times), 1])
        a = np.zeros_like(p)
    elif spline.kind == CUBIC:
        # The cubic's own acceleration, which differs on the two sides of a point: the input's
        # cubic is fixed by positions and velocities alone, so it takes no acceleration.
        a = np.zeros_like(p) if spline.trajectory.accelerations is None else a
    effort = spline.effort(times)
    state = joint.solve_input(p, v, a, effort, **_bend_at(bend, times))
    torque = None if effort is None else state.input_torque
    return [state.input_angle + offset, state.input_speed, state.input_acceleration, torque]


def _segment_errors(joint: CardanJoint, spline: _Spline, kind: str, times: FloatArray,
                    states: Sequence[Any], offset: float, bend: Optional[BendFunction],
                    grid: FloatArray) -> FloatArray:
    """Return, per segment, the largest |output spline - joint(input spline)| (rad) on the grid."""
    h = np.diff(times)
    positions, velocities, accelerations, _ = states
    args: tuple[FloatArray, ...] = (positions[:-1], positions[1:])
    if kind != LINEAR:
        args += (velocities[:-1], velocities[1:])
    if kind == QUINTIC:
        args += (accelerations[:-1], accelerations[1:])
    coefficients = _coefficients(kind, h, *args)
    tau = h[:, None] * grid[None, :]
    instants = times[:-1, None] + tau
    phi1, omega1, epsilon1 = _poly(coefficients[:, None, :], tau)
    mapped = joint.solve(phi1 - offset, omega1, epsilon1, **_bend_at(bend, instants))
    wanted, _, _ = spline(instants)
    errors: FloatArray = np.abs(mapped.output_angle - wanted).max(axis=1)
    return errors


def evaluate(trajectory: 'Trajectory', times: ArrayLike
             ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """
    Return position, velocity, acceleration of a trajectory at ``times`` (s), as interpolated.

    The polynomials joint_trajectory_controller follows between points (see the module
    docstring); ``times`` within the trajectory's first and last.
    """
    return _Spline(trajectory)(np.asarray(times, dtype=float))


class InputCommand(NamedTuple):
    """One converted command of the input shaft: the fields the output command had."""

    #: input angle phi1 (rad), unwrapped, or None without an output position
    position: Optional[float]
    #: input speed omega1 (rad/s), or None without an output velocity
    velocity: Optional[float]
    #: input torque T1 (N*m), or None without an output effort
    effort: Optional[float]
    #: the input angle the command is converted at (rad): ``position``, or the reference
    angle: float


class CommandConverter:
    """
    Turn output commands (position and/or velocity and/or effort) into input commands.

    It keeps the motor's state between commands: the turn offset, fixed by the first position
    command (within pi of the reference: the measured input when one came, else the last
    command, else zero), and the reference angle and speed at which a velocity or an effort
    command is converted: the measured input's (from :meth:`measured`, advanced at its speed
    to the command's time, for at most :attr:`MAX_EXTRAPOLATION`) when one came, else the last
    command's (advanced likewise).
    """

    #: Longest time (s) over which a reference is advanced at its speed; past it, a stamp of
    #: another clock, or a motor long silent, the reference stays where it was last known.
    MAX_EXTRAPOLATION = 1.0

    def __init__(self, joint: CardanJoint) -> None:
        self.joint = joint
        self.offset: Optional[float] = None
        self._measured: Optional[tuple[float, float, Optional[float]]] = None
        self._commanded: Optional[tuple[float, float, Optional[float]]] = None

    def measured(self, time: float, angle: float, speed: Optional[float] = None) -> None:
        """Take the motor's measured angle (rad) and speed (rad/s, or None) at ``time`` (s)."""
        self._measured = (float(time), float(angle), None if speed is None else float(speed))

    @property
    def source(self) -> str:
        """Where the reference comes from: 'measured input', 'last command' or 'none'."""
        if self._measured is not None:
            return 'measured input'
        return 'last command' if self._commanded is not None else 'none'

    def reference(self, time: float) -> Optional[tuple[float, float]]:
        """Return the motor's (angle, speed) expected at ``time`` (s), or None."""
        for known in (self._measured, self._commanded):
            if known is not None:
                t0, phi1, omega1 = known
                speed = 0.0 if omega1 is None else omega1
                elapsed = time - t0
                if not 0.0 < elapsed <= self.MAX_EXTRAPOLATION:
                    elapsed = 0.0
                return phi1 + speed * elapsed, speed
        return None

    def convert(self, time: float, position: Optional[float] = None,
                velocity: Optional[float] = None, effort: Optional[float] = None,
                bend: Optional[Sequence[float]] = None) -> 'InputCommand':
        """
        Return the :class:`InputCommand` for an output command at ``time`` (s).

        ``position`` phi2 (rad), ``velocity`` omega2 (rad/s), ``effort`` T2 (N*m), each a
        float or None; ``bend`` None or a moving bend's ``(alpha, alpha-dot,
        alpha-double-dot)``. The output acceleration is taken as zero. Without a position
        the command is converted at the reference angle (the joint's speed ratio there);
        an effort alone at the reference speed too. Raises ValueError for a command with
        none of the three, or with a value that is not finite.
        """
        if position is None and velocity is None and effort is None:
            raise ValueError('a command needs a position, a velocity or an effort')
        for name, value in (('position', position), ('velocity', velocity),
                            ('effort', effort)):
            if value is not None and not math.isfinite(value):
                raise ValueError(f'{name} must be finite; got {value!r}')
        keywords: dict[str, Any] = {} if bend is None else dict(zip(
            ('shaft_angle', 'shaft_angle_rate', 'shaft_angle_acceleration'),
            (float(v) for v in bend)))
        reference = self.reference(time)
        torque2 = None if effort is None else float(effort)
        # Floats in give floats out (the model's float path), which the types cannot follow.
        phi2: Any
        speed: Any
        state: Any
        if position is not None:
            phi2 = float(position)
        else:
            # The output angle at the reference: the same theta as the motor's.
            phi1_ref = 0.0 if reference is None else reference[0]
            phi2 = self.joint.solve(phi1_ref - (self.offset or 0.0), 0.0,
                                    **keywords).output_angle
        if velocity is not None:
            speed = float(velocity)
        else:   # no output speed asked: the one the motor's reference speed gives
            speed = self.joint.solve(self.joint.solve_input(phi2, 0.0, **keywords).input_angle,
                                     0.0 if reference is None else reference[1],
                                     **keywords).output_speed
        state = self.joint.solve_input(phi2, speed, 0.0, torque2, **keywords)
        if self.offset is None and position is not None:
            self.offset = turn_offset(state.input_angle,
                                      None if reference is None else reference[0])
        if position is not None:
            phi1 = state.input_angle + self.offset
        else:
            phi1 = 0.0 if reference is None else reference[0]
        self._commanded = (float(time), phi1, state.input_speed)
        return InputCommand(
            phi1 if position is not None else None,
            state.input_speed if velocity is not None else None,
            state.input_torque, phi1)
