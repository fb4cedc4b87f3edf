#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""
Draw the Cardan joint as its URDF draws it, at a few input angles: ``doc/urdf_joint.png``.

The example ``urdf/cardan_example.urdf.xacro`` is expanded by ``xacro`` and loaded with
``yourdfpy``; the joint positions are the node's (the model's solution packed by
:class:`ujoint_ros.urdf_joints.CrossJointState`), and every visual (the boxes and cylinders of
the shafts, the yokes and the cross) is drawn where the URDF's forward kinematics puts it, in
the joint's base frame, with matplotlib. Usage::

    .venv/bin/python tools/urdf_picture.py [-o doc/urdf_joint.png] [--shaft-angle DEG]
"""

import argparse
import io
import math
from pathlib import Path
import sys

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402 (after the backend is chosen)
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402
import numpy as np  # noqa: E402
import xacro  # noqa: E402
import yourdfpy  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parent.parent
try:
    from ujoint_ros.model import CardanJoint
    from ujoint_ros.urdf_joints import CrossJointState, joint_names
except ImportError:  # run from a source tree where the package is not installed
    sys.path.insert(0, str(REPO_ROOT))
    from ujoint_ros.model import CardanJoint
    from ujoint_ros.urdf_joints import CrossJointState, joint_names
EXAMPLE = REPO_ROOT / 'urdf' / 'cardan_example.urdf.xacro'
INPUT_ANGLES_DEG = (0.0, 45.0, 90.0, 135.0)


def box_faces(size):
    """Return the 6 faces (4 corners each, shape (6, 4, 3)) of a box centred at the origin."""
    x, y, z = 0.5 * np.asarray(size)
    corners = np.array([[sx * x, sy * y, sz * z] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)])
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return corners[np.array(quads)]


def cylinder_faces(radius, length, sides=24):
    """Return the side quads and two end polygons of a cylinder along z, centred."""
    angles = np.linspace(0.0, 2.0 * math.pi, sides + 1)
    ring = np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=-1)
    low = np.column_stack([ring, np.full(len(ring), -0.5 * length)])
    high = np.column_stack([ring, np.full(len(ring), 0.5 * length)])
    sides_quads = [np.array([low[k], low[k + 1], high[k + 1], high[k]]) for k in range(sides)]
    return sides_quads + [low[:-1], high[:-1]]


def shaded(rgba, face, light=(0.4, -0.6, 0.7)):
    """Return ``rgba`` darkened by the angle between the face's normal and the light."""
    normal = np.cross(face[1] - face[0], face[2] - face[0])
    norm = np.linalg.norm(normal)
    factor = 0.55 + 0.45 * abs(np.dot(normal, light)) / (norm * np.linalg.norm(light)) \
        if norm > 0 else 1.0
    return (*(factor * np.asarray(rgba[:3], dtype=float)), 1.0)


def visual_polygons(robot, base):
    """Return ``[(polygons in the base frame, rgba)]`` of every visual of ``robot``."""
    colours = {material.name: material.color.rgba for material in robot.robot.materials
               if material.color is not None}
    drawn = []
    for link in robot.robot.links:
        pose = robot.get_transform(link.name, base)
        for visual in link.visuals:
            geometry = visual.geometry
            if geometry.box is not None:
                faces = list(box_faces(geometry.box.size))
            elif geometry.cylinder is not None:
                faces = cylinder_faces(geometry.cylinder.radius, geometry.cylinder.length)
            else:
                continue
            transform = pose @ (visual.origin if visual.origin is not None else np.eye(4))
            placed = [face @ transform[:3, :3].T + transform[:3, 3] for face in faces]
            rgba = colours.get(visual.material.name if visual.material else None,
                               (0.6, 0.6, 0.6, 1.0))
            drawn.append((placed, rgba))
    return drawn


def draw(output, shaft_angle, yoke_phase=0.0):
    """Draw the example at ``INPUT_ANGLES_DEG`` into ``output`` (PNG)."""
    urdf = xacro.process_file(str(EXAMPLE), mappings={
        'shaft_angle': repr(shaft_angle), 'yoke_phase': repr(yoke_phase)}).toxml()
    robot = yourdfpy.URDF.load(io.StringIO(urdf), build_collision_scene_graph=False,
                               load_meshes=False)
    joint = CardanJoint(shaft_angle, yoke_phase)
    cross_joints = CrossJointState(shaft_angle, yoke_phase)
    names = ['input_shaft_joint', *joint_names('')]
    figure = plt.figure(figsize=(12, 3.8))
    for index, degrees in enumerate(INPUT_ANGLES_DEG):
        phi1 = math.radians(degrees)
        solution = joint.solve(phi1, 1.0)
        (gamma, eta), _ = cross_joints.of(phi1, solution)
        robot.update_cfg(dict(zip(names, (phi1, gamma, eta))))
        axes = figure.add_subplot(1, len(INPUT_ANGLES_DEG), index + 1, projection='3d')
        for polygons, rgba in visual_polygons(robot, 'ujoint_base'):
            axes.add_collection3d(Poly3DCollection(
                polygons, facecolors=[shaded(rgba, face) for face in polygons],
                edgecolors='none'))
        # The base frame's axes: x normal to the shafts' plane, z along the input shaft.
        for vector, colour in (((0.08, 0, 0), 'tab:red'), ((0, 0.08, 0), 'tab:green'),
                               ((0, 0, 0.08), 'tab:blue')):
            axes.plot(*zip((0, 0, 0), vector), color=colour, linewidth=1.0)
        extent = 0.18
        axes.set(xlim=(-extent, extent), ylim=(-extent, extent), zlim=(-0.22, 0.22),
                 xticks=[], yticks=[], zticks=[])
        axes.set_box_aspect((1, 1, 1.2))
        axes.view_init(elev=12, azim=-20)
        axes.set_title(f'phi1 = {degrees:.0f} deg, phi2 = '
                       f'{math.degrees(solution.output_angle):.1f} deg\n'
                       f'gamma = {math.degrees(gamma):.1f}, pin = {math.degrees(eta):.1f} deg',
                       fontsize=9)
    figure.suptitle(f'urdf/cardan_example.urdf.xacro, shaft_angle = '
                    f'{math.degrees(shaft_angle):.0f} deg, yoke_phase = {yoke_phase:g}: the '
                    "URDF visuals placed by yourdfpy at the node's joint positions "
                    '(input blue, cross orange, output green)', fontsize=9)
    figure.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=110)
    plt.close(figure)


def main(argv=None):
    """Parse the command line and draw."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('-o', '--output', type=Path, default=REPO_ROOT / 'doc' / 'urdf_joint.png')
    parser.add_argument('--shaft-angle', type=float, default=35.0, help='deg (default 35)')
    arguments = parser.parse_args(argv)
    draw(arguments.output, math.radians(arguments.shaft_angle))
    print(f'wrote {arguments.output}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
