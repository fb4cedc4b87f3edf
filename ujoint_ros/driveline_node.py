# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_driveline_node``: a whole driveline of Cardan joints on live ROS 2 topics.

From the input shaft's ``input_joint_states`` (sensor_msgs/JointState), in one callback and no
DDS hop per joint: every shaft's angle, speed, acceleration and torque, each cross's
orientation, roll and moment (topics in :mod:`ujoint_ros.driveline_outputs`). The input rules,
the estimator and the QoS are ``ujoint_node``'s (:mod:`ujoint_ros.pipeline`); the geometry
comes from the ``driveline_file`` (:mod:`ujoint_ros.driveline`). Inputs are taken on a thread
of their own (:mod:`ujoint_ros.input_thread`), as ``ujoint_node`` does; the executor serves the
parameters and ``/diagnostics`` (1 Hz).
"""

import sys
import time
from typing import Any, Callable, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, QuaternionStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from ujoint_ros import cdr, rclpy_private
from ujoint_ros.driveline_outputs import DrivelineOutputs
from ujoint_ros.driveline_parameters import (driveline_of, DRIVELINE_PARAMETERS,
                                             INPUT_JOINT_STATES, NODE_NAME, SPEC_BY_NAME, SPECS)
from ujoint_ros.input_thread import InputThread
from ujoint_ros.node import declare_parameters, qos_profile
from ujoint_ros.node_main import run_node, spin_with_input
from ujoint_ros.parameters import check_parameter_value, parameter_help_lines
from ujoint_ros.pipeline import DROP_MALFORMED

_TYPES = {'sensor_msgs/msg/JointState': JointState,
          'geometry_msgs/msg/QuaternionStamped': QuaternionStamped,
          'geometry_msgs/msg/WrenchStamped': WrenchStamped,
          'geometry_msgs/msg/AccelStamped': AccelStamped}


class StartupError(Exception):
    """A parameter or driveline file the node cannot run with."""


class DrivelineNode(Node):
    """The live driveline node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._values = declare_parameters(self, SPECS, StartupError)
        try:
            self.outputs = DrivelineOutputs(self._values)
        except ValueError as error:
            raise StartupError(str(error)) from None
        self.add_on_set_parameters_callback(self._check_parameter_change)
        qos = qos_profile(self._values['qos_reliability'], self._values['qos_depth'])
        self._publishers_in_order = [self.create_publisher(_TYPES[msgtype], name, qos)
                                     for name, msgtype in self.outputs.topics]
        self._publish = [rclpy_private.bytes_publisher(publisher)
                         for publisher in self._publishers_in_order]
        self.received = 0
        self._last_input: Optional[float] = None
        self.input = InputThread(self, JointState, INPUT_JOINT_STATES, self._on_input, qos,
                                 raw=True, keep_in_use=[p.handle for p in
                                                        self._publishers_in_order])
        self._pub_diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self.publish_diagnostics)
        line = self.outputs.driveline
        self.get_logger().info(
            f'ready: {self.get_fully_qualified_name()} driveline {line.source}, '
            f'{len(line.joints)} joints in frame {line.frame}; ' + '; '.join(line.describe()))

    def destroy_node(self) -> None:
        """Stop and join the input thread, which uses the node's handles; destroy the node."""
        self.input.stop()
        super().destroy_node()

    def _on_input(self, data: bytes) -> None:
        self.received += 1
        self._last_input = time.monotonic()
        try:
            layout, sec, nanosec, values = cdr.read_joint_state(data)
        except cdr.CdrError as error:
            self.outputs.pipeline.drop(DROP_MALFORMED)
            self.get_logger().warn(f'dropped a malformed JointState: {error}',
                                   throttle_duration_sec=5.0)
            return
        out = self.outputs.process_read(layout, sec, nanosec, values, self._receive_time_ns)
        if out is None:
            drops = self.outputs.pipeline.drops
            if set(drops) != {'warmup'}:
                self.get_logger().warn(f'dropping inputs, so far by reason: {dict(drops)}',
                                       throttle_duration_sec=5.0)
            return
        for publish, message in zip(self._publish, out):
            publish(message)

    def _receive_time_ns(self) -> int:
        nanoseconds: int = self.get_clock().now().nanoseconds
        return nanoseconds

    def _check_parameter_change(self, changed: Sequence[Any]) -> Any:
        values = dict(self._values)
        for parameter in changed:
            spec = SPEC_BY_NAME.get(parameter.name)
            if spec is None:
                continue   # use_sim_time and the like: rclpy's own
            if spec.read_only:
                return SetParametersResult(successful=False,
                                           reason=f'{parameter.name} is read-only')
            try:
                check_parameter_value(spec, parameter.value)
            except ValueError as error:
                return SetParametersResult(successful=False, reason=str(error))
            values[parameter.name] = parameter.value
        if any(p.name in DRIVELINE_PARAMETERS for p in changed):
            try:
                driveline = driveline_of(values)
            except ValueError as error:
                return SetParametersResult(successful=False, reason=str(error))
            with self.input.lock:
                self.outputs.set_driveline(driveline)
        self._values = values
        return SetParametersResult(successful=True)

    def diagnostics_status(self) -> Any:
        """Return the node's DiagnosticStatus: counts by reason, input age, the geometry."""
        pipeline = self.outputs.pipeline
        age = None if self._last_input is None else time.monotonic() - self._last_input
        stale = age is None or age > self._values['stale_timeout']
        pairs = [('received', str(self.received)), ('accepted', str(pipeline.accepted)),
                 ('last_input_age_s', 'never' if age is None else f'{age:.3f}')]
        pairs += [(f'dropped.{k}', str(v)) for k, v in sorted(pipeline.drops.items())]
        pairs += [(f'repaired.{k}', str(v)) for k, v in sorted(pipeline.repairs.items())]
        line = self.outputs.driveline
        for i, (a, b) in enumerate(zip(line.bends, line.yoke_phases)):
            pairs += [(f'joint_{i + 1}.shaft_angle_rad', f'{a:.9f}'),
                      (f'joint_{i + 1}.yoke_phase_rad', f'{b:.9f}')]
        return DiagnosticStatus(
            level=DiagnosticStatus.WARN if stale else DiagnosticStatus.OK,
            name=self.get_fully_qualified_name(), hardware_id=line.frame,
            message='no recent input' if stale else 'running',
            values=[KeyValue(key=k, value=v) for k, v in pairs])

    def publish_diagnostics(self) -> None:
        """Publish one DiagnosticArray on /diagnostics."""
        with self.input.lock:
            status = self.diagnostics_status()
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._pub_diagnostics.publish(array)


def help_text() -> str:
    """Return what ``--help`` prints: usage, topics, every parameter with its default."""
    lines = ['usage: ros2 run ujoint_ros ujoint_driveline_node [--help] '
             '[--ros-args -p driveline_file:=FILE -p NAME:=VALUE ...]', '',
             __doc__.strip().split('\n\n')[1].strip(), '']
    return '\n'.join(lines + parameter_help_lines(SPECS))


def main(args: Optional[list[str]] = None) -> int:
    """Run ``ujoint_driveline_node``; exit 1 with a message for a bad parameter or file."""
    return run_node(args, NODE_NAME, help_text, DrivelineNode, _spin, (StartupError,))


def _spin(node: DrivelineNode, stop_requested: Callable[[], bool]) -> None:
    """Serve ``node``: its input thread takes the inputs, an executor the rest."""
    spin_with_input(node, node.input, stop_requested)


if __name__ == '__main__':
    sys.exit(main())
