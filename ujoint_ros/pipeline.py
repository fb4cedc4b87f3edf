# SPDX-License-Identifier: Apache-2.0
"""
What happens to one input JointState, the same for the live node and the offline replay.

:class:`JointPipeline` takes the decoded fields of one input message, applies the input rules
(drops, repairs, estimator resets), estimates the missing speed and acceleration, calls the
model, and counts what it did by reason. No rclpy here: the node and the replay are adapters
around it, which is what makes their numbers identical. Both hand it messages as
:func:`ujoint_ros.cdr.read_joint_state` reads them (:meth:`JointPipeline.process_read`): the
rules that depend on a message's layout alone (its names and sequence lengths) are then
worked out once per layout, not once per message.
"""

import collections
import math
from typing import (Any, Callable, Counter, Dict, Mapping, NamedTuple, Optional, Sequence,
                    Tuple, Union)

from ujoint_ros.estimator import EstimatorSettings, InputEstimator
from ujoint_ros.model import CardanJoint, LOCK_ANGLE

# Reasons an input is dropped (no outputs).
DROP_MALFORMED = 'malformed'
DROP_EMPTY = 'empty'
DROP_LENGTH_MISMATCH = 'length_mismatch'
DROP_JOINT_MISSING = 'joint_missing'
DROP_NOT_SINGLE_JOINT = 'not_single_joint'
DROP_NON_FINITE_POSITION = 'non_finite_position'
DROP_DUPLICATE_STAMP = 'duplicate_stamp'
DROP_WARMUP = 'warmup'
DROP_OUT_OF_RANGE = 'out_of_range'
#: With a moving bend (``shaft_angle_joint``): the message lacks that joint, or its position
#: is no bend angle in [0, pi/2).
DROP_SHAFT_ANGLE_MISSING = 'shaft_angle_missing'
DROP_SHAFT_ANGLE_OUT_OF_RANGE = 'shaft_angle_out_of_range'
DROP_REASONS = (DROP_MALFORMED, DROP_EMPTY, DROP_LENGTH_MISMATCH, DROP_JOINT_MISSING,
                DROP_NOT_SINGLE_JOINT, DROP_NON_FINITE_POSITION, DROP_DUPLICATE_STAMP,
                DROP_WARMUP, DROP_OUT_OF_RANGE, DROP_SHAFT_ANGLE_MISSING,
                DROP_SHAFT_ANGLE_OUT_OF_RANGE)
#: Largest speed (rad/s), acceleration (rad/s^2) or torque (N*m) the model is fed: its products
#: (omega1^2 tan^3 a, inertia * omega1^2) stay far below the float range (1.8e308).
LARGEST_INPUT = 1e100

# Reasons an input is processed after a repair.
REPAIR_NON_FINITE_VELOCITY = 'non_finite_velocity'
REPAIR_NON_FINITE_EFFORT = 'non_finite_effort'
REPAIR_ZERO_STAMP = 'zero_stamp'
REPAIR_STAMP_BACKWARDS = 'stamp_backwards'
REPAIR_GAP = 'gap'
REPAIR_REASONS = (REPAIR_NON_FINITE_VELOCITY, REPAIR_NON_FINITE_EFFORT, REPAIR_ZERO_STAMP,
                  REPAIR_STAMP_BACKWARDS, REPAIR_GAP)

#: A NamedTuple's tuple made without its generated ``__new__``, which is slower (measured:
#: benchmarks/NOTES.md).
_new_tuple = tuple.__new__

#: What the input rules give an accepted input: (sec, nanosec, phi1, omega1, epsilon1,
#: torque1) and, with a moving bend, the bend (alpha, alpha-dot, alpha-double-dot).
Accepted = Tuple[Any, ...]
#: A message's header stamp's stand-in: int ns, or a callable returning it.
ReceiveTime = Union[int, Callable[[], int]]

_RESET_REPAIRS: Dict[Optional[str], str] = {'backwards': REPAIR_STAMP_BACKWARDS, 'gap': REPAIR_GAP}


class PipelineOutput(NamedTuple):
    """The outputs for one accepted input."""

    #: output stamp, the input's header stamp (or the receive time for a zero stamp)
    sec: int
    nanosec: int
    #: input angle, speed, acceleration and torque the model was fed (rad, rad/s, rad/s^2, N*m);
    #: torque is None when the input carried no finite effort
    phi1: float
    omega1: float
    epsilon1: float
    torque1: Optional[float]
    #: the model's JointSolution (floats and tuples), or its OutputState (``state_only``)
    solution: Any
    #: with a moving bend, the (alpha, alpha-dot, alpha-double-dot) the model was fed (rad,
    #: rad/s, rad/s^2); None for a fixed bend
    bend: Optional[Tuple[float, float, float]] = None


class JointPipeline:
    """
    The input rules and the model for one joint.

    ``joint`` a :class:`ujoint_ros.model.CardanJoint`; ``estimator_settings`` an
    :class:`ujoint_ros.estimator.EstimatorSettings`; ``input_joint`` the joint's name within
    the message, or '' for messages that hold exactly one joint. ``drops`` and ``repairs`` count
    by reason; ``accepted`` counts inputs answered with outputs.

    ``shaft_angle_joint``, when not '', names the joint of each message whose position is the
    bend angle alpha (rad; its velocity alpha-dot when present and finite, else estimated as
    the input's speed is; alpha-double-dot estimated): the model then takes a moving bend.
    With ``input_joint`` '' a message then holds exactly that joint and one other.
    """

    def __init__(self, joint: CardanJoint, estimator_settings: EstimatorSettings,
                 input_joint: str = '', shaft_angle_joint: str = '') -> None:
        self.joint = joint
        self.input_joint = input_joint
        self.shaft_angle_joint = shaft_angle_joint
        #: the bend (alpha, alpha-dot, alpha-double-dot) of the last accepted input, or None
        self.last_bend: Optional[Tuple[float, float, float]] = None
        # Chosen once: the fixed bend's path checks nothing of the moving one's.
        self._solve = self._solve_moving if shaft_angle_joint else self._solve_fixed
        self.drops: Counter[str] = collections.Counter()
        self.repairs: Counter[str] = collections.Counter()
        self.accepted = 0
        # What the last message layout seen by accept_read or process_read means: the
        # layout, and where its input joint's values are (or why it is dropped).
        self._read_layout: Any = None
        self._read_at: Any = None
        self._read_bend_at: Any = None
        self.set_estimator_settings(estimator_settings)

    def set_joint(self, joint: CardanJoint) -> None:
        """Use a new joint geometry from the next input on (the estimator keeps its state)."""
        self.joint = joint

    @property
    def shaft_angle(self) -> float:
        """Return the bend angle (rad) now: the last accepted input's, else the joint's."""
        return self.joint.shaft_angle if self.last_bend is None else self.last_bend[0]

    def set_estimator_settings(self, settings: EstimatorSettings) -> None:
        """Restart the estimator with new settings."""
        self.estimator = InputEstimator(settings)
        # The bend's own estimator: the same filter; assume_constant_speed is the input's.
        self._bend_estimator = InputEstimator(settings._replace(assume_constant_speed=False))
        self._max_gap_ns = settings.max_gap * 1e9
        self._last_stamp_ns: Optional[int] = None
        # The estimator works in float seconds since the first stamp: epoch seconds as floats
        # would lose a quarter of a microsecond, 2e-4 of a 1 kHz sample interval.
        self._origin_ns: Optional[int] = None

    def drop(self, reason: str) -> None:
        """Count a drop the caller decided on (for example a message that did not decode)."""
        self.drops[reason] += 1

    def process(self, sec: int, nanosec: int, name: Sequence[str], position: Sequence[float],
                velocity: Sequence[float], effort: Sequence[float],
                receive_time_ns: ReceiveTime,
                state_only: bool = False) -> Optional[PipelineOutput]:
        """
        Apply the input rules to one message and solve; return a :class:`PipelineOutput` or None.

        The arguments are those of :meth:`accept`. With ``state_only`` the solution is the
        model's :class:`ujoint_ros.model.OutputState` (output angle, speed and torque alone, the
        cheaper path), for a caller that publishes nothing else.
        """
        return self._solve(
            self._accept(sec, nanosec, name, position, velocity, effort, receive_time_ns),
            state_only)

    def process_read(self, layout: Any, sec: int, nanosec: int, values: Sequence[Any],
                     receive_time_ns: ReceiveTime,
                     state_only: bool = False) -> Optional[PipelineOutput]:
        """
        :meth:`process` for a message as :func:`ujoint_ros.cdr.read_joint_state` returns it.

        ``layout`` its :class:`ujoint_ros.cdr.JointStateLayout`, ``sec`` and ``nanosec`` its
        stamp, ``values`` its flat tuple of sequences. What the layout means (which joint is the
        input, or why its messages are dropped) is worked out once per layout object.
        """
        return self._solve(self._accept_read(layout, sec, nanosec, values, receive_time_ns),
                           state_only)

    def _solve_fixed(self, accepted: Optional[Accepted],
                     state_only: bool) -> Optional[PipelineOutput]:
        if accepted is None:
            return None
        _, _, phi1, omega1, epsilon1, torque1 = accepted
        solve = self.joint.output_state if state_only else self.joint.solve
        return _new_tuple(PipelineOutput, (*accepted, solve(phi1, omega1, epsilon1, torque1,
                                                            check=False), None))

    def _solve_moving(self, accepted: Optional[Accepted],
                      state_only: bool) -> Optional[PipelineOutput]:
        if accepted is None:
            return None
        sec, nanosec, phi1, omega1, epsilon1, torque1, bend = accepted
        solve = self.joint.output_state if state_only else self.joint.solve
        return _new_tuple(PipelineOutput, (
            sec, nanosec, phi1, omega1, epsilon1, torque1,
            solve(phi1, omega1, epsilon1, torque1, False, shaft_angle=bend[0],
                  shaft_angle_rate=bend[1], shaft_angle_acceleration=bend[2]), bend))

    def accept(self, sec: int, nanosec: int, name: Sequence[str], position: Sequence[float],
               velocity: Sequence[float], effort: Sequence[float],
               receive_time_ns: ReceiveTime) -> Optional[PipelineOutput]:
        """
        Apply the input rules to one message, without the model; return a PipelineOutput or None.

        The output's ``solution`` is None: the offline replay solves a block of accepted inputs
        at once, vectorized. Counts (drops, repairs, accepted) as :meth:`process` does.

        ``name``, ``position``, ``velocity``, ``effort`` are the message's sequences;
        ``receive_time_ns`` stands in for a zero header stamp: int ns, or a callable returning
        it (the node reads its clock only when it has to).
        """
        accepted = self._accept(sec, nanosec, name, position, velocity, effort, receive_time_ns)
        return None if accepted is None else _output_without_solution(accepted)

    def accept_read(self, layout: Any, sec: int, nanosec: int, values: Sequence[Any],
                    receive_time_ns: ReceiveTime) -> Optional[PipelineOutput]:
        """:meth:`accept` for a message as :meth:`process_read` takes it."""
        accepted = self._accept_read(layout, sec, nanosec, values, receive_time_ns)
        return None if accepted is None else _output_without_solution(accepted)

    def joint_index(self, name: Sequence[str], position_count: int, velocity_count: int,
                    effort_count: int) -> Union[int, str]:
        """
        Return which joint of a message is the input, or why such a message is dropped.

        The rules that depend on the message's layout alone: its names and the lengths of its
        position, velocity and effort sequences (a velocity or effort of length 0 is absent).
        Returns the joint's index in them, or the drop reason, a ``str``; counts nothing. The
        answer is the same for every message of one layout, so a caller that sees a stream of
        alike messages asks once.
        """
        count = len(name)
        if count == 0 or position_count == 0:
            return DROP_EMPTY
        if (position_count != count or (velocity_count and velocity_count != count)
                or (effort_count and effort_count != count)):
            return DROP_LENGTH_MISMATCH
        if self.input_joint:
            try:
                return name.index(self.input_joint)
            except ValueError:
                return DROP_JOINT_MISSING
        if self.shaft_angle_joint:
            # Any: narrowed by the class test below, which mypy does not follow
            bend: Any = self.bend_index(name)
            if bend.__class__ is str:
                return bend
            return 1 - bend if count == 2 else DROP_NOT_SINGLE_JOINT
        if count == 1:
            return 0
        return DROP_NOT_SINGLE_JOINT

    def bend_index(self, name: Sequence[str]) -> Union[int, str]:
        """Return the index of ``shaft_angle_joint`` in a message's names, or why it is missing."""
        try:
            return name.index(self.shaft_angle_joint)
        except ValueError:
            return DROP_SHAFT_ANGLE_MISSING

    def _accept(self, sec: int, nanosec: int, name: Sequence[str], position: Sequence[float],
                velocity: Sequence[float], effort: Sequence[float],
                receive_time_ns: ReceiveTime) -> Optional[Accepted]:
        """Return :meth:`accept`'s fields but the solution, as a plain tuple (none to build)."""
        # Any: an int or a drop reason, told apart by their class (mypy does not narrow it)
        index: Any = self.joint_index(name, len(position), len(velocity), len(effort))
        if index.__class__ is str:
            self.drops[index] += 1
            return None
        bend = None
        if self.shaft_angle_joint:
            at: Any = self.bend_index(name)
            if at.__class__ is str:
                self.drops[at] += 1
                return None
            bend = (position[at], velocity[at] if velocity else None)
        return self._accept_values(sec, nanosec, position[index],
                                   velocity[index] if velocity else None,
                                   effort[index] if effort else None, receive_time_ns, bend)

    def _accept_read(self, layout: Any, sec: int, nanosec: int, values: Sequence[Any],
                     receive_time_ns: ReceiveTime) -> Optional[Accepted]:
        """Return :meth:`accept_read`'s fields but the solution, as :meth:`_accept` does."""
        if layout is not self._read_layout:
            # Any: an int or a drop reason, told apart by their class (mypy does not narrow it)
            index: Any = self.joint_index(layout.name, *layout.counts)
            self._read_layout = layout
            self._read_at = index if index.__class__ is str else layout.value_indices(index)
            if self.shaft_angle_joint and index.__class__ is not str:
                bend: Any = self.bend_index(layout.name)
                self._read_bend_at = bend if bend.__class__ is str else layout.value_indices(
                    bend)[:2]
        at = self._read_at
        if at.__class__ is str:
            self.drops[at] += 1
            return None
        position_at, velocity_at, effort_at = at
        bend = None
        if self.shaft_angle_joint:
            bend_at = self._read_bend_at
            if bend_at.__class__ is str:
                self.drops[bend_at] += 1
                return None
            bend = (values[bend_at[0]], None if bend_at[1] is None else values[bend_at[1]])
        return self._accept_values(sec, nanosec, values[position_at],
                                   None if velocity_at is None else values[velocity_at],
                                   None if effort_at is None else values[effort_at],
                                   receive_time_ns, bend)

    def _accept_values(self, sec: int, nanosec: int, phi1: float,
                       measured_speed: Optional[float], torque1: Optional[float],
                       receive_time_ns: ReceiveTime,
                       bend: Optional[Tuple[Any, ...]] = None) -> Optional[Accepted]:
        """
        Apply the rules on the input joint's values, after :meth:`joint_index`.

        ``bend``: with a moving bend, the bend joint's (position, velocity or None).
        """
        if not math.isfinite(phi1):
            self.drops[DROP_NON_FINITE_POSITION] += 1
            return None
        if bend is not None and not 0.0 <= bend[0] < LOCK_ANGLE:   # NaN fails too
            self.drops[DROP_SHAFT_ANGLE_OUT_OF_RANGE] += 1
            return None

        if sec == 0 and nanosec == 0:
            self.repairs[REPAIR_ZERO_STAMP] += 1
            if callable(receive_time_ns):
                receive_time_ns = receive_time_ns()
            sec, nanosec = divmod(int(receive_time_ns), 1_000_000_000)
        stamp_ns = sec * 1_000_000_000 + nanosec
        previous_ns = self._last_stamp_ns
        if stamp_ns == previous_ns:
            self.drops[DROP_DUPLICATE_STAMP] += 1
            return None
        self._last_stamp_ns = stamp_ns

        if measured_speed is not None and not math.isfinite(measured_speed):
            self.repairs[REPAIR_NON_FINITE_VELOCITY] += 1
            measured_speed = None
        if torque1 is not None and not math.isfinite(torque1):
            self.repairs[REPAIR_NON_FINITE_EFFORT] += 1
            torque1 = None

        if previous_ns is not None and (
                stamp_ns < previous_ns
                or stamp_ns - previous_ns > self._max_gap_ns):
            # The estimator starts again here, and so does its time origin: float seconds
            # counted from a stamp far away cannot tell stamps 1 ns apart (dt == 0 raises).
            self.repairs[REPAIR_STAMP_BACKWARDS if stamp_ns < previous_ns else REPAIR_GAP] += 1
            self.estimator.reset()
            self._bend_estimator.reset()
            self._origin_ns = None
        if self._origin_ns is None:
            self._origin_ns = stamp_ns
        try:
            estimate = self.estimator.step((stamp_ns - self._origin_ns) * 1e-9, phi1,
                                           measured_speed)
        except ValueError:
            # Stamps 1 ns apart after 52 days without a restart: float seconds cannot tell them.
            self.drops[DROP_DUPLICATE_STAMP] += 1
            return None
        reset = _RESET_REPAIRS.get(self.estimator.last_reset_reason)
        if reset is not None:
            self.repairs[reset] += 1
        if bend is not None:
            alpha, alpha_velocity = bend
            if alpha_velocity is not None and not math.isfinite(alpha_velocity):
                alpha_velocity = None
            # Same stamps as the input's estimator, which took this one: no ValueError.
            bend_estimate = self._bend_estimator.step(
                (stamp_ns - self._origin_ns) * 1e-9, alpha, alpha_velocity)
            if estimate is None or bend_estimate is None:
                self.drops[DROP_WARMUP] += 1
                return None
            bend = (alpha, *bend_estimate)
            if not (abs(bend[1]) <= LARGEST_INPUT and abs(bend[2]) <= LARGEST_INPUT):
                self.drops[DROP_OUT_OF_RANGE] += 1
                self._bend_estimator.reset()
                return None
        if estimate is None:
            self.drops[DROP_WARMUP] += 1
            return None
        omega1, epsilon1 = estimate
        if not (abs(omega1) <= LARGEST_INPUT and abs(epsilon1) <= LARGEST_INPUT
                and (torque1 is None or abs(torque1) <= LARGEST_INPUT)):
            # Finite but absurd (a speed of 1e200 rad/s): the outputs would overflow to inf.
            self.drops[DROP_OUT_OF_RANGE] += 1
            if not (math.isfinite(omega1) and math.isfinite(epsilon1)):
                self.estimator.reset()   # its state overflowed: start again
            return None
        self.accepted += 1
        if bend is not None:
            self.last_bend = bend
            return sec, nanosec, phi1, omega1, epsilon1, torque1, bend
        return sec, nanosec, phi1, omega1, epsilon1, torque1


def _output_without_solution(accepted: Accepted) -> PipelineOutput:
    """Return the PipelineOutput of an accepted input's fields, its solution None."""
    if len(accepted) == 7:
        return PipelineOutput(*accepted[:6], None, accepted[6])
    return PipelineOutput(*accepted, None)  # type: ignore[call-arg]  # the six fields


def no_answer_reason(drops: Mapping[str, int], topic: str, input_joint: str,
                     names: Sequence[str]) -> str:
    """
    Return, as one line, why no input on ``topic`` was answered, and what would answer them.

    ``drops`` the {reason: count} of the inputs (none accepted), ``input_joint`` the
    parameter's value, ``names`` the sorted joint names the inputs held. The node logs it, and
    ``ujoint_replay`` exits with it.
    """
    dropped = {reason: count for reason, count in drops.items() if count}
    listed = ', '.join(names) if names else 'none'
    if len(dropped) != 1:
        counts = ', '.join(f'{reason} {count}' for reason, count in sorted(dropped.items()))
        return (f'no input answered: the {sum(dropped.values())} messages on {topic} were '
                f'dropped ({counts}); joints seen: {listed}')
    (reason, count), = dropped.items()
    head = f'no input answered: all {count} messages on {topic} were dropped as {reason}'
    if reason == DROP_MALFORMED:
        return f'{head}: none is a sensor_msgs/msg/JointState'
    if reason == DROP_JOINT_MISSING and names:
        return f'{head} (no joint {input_joint!r}); set input_joint to one of: {listed}'
    if reason == DROP_NOT_SINGLE_JOINT:
        return (f'{head} (input_joint is empty, and they hold several joints); set input_joint '
                f'to one of: {listed}')
    return f'{head}; joints seen: {listed}'
