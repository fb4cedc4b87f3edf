# SPDX-License-Identifier: Apache-2.0
"""
The input rules and the estimator over a block of decoded inputs, for the offline replay.

:class:`BlockPipeline` wraps a :class:`ujoint_ros.pipeline.JointPipeline` and does, for a whole
:class:`ujoint_ros.cdr_block.JointStateBlock`, what ``JointPipeline.accept_read`` does message by
message, with the same counts and the same numbers, bit for bit:

- the rules that depend on a message's layout alone (``JointPipeline.joint_index``) are masks:
  worked out once per layout, they pick the input joint's position, velocity and effort out of
  the block's columns, or drop every message of that layout at once;
- the rules on values (non-finite position, zero stamp, duplicate stamp, non-finite velocity or
  effort, stamp backwards, gap, out of range) and the estimator run in one loop over the
  remaining messages, on plain floats in local variables. The estimator is a recursion (each
  estimate depends on the last), so it cannot be a numpy expression without changing its
  rounding; the loop does the very operations of ``InputEstimator.step``, in the same order,
  with its state read from the pipeline's :class:`InputEstimator` before the block and written
  back after it, so the state carries from block to block (and to and from the per-message
  path), restarting at gaps and backward stamps exactly as there.

Only the fixed bend is handled (``shaft_angle_joint`` empty): :func:`supports` says whether a
pipeline can go through here; the replay takes the per-message path otherwise.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, NamedTuple, Sequence, Tuple, TYPE_CHECKING

import numpy as np
from ujoint_ros.pipeline import (DROP_DUPLICATE_STAMP, DROP_MALFORMED, DROP_NON_FINITE_POSITION,
                                 DROP_OUT_OF_RANGE, DROP_WARMUP, LARGEST_INPUT,
                                 REPAIR_GAP, REPAIR_NON_FINITE_EFFORT,
                                 REPAIR_NON_FINITE_VELOCITY, REPAIR_STAMP_BACKWARDS,
                                 REPAIR_ZERO_STAMP)

if TYPE_CHECKING:   # for the annotations alone (postponed): no import at run time
    from ujoint_ros.cdr import JointStateLayout
    from ujoint_ros.cdr_block import JointStateBlock
    from ujoint_ros.pipeline import JointPipeline

#: pi: an angle step within [-pi, pi] is its own remainder modulo 2 pi (_TWO_PI = 2 * _PI)
_PI = math.pi
#: 2 pi, the period the input angle is unwrapped over: the same float as the estimator's
#: (2.0 * math.pi), so that a block and the message path round alike
_TWO_PI = 2.0 * _PI
#: The InputEstimator attributes that make its state, saved and restored around a block.
_STATE = ('_last_t', '_count', '_last_position', '_last_dt', '_offset', '_speed',
          '_acceleration', '_fading', '_velocity_count', '_velocity_t', '_velocity',
          '_velocity_acceleration', '_velocity_fading')


class AcceptedBlock(NamedTuple):
    """The accepted inputs of a block, in order: what ``accept_read`` returned for each."""

    #: the accepted messages' places in the block (int64)
    index: np.ndarray  # type: ignore[assignment]  # the field's name hides tuple.index
    #: output stamp (s, ns; int64): the header stamp, or the log time for a zero stamp
    sec: np.ndarray
    nanosec: np.ndarray
    #: the model's inputs: angle (rad), speed (rad/s), acceleration (rad/s^2), torque (N*m, 0
    #: where ``has_torque`` is false: no finite effort)
    phi1: np.ndarray
    omega1: np.ndarray
    epsilon1: np.ndarray
    torque1: np.ndarray
    has_torque: np.ndarray


def supports(pipeline: JointPipeline) -> bool:
    """Return whether :class:`BlockPipeline` gives ``pipeline``'s results (fixed bend only)."""
    return not pipeline.shaft_angle_joint


class BlockPipeline:
    """``pipeline.accept_read`` over blocks; ``pipeline`` keeps the counts and the state."""

    def __init__(self, pipeline: JointPipeline) -> None:
        """Wrap ``pipeline`` (a JointPipeline for which :func:`supports` is true)."""
        if not supports(pipeline):
            raise ValueError('the block path takes a fixed bend only (no shaft_angle_joint)')
        self.pipeline = pipeline
        #: layout -> (position, velocity, effort value indices) or a drop reason
        self._meaning: Dict[int, Tuple[Any, Any]] = {}

    def _indices(self, layout: JointStateLayout) -> Any:
        meaning = self._meaning.get(id(layout))
        if meaning is None or meaning[0] is not layout:
            index: Any = self.pipeline.joint_index(layout.name, *layout.counts)   # int or str
            at = index if index.__class__ is str else layout.value_indices(index)
            meaning = self._meaning[id(layout)] = (layout, at)
        return meaning[1]

    def accept(self, block: JointStateBlock, log_times: Sequence[int]) -> AcceptedBlock:
        """
        Apply the rules and the estimator to ``block`` (a JointStateBlock); return the accepted.

        ``log_times`` (int ns, one per message) stand in for zero stamps, as the receive time
        does in the node. Counts go to the pipeline's ``drops``, ``repairs`` and ``accepted``.
        """
        pipeline = self.pipeline
        drops = pipeline.drops
        count = len(block.layouts)
        if block.errors:
            drops[DROP_MALFORMED] += len(block.errors)
        nan = math.nan
        phi = np.full(count, nan)
        velocity = np.full(count, nan)
        has_velocity = np.zeros(count, dtype=bool)
        effort = np.full(count, nan)
        has_effort = np.zeros(count, dtype=bool)
        valid = np.zeros(count, dtype=bool)
        if block.common is not None:
            common = block.common
            rows = common.rows
            at = self._indices(common.layout)
            if at.__class__ is str:
                drops[at] += len(rows)
            else:
                valid[rows] = True
                position_at, velocity_at, effort_at = at
                phi[rows] = common.column(position_at)
                if velocity_at is not None:
                    velocity[rows] = common.column(velocity_at)
                    has_velocity[rows] = True
                if effort_at is not None:
                    effort[rows] = common.column(effort_at)
                    has_effort[rows] = True
        for k, flat in enumerate(block.values):
            if flat is None:
                continue
            at = self._indices(block.layouts[k])
            if at.__class__ is str:
                drops[at] += 1
                continue
            valid[k] = True
            position_at, velocity_at, effort_at = at
            phi[k] = flat[position_at]
            if velocity_at is not None:
                velocity[k] = flat[velocity_at]
                has_velocity[k] = True
            if effort_at is not None:
                effort[k] = flat[effort_at]
                has_effort[k] = True
        chosen = np.flatnonzero(valid)
        return self._values(chosen, block.sec[chosen], block.nanosec[chosen], phi[chosen],
                            velocity[chosen], has_velocity[chosen], effort[chosen],
                            has_effort[chosen], log_times)

    def _values(self, chosen: np.ndarray, sec: np.ndarray, nanosec: np.ndarray, phi: np.ndarray,
                velocity: np.ndarray, has_velocity: np.ndarray, effort: np.ndarray,
                has_effort: np.ndarray, log_times: Sequence[int]) -> AcceptedBlock:
        """
        Apply the rules on values as masks (``_accept_values`` up to the estimator), then loop.

        What makes this exact: a message dropped for its position changes nothing; the last
        stamp a message is compared with is the previous remaining message's (a duplicate has
        that very stamp), so duplicates, backward stamps and gaps are comparisons of neighbours;
        the estimator's time origin is the stamp where it last started again.
        """
        pipeline = self.pipeline
        drops, repairs = pipeline.drops, pipeline.repairs
        finite = np.isfinite(phi)
        if not finite.all():
            drops[DROP_NON_FINITE_POSITION] += int(np.count_nonzero(~finite))
            chosen, sec, nanosec, phi = chosen[finite], sec[finite], nanosec[finite], phi[finite]
            velocity, has_velocity = velocity[finite], has_velocity[finite]
            effort, has_effort = effort[finite], has_effort[finite]
        count = len(chosen)
        zero = (sec == 0) & (nanosec == 0)
        if zero.any():
            # The receive time stands in, as int ns (a log time may exceed int64's range).
            repairs[REPAIR_ZERO_STAMP] += int(np.count_nonzero(zero))
            sec, nanosec = sec.copy(), nanosec.copy()
            for k in np.flatnonzero(zero).tolist():
                sec[k], nanosec[k] = divmod(int(log_times[int(chosen[k])]), 1_000_000_000)
        stamps = sec * 1_000_000_000 + nanosec
        last_stamp_ns = pipeline._last_stamp_ns
        previous = np.empty(count, dtype=np.int64)
        has_previous = np.ones(count, dtype=bool)
        if count:
            previous[1:] = stamps[:-1]
            if last_stamp_ns is None:
                previous[0] = 0
                has_previous[0] = False
            else:
                previous[0] = last_stamp_ns
        fresh = ~(has_previous & (stamps == previous))
        if not fresh.all():
            drops[DROP_DUPLICATE_STAMP] += int(np.count_nonzero(~fresh))
        # stamp_ns - previous_ns > max_gap_ns, for ints: > its floor.
        backwards = fresh & has_previous & (stamps < previous)
        gap = fresh & has_previous & ~backwards & (
            stamps - previous > math.floor(pipeline._max_gap_ns))
        bad_velocity = fresh & has_velocity & ~np.isfinite(velocity)
        bad_effort = fresh & has_effort & ~np.isfinite(effort)
        for counter, reason, mask in (
                (repairs, REPAIR_NON_FINITE_VELOCITY, bad_velocity),
                (repairs, REPAIR_NON_FINITE_EFFORT, bad_effort),
                (repairs, REPAIR_STAMP_BACKWARDS, backwards), (repairs, REPAIR_GAP, gap)):
            number = int(np.count_nonzero(mask))
            if number:
                counter[reason] += number
        if count:
            pipeline._last_stamp_ns = int(stamps[-1])
        # What reaches the estimator: the fresh messages.
        restart = (backwards | gap)[fresh]
        chosen, sec, nanosec, phi, stamps = (
            chosen[fresh], sec[fresh], nanosec[fresh], phi[fresh], stamps[fresh])
        speed_given = (has_velocity & ~bad_velocity)[fresh]
        velocity = velocity[fresh]
        has_torque = (has_effort & ~bad_effort)[fresh]
        torque = np.where(has_torque, effort[fresh], 0.0)
        fresh_count = len(chosen)
        # The time origin of each message: the stamp where the estimator last started again.
        origin_ns = pipeline._origin_ns
        starts = restart.copy()
        if fresh_count and origin_ns is None:
            starts[0] = True
        at = np.maximum.accumulate(np.where(starts, np.arange(fresh_count), -1))
        origins = np.where(at >= 0, stamps[np.maximum(at, 0)],
                           0 if origin_ns is None else origin_ns)
        if fresh_count:
            pipeline._origin_ns = int(origins[-1])
        # (stamp_ns - origin_ns) * 1e-9 as Python computes it: exact while the difference
        # stays below 2**53 ns (104 days), else rounded to nearest as Python's int -> float.
        times = ((stamps - origins).astype(np.float64) * 1e-9).tolist()
        if speed_given.all():
            speeds = velocity.tolist()
        elif not speed_given.any():
            speeds = [None] * fresh_count
        else:
            speeds = [v if given else None
                      for v, given in zip(velocity.tolist(), speed_given.tolist())]
        torque_fits = (np.abs(torque) <= LARGEST_INPUT).tolist()
        kept, omega, epsilon = self._run(times, phi.tolist(), speeds, restart.tolist(),
                                         torque_fits)
        kept = np.array(kept, dtype=np.int64)  # type: ignore[assignment]  # the list, as places
        pipeline.accepted += len(kept)
        return AcceptedBlock(
            chosen[kept], sec[kept], nanosec[kept], phi[kept],
            np.array(omega, dtype=np.float64), np.array(epsilon, dtype=np.float64),
            torque[kept], has_torque[kept])

    def _run(self, times: Sequence[float], phis: Sequence[float], speeds: Sequence[Any],
             restarts: Sequence[bool],
             torque_fits: Sequence[bool]) -> Tuple[List[int], List[float], List[float]]:
        """
        Run the estimator over the fresh messages: ``InputEstimator.step`` inlined, and drops.

        ``times`` the estimator's stamps (s since its origin), ``phis`` the angles, ``speeds``
        the measured speeds or None, ``restarts`` where the pipeline starts the estimator again
        (backward stamp, gap), ``torque_fits`` whether the torque, if any, is at most
        LARGEST_INPUT. Returns (kept places, omega1s, epsilon1s). Each statement
        mirrors one of ``JointPipeline._accept_values`` and ``InputEstimator.step`` /
        ``_update_position`` / ``_update_velocity``: keep them together
        (test/test_block_pipeline.py compares the two paths bit for bit).
        """
        pipeline = self.pipeline
        estimator = pipeline.estimator
        drops, repairs = pipeline.drops, pipeline.repairs
        isfinite, remainder, exp = math.isfinite, math.remainder, math.exp
        omega_c = estimator._omega_c
        max_gap = estimator._max_gap
        zero_epsilon = estimator._zero_epsilon
        (last_t, count, last_position, last_dt, offset, speed, acceleration, fading,
         velocity_count, velocity_t, velocity_state, velocity_acceleration,
         velocity_fading) = (getattr(estimator, name) for name in _STATE)
        reset_reason = estimator.last_reset_reason
        n_duplicate = n_warmup = n_out_of_range = n_backwards = n_gap = 0
        kept: List[int] = []
        omegas: List[float] = []
        epsilons: List[float] = []
        keep, keep_omega, keep_epsilon = kept.append, omegas.append, epsilons.append
        # exp(-omega_c dt) of the last dt: the velocity filter's dt is the position filter's
        # whenever every sample has a velocity, and a steady stream repeats its dt.
        # Any: None until the first dt (mypy would call them Optional in the arithmetic)
        theta_dt: Any = None
        theta_last: Any = None
        overflowed = False
        for k, (t, phi1, measured_speed, restart, torque_fits_k) in enumerate(zip(
                times, phis, speeds, restarts, torque_fits)):
            if overflowed:
                restart = True
                overflowed = False
            # -- InputEstimator.step(t, phi1, measured_speed) --
            reset_reason = None
            if not restart and last_t is not None:
                dt = t - last_t
                if not 0.0 < dt <= max_gap:   # rare: a repeated stamp, or a restart
                    if dt == 0.0:
                        # ValueError in step: nothing changed; the pipeline drops a duplicate
                        n_duplicate += 1
                        continue
                    # counted where _accept_values counts last_reset_reason: step goes on
                    if dt < 0.0:
                        reset_reason = 'backwards'
                        n_backwards += 1
                    else:
                        reset_reason = 'gap'
                        n_gap += 1
                    restart = True
            if restart:
                # estimator.reset(): by the pipeline (backward stamp, gap, overflow at the
                # last sample) or by step itself; the bend's estimator is unused here
                last_t = None
                count = 0
                last_position = last_dt = offset = speed = acceleration = 0.0
                fading = False
                velocity_count = 0
                velocity_t = velocity_state = velocity_acceleration = 0.0
                velocity_fading = False
            # -- _update_position(t, phi1) --
            position_count = count
            count = position_count + 1
            if position_count == 0:
                last_position = phi1
                speed_known = False
            else:
                # dt = t - last_t: computed above (a position count implies a last stamp)
                difference = phi1 - last_position
                if difference - difference != 0.0:   # not finite (inf - inf and NaN are NaN)
                    difference = remainder(phi1, _TWO_PI) - remainder(last_position, _TWO_PI)
                # remainder(x, 2 pi) is x itself for |x| <= pi (IEEE remainder, n = 0)
                step = (difference if -_PI <= difference <= _PI
                        else remainder(difference, _TWO_PI))
                last_position = phi1
                if position_count > 2:
                    predicted_acceleration = acceleration
                    speed_predicted = speed + predicted_acceleration * dt
                    residual = step - offset - dt * (speed + 0.5 * predicted_acceleration * dt)
                    if dt != theta_dt:
                        theta_dt = dt
                        theta_last = exp(-omega_c * dt)
                    theta = theta_last
                    one_minus = 1.0 - theta
                    g = 1.0 - theta * theta * theta
                    h = 1.5 * one_minus * one_minus * (1.0 + theta)
                    gain_k = one_minus * one_minus * one_minus
                    if not fading:
                        m = position_count
                        scale = 1.0 / ((m + 1) * (m + 2) * (m + 3))
                        g_growing = 3.0 * (3 * m * m + 3 * m + 2) * scale
                        if g_growing > g:
                            g = g_growing
                            h = 18.0 * (2 * m + 1) * scale
                            gain_k = 60.0 * scale
                        else:
                            fading = True
                    offset = (g - 1.0) * residual
                    speed = speed_predicted + h * residual / dt
                    acceleration = predicted_acceleration + gain_k * residual / (dt * dt)
                elif position_count == 1:
                    speed = step / dt
                    acceleration = 0.0
                else:
                    chord_speed = step / dt
                    acceleration = 2.0 * (chord_speed - speed) / (dt + last_dt)
                    speed = chord_speed + 0.5 * acceleration * dt
                last_dt = dt
                speed_known = True
            last_t = t
            if measured_speed is not None:
                # -- _update_velocity(t, measured_speed) --
                previous_count = velocity_count
                velocity_dt = t - velocity_t
                if previous_count and velocity_dt > max_gap:
                    previous_count = 0
                    velocity_fading = False
                velocity_count = previous_count + 1
                velocity_t = t
                if previous_count > 1:
                    velocity_predicted = velocity_state + velocity_acceleration * velocity_dt
                    residual = measured_speed - velocity_predicted
                    if velocity_dt != theta_dt:
                        theta_dt = velocity_dt
                        theta_last = exp(-omega_c * velocity_dt)
                    theta = theta_last
                    g = 1.0 - theta * theta
                    h = (1.0 - theta) * (1.0 - theta)
                    if not velocity_fading:
                        m = previous_count
                        scale = 1.0 / ((m + 1) * (m + 2))
                        g_growing = 2.0 * (2 * m + 1) * scale
                        if g_growing > g:
                            g = g_growing
                            h = 6.0 * scale
                        else:
                            velocity_fading = True
                    velocity_state = velocity_predicted + g * residual
                    velocity_acceleration += h * residual / velocity_dt
                elif previous_count == 1:
                    velocity_acceleration = (measured_speed - velocity_state) / velocity_dt
                    velocity_state = measured_speed
                else:
                    velocity_state = measured_speed
                    velocity_acceleration = 0.0
                omega1 = measured_speed
                epsilon1 = 0.0 if zero_epsilon else velocity_acceleration
            elif speed_known:
                omega1 = speed
                epsilon1 = 0.0 if zero_epsilon else acceleration
            else:
                n_warmup += 1
                continue
            # -- back in _accept_values --
            if not (-LARGEST_INPUT <= omega1 <= LARGEST_INPUT
                    and -LARGEST_INPUT <= epsilon1 <= LARGEST_INPUT and torque_fits_k):
                n_out_of_range += 1
                if not (isfinite(omega1) and isfinite(epsilon1)):
                    # estimator.reset(): its state overflowed; done before the next sample
                    # (or after the block), which then skips step's stamp checks
                    reset_reason = None
                    last_t = None
                    overflowed = True
                continue
            keep(k)
            keep_omega(omega1)
            keep_epsilon(epsilon1)
        for name, value in zip(_STATE, (
                last_t, count, last_position, last_dt, offset, speed, acceleration, fading,
                velocity_count, velocity_t, velocity_state, velocity_acceleration,
                velocity_fading)):
            setattr(estimator, name, value)
        estimator.last_reset_reason = reset_reason
        if overflowed:
            estimator.reset()
        for counter, reason, number in (
                (drops, DROP_DUPLICATE_STAMP, n_duplicate), (drops, DROP_WARMUP, n_warmup),
                (drops, DROP_OUT_OF_RANGE, n_out_of_range),
                (repairs, REPAIR_STAMP_BACKWARDS, n_backwards), (repairs, REPAIR_GAP, n_gap)):
            if number:
                counter[reason] += number
        return kept, omegas, epsilons
