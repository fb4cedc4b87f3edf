# SPDX-License-Identifier: Apache-2.0
"""
Live identification of the bend angle and yoke phase over a sliding window.

Pure Python and numpy, no ROS: the node (and the offline tools) feed it samples and ask it to
fit now and then; the fit is :func:`ujoint_ros.identify.identify` on the window's positions.

Threads: :meth:`LiveIdentifier.record_read` runs on the node's input thread, once per message,
and only appends ``(stamp, phi1, phi2)`` to a deque (``append`` and ``popleft`` are atomic, so
no lock: about 3.5 times a trivial Python call); :meth:`LiveIdentifier.update` runs elsewhere
at a low rate (the node's executor), takes what is there, keeps the last ``window`` seconds
and fits them. The input thread never waits for a fit.

Converged: the last fit succeeded and both 1-sigma uncertainties, of a and of beta, are at
most ``converged_sigma`` (rad). Drift: a converged estimate that differs from the reference
geometry (the configured parameters) by more than ``drift_tolerance`` in a or in beta (beta
modulo pi, as it is identified).
"""

import collections
import math
import time
from typing import Any, NamedTuple, Optional, Sequence

import numpy as np

from ujoint_ros.identify import Identification, identify, IdentifyError

_NS_PER_S = 1_000_000_000


class LiveEstimate(NamedTuple):
    """What the last fit found, for diagnostics: ``result`` None when it was refused."""

    result: Optional[Identification]
    converged: bool
    #: why there is no result (the refusal's line), or ''
    reason: str
    #: samples and span (s) of the window fitted
    samples: int
    span: float


def closest_yoke_phase(estimate: float, reference: float) -> float:
    """Return ``estimate + k pi`` (rad) nearest to ``reference``: beta is known modulo pi."""
    return estimate + math.pi * round((reference - estimate) / math.pi)


class LiveIdentifier:
    """
    A sliding window of both shafts' positions and the last fit of a and beta over it.

    ``input_joint`` and ``output_joint`` name the two joints in the messages; ``window`` (s) the
    span fitted; ``converged_sigma`` (rad) the largest 1-sigma of a and beta that counts as
    converged.
    """

    def __init__(self, input_joint: str, output_joint: str, window: float,
                 converged_sigma: float) -> None:
        self.input_joint = input_joint
        self.output_joint = output_joint
        self.window_ns = int(window * _NS_PER_S)
        self.converged_sigma = converged_sigma
        # Filled by the input thread, emptied by update(): one producer, one consumer.
        self._pending: collections.deque[tuple[int, float, float]] = collections.deque()
        self._read_layout: Any = None   # a cdr layout of the last message read
        self._read_at: Optional[tuple[int, int]] = None
        self._stamps = np.empty(0, dtype=np.int64)
        self._phi1 = np.empty(0)
        self._phi2 = np.empty(0)
        #: messages without both joints, counted
        self.missing = 0
        self.fits = 0
        self.estimate = LiveEstimate(None, False, 'no samples yet', 0, 0.0)

    def record(self, stamp_ns: int, phi1: float, phi2: float) -> None:
        """Add one sample: stamp (int ns), input and output positions (rad)."""
        self._pending.append((stamp_ns, phi1, phi2))

    def record_read(self, layout: Any, sec: int, nanosec: int, values: Sequence[float]
                    ) -> None:
        """Add the sample of a message as :func:`ujoint_ros.cdr.read_joint_state` returns it."""
        if layout is not self._read_layout:
            self._read_layout = layout
            names = layout.name
            count = layout.counts[0]
            try:
                at = (4 + names.index(self.input_joint), 4 + names.index(self.output_joint))
            except ValueError:
                at = None
            if at is not None and (len(names) != count or max(at) - 4 >= count):
                at = None
            self._read_at = at
        at = self._read_at
        if at is None:
            self.missing += 1
            return
        self._pending.append((sec * _NS_PER_S + nanosec or time.monotonic_ns(),
                              values[at[0]], values[at[1]]))

    def update(self) -> LiveEstimate:
        """Take the new samples, keep the window and fit it; return the :class:`LiveEstimate`."""
        take = self._pending.popleft
        pending = [take() for _ in range(len(self._pending))]
        if pending:
            new = np.array(pending)
            self._stamps = np.concatenate([self._stamps, new[:, 0].astype(np.int64)])
            self._phi1 = np.concatenate([self._phi1, new[:, 1]])
            self._phi2 = np.concatenate([self._phi2, new[:, 2]])
            # Newest stamp decides the window; a stamp that went back starts the window again.
            newest = self._stamps[-1]
            keep = (self._stamps > newest - self.window_ns) & (self._stamps <= newest)
            self._stamps, self._phi1, self._phi2 = (
                self._stamps[keep], self._phi1[keep], self._phi2[keep])
        samples = self._stamps.size
        span = (self._stamps[-1] - self._stamps[0]) / _NS_PER_S if samples else 0.0
        if samples == 0:
            return self.estimate
        try:
            result = identify(self._phi1, self._phi2)
        except IdentifyError as error:
            self.estimate = LiveEstimate(None, False, str(error), samples, span)
            return self.estimate
        self.fits += 1
        converged = (result.shaft_angle_sigma <= self.converged_sigma
                     and result.yoke_phase_sigma <= self.converged_sigma)
        self.estimate = LiveEstimate(result, converged, '', samples, span)
        return self.estimate


def drift(result: Identification, shaft_angle: float, yoke_phase: float
          ) -> tuple[float, float]:
    """Return ``(a - shaft_angle, beta - yoke_phase)`` (rad), beta's modulo pi, nearest."""
    return (result.shaft_angle - shaft_angle,
            closest_yoke_phase(result.yoke_phase, yoke_phase) - yoke_phase)


def diagnostics_pairs(estimate: LiveEstimate, shaft_angle: float, yoke_phase: float,
                      drift_tolerance: float) -> tuple[list[tuple[str, str]], Optional[str]]:
    """
    Return ``(pairs, problem)``: diagnostics key/values of ``estimate`` and a warning or None.

    ``shaft_angle`` and ``yoke_phase`` (rad) are the reference geometry (the configured
    parameters), ``drift_tolerance`` (rad) the largest difference not warned about.
    """
    result = estimate.result
    pairs = [('identify.converged', 'true' if estimate.converged else 'false'),
             ('identify.window_samples', str(estimate.samples)),
             ('identify.window_s', f'{estimate.span:.3f}')]
    if result is None:
        pairs.append(('identify.status', estimate.reason))
        return pairs, None
    beta = closest_yoke_phase(result.yoke_phase, yoke_phase)
    pairs += [
        ('identify.status', 'converged' if estimate.converged else 'not converged'),
        ('identify.shaft_angle_rad', f'{result.shaft_angle:.9g}'),
        ('identify.shaft_angle_sigma_rad', f'{result.shaft_angle_sigma:.3g}'),
        ('identify.yoke_phase_rad', f'{beta:.9g}'),
        ('identify.yoke_phase_sigma_rad', f'{result.yoke_phase_sigma:.3g}'),
        ('identify.output_sign', str(result.output_sign)),
        ('identify.residual_rms_rad', f'{result.residual_rms:.3g}'),
    ]
    if not estimate.converged:
        return pairs, None
    da, db = drift(result, shaft_angle, yoke_phase)
    if abs(da) > drift_tolerance or abs(db) > drift_tolerance:
        return pairs, (f'identified geometry drifted from the parameters: a '
                       f'{math.degrees(da):+.2f} deg, beta {math.degrees(db):+.2f} deg')
    return pairs, None


class ReplayIdentification:
    """
    What the live node reports of its identification, computed offline for ``ujoint_replay``.

    ``values`` the node's parameters; ``status_name`` the node's full name (the diagnostics
    status name). Inputs are recorded as the node's input thread does, and the window is fitted
    every ``1 / identify_rate`` s of stamp time (the node fits on wall time). Each fit gives a
    ``/diagnostics`` DiagnosticArray's CDR bytes with the node's ``identify.*`` values. The
    replay does not switch its model to the estimates (``use_identified_geometry``): it
    reports them.
    """

    def __init__(self, values: dict[str, Any], status_name: str) -> None:
        self.identifier = LiveIdentifier(values['input_joint'], values['identify_output_joint'],
                                         values['identify_window'],
                                         values['identify_converged_sigma'])
        self.period_ns = int(_NS_PER_S / values['identify_rate'])
        self.geometry = (values['shaft_angle'], values['yoke_phase'])
        self.tolerance = values['identify_drift_tolerance']
        self.status_name = status_name
        # As the node's: the joint's namespace and output joint (UJointNode.hardware_id).
        self.hardware_id = f"{status_name.rsplit('/', 1)[0]}/{values['output_joint']}"
        self._next_fit_ns: Optional[int] = None

    def record_read(self, layout: Any, sec: int, nanosec: int, values: Sequence[float],
                    log_time: int) -> Optional[tuple[int, bytes]]:
        """Record one input; return ``(log_time, cdr_bytes)`` when a fit is due, else None."""
        self.identifier.record_read(layout, sec, nanosec, values)
        stamp = sec * _NS_PER_S + nanosec or log_time
        if self._next_fit_ns is None:
            self._next_fit_ns = stamp + self.period_ns
        if stamp < self._next_fit_ns:
            return None
        self._next_fit_ns = stamp + self.period_ns
        return log_time, self.diagnostics(stamp)

    def diagnostics(self, stamp_ns: int) -> bytes:
        """Fit now; return the CDR bytes of a DiagnosticArray stamped ``stamp_ns``."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.serialization import serialize_message

        pairs, problem = diagnostics_pairs(self.identifier.update(), *self.geometry,
                                           self.tolerance)
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if problem else DiagnosticStatus.OK,
            name=self.status_name, message=problem or 'OK', hardware_id=self.hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in pairs])
        array = DiagnosticArray(status=[status])
        array.header.stamp.sec, array.header.stamp.nanosec = divmod(stamp_ns, _NS_PER_S)
        return serialize_message(array)

    def last_report(self) -> str:
        """Return the last estimate as one line for the replay's summary."""
        estimate = self.identifier.estimate
        result = estimate.result
        if result is None:
            return f'identification: {estimate.reason}'
        beta = closest_yoke_phase(result.yoke_phase, self.geometry[1])
        return (f'identification ({"converged" if estimate.converged else "not converged"}, '
                f'last {estimate.span:.1f} s): a = {math.degrees(result.shaft_angle):.4f} '
                f'+- {math.degrees(result.shaft_angle_sigma):.4f} deg, beta = '
                f'{math.degrees(beta):.4f} +- {math.degrees(result.yoke_phase_sigma):.4f} deg')
