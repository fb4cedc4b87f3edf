# SPDX-License-Identifier: Apache-2.0
"""
The RViz markers against the joint's geometry, rebuilt here from the pin constraints alone.

Reference, for input angle phi1, yoke phase beta and shaft angle a (scipy Rotation only): the
input-yoke pin ``pa`` is ``e1`` turned by ``phi1 + beta`` about ``x3``; the output-yoke pin
``pb`` is the unit vector normal to both ``pa`` (the cross's arms are square) and
``d = (0, sin a, cos a)`` (the output yoke turns about d), on the branch where the cross's roll
about ``pa`` is in (0, pi), that is ``pb . (e3 x pa) < 0``; the cross rotation has columns
``pa, pb x pa, pb``.
"""

import math

from builtin_interfaces.msg import Time
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from ujoint_ros.markers import joint_markers
from ujoint_ros.markers import MARKER_IDS
from ujoint_ros.model import CardanJoint
from visualization_msgs.msg import Marker

E1 = np.array([1.0, 0.0, 0.0])
E3 = np.array([0.0, 0.0, 1.0])
SIZE = 0.2
TORQUE_SCALE = 0.03
STAMP = Time(sec=1234, nanosec=567_000_000)


class Case:
    """One random joint sample with its markers and its independent reference geometry."""

    def __init__(self, rng, with_torque=True):
        self.a = rng.uniform(0.0, 1.4)
        self.beta = rng.uniform(-math.pi, math.pi)
        self.phi1 = rng.uniform(-10.0, 10.0)
        inertia = tuple(rng.uniform(1e-3, 2e-3, 3))   # each <= 2e-3 <= the sum of the others
        self.joint = CardanJoint(self.a, self.beta, inertia)
        torque = float(rng.uniform(-20.0, 20.0)) if with_torque else None
        self.solution = self.joint.solve(float(self.phi1), float(rng.uniform(-30.0, 30.0)),
                                         float(rng.uniform(-50.0, 50.0)), torque)
        array = joint_markers(self.joint, self.solution, 'joint_base', STAMP, ns='test_joint',
                              torque_scale=TORQUE_SCALE, size=SIZE)
        self.markers = {marker.id: marker for marker in array.markers}
        assert len(self.markers) == len(array.markers) == len(MARKER_IDS)

        self.d = np.array([0.0, math.sin(self.a), math.cos(self.a)])
        self.pa = Rotation.from_rotvec((self.phi1 + self.beta) * E3).apply(E1)
        pb = np.cross(self.d, self.pa)
        pb /= np.linalg.norm(pb)
        if np.dot(pb, np.cross(E3, self.pa)) > 0.0:
            pb = -pb
        self.pb = pb
        self.rotation = Rotation.from_matrix(np.column_stack([self.pa, np.cross(pb, self.pa), pb]))

    def marker(self, name):
        return self.markers[MARKER_IDS[name]]


def cases(seed, count=40, with_torque=True):
    rng = np.random.default_rng(seed)
    return [Case(rng, with_torque) for _ in range(count)]


def orientation(marker):
    o = marker.pose.orientation
    return Rotation.from_quat([o.x, o.y, o.z, o.w])


def axis(marker):
    """Return the axis of a cylinder marker: its own z, in the base frame."""
    return orientation(marker).apply(E3)


def position(marker):
    p = marker.pose.position
    return np.array([p.x, p.y, p.z])


def points(marker):
    return np.array([[p.x, p.y, p.z] for p in marker.points])


def assert_parallel(u, v, tol=1e-9):
    """Assert that unit vectors u and v are parallel, either sense."""
    assert np.linalg.norm(np.cross(u, v)) < tol, (u, v)


def test_cross_output_pin_marker_has_the_cross_orientation_q_or_minus_q():
    for case in cases(1):
        q = np.array([getattr(case.marker('cross_output_pin').pose.orientation, k)
                      for k in 'xyzw'])
        reference = case.rotation.as_quat()
        assert min(np.linalg.norm(q - reference), np.linalg.norm(q + reference)) < 1e-9
        assert np.dot(axis(case.marker('cross_output_pin')), case.d) == pytest.approx(
            0.0, abs=1e-9)
        assert_parallel(axis(case.marker('cross_output_pin')), case.pb)


def test_cross_input_pin_marker_is_the_cross_turned_to_lay_its_cylinder_along_x1():
    lay_z_along_x = Rotation.from_rotvec([0.0, 0.5 * math.pi, 0.0])
    for case in cases(2):
        marker = case.marker('cross_input_pin')
        assert np.dot(axis(marker), E3) == pytest.approx(0.0, abs=1e-9)
        assert_parallel(axis(marker), case.pa)
        difference = (case.rotation * lay_z_along_x).inv() * orientation(marker)
        assert difference.magnitude() < 1e-7


def test_cross_arms_are_centred_and_span_the_size():
    for case in cases(3, count=5):
        for name in ('cross_input_pin', 'cross_output_pin'):
            marker = case.marker(name)
            assert np.allclose(position(marker), 0.0)
            assert marker.scale.z == pytest.approx(SIZE)
            assert marker.type == Marker.CYLINDER


@pytest.mark.parametrize('yoke, pin, shaft', [
    ('input_yoke', 'pa', 'input'), ('output_yoke', 'pb', 'output')])
def test_yoke_prongs_reach_the_pin_ends_and_run_along_their_shaft(yoke, pin, shaft):
    for case in cases(4):
        pin_direction = getattr(case, pin)
        shaft_direction = -E3 if shaft == 'input' else case.d
        marker = case.marker(yoke)
        assert marker.type == Marker.LINE_LIST
        vertices = points(marker)
        assert len(vertices) % 2 == 0
        for end in (0.5 * SIZE * pin_direction, -0.5 * SIZE * pin_direction):
            assert np.min(np.linalg.norm(vertices - end, axis=1)) < 1e-9
        # The pin ends the prongs reach lie on a line normal to the yoke's shaft.
        tips = vertices[np.abs(vertices @ shaft_direction) < 1e-9]
        assert len(tips) == 2
        assert np.dot(tips[0] - tips[1], shaft_direction) == pytest.approx(0.0, abs=1e-9)
        for start, end in zip(vertices[0::2], vertices[1::2]):
            segment = (end - start) / np.linalg.norm(end - start)
            along_shaft = np.linalg.norm(np.cross(segment, shaft_direction)) < 1e-9
            along_pin = np.linalg.norm(np.cross(segment, pin_direction)) < 1e-9
            assert along_shaft or along_pin
            # Nothing of the yoke reaches across the centre to the other shaft's side.
            assert np.dot(start, shaft_direction) >= -1e-9
            assert np.dot(end, shaft_direction) >= -1e-9


def test_output_shaft_marker_lies_along_d_and_input_shaft_along_minus_x3():
    for case in cases(5):
        output_shaft = case.marker('output_shaft')
        assert np.allclose(axis(output_shaft), case.d, atol=1e-12)
        assert_parallel(position(output_shaft) / np.linalg.norm(position(output_shaft)), case.d)
        assert np.dot(position(output_shaft), case.d) > 0.0
        input_shaft = case.marker('input_shaft')
        assert_parallel(axis(input_shaft), E3)
        assert np.allclose(position(input_shaft)[:2], 0.0)
        assert position(input_shaft)[2] < 0.0


def test_torque_arrows_point_along_each_moment_with_length_times_scale():
    for case in cases(6):
        references = {
            'input_shaft_moment': np.array(case.solution.input_shaft_moment),
            'output_shaft_moment': np.array(case.solution.output_shaft_moment),
            'cross_moment': case.rotation.apply(np.array(case.solution.cross_moment)),
        }
        for name, moment in references.items():
            marker = case.marker(name)
            assert marker.type == Marker.ARROW
            start, end = points(marker)
            arrow = end - start
            assert np.linalg.norm(arrow) == pytest.approx(
                TORQUE_SCALE * np.linalg.norm(moment), rel=1e-9, abs=1e-12)
            assert np.allclose(arrow, TORQUE_SCALE * moment, rtol=1e-9, atol=1e-12)


def test_shaft_moment_arrows_are_deleted_without_an_input_torque():
    for case in cases(7, count=5, with_torque=False):
        for name, marker_id in MARKER_IDS.items():
            deleted = name in ('input_shaft_moment', 'output_shaft_moment')
            action = case.markers[marker_id].action
            assert action == (Marker.DELETE if deleted else Marker.ADD), name


def test_markers_have_fixed_ids_frame_stamp_and_namespace():
    first, second = cases(8, count=2)
    assert set(first.markers) == set(second.markers) == set(MARKER_IDS.values())
    for marker in first.markers.values():
        assert marker.header.frame_id == 'joint_base'
        assert marker.header.stamp == STAMP
        assert marker.ns == 'test_joint'
        assert marker.action == Marker.ADD
        assert not marker.frame_locked
