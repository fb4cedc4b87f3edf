# SPDX-License-Identifier: Apache-2.0
"""
Simulated input shaft: publishes ``sensor_msgs/JointState`` from an exact speed profile.

The node ``ujoint_drive`` publishes on the relative topic ``input_joint_states`` (so a namespace
or a remap moves it), one joint named by ``joint_name``: position (rad), velocity (rad/s) and
effort (the input torque, N*m), stamped with the node clock (``use_sim_time`` honoured).

Time base
---------
The profile starts at the first published sample: ``t = (stamp - first stamp)`` in s, computed
from the integer nanoseconds of the two stamps, so a subscriber that keeps the first stamp it
receives evaluates :func:`profile_state` at exactly the node's ``t``. With
``wait_for_subscribers`` > 0 the first sample waits until that many subscriptions are matched;
``duration`` counts from the first sample, and samples with ``t < duration`` are published.

Profiles (``t >= 0`` s; phi rad, omega rad/s, epsilon rad/s^2, each the exact derivative of
the one before)
---------------------------------------------------------------------------------------------
- ``constant``: ``omega = speed``.
- ``ramp``: ``omega`` rises linearly from 0 to ``speed`` over ``ramp_time``, then stays.
- ``sine``: ``omega = speed + amplitude sin(2 pi frequency t)``.
- ``reversal``: ``omega = speed cos(2 pi t / reversal_period)``: +speed, through zero to
  -speed at half the period, back to +speed.

All start at ``phi = 0``. The published position is the profile's, quantized to
``2 pi / encoder_counts`` (nearest count) when ``encoder_counts`` > 0 and kept in ``[-pi, pi)``
when ``wrap_position`` is set; velocity is always the exact profile speed.
"""

import math
from typing import Any, Callable, NamedTuple, Optional, Sequence, Union

import numpy as np
from numpy.typing import NDArray
from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from rclpy.task import Future
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from ujoint_ros.node_main import run_node, spin_until
from ujoint_ros.parameters import check_parameter_value, parameter_help_lines, ParameterSpec

#: The speed profiles :func:`profile_state` knows.
PROFILES = ('constant', 'ramp', 'sine', 'reversal')

#: Name of the node (``ros2 run ujoint_ros ujoint_drive`` starts ``/ujoint_drive``).
DRIVE_NODE_NAME = 'ujoint_drive'

#: Relative topic of the simulated input shaft.
TOPIC = 'input_joint_states'

_TWO_PI = 2.0 * math.pi
_NS_PER_S = 1_000_000_000


class ProfileSettings(NamedTuple):
    """The numbers that shape a speed profile; each profile reads the fields it needs."""

    #: mean or base speed (rad/s): the constant speed, the ramp's end, the sine's mean,
    #: the reversal's peak
    speed: float = 2.0
    #: sine amplitude (rad/s), signed
    amplitude: float = 0.5
    #: sine frequency (Hz); 0 gives a constant speed
    frequency: float = 0.5
    #: time to ramp from 0 to speed (s); 0 gives a constant speed
    ramp_time: float = 2.0
    #: period of a full +speed -> -speed -> +speed cycle (s), > 0
    reversal_period: float = 4.0


def profile_state(profile: str, t: Union[float, NDArray[np.floating[Any]]],
                  settings: ProfileSettings) -> tuple[Any, Any, Any]:
    """
    Return ``(phi, omega, epsilon)`` of ``profile`` at time ``t`` (s, >= 0) from ``settings``.

    ``phi`` (rad, zero at ``t = 0``) is the exact integral of ``omega`` (rad/s) and ``epsilon``
    (rad/s^2) its exact derivative. ``t`` a float gives floats; an array gives arrays of its
    shape. ``settings`` a :class:`ProfileSettings`. Raises ValueError for an unknown profile, a
    negative ``t`` or a reversal period that is not positive.
    """
    scalar = isinstance(t, (int, float))
    xp = math if scalar else np
    if not scalar:
        t = np.asarray(t, dtype=float)
    if (t < 0.0) if scalar else bool((t < 0.0).any()):  # type: ignore[union-attr]  # an array
        raise ValueError(f'profile time must be >= 0 s; got {np.min(t)!r}')
    speed = settings.speed
    if profile == 'constant':
        return speed * t, speed + 0.0 * t, 0.0 * t
    if profile == 'ramp':
        duration = settings.ramp_time
        if duration <= 0.0:
            return speed * t, speed + 0.0 * t, 0.0 * t
        # Time spent ramping so far, then at full speed.
        ramping = min(t, duration) if scalar else np.minimum(t, duration)
        phi = 0.5 * speed * ramping * ramping / duration + speed * (t - ramping)
        omega = speed * ramping / duration
        epsilon = (speed / duration) * (t < duration)
        return phi, omega, epsilon
    if profile == 'sine':
        w = _TWO_PI * settings.frequency
        amplitude = settings.amplitude
        if w == 0.0:
            return speed * t, speed + 0.0 * t, 0.0 * t
        half = xp.sin(0.5 * w * t)
        # (1 - cos wt) / w written as 2 sin^2(wt/2) / w: no cancellation at small wt.
        phi = speed * t + amplitude * 2.0 * half * half / w
        return phi, speed + amplitude * xp.sin(w * t), amplitude * w * xp.cos(w * t)
    if profile == 'reversal':
        period = settings.reversal_period
        if not period > 0.0:
            raise ValueError(f'reversal_period must be > 0 s; got {period!r}')
        w = _TWO_PI / period
        s = xp.sin(w * t)
        return speed * s / w, speed * xp.cos(w * t), -speed * w * s
    raise ValueError(f'profile must be one of {", ".join(PROFILES)}; got {profile!r}')


def wrap_angle(phi: Union[float, NDArray[np.floating[Any]]]) -> Any:
    """Return ``phi`` (rad, float or array) wrapped into ``[-pi, pi)``."""
    # Near an odd multiple of pi the rounding of the turn count and of the product can leave
    # the result a few ulp outside the range on either side; one turn brings it back.
    if isinstance(phi, (int, float)):
        wrapped = phi - _TWO_PI * math.floor((phi + math.pi) / _TWO_PI)
        if wrapped < -math.pi:
            wrapped += _TWO_PI
        return wrapped - _TWO_PI if wrapped >= math.pi else wrapped
    phi = np.asarray(phi, dtype=float)
    wrapped = phi - _TWO_PI * np.floor((phi + math.pi) / _TWO_PI)
    wrapped = np.where(wrapped < -math.pi, wrapped + _TWO_PI, wrapped)
    return np.where(wrapped >= math.pi, wrapped - _TWO_PI, wrapped)


def measured_position(phi: Union[float, NDArray[np.floating[Any]]], encoder_counts: int = 0,
                      wrap: bool = False) -> Any:
    """
    Return the position (rad) an encoder reports for the true angle ``phi`` (rad).

    ``encoder_counts`` 0 reports ``phi`` exactly; ``n`` > 0 rounds it to the nearest multiple of
    ``2 pi / n`` (error at most half a count). ``wrap`` keeps the result in ``[-pi, pi)``; with
    counts the wrap is done on the integer count, so a wrapped position is still an exact
    multiple of the count step. ``phi`` a float gives a float, an array an array.
    """
    if encoder_counts < 0:
        raise ValueError(f'encoder_counts must be >= 0; got {encoder_counts!r}')
    if encoder_counts == 0:
        return wrap_angle(phi) if wrap else phi
    n = int(encoder_counts)
    step = _TWO_PI / n
    count: Union[int, NDArray[np.int64]]
    if isinstance(phi, (int, float)):
        count = math.floor(phi / step + 0.5)
    else:
        count = np.floor(np.asarray(phi, dtype=float) / step + 0.5).astype(np.int64)
    if wrap:
        # Counts in [-n/2, n/2) are the angles in [-pi, pi).
        count = count - n * ((2 * count + n) // (2 * n))
    return count * step


#: Every parameter of ``ujoint_drive``, declared once: its descriptors and its ``--help``.
#: Profile parameters are read-only because the profile is one closed-form function of time
#: from the first sample: a change could only be honoured by a jump in position. The QoS and
#: ``wait_for_subscribers`` act once, at start.
DRIVE_SPECS = (
    ParameterSpec('rate', 100.0, 'publish rate (Hz)', bounds=(0.1, 10000.0)),
    ParameterSpec('profile', 'constant', 'speed profile', read_only=True, choices=PROFILES),
    ParameterSpec(
        'speed', ProfileSettings().speed,
        'mean or base input speed (rad/s): the constant speed, the ramp end, the sine mean, the '
        'reversal peak', read_only=True),
    ParameterSpec(
        'amplitude', ProfileSettings().amplitude,
        'sine profile: speed amplitude (rad/s), signed', read_only=True),
    ParameterSpec(
        'frequency', ProfileSettings().frequency, 'sine profile: frequency (Hz)',
        read_only=True, bounds=(0.0, 1000.0)),
    ParameterSpec(
        'ramp_time', ProfileSettings().ramp_time,
        'ramp profile: time from 0 to speed (s), then constant', read_only=True,
        bounds=(0.0, 1.0e6)),
    ParameterSpec(
        'reversal_period', ProfileSettings().reversal_period,
        'reversal profile: period of +speed -> -speed -> +speed (s)', read_only=True,
        bounds=(1.0e-3, 1.0e6)),
    ParameterSpec(
        'duration', 0.0,
        'run time from the first sample (s), then the node exits with code 0; 0 = forever',
        bounds=(0.0, 1.0e9)),
    ParameterSpec('torque', 1.0, 'input torque published as effort (N*m), about +x3'),
    ParameterSpec('joint_name', 'input_shaft', 'name of the published joint'),
    ParameterSpec('publish_velocity', True, 'publish the exact speed (rad/s) as velocity'),
    ParameterSpec('publish_effort', True, 'publish the torque (N*m) as effort'),
    ParameterSpec('wrap_position', False, 'keep the published position in [-pi, pi) rad'),
    ParameterSpec(
        'encoder_counts', 0,
        'counts per turn the position is quantized to (2 pi / counts rad); 0 = exact',
        bounds=(0, 1 << 30)),
    ParameterSpec(
        'wait_for_subscribers', 0,
        'start the profile only once this many subscriptions are matched; 0 = at once',
        read_only=True, bounds=(0, 1000)),
    ParameterSpec(
        'qos_reliability', 'reliable', 'publisher reliability', read_only=True,
        choices=('reliable', 'best_effort')),
    ParameterSpec(
        'qos_depth', 1000,
        "publisher history depth (messages), as the node's: a reader that stalls for longer "
        'than depth / rate loses the samples overwritten meanwhile', read_only=True,
        bounds=(1, 100000)),
)


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """
    Build the ParameterDescriptor of one spec: its range, and its rule in the constraints.

    The constraints say what no range can: the choices of a string, or that a double without
    a range must be finite (rclpy would take inf and nan).
    """
    constraints = ''
    if spec.choices is not None:
        constraints = 'one of: ' + ', '.join(spec.choices)
    elif isinstance(spec.default, float) and spec.bounds is None:
        constraints = 'finite'
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                                     additional_constraints=constraints)
    if spec.bounds is not None and isinstance(spec.default, float):
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=spec.bounds[0], to_value=spec.bounds[1], step=0.0)]
    elif spec.bounds is not None:
        descriptor.integer_range = [
            IntegerRange(from_value=spec.bounds[0], to_value=spec.bounds[1], step=0)]
    return descriptor


def parameter_declarations() -> tuple[tuple[str, Any, ParameterDescriptor], ...]:
    """Return every parameter of :data:`DRIVE_SPECS` as ``(name, default, descriptor)``, new."""
    return tuple((spec.name, spec.default, _descriptor(spec)) for spec in DRIVE_SPECS)


_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_SPEC_BY_NAME = {spec.name: spec for spec in DRIVE_SPECS}


def parameter_refusal(name: str, value: Any) -> Optional[str]:
    """
    Return why ``ujoint_drive`` refuses ``value`` for its parameter ``name``; None to accept it.

    A parameter of :data:`DRIVE_SPECS` is checked against its spec by
    :func:`ujoint_ros.parameters.check_parameter_value`, with its words (type, finite, range,
    choices: ``speed must be finite; got nan``, ``profile must be one of [...]; got 'square'``);
    beyond its spec, ``joint_name`` must not be empty (a JointState with a nameless joint
    matches no node's ``input_joint``). Any other name (``use_sim_time``) is rclpy's to check.
    """
    spec = _SPEC_BY_NAME.get(name)
    if spec is None:
        return None
    try:
        check_parameter_value(spec, value)
    except ValueError as error:
        return str(error)
    if name == 'joint_name' and not value:
        return 'joint_name must not be empty'
    return None


class DriveNode(Node):
    """Publish the simulated input shaft's JointState on a timer at ``rate``."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(DRIVE_NODE_NAME, **kwargs)
        self._timer: Optional[Timer] = None
        self._start_ns: Optional[int] = None
        #: Done when ``duration`` has run out; ``main`` spins until then.
        self.finished = Future()
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        for name, default, descriptor in parameter_declarations():
            self.declare_parameter(name, default, descriptor)
        value = self._value
        self._profile = value('profile')
        self._settings = ProfileSettings(
            speed=value('speed'), amplitude=value('amplitude'), frequency=value('frequency'),
            ramp_time=value('ramp_time'), reversal_period=value('reversal_period'))
        self._wait_for = value('wait_for_subscribers')
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=value('qos_depth'),
                         reliability=_RELIABILITY[value('qos_reliability')])
        self._publisher = self.create_publisher(JointState, TOPIC, qos)
        # The node clock: ROS time, which follows /clock under use_sim_time.
        self._timer = self.create_timer(1.0 / value('rate'), self._tick)
        self.get_logger().info(
            f'{self._profile} profile on {self._publisher.topic_name} at {value("rate")} Hz')

    def _value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _validate_parameters(self, parameters: Sequence[Any]) -> SetParametersResult:
        for parameter in parameters:
            reason = parameter_refusal(parameter.name, parameter.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: Sequence[Any]) -> None:
        # The per-sample parameters are read in _tick; only the rate needs an action.
        for parameter in parameters:
            if parameter.name == 'rate' and self._timer is not None:
                self._timer.timer_period_ns = int(round(_NS_PER_S / parameter.value))

    def wait_until_delivered(self, timeout_s: float = 2.0) -> bool:
        """
        Wait until every matched reader has acknowledged every sample (reliable QoS).

        Without this, the process may exit with its last samples still on the way to a reader
        that lags (a busy node), and they are lost with the writer. Returns whether they all
        arrived within ``timeout_s``; logs a warning when not.
        """
        delivered = self._publisher.wait_for_all_acked(Duration(seconds=timeout_s))
        if not delivered:
            self.get_logger().warning(
                f'not every sample was acknowledged within {timeout_s} s of the end')
        return delivered

    def _tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self._start_ns is None:
            if self._publisher.get_subscription_count() < self._wait_for:
                return
            self._start_ns = now_ns
        elif now_ns < self._start_ns:
            # The clock went back (a sim-time bag looped): start the profile again.
            self.get_logger().warning('clock jumped back; restarting the profile')
            self._start_ns = now_ns
        elapsed_ns = now_ns - self._start_ns
        duration = self._value('duration')
        if duration > 0.0 and elapsed_ns >= duration * _NS_PER_S:
            self._timer.cancel()  # type: ignore[union-attr]  # set before the first tick
            if not self.finished.done():
                self.get_logger().info(f'duration of {duration} s ended')
                self.finished.set_result(True)
            return
        t = elapsed_ns * 1e-9
        phi, omega, _ = profile_state(self._profile, t, self._settings)
        message = JointState()
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(now_ns, _NS_PER_S)
        message.name = [self._value('joint_name')]
        message.position = [
            measured_position(phi, self._value('encoder_counts'), self._value('wrap_position'))]
        if self._value('publish_velocity'):
            message.velocity = [omega]
        if self._value('publish_effort'):
            message.effort = [self._value('torque')]
        self._publisher.publish(message)


def help_text() -> str:
    """Return what ``ujoint_drive --help`` prints: how to run it, and every parameter."""
    lines = ['usage: ros2 run ujoint_ros ujoint_drive [--help] [--ros-args -p NAME:=VALUE ...]',
             '',
             __doc__.strip().split('\n\n')[0].strip(),
             f'Publishes on the relative topic {TOPIC}.',
             '']
    return '\n'.join(lines + parameter_help_lines(DRIVE_SPECS))


def main(args: Optional[list[str]] = None) -> int:
    """
    Run ``ujoint_drive`` until ``duration`` ends or it is stopped or shut down: exit 0.

    ``--help`` or ``-h``, wherever it stands: the parameters, and no node, no publishing. A
    parameter it cannot run with (a bad ``--ros-args -p`` value): one ``cannot start:`` line
    naming it, exit 1 (:func:`ujoint_ros.node_main.run_node`).
    """
    return run_node(args, DRIVE_NODE_NAME, help_text, DriveNode, _publish_until_done,
                    (ParameterException,))


def _publish_until_done(node: DriveNode, stop_requested: Callable[[], bool]) -> None:
    """Publish until ``duration`` ends or a stop; at the end, wait for the last samples' acks."""
    spin_until(node, lambda: stop_requested() or node.finished.done())
    if node.finished.done():
        node.wait_until_delivered()


if __name__ == '__main__':
    raise SystemExit(main())
