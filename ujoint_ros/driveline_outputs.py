# SPDX-License-Identifier: Apache-2.0
"""
One input JointState through the whole driveline: input rules, the chain, the output messages.

The same for ``ujoint_driveline_node`` and ``ujoint_driveline replay`` (no rclpy here):
:class:`DrivelineOutputs` takes a message as :func:`ujoint_ros.cdr.read_joint_state` reads
it, applies the single-joint node's input rules and estimator
(:class:`ujoint_ros.pipeline.JointPipeline`, which counts drops and repairs by reason), solves
every joint of the :class:`ujoint_ros.driveline.Driveline` in one call and returns the CDR bytes
of every output, in the order of :attr:`DrivelineOutputs.topics`.

Outputs (relative names, each stamped with the input's stamp), for joint i = 1..n and
shaft k = 1..n+1 (shaft 1 the input):

- ``driveline_joint_states`` (sensor_msgs/JointState): joints ``PREFIXshaft_k_joint``, every
  shaft's angle (rad), speed (rad/s) and, with an input effort, driving torque (N*m).
- ``cross_joint_states`` (sensor_msgs/JointState): joints ``PREFIXcross_i_joint``, each cross's
  roll gamma_i (rad) and its rate (rad/s), the xacro's cross joints.
- ``joint_i/output_joint_states`` (sensor_msgs/JointState): joint ``PREFIXshaft_{i+1}_joint``,
  the joint's output shaft as ``ujoint_node`` of that joint would publish it.
- ``joint_i/output_shaft_acceleration`` (geometry_msgs/AccelStamped): frame
  ``PREFIXshaft_{i+1}``, angular z the shaft's acceleration (rad/s^2), the rest zero.
- ``joint_i/cross_orientation`` (geometry_msgs/QuaternionStamped): the cross in the
  driveline's frame.
- ``joint_i/cross_wrench`` (geometry_msgs/WrenchStamped): frame ``PREFIXcross_i``, the Euler
  moment the yokes apply to the cross (N*m), force zero.
"""

from typing import Any, Callable, Mapping, Optional, Sequence, Union

from ujoint_ros import cdr
from ujoint_ros.driveline import Driveline, DrivelineSolution
from ujoint_ros.driveline_parameters import (check_parameters, cross_joint_name,
                                             CROSS_JOINT_STATES, cross_link_name,
                                             DRIVELINE_JOINT_STATES, joint_topic,
                                             shaft_joint_name, shaft_link_name)
from ujoint_ros.pipeline import JointPipeline

JOINT_STATE = 'sensor_msgs/msg/JointState'
QUATERNION_STAMPED = 'geometry_msgs/msg/QuaternionStamped'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
ACCEL_STAMPED = 'geometry_msgs/msg/AccelStamped'
_ZERO3 = (0.0, 0.0, 0.0)


class DrivelineOutputs:
    """
    The driveline node's work for one input, from the parameter ``values`` (checked here).

    Raises ValueError naming the bad parameter. ``pipeline`` counts what the input rules did;
    ``driveline`` is the chain the outputs come from.
    """

    def __init__(self, values: Mapping[str, Any]) -> None:
        self.values = dict(values)
        driveline, settings = check_parameters(self.values)
        # The pipeline's joint is the first one: it applies the input rules, not the model.
        self.pipeline = JointPipeline(driveline.joints[0], settings, values['input_joint'])
        self.set_driveline(driveline)
        prefix = values['urdf_prefix']
        joints = len(driveline.joints)
        self.shaft_names = [shaft_joint_name(prefix, k + 1) for k in range(joints + 1)]
        self.cross_names = [cross_joint_name(prefix, i + 1) for i in range(joints)]
        self.topics = [(DRIVELINE_JOINT_STATES, JOINT_STATE), (CROSS_JOINT_STATES, JOINT_STATE)]
        self._encode_output: list[Callable[..., bytes]] = []
        self._encode_acceleration: list[Callable[..., bytes]] = []
        self._encode_cross_wrench: list[Callable[..., bytes]] = []
        for i in range(joints):
            self.topics += [(joint_topic(i + 1, 'output_joint_states'), JOINT_STATE),
                            (joint_topic(i + 1, 'output_shaft_acceleration'), ACCEL_STAMPED),
                            (joint_topic(i + 1, 'cross_orientation'), QUATERNION_STAMPED),
                            (joint_topic(i + 1, 'cross_wrench'), WRENCH_STAMPED)]
            self._encode_output.append(cdr.JointStateEncoder('', self.shaft_names[i + 1]).encode)
            # AccelStamped is laid out as WrenchStamped: a header and two Vector3.
            self._encode_acceleration.append(
                cdr.WrenchStampedEncoder(shaft_link_name(prefix, i + 2)).encode)
            self._encode_cross_wrench.append(
                cdr.WrenchStampedEncoder(cross_link_name(prefix, i + 1)).encode)
        self._encode_orientation = cdr.QuaternionStampedEncoder(driveline.frame).encode
        self._encode_crosses = cdr.JointStatesEncoder('', self.cross_names).encode
        #: the last accepted input's PipelineOutput and DrivelineSolution, or None
        self.last: Optional[tuple[Any, DrivelineSolution]] = None

    def set_driveline(self, driveline: Driveline) -> None:
        """Use ``driveline`` (same points, other inertias) from the next input on."""
        self.driveline = driveline

    def process_read(self, layout: Any, sec: int, nanosec: int, values: Sequence[float],
                     receive_time_ns: Union[int, Callable[[], int]]
                     ) -> Optional[list[bytes]]:
        """
        Return the outputs' bytes for one input, in :attr:`topics` order, or None if dropped.

        Arguments as :meth:`ujoint_ros.pipeline.JointPipeline.accept_read`.
        """
        accepted = self.pipeline.accept_read(layout, sec, nanosec, values, receive_time_ns)
        if accepted is None:
            return None
        s = self.driveline.solve(accepted.phi1, accepted.omega1, accepted.epsilon1,
                                 accepted.torque1)
        self.last = (accepted, s)
        return self.encode(accepted.sec, accepted.nanosec, s)

    def encode(self, sec: int, nanosec: int, s: DrivelineSolution) -> list[bytes]:
        """Return the outputs' bytes of the :class:`DrivelineSolution` ``s`` (one sample)."""
        angle, speed = s.angle.tolist(), s.speed.tolist()
        acceleration = s.acceleration.tolist()
        torque = None if s.torque is None else s.torque.tolist()
        out = [cdr.encode_joint_state(sec, nanosec, '', self.shaft_names, angle, speed,
                                      torque or []),
               self._encode_crosses(sec, nanosec, s.cross_roll.tolist(),
                                    s.cross_roll_rate.tolist())]
        quaternions = s.cross_quaternion.tolist()
        for i, joint in enumerate(s.joints):
            out.append(self._encode_output[i](sec, nanosec, angle[i + 1], speed[i + 1],
                                              None if torque is None else torque[i + 1]))
            out.append(self._encode_acceleration[i](sec, nanosec, *_ZERO3, 0.0, 0.0,
                                                    acceleration[i + 1]))
            out.append(self._encode_orientation(sec, nanosec, *quaternions[i]))
            out.append(self._encode_cross_wrench[i](sec, nanosec, *_ZERO3,
                                                    *joint.cross_moment))
        return out
