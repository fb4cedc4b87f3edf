# SPDX-License-Identifier: Apache-2.0
"""
urdf/driveline.urdf.xacro against the driveline node's outputs, by yourdfpy's forward kinematics.

The xacro expands from the driveline YAML (xacro.load_yaml) with the real xacro package; the
joint positions are those the node's outputs carry (driveline_joint_states and
cross_joint_states, decoded from their CDR bytes). Checked: each cross link is
joint_I/cross_orientation, each shaft link turns about its axis from the points by its
published angle, and the tree closes the mechanism's loops: each shaft's first yoke's pin (its
x axis) is the pin the cross before it holds (that cross's z), each cross's x the pin of the
shaft before it turned by the phasing.
"""

import io
import math
from pathlib import Path

from driveline_reference import random_driveline
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from ujoint_ros import cdr
from ujoint_ros.driveline_outputs import DrivelineOutputs
from ujoint_ros.driveline_parameters import defaults
import xacro
import yaml
import yourdfpy

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE_XACRO = ROOT / 'urdf' / 'driveline_example.urdf.xacro'
EXAMPLE_YAML = ROOT / 'config' / 'driveline_example.yaml'
TOLERANCE = 1e-9


def robot_of(config, prefix=''):
    text = xacro.process_file(str(EXAMPLE_XACRO), mappings={
        'config': str(config), 'prefix': prefix}).toxml()
    return yourdfpy.URDF.load(io.StringIO(text), build_collision_scene_graph=False,
                              load_meshes=False)


def outputs_for(config, prefix=''):
    values = defaults()
    values.update(driveline_file=str(config), urdf_prefix=prefix, input_joint='motor')
    return DrivelineOutputs(values)


def random_config(tmp_path, seed):
    points, yoke, phasing = random_driveline(np.random.default_rng(seed))
    path = tmp_path / f'driveline_{seed}.yaml'
    path.write_text(yaml.safe_dump({'driveline': {
        'frame': 'chassis', 'points': points.tolist(), 'input_yoke': yoke.tolist(),
        'phasing': phasing.tolist()}}))
    return path


@pytest.mark.parametrize('case', ['example', 0, 1, 2])
def test_forward_kinematics_equals_the_nodes_outputs(tmp_path, case):
    config = EXAMPLE_YAML if case == 'example' else random_config(tmp_path, 40 + case)
    prefix = '' if case == 'example' else f'line{case}_'
    robot = robot_of(config, prefix)
    outputs = outputs_for(config, prefix)
    line = outputs.driveline
    frame = line.frame
    joints = len(line.joints)
    assert {f'{prefix}shaft_{k + 1}' for k in range(joints + 1)} | {
        f'{prefix}cross_{i + 1}' for i in range(joints)} <= set(robot.link_map)
    rng = np.random.default_rng(9)
    stamp = 1_700_000_000_000_000_000
    checked = 0
    for phi1, omega in zip(rng.uniform(-9.0, 9.0, 12), rng.uniform(-50.0, 50.0, 12)):
        stamp += 1_000_000
        message = cdr.encode_joint_state(*divmod(stamp, 10**9), '', ['motor'], [float(phi1)],
                                         [float(omega)], [])
        out = outputs.process_read(*cdr.read_joint_state(message), 0)
        assert out is not None
        shafts, crosses = cdr.decode_joint_state(out[0]), cdr.decode_joint_state(out[1])
        robot.update_cfg(dict(zip(shafts.name + crosses.name,
                                  shafts.position + crosses.position)))
        for k in range(joints + 1):
            shaft = robot.get_transform(f'{prefix}shaft_{k + 1}', frame)
            axis = line.points[k + 1] - line.points[k]
            np.testing.assert_allclose(shaft[:3, 2], axis / np.linalg.norm(axis),
                                       atol=TOLERANCE)
            np.testing.assert_allclose(shaft[:3, 3], line.points[k], atol=TOLERANCE)
        for i in range(joints):
            orientation = cdr.decode_quaternion_stamped(out[2 + 4 * i + 2])
            assert orientation.frame_id == frame
            cross = robot.get_transform(f'{prefix}cross_{i + 1}', frame)
            expected = Rotation.from_quat(orientation[3:]).as_matrix()
            np.testing.assert_allclose(cross[:3, :3], expected, atol=TOLERANCE)
            np.testing.assert_allclose(cross[:3, 3], line.points[i + 1], atol=TOLERANCE)
            after = robot.get_transform(f'{prefix}shaft_{i + 2}', frame)
            before = robot.get_transform(f'{prefix}shaft_{i + 1}', frame)
            # The loops close: the next shaft's first yoke holds the cross's z pin ...
            np.testing.assert_allclose(after[:3, 0], cross[:3, 2], atol=TOLERANCE)
            # ... and the cross's x pin is this shaft's yoke, turned by the phasing.
            phase = 0.0 if i == 0 else line.phasing[i - 1]
            yoke = before[:3, :3] @ [math.cos(phase), math.sin(phase), 0.0]
            np.testing.assert_allclose(cross[:3, 0], yoke, atol=TOLERANCE)
        checked += 1
    assert checked == 12


def test_the_shaft_joints_turn_by_the_published_angles():
    robot = robot_of(EXAMPLE_YAML)
    outputs = outputs_for(EXAMPLE_YAML)
    message = cdr.encode_joint_state(5, 0, '', ['motor'], [1.234], [3.0], [2.0])
    out = outputs.process_read(*cdr.read_joint_state(message), 0)
    shafts = cdr.decode_joint_state(out[0])
    assert shafts.effort and len(shafts.effort) == 4
    zero = dict.fromkeys(robot.actuated_joint_names, 0.0)
    robot.update_cfg(zero)
    rest = [robot.get_transform(f'shaft_{k + 1}', 'base_link')[:3, :3] for k in range(4)]
    robot.update_cfg(dict(zip(shafts.name, shafts.position)))
    for k, angle in enumerate(shafts.position):
        turned = rest[k].T @ robot.get_transform(f'shaft_{k + 1}', 'base_link')[:3, :3]
        assert abs(math.atan2(turned[1, 0], turned[0, 0]) - math.remainder(angle, 2 * math.pi)
                   ) < TOLERANCE
