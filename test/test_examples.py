# SPDX-License-Identifier: Apache-2.0
"""
The example logs (``examples/``, installed under ``share/ujoint_ros/examples/``).

They are what ``tools/make_examples.py`` writes now (so the model and the files agree), read
back by rosbags, small, and each does the job examples/README.md gives it: the two-encoder
log identifies as the geometry the README states, and the file ``ujoint_identify -o`` writes
runs the replay on that same log (before issue 28 it lacked ``input_joint``: no answer).
"""

import filecmp
import importlib.util
import math
import re

from conftest import REPO_ROOT
import pytest
from rosbags.highlevel import AnyReader
from ujoint_ros import identify_cli, replay
import yaml

EXAMPLES = REPO_ROOT / 'examples'
TWO_ENCODERS = EXAMPLES / 'two_encoders'
DRIVELINE = EXAMPLES / 'driveline'
DRIVELINE_JOINTS = {'front_steering_joint', 'prop_shaft_joint', 'rear_left_wheel_joint',
                    'rear_right_wheel_joint'}


def _load_tool():
    spec = importlib.util.spec_from_file_location(
        'make_examples', REPO_ROOT / 'tools' / 'make_examples.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _stated_geometry():
    """Return (a, beta) in rad as examples/README.md states them, read from its text."""
    text = (EXAMPLES / 'README.md').read_text()
    a = re.search(r'bend angle a = [\d.]+ deg \(([\d.]+) rad\)', text).group(1)
    beta = re.search(r'yoke\s+phase beta = ([\d.]+) rad', text).group(1)
    return float(a), float(beta)


def test_the_committed_examples_are_what_the_tool_writes(tmp_path):
    _load_tool().main(['--output-dir', str(tmp_path)])
    for name in ('driveline', 'two_encoders', 'fleet/run_a', 'fleet/run_b'):
        for path in (EXAMPLES / name).iterdir():
            assert filecmp.cmp(path, tmp_path / name / path.name, shallow=False), (
                f'{path} differs from what tools/make_examples.py writes: run it again')
    assert (EXAMPLES / 'driveline.yaml').read_text() == (tmp_path / 'driveline.yaml').read_text()


@pytest.mark.parametrize('log, joints, size_kib', [
    (DRIVELINE, DRIVELINE_JOINTS, (10, 400)),
    (TWO_ENCODERS, {'motor', 'wheel'}, (10, 400)),
    (EXAMPLES / 'fleet' / 'run_a', DRIVELINE_JOINTS, (5, 100)),
    (EXAMPLES / 'fleet' / 'run_b', DRIVELINE_JOINTS, (5, 100)),
])
def test_each_log_is_small_rosbag2_with_multi_joint_states(log, joints, size_kib):
    size = sum(path.stat().st_size for path in log.iterdir()) / 1024
    assert size_kib[0] <= size <= size_kib[1], size
    with AnyReader([log]) as reader:
        (connection,) = reader.connections
        assert (connection.topic, connection.msgtype) == (
            '/joint_states', 'sensor_msgs/msg/JointState')
        messages = [reader.deserialize(raw, connection.msgtype)
                    for _, _, raw in reader.messages()]
        assert 1.5 <= (reader.end_time - reader.start_time) * 1e-9 <= 10.0
    assert all(set(m.name) == joints for m in messages)
    if joints == DRIVELINE_JOINTS:   # as joint_state_broadcaster: every interface of every joint
        assert all(len(m.position) == len(m.velocity) == len(m.effort) == 4 for m in messages)


def test_the_two_encoder_log_identifies_as_its_readme_says_and_replays_with_the_file(
        tmp_path, capsys):
    a, beta = _stated_geometry()
    params = tmp_path / 'my_joint.yaml'
    code = identify_cli.main([str(TWO_ENCODERS), '--input-topic', '/joint_states',
                              '--input-joint', 'motor', '--output-joint', 'wheel',
                              '-o', str(params)])
    assert code == 0, capsys.readouterr().err
    values = yaml.safe_load(params.read_text())['/**']['ros__parameters']
    assert values['input_joint'] == 'motor'
    assert abs(values['shaft_angle'] - a) < math.radians(0.05)
    assert abs((values['yoke_phase'] - beta + math.pi / 2) % math.pi - math.pi / 2) < \
        math.radians(0.1)
    # The identified file, as it is, runs the replay on the log it came from.
    code = replay.main([str(TWO_ENCODERS), '--params-file', str(params),
                        '-o', str(tmp_path / 'out.mcap'), '--quiet'])
    err = capsys.readouterr().err
    assert code == 0, err
    with AnyReader([tmp_path / 'out.mcap']) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    # Every input but the estimator's first (no speed in the log yet) is answered.
    assert counts['/output_joint_states'] == 3000 - 1, counts


def test_the_driveline_log_replays_with_its_parameters_file(tmp_path, capsys):
    code = replay.main([str(DRIVELINE), '--params-file', str(EXAMPLES / 'driveline.yaml'),
                        '-o', str(tmp_path / 'out.mcap'), '--quiet'])
    assert code == 0, capsys.readouterr().err
    with AnyReader([tmp_path / 'out.mcap']) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/output_joint_states'] == 500, counts


@pytest.mark.colcon
def test_every_example_file_is_installed_as_it_is(colcon_install):
    sources = sorted(path for path in EXAMPLES.rglob('*') if path.is_file())
    installed = colcon_install / 'share' / 'ujoint_ros' / 'examples'
    for source in sources:
        target = installed / source.relative_to(EXAMPLES)
        assert target.is_file(), f'{source} is not installed by setup.py data_files'
        assert target.read_bytes() == source.read_bytes(), target
