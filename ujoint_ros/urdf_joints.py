# SPDX-License-Identifier: Apache-2.0
"""
The Cardan joint as a URDF tree: the joint positions that ``urdf/cardan_joint.urdf.xacro`` needs.

URDF cannot close a loop, so the macro cuts the mechanism at the output shaft's bearing (the
housing) and describes the rest as a chain (frames as in ``/work/shared/design/model.md``)::

    base --input_shaft_joint (about z, phi1)--> input_shaft            = Rz(phi1)
         --cross_joint (origin Rz(beta), about x, gamma)--> cross      = Rz(theta) Rx(gamma)
         --output_pin_joint (origin C, about b_O, eta)--> output_shaft = Rx(-a) Rz(phi2)

with ``theta = phi1 + beta``. The output pin joint turns the output shaft about the cross's
output-yoke pin ``b = cross z``; its origin ``C = Ry(-k) Rx(-pi/2)`` (URDF rpy ``(-pi/2, -k, 0)``)
and its axis ``b_O = (sin k, -cos k, 0)`` (the pin seen from the output shaft) are constant, with
``k = psi(beta) = atan2(sin beta cos a, cos beta)`` the output yoke's angle at input zero, which
the published output angle ``phi2 = psi - k`` leaves out. Then ``cross * Rz(eta) * C`` is the
output shaft's frame when

    cos eta = a_pin . y1,  sin eta = (R e2) . y1,   y1 = Rx(-a) (cos psi, sin psi, 0)

(``a_pin = R e1`` the input-yoke pin, ``R e2`` the cross normal, ``y1`` the output yoke's x axis,
normal to both ``b`` and the output shaft ``d``). Nothing in it assumes a constant bend angle:
given the cross and the output yoke's angle ``psi`` of one instant (from ``b0 = (0, -cos a,
sin a)`` about ``d``), it holds for that instant's ``a``, so it stays exact when the bend angle
moves, ``a = alpha(t)``, the output shaft's frame being ``Rx(-alpha(t)) Rz(psi - k)``. The joint
speeds follow from the relative angular velocities: the cross turns on the input shaft about the
input pin, ``gamma' = Omega1``; the output shaft on the cross about ``b``, ``eta' = (w2 - w_cross)
. b = -Omega3 - alpha' (x1 . b)``, with ``Omega`` the cross's body rate (cross frame) and
``w2 = psi' d - alpha' x1`` the output shaft's absolute angular velocity.

Pure numpy (no rclpy); every function takes floats or arrays (broadcast together). Units: rad,
rad/s.
"""

import math
import re
from typing import Any, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike
from ujoint_ros.model import FloatOrArray, JointSolution

#: Names of the movable joints the macro adds besides the input shaft's own joint, in the order
#: of ``cross_joint_states``; each is prefixed with the macro's ``prefix`` (``urdf_prefix``).
CROSS_JOINT = 'cross_joint'
OUTPUT_PIN_JOINT = 'output_pin_joint'
#: The input shaft's joint in the macro (the node's input, not published by it).
INPUT_SHAFT_JOINT = 'input_shaft_joint'

_sin, _cos, _atan2 = math.sin, math.cos, math.atan2
#: What a prefix may hold: it begins link, joint and TF frame names, which must stay plain
#: names (no spaces, quotes or XML markup; no leading '/', which tf2 refuses in frame ids).
_PREFIX = re.compile(r'([A-Za-z_][A-Za-z0-9_./-]*)?')


def check_prefix(prefix: object) -> str:
    """Return ``prefix`` if URDF link, joint and TF names can begin with it; else ValueError."""
    if not isinstance(prefix, str) or not _PREFIX.fullmatch(prefix):
        raise ValueError(
            f'urdf_prefix must be empty or start with a letter or an underscore and hold only '
            f"letters, digits, '_', '.', '-' and '/' (it begins URDF link and joint names); got "
            f'{prefix!r}')
    return prefix


def joint_names(prefix: str = '') -> tuple[str, str]:
    """Return the names of the two joints of ``cross_joint_states``: cross, output pin."""
    return (prefix + CROSS_JOINT, prefix + OUTPUT_PIN_JOINT)


def is_cross_joint_states(names: Sequence[str]) -> bool:
    """
    Tell whether a JointState's ``names`` are those of a ``cross_joint_states`` of any prefix.

    True for exactly ``(P + 'cross_joint', P + 'output_pin_joint')`` whatever ``P``: what this
    node, or another one on the same ``/joint_states``, publishes on ``cross_joint_states``.
    """
    if len(names) != 2:
        return False
    cross, pin = names
    return (cross.endswith(CROSS_JOINT)
            and pin == cross[:len(cross) - len(CROSS_JOINT)] + OUTPUT_PIN_JOINT)


def output_offset(shaft_angle: ArrayLike, yoke_phase: ArrayLike) -> Any:
    """
    Return k = psi(beta) (rad), the output yoke's angle at input zero, in (-pi, pi].

    ``tan k = cos a tan beta`` on the branch of ``beta`` (``k`` in the quadrant of ``beta``).
    The published output angle is ``psi - k``; the macro's output pin joint carries ``k`` in
    its fixed origin and axis. Zero for ``beta = 0``, whatever the bend angle.
    """
    return np.arctan2(np.sin(yoke_phase) * np.cos(shaft_angle), np.cos(yoke_phase))


def pin_angle(theta: ArrayLike, gamma: ArrayLike, shaft_angle: ArrayLike,
              psi: ArrayLike) -> Any:
    """
    Return eta (rad), the output pin joint's angle, in (-pi, pi].

    ``theta = phi1 + beta`` and ``gamma`` give the cross ``Rz(theta) Rx(gamma)``; ``psi`` is the
    output yoke's angle about ``d`` from ``b0 = (0, -cos a, sin a)``, that is the published
    output angle plus :func:`output_offset`; ``shaft_angle`` the bend angle ``a`` of the same
    instant (it may move). See the module docstring.
    """
    st, ct = np.sin(theta), np.cos(theta)
    sg, cg = np.sin(gamma), np.cos(gamma)
    sp, cp = np.sin(psi), np.cos(psi)
    sa, ca = np.sin(shaft_angle), np.cos(shaft_angle)
    # y1 = Rx(-a) (cos psi, sin psi, 0) = (cp, sp ca, -sp sa); a_pin = (ct, st, 0);
    # R e2 = (-st cg, ct cg, sg).
    cos_eta = ct * cp + st * sp * ca
    sin_eta = -st * cg * cp + ct * cg * sp * ca - sg * sp * sa
    return np.arctan2(sin_eta, cos_eta)


def pin_rate(theta: FloatOrArray, gamma: FloatOrArray, body_rate_3: FloatOrArray,
             bend_rate: FloatOrArray = 0.0) -> FloatOrArray:
    """
    Return eta' (rad/s), the output pin joint's speed.

    ``eta' = -Omega3 - alpha' (x1 . b)``, with ``Omega3`` the cross's body rate about its
    output-yoke pin (rad/s, the model's ``body_rate[..., 2]``), ``alpha'`` the bend angle's
    rate (rad/s, 0 for a fixed bend) and ``x1 . b = sin theta sin gamma``.
    """
    return -body_rate_3 - bend_rate * np.sin(theta) * np.sin(gamma)


class CrossJointState:
    """
    The positions and speeds of the macro's cross and output pin joints for one joint.

    Built from the joint's geometry (``shaft_angle`` a, ``yoke_phase`` beta, rad); its
    :meth:`of` turns the model's solution for one input into the two joints' positions (rad)
    and velocities (rad/s), in :func:`joint_names` order.
    """

    def __init__(self, shaft_angle: float, yoke_phase: float) -> None:
        self.shaft_angle = float(shaft_angle)
        self.yoke_phase = float(yoke_phase)
        self.offset = float(output_offset(shaft_angle, yoke_phase))
        self._sin_a, self._cos_a = math.sin(self.shaft_angle), math.cos(self.shaft_angle)

    def of(self, phi1: FloatOrArray, solution: JointSolution,
           shaft_angle: Optional[FloatOrArray] = None, bend_rate: FloatOrArray = 0.0
           ) -> tuple[tuple[Any, Any], tuple[Any, Any]]:
        """
        Return ``((gamma, eta), (gamma', eta'))`` for input angle ``phi1`` and its solution.

        ``solution`` is a :class:`ujoint_ros.model.JointSolution` (floats or arrays): its
        cross roll, output angle and body rate are used. With a moving bend, ``shaft_angle``
        (rad) and ``bend_rate`` (rad/s) are the bend the model was fed for that input (None and
        0: the fixed bend of this joint); the output angle's zero offset stays the fixed one,
        as the model's does. A float ``phi1`` (the node's path) takes the same formulas with
        ``math``, a tenth of numpy's cost on scalars.
        """
        theta = phi1 + self.yoke_phase
        gamma = solution.cross_roll
        rate = solution.body_rate
        if isinstance(phi1, float):
            rate1, _, rate3 = rate
            st, ct = _sin(theta), _cos(theta)
            sg, cg = _sin(gamma), _cos(gamma)
            psi = solution.output_angle + self.offset
            sp, cp = _sin(psi), _cos(psi)
            if shaft_angle is None:
                sa, ca = self._sin_a, self._cos_a
            else:
                sa, ca = _sin(shaft_angle), _cos(shaft_angle)
            eta = _atan2(-st * cg * cp + ct * cg * sp * ca - sg * sp * sa,
                         ct * cp + st * sp * ca)
            return (gamma, eta), (rate1, -rate3 - bend_rate * st * sg)
        rate1, rate3 = rate[..., 0], rate[..., 2]  # type: ignore[call-overload]  # arrays here
        bend = self.shaft_angle if shaft_angle is None else shaft_angle
        eta = pin_angle(theta, gamma, bend, solution.output_angle + self.offset)
        return (gamma, eta), (rate1, pin_rate(theta, gamma, rate3, bend_rate))
