# SPDX-License-Identifier: Apache-2.0
"""
RViz markers of one Cardan joint sample: shafts, yokes, cross and torque arrows.

Everything is drawn in the model's base frame (see :mod:`ujoint_ros.model`): ``x3`` along the
input shaft, which lies on the input side (``z < 0``); the output shaft along
``d = (0, sin a, cos a)``; the cross at the origin with its input-yoke pin ``pa = R e1`` and its
output-yoke pin ``pb = R e3``, ``R`` the rotation of the cross quaternion.

Parts and their fixed marker ids (:data:`MARKER_IDS`), all in one namespace:

- ``input_shaft``, ``output_shaft``: cylinders along ``-x3`` and ``+d`` behind the yokes.
- ``input_yoke``, ``output_yoke``: line lists, a fork whose two prongs run parallel to the shaft
  from the bridge to the ends of the yoke's pin (``+-size/2 pa``, ``+-size/2 pb``).
- ``cross_input_pin``, ``cross_output_pin``: the two arms of the cross, cylinders along ``pa``
  and ``pb``. A cylinder's axis is its own ``z``: the output-pin arm's orientation is the cross
  quaternion ``q`` itself; the input-pin arm's is ``q * qy(+90 deg)``, which lays that ``z``
  along the cross's ``x1``.
- ``input_shaft_moment``, ``output_shaft_moment``: arrows of the moments the joint applies to
  the shafts (N*m, base frame), drawn from the middle of each shaft; present only when the
  solution has them (an input torque was given), otherwise sent as DELETE so that no stale
  arrow stays on screen.
- ``cross_moment``: arrow of the moment the yokes apply to the cross, turned into the base
  frame, drawn from the centre.

Arrow lengths are the moment times ``torque_scale`` (m per N*m). All sizes derive from ``size``
(m), the cross's span from pin end to pin end.
"""

import math
from typing import Any, Optional, Sequence

from geometry_msgs.msg import Point
from geometry_msgs.msg import Pose
from geometry_msgs.msg import Quaternion
from geometry_msgs.msg import Vector3
from std_msgs.msg import ColorRGBA
from std_msgs.msg import Header
from ujoint_ros.model import CardanJoint, JointSolution
from visualization_msgs.msg import Marker
from visualization_msgs.msg import MarkerArray

#: A point or a vector (m, or N*m for a moment): x, y, z.
Vector3Tuple = tuple[float, float, float]

#: Fixed marker id of each part.
MARKER_IDS = {
    'input_shaft': 0,
    'output_shaft': 1,
    'input_yoke': 2,
    'output_yoke': 3,
    'cross_input_pin': 4,
    'cross_output_pin': 5,
    'input_shaft_moment': 6,
    'output_shaft_moment': 7,
    'cross_moment': 8,
}

#: Proportions of the drawing, as fractions of ``size`` (the cross's span, m).
SHAFT_LENGTH = 2.5
SHAFT_DIAMETER = 0.2
YOKE_DEPTH = 0.6
YOKE_LINE_WIDTH = 0.06
PIN_DIAMETER = 0.12
ARROW_SHAFT_DIAMETER = 0.08
ARROW_HEAD_DIAMETER = 0.16

_COLORS = {
    'input_shaft': (0.25, 0.45, 0.85, 1.0),
    'output_shaft': (0.90, 0.55, 0.15, 1.0),
    'input_yoke': (0.25, 0.45, 0.85, 1.0),
    'output_yoke': (0.90, 0.55, 0.15, 1.0),
    'cross_input_pin': (0.65, 0.65, 0.70, 1.0),
    'cross_output_pin': (0.50, 0.50, 0.55, 1.0),
    'input_shaft_moment': (0.85, 0.15, 0.15, 1.0),
    'output_shaft_moment': (0.15, 0.70, 0.25, 1.0),
    'cross_moment': (0.75, 0.20, 0.75, 1.0),
}

_HALF_SQRT2 = math.sqrt(0.5)


def joint_markers(joint: CardanJoint, solution: JointSolution, base_frame: str, stamp: Any,
                  ns: str = 'ujoint', torque_scale: float = 0.05, size: float = 0.1,
                  shaft_angle: Optional[float] = None) -> Any:
    """
    Return a ``visualization_msgs/MarkerArray`` drawing one joint sample.

    ``joint`` a :class:`ujoint_ros.model.CardanJoint`; ``solution`` the
    :class:`ujoint_ros.model.JointSolution` of ``joint.solve`` with float inputs (one sample);
    ``base_frame`` the frame id of the model's base frame; ``stamp`` a
    ``builtin_interfaces/Time`` (or an ``rclpy.time.Time``); ``torque_scale`` arrow length per
    moment (m per N*m); ``size`` the cross's span (m), from which every other size follows.
    ``shaft_angle`` the bend (rad) of a moving one, where the output shaft is drawn (default
    the joint's). Markers are ADD (DELETE for an absent shaft moment), ``frame_locked`` False,
    lifetime 0.
    """
    if hasattr(stamp, 'to_msg'):
        stamp = stamp.to_msg()
    qx, qy, qz, qw = (float(v) for v in solution.cross_quaternion)
    rotation = _rotation_matrix(qx, qy, qz, qw)
    pa = (rotation[0][0], rotation[1][0], rotation[2][0])
    pb = (rotation[0][2], rotation[1][2], rotation[2][2])
    alpha = joint.shaft_angle if shaft_angle is None else shaft_angle
    sin_a = math.sin(alpha)
    cos_a = math.cos(alpha)
    d = (0.0, sin_a, cos_a)
    e3 = (0.0, 0.0, 1.0)

    half_span = 0.5 * size
    depth = YOKE_DEPTH * size
    shaft_length = SHAFT_LENGTH * size
    shaft_middle = depth + 0.5 * shaft_length
    shaft_scale = (SHAFT_DIAMETER * size, SHAFT_DIAMETER * size, shaft_length)
    half_angle = 0.5 * alpha

    def part(name: str, marker_type: int, position: Sequence[float] = (0.0, 0.0, 0.0),
             orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
             scale: Sequence[float] = (1.0, 1.0, 1.0),
             points: Sequence[Sequence[float]] = ()) -> Any:
        marker = Marker(
            header=Header(stamp=stamp, frame_id=base_frame), ns=ns, id=MARKER_IDS[name],
            type=marker_type, action=Marker.ADD, frame_locked=False,
            pose=Pose(position=Point(x=position[0], y=position[1], z=position[2]),
                      orientation=Quaternion(x=orientation[0], y=orientation[1],
                                             z=orientation[2], w=orientation[3])),
            scale=Vector3(x=scale[0], y=scale[1], z=scale[2]),
            color=ColorRGBA(r=_COLORS[name][0], g=_COLORS[name][1], b=_COLORS[name][2],
                            a=_COLORS[name][3]))
        if points:
            marker.points = [Point(x=p[0], y=p[1], z=p[2]) for p in points]
        return marker

    def fork(pin: Sequence[float], axis: Sequence[float]) -> tuple[Vector3Tuple, ...]:
        # Prongs from the pin ends back along the shaft axis to the bridge, then the bridge.
        tip_plus = _scaled(pin, half_span)
        tip_minus = _scaled(pin, -half_span)
        back = _scaled(axis, depth)
        root_plus = _added(tip_plus, back)
        root_minus = _added(tip_minus, back)
        return (tip_plus, root_plus, tip_minus, root_minus, root_plus, root_minus)

    line_width = (YOKE_LINE_WIDTH * size, 0.0, 0.0)
    pin_scale = (PIN_DIAMETER * size, PIN_DIAMETER * size, size)
    markers = [
        part('input_shaft', Marker.CYLINDER, position=_scaled(e3, -shaft_middle),
             scale=shaft_scale),
        # Rx(-a) turns the cylinder's z onto d.
        part('output_shaft', Marker.CYLINDER, position=_scaled(d, shaft_middle),
             orientation=(-math.sin(half_angle), 0.0, 0.0, math.cos(half_angle)),
             scale=shaft_scale),
        part('input_yoke', Marker.LINE_LIST, scale=line_width,
             points=fork(pa, _scaled(e3, -1.0))),
        part('output_yoke', Marker.LINE_LIST, scale=line_width, points=fork(pb, d)),
        part('cross_input_pin', Marker.CYLINDER, scale=pin_scale,
             orientation=(_HALF_SQRT2 * (qx - qz), _HALF_SQRT2 * (qw + qy),
                          _HALF_SQRT2 * (qz + qx), _HALF_SQRT2 * (qw - qy))),
        part('cross_output_pin', Marker.CYLINDER, scale=pin_scale,
             orientation=(qx, qy, qz, qw)),
    ]

    arrow_scale = (ARROW_SHAFT_DIAMETER * size, ARROW_HEAD_DIAMETER * size, 0.0)
    shaft_moments = (
        ('input_shaft_moment', solution.input_shaft_moment, _scaled(e3, -shaft_middle)),
        ('output_shaft_moment', solution.output_shaft_moment, _scaled(d, shaft_middle)))
    for name, moment, origin in shaft_moments:
        if moment is None:
            markers.append(Marker(header=Header(stamp=stamp, frame_id=base_frame), ns=ns,
                                  id=MARKER_IDS[name], action=Marker.DELETE))
            continue
        tip = _added(origin, _scaled(tuple(float(v) for v in moment), torque_scale))
        markers.append(part(name, Marker.ARROW, scale=arrow_scale, points=(origin, tip)))
    cross_moment = _rotated(rotation, tuple(float(v) for v in solution.cross_moment))
    markers.append(part('cross_moment', Marker.ARROW, scale=arrow_scale,
                        points=((0.0, 0.0, 0.0), _scaled(cross_moment, torque_scale))))
    return MarkerArray(markers=markers)


def _rotation_matrix(x: float, y: float, z: float, w: float
                     ) -> tuple[Vector3Tuple, Vector3Tuple, Vector3Tuple]:
    """Return the rows of the rotation matrix of the unit quaternion (x, y, z, w)."""
    return (
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)),
        (2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)),
        (2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)),
    )


def _rotated(rows: Sequence[Sequence[float]], v: Sequence[float]) -> tuple[float, ...]:
    return tuple(row[0] * v[0] + row[1] * v[1] + row[2] * v[2] for row in rows)


def _scaled(v: Sequence[float], k: float) -> Vector3Tuple:
    return (v[0] * k, v[1] * k, v[2] * k)


def _added(u: Sequence[float], v: Sequence[float]) -> Vector3Tuple:
    return (u[0] + v[0], u[1] + v[1], u[2] + v[2])
