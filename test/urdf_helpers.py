# SPDX-License-Identifier: Apache-2.0
"""The xacro macro expanded and loaded with yourdfpy, and the rotations the URDF tests compare."""

import io
import math
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
import xacro
import yourdfpy

URDF_DIR = Path(__file__).resolve().parent.parent / 'urdf'
EXAMPLE = URDF_DIR / 'cardan_example.urdf.xacro'
MACRO = URDF_DIR / 'cardan_joint.urdf.xacro'
TOLERANCE = 1e-9


def expand(path, **arguments):
    """Return the URDF text of a xacro file expanded with ``arguments`` (name=value strings)."""
    return xacro.process_file(str(path), mappings={k: str(v) for k, v in arguments.items()}
                              ).toxml()


def load(urdf_text):
    """Load a URDF with yourdfpy (forward kinematics only, no meshes)."""
    return yourdfpy.URDF.load(io.StringIO(urdf_text), build_collision_scene_graph=False,
                              load_meshes=False)


def rx(angle):
    return Rotation.from_rotvec([angle, 0.0, 0.0]).as_matrix()


def rz(angle):
    return Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix()


def rotation(robot, link, base):
    """Return the orientation of ``link`` in ``base`` by the URDF's forward kinematics."""
    return robot.get_transform(link, base)[:3, :3]


def angle_about_z(matrix):
    """Return the angle of a rotation about z (rad), after checking that it is one."""
    angle = math.atan2(matrix[1, 0], matrix[0, 0])
    np.testing.assert_allclose(matrix, rz(angle), atol=TOLERANCE)
    return angle


def wrapped(angle):
    """Return ``angle`` in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def double_cardan_xacro(tmp_path, alpha, middle_length):
    """Write a robot with two cardan_joint macros chained into a double Cardan shaft."""
    path = tmp_path / 'double_cardan.urdf.xacro'
    path.write_text(f"""<?xml version="1.0"?>
<robot name="double_cardan" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:include filename="{MACRO}"/>
  <link name="world"/>
  <xacro:cardan_joint prefix="front_" parent="world" shaft_angle="{alpha!r}" yoke_phase="0.0">
    <origin xyz="0.1 0.2 0.3" rpy="0.4 -0.2 0.9"/>
  </xacro:cardan_joint>
  <xacro:cardan_joint prefix="rear_" input_shaft="front_ujoint_output_shaft"
                      shaft_angle="{alpha!r}" yoke_phase="${{pi / 2}}">
    <origin xyz="0 0 {middle_length!r}" rpy="0 0 0"/>
  </xacro:cardan_joint>
</robot>
""")
    return path
