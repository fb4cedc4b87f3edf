# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_command``: commands for the output shaft turned into commands for the motor.

A stack's controllers command the output shaft (the wheel, the tool); only the motor on the
input shaft can be commanded. This node converts through the joint's exact inverse
(:mod:`ujoint_ros.command`, :meth:`ujoint_ros.model.CardanJoint.solve_input`). Topics, all
relative:

- subscribes ``output_command`` (sensor_msgs/JointState naming ``output_joint``: position
  and/or velocity and/or effort) and publishes ``input_command`` (sensor_msgs/JointState of
  ``input_joint``, the same fields converted, the same header) and ``input_command_array``
  (std_msgs/Float64MultiArray: the one interface ``command_interface`` names, as
  forward_command_controller takes it);
- subscribes ``output_trajectory`` (trajectory_msgs/JointTrajectory naming ``output_joint``)
  and publishes ``input_trajectory`` (the same for ``input_joint``, same header, points added
  so that joint_trajectory_controller's interpolation maps through the joint to within
  ``trajectory_tolerance``);
- subscribes ``input_joint_states`` (sensor_msgs/JointState, optional): the measured motor,
  whose angle keeps the turn count and at whose angle velocity and effort commands are
  converted; with ``shaft_angle_joint``, the moving bend too;
- publishes ``/diagnostics`` at 1 Hz.

Bad commands are counted, logged (throttled) and dropped; the node goes on.
"""

from collections import Counter
import math
import sys
import time
from typing import Any, Iterable, Optional, Sequence

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from ujoint_ros.command import CommandConverter, input_trajectory, interpolation, trajectory
from ujoint_ros.command_parameters import (check_command_parameters, COMMAND_NODE_NAME,
                                           COMMAND_SPECS)
from ujoint_ros.node import parameter_descriptor, qos_profile
from ujoint_ros.node_main import check_parameter_change, run_node, spin_until
from ujoint_ros.parameters import parameter_help_lines

OUTPUT_COMMAND = 'output_command'
INPUT_COMMAND = 'input_command'
INPUT_COMMAND_ARRAY = 'input_command_array'
OUTPUT_TRAJECTORY = 'output_trajectory'
INPUT_TRAJECTORY = 'input_trajectory'
INPUT_JOINT_STATES = 'input_joint_states'
DIAGNOSTICS = '/diagnostics'

#: Why a command, a trajectory or a measured input was dropped (diagnostics ``dropped.*``).
DROP_REASONS = ('joint_missing', 'length_mismatch', 'no_value', 'non_finite',
                'time_backwards', 'no_points', 'no_positions', 'fields_mixed',
                'times_not_increasing', 'tolerance_unmet', 'bend_out_of_range', 'out_of_range')
#: Longest wait (s) of one executor turn: how soon a stop signal is seen at the latest.
SPIN_BACKSTOP = 0.2
_NS = 1_000_000_000


class CommandDropped(Exception):
    """A command that cannot be converted; ``reason`` is one of :data:`DROP_REASONS`."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


def _stamp_seconds(stamp: Any) -> float:
    seconds: float = stamp.sec + stamp.nanosec * 1e-9
    return seconds


def _field(values: Sequence[float], index: int, count: int, what: str) -> Optional[float]:
    """Return one joint's value of a JointState field: None when empty, else checked."""
    if len(values) == 0:
        return None
    if len(values) != count:
        raise CommandDropped('length_mismatch', f'{what} has {len(values)} values for '
                                                f'{count} joints')
    value = float(values[index])
    if not math.isfinite(value):
        raise CommandDropped('non_finite', f'{what} is {value!r}')
    return value


def _joint_index(names: Iterable[str], joint: str, topic: str) -> int:
    try:
        return list(names).index(joint)
    except ValueError:
        raise CommandDropped('joint_missing', f'{topic} names {list(names)}, not '
                                              f'{joint!r}') from None


class CommandNode(Node):
    """The command node; see the module docstring for its topics."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(COMMAND_NODE_NAME, **kwargs)
        for spec in COMMAND_SPECS:
            self.declare_parameter(spec.name, spec.default, parameter_descriptor(spec))
        self._values = {spec.name: self.get_parameter(spec.name).value for spec in COMMAND_SPECS}
        joint = check_command_parameters(self._values)   # ValueError: main() says why, exit 1
        self.converter = CommandConverter(joint)
        self.add_on_set_parameters_callback(self._check_parameter_change)
        self.add_post_set_parameters_callback(self._apply_parameter_change)
        qos = qos_profile(self._values['qos_reliability'], self._values['qos_depth'])
        self._pub_command = self.create_publisher(JointState, INPUT_COMMAND, qos)
        self._pub_array = self.create_publisher(Float64MultiArray, INPUT_COMMAND_ARRAY, qos)
        self._pub_trajectory = self.create_publisher(JointTrajectory, INPUT_TRAJECTORY, qos)
        self._pub_diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._sub_command = self.create_subscription(JointState, OUTPUT_COMMAND,
                                                     self._on_command, qos)
        self._sub_trajectory = self.create_subscription(JointTrajectory, OUTPUT_TRAJECTORY,
                                                        self._on_trajectory, qos)
        self._sub_measured = self.create_subscription(JointState, INPUT_JOINT_STATES,
                                                      self._on_measured, qos)
        self.counts: Counter[str] = Counter()
        self.drops: Counter[str] = Counter()
        self._last_command_time = -math.inf
        self._last_measured_time = -math.inf
        # time.monotonic() of the last measured input
        self._last_measured_at: Optional[float] = None
        # (alpha, alpha-dot, alpha-double-dot) measured
        self._bend: Optional[tuple[float, float, float]] = None
        # (points in, points out, largest error, interpolation, turn offset)
        self._last_trajectory: Optional[tuple[int, int, float, str, float]] = None
        self._diagnostics_timer = self.create_timer(1.0, self.publish_diagnostics)
        self.get_logger().info(
            f'ready: {self.get_fully_qualified_name()} {self._sub_command.topic_name} -> '
            f'{self._pub_command.topic_name}, {self._pub_array.topic_name} '
            f'({self._values["command_interface"]}); {self._sub_trajectory.topic_name} -> '
            f'{self._pub_trajectory.topic_name}')

    # -- inputs --------------------------------------------------------------------------------

    def _drop(self, error: CommandDropped, what: str) -> None:
        self.drops[error.reason] += 1
        self.get_logger().warn(f'dropped {what}: {error}', throttle_duration_sec=5.0)

    def _bend_now(self) -> Optional[tuple[float, float, float]]:
        """Return the moving bend as measured, or None (a fixed bend, or none measured yet)."""
        return self._bend if self._values['shaft_angle_joint'] else None

    def _on_measured(self, message: Any) -> None:
        """Take the motor's measured state (and a moving bend's): the reference of commands."""
        self.counts['measured'] += 1
        try:
            names = list(message.name)
            index = _joint_index(names, self._values['input_joint'], INPUT_JOINT_STATES)
            angle = _field(message.position, index, len(names), 'position')
            if angle is None:
                raise CommandDropped('no_value', 'the input has no position')
            speed = _field(message.velocity, index, len(names), 'velocity')
            bend = None
            if self._values['shaft_angle_joint']:
                k = _joint_index(names, self._values['shaft_angle_joint'], INPUT_JOINT_STATES)
                alpha = _field(message.position, k, len(names), 'bend position')
                rate = _field(message.velocity, k, len(names), 'bend velocity')
                if alpha is None or not 0.0 <= alpha < 0.5 * math.pi:
                    raise CommandDropped('bend_out_of_range', f'bend angle {alpha!r} is not in '
                                                              '[0, pi/2) rad')
                bend = (alpha, 0.0 if rate is None else rate, 0.0)
        except CommandDropped as error:
            self._drop(error, f'a measured input on {self._sub_measured.topic_name}')
            return
        stamp = _stamp_seconds(message.header.stamp)
        self.converter.measured(stamp if stamp > 0.0 else self._now(), angle, speed)
        if bend is not None:
            self._bend = bend
        self._last_measured_at = time.monotonic()
        self.counts['measured_accepted'] += 1

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_command(self, message: Any) -> None:
        self.counts['commands'] += 1
        try:
            names = list(message.name)
            index = _joint_index(names, self._values['output_joint'], OUTPUT_COMMAND)
            fields = [_field(getattr(message, name), index, len(names), name)
                      for name in ('position', 'velocity', 'effort')]
            if all(value is None for value in fields):
                raise CommandDropped('no_value', 'the command has no position, velocity or '
                                                 'effort')
            stamp = _stamp_seconds(message.header.stamp)
            stamp = stamp if stamp > 0.0 else self._now()
            if stamp < self._last_command_time:
                raise CommandDropped('time_backwards', f'stamp {stamp:.9f} s is before the '
                                                       'last command at '
                                                       f'{self._last_command_time:.9f} s')
            position, velocity, effort = fields
            try:
                converted = self.converter.convert(stamp, position, velocity, effort,
                                                   bend=self._bend_now())
            except ValueError as error:
                raise CommandDropped('out_of_range', str(error)) from None
            if not all(math.isfinite(v) for v in converted if v is not None):
                raise CommandDropped('out_of_range', f'the converted command {converted} is '
                                                     'not finite')
        except CommandDropped as error:
            self._drop(error, f'a command on {self._sub_command.topic_name}')
            return
        self._last_command_time = stamp
        out = JointState()
        out.header = message.header
        out.name = [self._values['input_joint']]
        for name, value in zip(('position', 'velocity', 'effort'), converted[:3]):
            if value is not None:
                setattr(out, name, [value])
        self._pub_command.publish(out)
        interface = self._values['command_interface']
        value = getattr(converted, interface)
        if value is None:
            self.counts[f'array_skipped.no_{interface}'] += 1
        else:
            self._pub_array.publish(Float64MultiArray(data=[value]))
        self.counts['commands_converted'] += 1

    def _on_trajectory(self, message: Any) -> None:
        self.counts['trajectories'] += 1
        try:
            out = self._convert_trajectory(message)
        except CommandDropped as error:
            self._drop(error, f'a trajectory on {self._sub_trajectory.topic_name}')
            return
        self._pub_trajectory.publish(out)
        self.counts['trajectories_converted'] += 1

    def _convert_trajectory(self, message: Any) -> Any:
        """Return the input's JointTrajectory of an output's; CommandDropped says why not."""
        names = list(message.joint_names)
        index = _joint_index(names, self._values['output_joint'], OUTPUT_TRAJECTORY)
        points = message.points
        if not points:
            raise CommandDropped('no_points', 'the trajectory has no points')
        columns: dict[str, Any] = {}   # lists of floats (every point has the field), or None
        for field in ('positions', 'velocities', 'accelerations', 'effort'):
            given = [len(getattr(point, field)) > 0 for point in points]
            if any(given) and not all(given):
                raise CommandDropped('fields_mixed', f'some points have {field}, others not')
            columns[field] = ([_field(getattr(point, field), index, len(names), field)
                               for point in points] if all(given) else None)
        if columns['positions'] is None:
            raise CommandDropped('no_positions', 'the points have no positions')
        times = [point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
                 for point in points]
        try:
            output = trajectory(times, columns['positions'], columns['velocities'],
                                columns['accelerations'], columns['effort'])
        except ValueError as error:
            reason = 'times_not_increasing' if 'times' in str(error) else 'fields_mixed'
            raise CommandDropped(reason, str(error)) from None
        reference = self.converter.reference(self._now())
        bend = self._bend_now()
        try:
            converted, offset, largest_error = input_trajectory(
                self.converter.joint, output, self._values['trajectory_tolerance'],
                reference_angle=None if reference is None else reference[0],
                bend=None if bend is None else (
                    lambda t, b=bend: (b[0], 0.0, 0.0)))  # type: ignore[misc]  # b's default
        except ValueError as error:
            raise CommandDropped('tolerance_unmet', str(error)) from None
        self._last_trajectory = (len(points), converted.times.size, largest_error,
                                 interpolation(output), offset)
        result = JointTrajectory()
        result.header = message.header
        result.joint_names = [self._values['input_joint']]
        fields = (('positions', converted.positions), ('velocities', converted.velocities),
                  ('accelerations', converted.accelerations), ('effort', converted.efforts))
        for k, t in enumerate(converted.times):
            point = JointTrajectoryPoint()
            sec, nanosec = divmod(int(round(t * _NS)), _NS)
            point.time_from_start = Duration(sec=sec, nanosec=nanosec)
            for name, values in fields:
                if values is not None:
                    setattr(point, name, [float(values[k])])
            result.points.append(point)
        return result

    # -- parameters ----------------------------------------------------------------------------

    def _check_parameter_change(self, parameters: Sequence[Any]) -> Any:
        return check_parameter_change(self._values, parameters, check_command_parameters)

    def _apply_parameter_change(self, parameters: Sequence[Any]) -> None:
        for parameter in parameters:
            if parameter.name in self._values:
                self._values[parameter.name] = parameter.value
        # The geometry may have changed: the converter keeps its turn offset and references.
        self.converter.joint = check_command_parameters(self._values)

    # -- diagnostics ---------------------------------------------------------------------------

    def diagnostics_status(self) -> Any:
        """Return the node's DiagnosticStatus: counts, drops, the turn count's reference."""
        values = self._values
        problems: list[str]
        level, problems = DiagnosticStatus.OK, []
        dropped = sum(self.drops.values())
        if dropped:
            level = DiagnosticStatus.WARN
            problems.append(f'{dropped} commands or inputs dropped')
        age = (None if self._last_measured_at is None
               else time.monotonic() - self._last_measured_at)
        if age is not None and age > values['stale_timeout']:
            level = DiagnosticStatus.WARN
            problems.append(f'measured input stale for {age:.1f} s')
        if values['shaft_angle_joint'] and self._bend is None:
            level = DiagnosticStatus.WARN
            problems.append(f'no bend measured on {values["shaft_angle_joint"]} yet: '
                            'shaft_angle used')
        # _bend_now() is the same at both calls, which mypy cannot know.
        alpha = (values['shaft_angle'] if self._bend_now() is None
                 else self._bend_now()[0])  # type: ignore[index]
        if alpha >= values['lock_warning_angle']:
            level = DiagnosticStatus.WARN
            problems.append(f'shaft angle {math.degrees(alpha):.1f} deg nears the lock at 90')
        offset = self.converter.offset
        pairs = [(key, str(self.counts[key])) for key in (
            'commands', 'commands_converted', 'trajectories', 'trajectories_converted',
            'measured', 'measured_accepted')]
        pairs += [(f'dropped.{reason}', str(self.drops[reason])) for reason in DROP_REASONS]
        pairs += [(key, str(count)) for key, count in sorted(self.counts.items())
                  if key.startswith('array_skipped')]
        pairs += [
            ('command_interface', values['command_interface']),
            ('turn_reference', self.converter.source),
            ('turn_offset_rad', 'not set' if offset is None else f'{offset:.9g}'),
            ('last_measured_age_s', 'never' if age is None else f'{age:.3f}'),
            ('shaft_angle_rad', f'{alpha:.9g}'),
        ]
        if self._last_trajectory is not None:
            points_in, points_out, error, kind, trajectory_offset = self._last_trajectory
            pairs += [('trajectory.points_in', str(points_in)),
                      ('trajectory.points_out', str(points_out)),
                      ('trajectory.interpolation', kind),
                      ('trajectory.max_error_rad', f'{error:.3g}'),
                      ('trajectory.turn_offset_rad', f'{trajectory_offset:.9g}')]
        return DiagnosticStatus(
            level=bytes([level]) if isinstance(level, int) else level,
            name=self.get_fully_qualified_name(),
            message='; '.join(problems) if problems else 'OK',
            hardware_id=f'{self.get_namespace().rstrip("/")}/{values["input_joint"]}',
            values=[KeyValue(key=k, value=v) for k, v in pairs])

    def publish_diagnostics(self) -> None:
        """Publish one DiagnosticArray on /diagnostics."""
        array = DiagnosticArray(status=[self.diagnostics_status()])
        array.header.stamp = self.get_clock().now().to_msg()
        self._pub_diagnostics.publish(array)


def help_text() -> str:
    """Return what ``ujoint_command --help`` prints: how to run it, its topics, parameters."""
    lines = [
        'usage: ros2 run ujoint_ros ujoint_command [--help] [--ros-args -p NAME:=VALUE ...]',
        '',
        "Commands for the output shaft of a Cardan joint, turned into the motor's (the input",
        'shaft) through the exact inverse of the joint.',
        '',
        f'topics (relative): {OUTPUT_COMMAND} (sensor_msgs/JointState) -> {INPUT_COMMAND}',
        f'  (sensor_msgs/JointState) and {INPUT_COMMAND_ARRAY} (std_msgs/Float64MultiArray);',
        f'  {OUTPUT_TRAJECTORY} -> {INPUT_TRAJECTORY} (trajectory_msgs/JointTrajectory);',
        f'  {INPUT_JOINT_STATES} (sensor_msgs/JointState, optional: the measured motor);',
        f'  {DIAGNOSTICS}.',
        '']
    return '\n'.join(lines + parameter_help_lines(COMMAND_SPECS))


def main(args: Optional[list[str]] = None) -> int:
    """
    Run ``ujoint_command``; exit 1 with a message for a parameter it cannot run with.

    ``--help`` (also after ``--ros-args``) prints the topics and parameters and starts no
    DDS participant. SIGINT and SIGTERM stop it, exit 0 (see :mod:`ujoint_ros.node_main`).
    """
    return run_node(args, COMMAND_NODE_NAME, help_text, CommandNode, spin_until,
                    (ValueError, ParameterException))


if __name__ == '__main__':
    sys.exit(main())
