# SPDX-License-Identifier: Apache-2.0
"""
A driveline in three dimensions: shafts between points, a Cardan joint at each inner point.

Pure numpy, no ROS. Every joint is a :class:`ujoint_ros.model.CardanJoint`: this module only
works out each joint's bend ``a_i`` and yoke phase ``beta_i`` from the points and chains the
joints, the output of joint i being the input of joint i+1.

Geometry (``/work/shared/design/model.md``, "A driveline in 3-D"; lengths in m, angles in rad)
---------------------------------------------------------------------------------------------
``points`` ``P_0 .. P_n``: the start of the input shaft, each joint's centre, the end of the
output shaft. Shaft k (k = 0 the input, n - 1 the end shaft) runs from ``P_k`` to ``P_k+1``
along ``u_k = (P_k+1 - P_k) / |P_k+1 - P_k|``, its direction away from the input; joint i joins
shafts i and i+1 at ``P_i+1``. Every shaft angle is about its ``u_k``, zero at input angle 0.

- Bend: ``a_i = atan2(|u_i x u_i+1|, u_i . u_i+1)``, in [0, pi/2).
- Joint i's model frame (its ``base_frame``): ``x3 = u_i``, ``x1 = (u_i+1 x u_i) / sin a_i``
  (the normal to the bend plane; for a straight joint, ``a_i = 0``, the yoke's pin, so
  ``beta_i = 0``), ``x2 = x3 x x1``: then ``u_i+1 = (0, sin a_i, cos a_i)`` in it, the model's
  ``d``.
- Pins at input angle 0: shaft 0's yoke pin ``p_0`` is ``input_yoke`` made normal to ``u_0``.
  Joint i's cross holds ``p_i`` (on shaft i's yoke) and the output-yoke pin
  ``q_i = p_i x u_i+1 / |p_i x u_i+1|``, normal to ``p_i`` and to shaft i+1: the model's
  ``pb = R e3`` at phi1 = 0 (its sign makes ``(q_i x p_i) . u_i = cos a_i / |p_i x u_i+1| > 0``,
  as ``pb x pa = R e2`` does). On the intermediate shaft i+1 the second yoke's pin is the first's
  turned about ``u_i+1`` by its phasing: ``p_i+1 = Rot(u_i+1, phasing_i) q_i``; 0 = in phase.
- ``beta_i = atan2((x1 x p_i) . x3, x1 . p_i)``: the model's yoke phase of joint i.
- Shaft k's frame at angle 0, ``H_k``: z along ``u_k``, x along its first yoke's pin
  (``p_0`` for the input shaft, ``q_k-1`` for the others). Shaft k at angle phi_k is
  ``H_k Rz(phi_k)``; cross i is ``H_i Rz(phi_i + phasing_i-1) Rx(gamma_i)`` (no phasing for
  i = 0), which equals ``F_i Rz(phi_i + beta_i) Rx(gamma_i)`` with ``F_i`` joint i's frame: the
  model's cross orientation carried into the driveline's frame.

Kinematics and torques
----------------------
``phi_i+1, omega_i+1, epsilon_i+1`` are joint i's output for the input ``phi_i, omega_i,
epsilon_i``. Torque: ``tau_0`` is the torque that drives the input shaft (the input's effort,
N*m about ``u_0``); shaft k, of inertia ``J_k`` about its axis (kg*m^2), passes ``tau_k - J_k
epsilon_k`` on to joint k (the model's ``T1``), whose ``T2`` drives shaft k+1 as ``tau_k+1``; the
end shaft passes ``tau_n-1 - J_n-1 epsilon_n-1`` to its load. With every ``J_k = 0`` that is the
chain of single-joint models, each output torque the next joint's input torque.
"""

import math
import os
from pathlib import Path
from typing import Any, Callable, NamedTuple, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ujoint_ros.model import CardanJoint, FloatOrArray, JointSolution, validate_inertia
import yaml

#: Shortest shaft (m): a shaft must have a direction.
MIN_SHAFT_LENGTH = 1e-9


class DrivelineSolution(NamedTuple):
    """
    The whole chain for one or many input samples.

    Shapes for an input of shape ``S`` (``()`` for floats): ``(*S, shafts)`` for the shafts'
    fields, ``(*S, joints)`` for the crosses' scalars, ``(*S, joints, 4)`` for quaternions.
    """

    #: every shaft's angle phi_k (rad) about u_k, input shaft first, zero at input zero
    angle: NDArray[np.float64]
    #: every shaft's speed omega_k (rad/s)
    speed: NDArray[np.float64]
    #: every shaft's acceleration epsilon_k (rad/s^2)
    acceleration: NDArray[np.float64]
    #: every shaft's driving torque tau_k (N*m), or None without an input torque
    torque: Optional[NDArray[np.float64]]
    #: torque the end shaft passes to its load (N*m), or None
    load_torque: Optional[FloatOrArray]
    #: each cross's roll gamma_i (rad) about its pin on shaft i: the URDF's cross joint position
    cross_roll: NDArray[np.float64]
    #: each cross's roll rate gamma_i' (rad/s)
    cross_roll_rate: NDArray[np.float64]
    #: each cross's orientation in the driveline's frame, (x, y, z, w)
    cross_quaternion: NDArray[np.float64]
    #: each joint's :class:`ujoint_ros.model.JointSolution`, in its own model frame
    joints: tuple[JointSolution, ...]


class DrivelineError(ValueError):
    """A driveline that cannot be used; the message names its file when there is one."""


def read_yaml(path: Union[str, os.PathLike[str]]) -> Any:
    """
    Return the YAML document of a driveline file, not yet checked.

    Raises :class:`DrivelineError` that names the file and says why: the system's words for
    a file that cannot be opened (``No such file or directory``), the parser's for bad YAML.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.safe_load(stream)
    except OSError as error:
        raise DrivelineError(f'{path}: cannot read a driveline: {error.strerror or error}'
                             ) from None
    except yaml.YAMLError as error:
        raise DrivelineError(f'{path}: cannot read a driveline: {error}') from None


def _unit(vector: ArrayLike, what: str) -> NDArray[np.float64]:
    norm = float(np.linalg.norm(vector))
    if not norm > MIN_SHAFT_LENGTH:
        raise DrivelineError(f'{what} has no direction (length {norm!r})')
    return np.asarray(vector, dtype=float) / norm


def rotate_about(axis: NDArray[np.float64], angle: float, vector: NDArray[np.float64]
                 ) -> NDArray[np.float64]:
    """Return ``vector`` turned by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    c, s = math.cos(angle), math.sin(angle)
    turned: NDArray[np.float64] = (vector * c + np.cross(axis, vector) * s
                                   + axis * np.dot(axis, vector) * (1.0 - c))
    return turned


def quaternion_of_matrix(matrix: ArrayLike) -> NDArray[np.float64]:
    """Return the unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(matrix, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    candidates = (trace, m[0, 0], m[1, 1], m[2, 2])
    k = int(np.argmax(candidates))
    if k == 0:
        w = 0.5 * math.sqrt(1.0 + trace)
        q = ((m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w),
             (m[1, 0] - m[0, 1]) / (4 * w), w)
    elif k == 1:
        x = 0.5 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (x, (m[0, 1] + m[1, 0]) / (4 * x), (m[0, 2] + m[2, 0]) / (4 * x),
             (m[2, 1] - m[1, 2]) / (4 * x))
    elif k == 2:
        y = 0.5 * math.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / (4 * y), y, (m[1, 2] + m[2, 1]) / (4 * y),
             (m[0, 2] - m[2, 0]) / (4 * y))
    else:
        z = 0.5 * math.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
        q = ((m[0, 2] + m[2, 0]) / (4 * z), (m[1, 2] + m[2, 1]) / (4 * z), z,
             (m[1, 0] - m[0, 1]) / (4 * z))
    return np.array(q)


def quaternion_product(p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return ``p * q`` (x, y, z, w order; ``p`` shape (4,), ``q`` shape (..., 4))."""
    px, py, pz, pw = p
    qx, qy, qz, qw = (q[..., k] for k in range(4))
    return np.stack((pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw,
                     pw * qw - px * qx - py * qy - pz * qz), axis=-1)


class Driveline:
    """
    A chain of Cardan joints in 3-D, its geometry worked out once (see the module docstring).

    ``points`` (m, shape (shafts + 1, 3)), ``input_yoke`` (a direction across the input
    shaft), ``phasing`` (rad, one per intermediate shaft), ``frame`` the name of the frame the
    points are in; ``shaft_inertia`` (kg*m^2, one per shaft, default 0), ``cross_inertia``
    (kg*m^2, ``[I1, I2, I3]`` for every cross, default massless) as in
    :class:`ujoint_ros.model.CardanJoint`. Raises :class:`DrivelineError` for a geometry the
    model cannot take (a bend at or beyond pi/2, a shaft of no length, a yoke along its shaft).
    """

    def __init__(self, points: ArrayLike, input_yoke: ArrayLike,
                 phasing: Optional[Sequence[float]] = None, frame: str = 'base_link',
                 shaft_inertia: Optional[Sequence[float]] = None,
                 cross_inertia: Sequence[float] = (0.0, 0.0, 0.0),
                 source: Optional[str] = None) -> None:
        where = f'{source}: ' if source else ''
        try:
            self._build(points, input_yoke, phasing, frame, shaft_inertia, cross_inertia)
        except ValueError as error:
            raise DrivelineError(f'{where}{error}') from None
        self.source = source

    def _build(self, points: ArrayLike, input_yoke: ArrayLike,
               phasing: Optional[Sequence[float]], frame: str,
               shaft_inertia: Optional[Sequence[float]], cross_inertia: Sequence[float]
               ) -> None:
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
            raise ValueError('points must be a list of at least three [x, y, z] (the start of '
                             'the input shaft, each joint centre, the end of the output shaft); '
                             f'got shape {points.shape}')
        if not np.isfinite(points).all():
            raise ValueError('points must be finite')
        shafts = len(points) - 1
        joints = shafts - 1
        phasing = [0.0] * (joints - 1) if phasing is None else [float(v) for v in phasing]
        if len(phasing) != joints - 1 or not all(math.isfinite(v) for v in phasing):
            raise ValueError(f'phasing must hold {joints - 1} finite angle(s) (rad), one per '
                             f'intermediate shaft; got {phasing}')
        shaft_inertia = [0.0] * shafts if shaft_inertia is None or len(shaft_inertia) == 0 else [
            float(v) for v in shaft_inertia]
        if len(shaft_inertia) != shafts or not all(
                math.isfinite(v) and v >= 0.0 for v in shaft_inertia):
            raise ValueError(f'shaft_inertia must hold {shafts} finite values >= 0 (kg*m^2), one '
                             f'per shaft; got {shaft_inertia}')
        validate_inertia(cross_inertia)
        axes = [_unit(points[k + 1] - points[k], f'shaft {k + 1} (points {k} to {k + 1})')
                for k in range(shafts)]
        yoke = np.asarray(input_yoke, dtype=float)
        if yoke.shape != (3,) or not np.isfinite(yoke).all():
            raise ValueError(f'input_yoke must be a finite [x, y, z]; got {input_yoke!r}')
        across = yoke - np.dot(yoke, axes[0]) * axes[0]
        if np.linalg.norm(across) < 1e-6 * max(float(np.linalg.norm(yoke)), 1e-300):
            raise ValueError(f'input_yoke {yoke.tolist()} lies along the input shaft; it must '
                             'point across it')
        pin = across / np.linalg.norm(across)

        self.frame = frame
        self.points = points
        self.axes = np.array(axes)
        self.lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        self.phasing = tuple(phasing)
        self.shaft_inertia = tuple(shaft_inertia)
        self.cross_inertia = tuple(float(v) for v in cross_inertia)
        shaft_frames, joint_frames, bends, phases, models = [], [], [], [], []
        first_pin = pin
        for i in range(joints):
            u, v = axes[i], axes[i + 1]
            shaft_frames.append(_frame(first_pin, u))
            if i > 0:
                pin = rotate_about(u, phasing[i - 1], first_pin)
            normal = np.cross(v, u)
            bend = math.atan2(float(np.linalg.norm(normal)), float(np.dot(u, v)))
            x1 = normal / np.linalg.norm(normal) if np.linalg.norm(normal) > 1e-12 else pin
            beta = math.atan2(float(np.dot(np.cross(x1, pin), u)), float(np.dot(x1, pin)))
            try:
                models.append(CardanJoint(bend, beta, cross_inertia))
            except ValueError as error:
                raise ValueError(f'joint {i + 1} at point {i + 1}: {error}') from None
            joint_frames.append(_frame(x1, u))
            bends.append(bend)
            phases.append(beta)
            first_pin = np.cross(pin, v)
            first_pin /= np.linalg.norm(first_pin)
        shaft_frames.append(_frame(first_pin, axes[-1]))
        self.shaft_frames = np.array(shaft_frames)
        self.joint_frames = np.array(joint_frames)
        self.bends = tuple(bends)
        self.yoke_phases = tuple(phases)
        self.joints = tuple(models)
        self._joint_quaternions = [quaternion_of_matrix(f) for f in joint_frames]

    @property
    def shaft_count(self) -> int:
        """Return the number of shafts (joints + 1)."""
        return len(self.joints) + 1

    @classmethod
    def from_file(cls, path: Union[str, os.PathLike[str]],
                  shaft_inertia: Optional[Sequence[float]] = None,
                  cross_inertia: Sequence[float] = (0.0, 0.0, 0.0)) -> 'Driveline':
        """
        Read a driveline YAML file (``config/driveline_example.yaml`` shows its keys).

        Raises :class:`DrivelineError` whose message begins with the file's name.
        """
        return cls.from_mapping(read_yaml(path), shaft_inertia, cross_inertia, source=str(path))

    @classmethod
    def from_mapping(cls, document: object, shaft_inertia: Optional[Sequence[float]] = None,
                     cross_inertia: Sequence[float] = (0.0, 0.0, 0.0),
                     source: Optional[str] = None) -> 'Driveline':
        """Build a driveline from a parsed file's mapping (its ``driveline`` key)."""
        where = f'{source}: ' if source else ''
        section = document.get('driveline') if isinstance(document, dict) else None
        if not isinstance(section, dict):
            raise DrivelineError(f'{where}no "driveline:" mapping (with frame, points, '
                                 'input_yoke, phasing)')
        unknown = set(section) - {'frame', 'points', 'input_yoke', 'phasing'}
        if unknown:
            raise DrivelineError(f'{where}unknown key(s) {sorted(unknown)} under driveline')
        for key in ('points', 'input_yoke'):
            if key not in section:
                raise DrivelineError(f'{where}driveline has no {key}')
        frame = section.get('frame', 'base_link')
        if not isinstance(frame, str) or not frame:
            raise DrivelineError(f'{where}frame must be a frame name; got {frame!r}')
        try:
            points = np.asarray(section['points'], dtype=float)
            yoke = np.asarray(section['input_yoke'], dtype=float)
            phasing = section.get('phasing') or []
            phasing = [float(v) for v in phasing]
        except (TypeError, ValueError) as error:
            raise DrivelineError(f'{where}points, input_yoke and phasing must be numbers: '
                                 f'{error}') from None
        return cls(points, yoke, phasing, frame, shaft_inertia, cross_inertia, source=source)

    def with_phasing(self, phasing: Sequence[float]) -> 'Driveline':
        """Return the same driveline with other phasings (rad, one per intermediate shaft)."""
        return Driveline(self.points, self.shaft_frames[0][:, 0], phasing, self.frame,
                         self.shaft_inertia, self.cross_inertia, self.source)

    def yoke_phases_with(self, phasing: ArrayLike) -> NDArray[np.float64]:
        """
        Return each joint's yoke phase beta_i (rad) with other phasings, vectorized.

        ``phasing`` shape ``(..., joints - 1)`` (rad); returns shape ``(..., joints)``: what
        :meth:`with_phasing` would give in :attr:`yoke_phases`, for many phasings at once (the
        bends do not change). A straight joint keeps its bend-plane normal.
        """
        phasing = np.asarray(phasing, dtype=float)
        pin = first_pin = np.broadcast_to(self.shaft_frames[0][:, 0], phasing.shape[:-1] + (3,))
        phases = []
        for i in range(len(self.joints)):
            u = self.axes[i]
            if i > 0:
                turn = phasing[..., i - 1, None]
                c, s = np.cos(turn), np.sin(turn)
                # Rodrigues about u, the pin being normal to u.
                pin = first_pin * c + np.cross(u, first_pin) * s
            x1 = self.joint_frames[i][:, 0]
            phases.append(np.arctan2(np.cross(x1, pin) @ u, pin @ x1))
            first_pin = np.cross(pin, self.axes[i + 1])
            first_pin /= np.linalg.norm(first_pin, axis=-1, keepdims=True)
        return np.stack(phases, axis=-1)

    def plane_rotations(self) -> tuple[float, ...]:
        """
        Return, per intermediate shaft, the rotation (rad) between its two bend planes.

        The angle from joint i's bend-plane normal to joint i+1's, about shaft i+1's axis, in
        [0, pi): as pins are lines, a phasing matters modulo pi. With equal bends, the phasing
        equal to it turns the end shaft at constant velocity. Straight joints give 0.
        """
        rotations = []
        for i in range(len(self.joints) - 1):
            u = self.axes[i + 1]
            n1 = self.joint_frames[i][:, 0]
            n2 = self.joint_frames[i + 1][:, 0]
            angle = math.atan2(float(np.dot(np.cross(n1, n2), u)), float(np.dot(n1, n2)))
            rotations.append(angle % math.pi)
        return tuple(rotations)

    def solve(self, phi1: FloatOrArray, omega1: FloatOrArray, epsilon1: FloatOrArray = 0.0,
              torque1: Optional[FloatOrArray] = None) -> DrivelineSolution:
        """
        Evaluate the chain for input angle(s) ``phi1`` (rad), speed ``omega1`` (rad/s).

        ``epsilon1`` input acceleration (rad/s^2), ``torque1`` the torque driving the input
        shaft (N*m) or None. Floats or arrays, broadcast together as in
        :meth:`ujoint_ros.model.CardanJoint.solve`. Returns a :class:`DrivelineSolution`.
        """
        angle, speed, acceleration = [phi1], [omega1], [epsilon1]
        torque = None if torque1 is None else [torque1]
        solutions = []
        for i, joint in enumerate(self.joints):
            into = None if torque is None else torque[i] - self.shaft_inertia[i] * acceleration[i]
            s = joint.solve(angle[i], speed[i], acceleration[i], into)
            solutions.append(s)
            angle.append(s.output_angle)
            speed.append(s.output_speed)
            acceleration.append(s.output_acceleration)
            if torque is not None:
                torque.append(s.output_torque)  # type: ignore[arg-type]  # given torque1
        stack = _stacker(phi1, omega1, epsilon1, torque1)
        quaternions = np.stack([
            quaternion_product(q, np.asarray(s.cross_quaternion, dtype=float))
            for q, s in zip(self._joint_quaternions, solutions)], axis=-2)
        load = None
        if torque is not None:
            load = torque[-1] - self.shaft_inertia[-1] * acceleration[-1]
        return DrivelineSolution(
            stack(angle), stack(speed), stack(acceleration),
            None if torque is None else stack(torque), load,
            stack([s.cross_roll for s in solutions]),
            stack([s.body_rate[0] if isinstance(s.body_rate, tuple) else s.body_rate[..., 0]
                   for s in solutions]),
            quaternions, tuple(solutions))

    def describe(self) -> list[str]:
        """Return lines naming each joint's bend and yoke phase (rad and deg)."""
        lines = []
        for i, (a, b) in enumerate(zip(self.bends, self.yoke_phases)):
            lines.append(f'joint {i + 1}: a = {a:.9f} rad ({math.degrees(a):.4f} deg), '
                         f'beta = {b:.9f} rad ({math.degrees(b):.4f} deg)')
        return lines


def _frame(x: NDArray[np.float64], z: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the rotation matrix whose columns are x, z x x, z (x normal to the unit z)."""
    x = x - np.dot(x, z) * z
    x = x / np.linalg.norm(x)
    return np.column_stack((x, np.cross(z, x), z))


def _stacker(*inputs: Optional[FloatOrArray]
             ) -> Callable[[Sequence[Any]], NDArray[np.float64]]:
    """Return a function that stacks per-shaft values on a last axis, broadcast to one shape."""
    shape = np.broadcast_shapes(*(np.shape(v) for v in inputs if v is not None))

    def stack(values: Sequence[Any]) -> NDArray[np.float64]:
        return np.stack([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in values],
                        axis=-1)
    return stack


def example_path() -> Path:
    """Return the installed ``config/driveline_example.yaml``, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = (Path(get_package_share_directory('ujoint_ros')) / 'config'
                     / 'driveline_example.yaml')
        if installed.is_file():
            return installed
    except (ImportError, LookupError, OSError, ValueError):
        pass
    return Path(__file__).resolve().parent.parent / 'config' / 'driveline_example.yaml'
