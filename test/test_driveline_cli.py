# SPDX-License-Identifier: Apache-2.0
"""``ujoint_driveline check`` and ``ujoint_driveline replay`` (no DDS)."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from ujoint_ros import cdr
from ujoint_ros.bag import BagReader, BagWriter
from ujoint_ros.driveline import Driveline
from ujoint_ros.driveline_cli import best_phasing, main, speed_argument
from ujoint_ros.model import CardanJoint
import yaml

EXAMPLE = Path(__file__).resolve().parent.parent / 'config' / 'driveline_example.yaml'


def check(capsys, *args):
    code = main(['check', *map(str, args), '--quiet'])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_speeds_are_read_in_rpm_rad_per_s_and_hz():
    assert speed_argument('3000rpm') == pytest.approx(100 * math.pi)
    assert speed_argument('314.5 rad/s') == 314.5
    assert speed_argument('50Hz') == pytest.approx(100 * math.pi)
    assert speed_argument('2') == 2.0
    for bad in ('fast', '-3rpm', '0rpm', '3000 rpms'):
        with pytest.raises(Exception, match='speed'):
            speed_argument(bad)


# Draws the example's ratio plot (matplotlib) besides the check.
@pytest.mark.slow
def test_the_check_of_the_example_says_within_or_over_on_every_line(capsys, tmp_path):
    plot = tmp_path / 'ratio.png'
    code, out, _ = check(capsys, EXAMPLE, '--speed', '3000rpm', '--plot', plot)
    assert code == 0
    lines = out.splitlines()
    line = Driveline.from_file(EXAMPLE)
    for i, (a, b) in enumerate(zip(line.bends, line.yoke_phases)):
        text = next(t for t in lines if t.startswith(f'joint {i + 1}: '))
        assert f'a = {math.degrees(a):.4f} deg' in text
        assert f'beta = {math.degrees(b):.4f} deg' in text
        assert f'U = tan a sin a = {math.tan(a) * math.sin(a):.6f}' in text
    findings = [t for t in lines if 'limit' in t or 'operating angle' in t]
    assert len(findings) == 3 + 2 + 1 + 1 + 2
    assert all(t.endswith(('within', 'over')) for t in findings), findings
    torsional = next(t for t in lines if t.startswith('torsional'))
    assert torsional.endswith('over')
    # The limits are parameters: a looser one turns the verdict.
    _, looser, _ = check(capsys, EXAMPLE, '--speed', '3000rpm', '--max-torsional', '2000')
    assert next(t for t in looser.splitlines() if t.startswith('torsional')).endswith('within')
    assert plot.read_bytes().startswith(b'\x89PNG')


def test_the_peak_excitations_are_the_shafts_accelerations_at_constant_speed(capsys):
    _, out, _ = check(capsys, EXAMPLE, '--speed', '100rad/s')
    line = Driveline.from_file(EXAMPLE)
    # Independent of the check's sampling: each shaft's acceleration maximised by scipy.
    from scipy.optimize import minimize_scalar
    for shaft, prefix in ((3, 'torsional'), (1, 'inertial excitation shaft 2'),
                          (2, 'inertial excitation shaft 3')):
        grid = np.linspace(0, math.pi, 721)
        values = np.abs(line.solve(grid, 100.0).acceleration[:, shaft])
        at = grid[int(np.argmax(values))]
        peak = -minimize_scalar(lambda p: -abs(line.solve(p, 100.0).acceleration[shaft]),
                                bounds=(at - 0.01, at + 0.01), method='bounded',
                                options={'xatol': 1e-10}).fun
        text = next(t for t in out.splitlines() if t.startswith(prefix))
        assert f'peak {peak:.1f} rad/s^2' in text, (text, peak)


def test_best_phasing_of_equal_bends_in_two_planes_is_the_planes_rotation():
    rng = np.random.default_rng(11)
    bend = math.radians(8.0)
    u1 = np.array([0.0, 0.0, 1.0])
    u2 = np.array([0.0, math.sin(bend), math.cos(bend)])
    u3 = Rotation.from_rotvec(u2 * rng.uniform(0.4, 2.6)).apply(
        Rotation.from_rotvec(u2 * math.pi).apply(u1))
    points = np.cumsum([[0, 0, 0], 0.5 * u1, 1.0 * u2, 0.5 * u3], axis=0)
    line = Driveline(points, [1.0, 0.0, 0.0], [0.3])
    (phasing,), least = best_phasing(line, progress=False)
    rotation, = line.plane_rotations()
    assert abs(math.remainder(phasing - rotation, math.pi)) < 1e-6
    assert least < 1e-10


def test_best_phasing_of_the_example_leaves_what_small_angles_predict():
    """Small bends add as vectors a_i^2 at twice their phase: the least is max(0, 2 max - sum)."""
    line = Driveline.from_file(EXAMPLE)
    _, least = best_phasing(line, progress=False)
    squares = [math.tan(a) * math.sin(a) for a in line.bends]
    assert least == pytest.approx(max(0.0, 2 * max(squares) - sum(squares)), rel=0.02)
    phi1 = np.linspace(0, math.pi, 4001)
    assert least < np.ptp(line.solve(phi1, 1.0).speed[:, -1])


def test_a_bad_driveline_file_fails_in_one_line_naming_it(capsys, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('driveline: {points: [[0, 0, 0]], input_yoke: [1, 0, 0]}\n')
    code, out, err = check(capsys, bad, '--speed', '3000rpm')
    assert code == 1 and out == ''
    assert err.count('\n') == 1 and str(bad) in err


def test_a_file_that_cannot_be_read_or_written_is_named_in_one_line(capsys, tmp_path):
    # Before: Python's "[Errno 2] No such file or directory: '...'" for the driveline, and a
    # traceback from matplotlib for a --plot in no directory.
    missing = tmp_path / 'missing.yaml'
    code, out, err = check(capsys, missing, '--speed', '3000rpm')
    assert code == 1 and out == ''
    assert err == (f'ujoint_driveline check: {missing}: cannot read a driveline: No such file '
                   'or directory\n')
    picture = tmp_path / 'no_such_directory' / 'ratio.png'
    code, out, err = check(capsys, EXAMPLE, '--speed', '3000rpm', '--plot', picture)
    assert code == 1
    assert err == (f'ujoint_driveline check: {picture}: cannot write it: No such file or '
                   'directory\n'), err


def write_log(path, count=300, effort=True):
    """Write an MCAP of a motor turning at a varying speed, velocity (and effort) given."""
    t = 1_700_000_000_000_000_000 + np.arange(count) * 2_000_000
    phi = 0.3 + np.cumsum(np.full(count, 40.0 * 0.002))
    omega = np.full(count, 40.0)
    with BagWriter(path) as writer:
        channel = writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        for k in range(count):
            writer.write(channel, cdr.encode_joint_state(
                *divmod(int(t[k]), 10**9), '', ['motor'], [float(phi[k])], [float(omega[k])],
                [5.0] if effort else []), int(t[k]))
    return t, phi, omega


def test_replay_writes_every_output_as_chained_single_joints_give_it(tmp_path, capsys):
    log = tmp_path / 'run.mcap'
    t, phi, omega = write_log(log)
    params = tmp_path / 'node.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'assume_constant_speed': True, 'shaft_inertia': [0.0, 0.02, 0.0, 0.0],
        'cross_inertia': [0.0, 0.0, 0.0]}}}))
    out = tmp_path / 'out.mcap'
    code = main(['replay', str(log), '-o', str(out), '--driveline', str(EXAMPLE),
                 '--params-file', str(params), '--quiet'])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert '300 inputs answered' in printed.out
    line = Driveline.from_file(EXAMPLE)
    with BagReader(out) as bag:
        topics = bag.topics()
        assert topics['/ujoint_driveline/driveline_joint_states'].message_count == 300
        for i in (1, 2, 3):
            for name in ('output_joint_states', 'output_shaft_acceleration',
                         'cross_orientation', 'cross_wrench'):
                assert topics[f'/ujoint_driveline/joint_{i}/{name}'].message_count == 300
        states = [cdr.decode_joint_state(m.data) for m in
                  bag.messages(['/ujoint_driveline/driveline_joint_states'])]
    for k, state in enumerate(states):
        assert state.sec * 10**9 + state.nanosec == t[k]
        angle, speed, acceleration, torque = phi[k], omega[k], 0.0, 5.0
        for i, (a, b) in enumerate(zip(line.bends, line.yoke_phases)):
            j = CardanJoint(a, b).solve(float(angle), float(speed), acceleration,
                                        torque - [0.0, 0.02, 0.0][i] * acceleration)
            angle, speed, acceleration, torque = (j.output_angle, j.output_speed,
                                                  j.output_acceleration, j.output_torque)
            assert state.position[i + 1] == pytest.approx(angle, rel=1e-12, abs=1e-12)
            assert state.velocity[i + 1] == pytest.approx(speed, rel=1e-12, abs=1e-12)
            assert state.effort[i + 1] == pytest.approx(torque, rel=1e-12, abs=1e-12)


def test_replay_refuses_to_overwrite_and_names_a_bad_log(tmp_path, capsys):
    log = tmp_path / 'run.mcap'
    write_log(log, count=20, effort=False)
    out = tmp_path / 'out.mcap'
    out.write_bytes(b'keep')
    assert main(['replay', str(log), '-o', str(out), '--driveline', str(EXAMPLE),
                 '--quiet']) == 1
    assert out.read_bytes() == b'keep'
    # Before: '... (pass overwrite=True to replace it)', the writer's word to Python callers.
    refused = capsys.readouterr().err
    assert f'{out}: already exists; pass --force to replace it' in refused, refused
    assert 'overwrite=True' not in refused, refused
    for same in (log, tmp_path / '.' / 'run.mcap'):   # never the input, even with --force
        assert main(['replay', str(log), '-o', str(same), '--driveline', str(EXAMPLE),
                     '--force', '--quiet']) == 1
        assert 'is the input' in capsys.readouterr().err
    assert main(['replay', str(log), '-o', str(out), '--driveline', str(EXAMPLE),
                 '--force', '--quiet']) == 0
    assert out.read_bytes()[:8] == b'\x89MCAP0\r\n'   # replaced, by an MCAP
    capsys.readouterr()
    bad = tmp_path / 'not_a_bag.mcap'
    bad.write_bytes(b'nothing')
    assert main(['replay', str(bad), '-o', str(tmp_path / 'o2.mcap'), '--driveline',
                 str(EXAMPLE), '--quiet']) == 1
    assert str(bad) in capsys.readouterr().err
