# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_replay`` gives, offline, what the live node publishes for the same input.

Input bags are made in ``tmp_path`` with BagWriter and ``cdr.encode_joint_state``. The reference
decodes the input with rosbags (not ``ujoint_ros.cdr``) and feeds it message by message through
:class:`JointPipeline` with its float model: the node's own path. Every bag the replay writes is
opened with rosbags ``AnyReader`` (it reads a bare ``.mcap``), with the mcap library's reader
with CRC validation and with Foxglove's ``mcap-ros2-support`` decoder, and compared by decoded
fields, never by bytes.
"""

import functools
import math
import os
import re

from mcap.reader import make_reader
import numpy as np
import pytest
from replay_helpers import (assert_outputs_match, default_values, JOINT_STATE, joint_state,
                            open_both_ways, OUTPUTS, params_file, read_with_anyreader,
                            read_with_mcap, reference, run_replay, shaft_motion, single_joint_bag,
                            T0, TYPESTORE, write_bag)
from ujoint_ros import cdr, replay, replay_engine
from ujoint_ros.bag import BagWriter
import yaml

# -- running the replay -------------------------------------------------------------------------


def summary_counts(text, label):
    """Return {reason: count} of the summary line ``label`` ('dropped' or 'repaired')."""
    match = re.search(rf'^  {label} +(\d+)(?:: (.*))?$', text, re.MULTILINE)
    assert match, f'no {label} line in:\n{text}'
    counts = {}
    for item in (match.group(2) or '').split(', '):
        if item:
            reason, count = item.rsplit(' ', 1)
            counts[reason] = int(count)
    assert sum(counts.values()) == int(match.group(1))
    return counts


def summary_number(text, pattern):
    """Return the integer the regular expression ``pattern`` captures in the summary."""
    match = re.search(pattern, text, re.MULTILINE)
    assert match, f'{pattern!r} not in:\n{text}'
    return int(match.group(1))


# -- tests --------------------------------------------------------------------------------------

def test_replay_with_velocity_matches_the_node_path(tmp_path, capsys):
    rng = np.random.default_rng(11)
    bag = single_joint_bag(tmp_path / 'run.mcap', 1500, rng)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out)
    assert code == 0, stderr
    assert stderr == ''
    expected, pipeline = reference(bag, '/joint_states', default_values())
    assert pipeline.accepted == 1500   # a measured speed needs no warm-up
    assert_outputs_match(out, expected)
    assert summary_number(stdout, r'answered +(\d+) inputs') == 1500
    assert summary_number(stdout, r'wrote (\d+) outputs') == 6 * 1500
    assert summary_counts(stdout, 'dropped') == {}


def test_replay_of_positions_only_runs_the_estimator(tmp_path, capsys):
    rng = np.random.default_rng(12)
    bag = single_joint_bag(tmp_path / 'run.mcap', 1200, rng, velocity=False, effort=False)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out)
    assert code == 0, stderr
    expected, pipeline = reference(bag, '/joint_states', default_values())
    assert pipeline.drops['warmup'] == 1
    assert expected['/input_shaft_wrench'] == []   # no effort in, no shaft wrenches out
    assert_outputs_match(out, expected)
    found, _ = read_with_anyreader(out)
    assert found['/input_shaft_wrench'] == [] and found['/output_shaft_wrench'] == []
    assert all(row[4][3] == [] for row in found['/output_joint_states'])
    assert summary_counts(stdout, 'dropped') == {'warmup': 1}
    # omega2 / omega1 stays within [cos a, 1/cos a], and the summary says so.
    ratio = re.search(r'omega2/omega1 in \[([0-9.]+), ([0-9.]+)\]; cos a = ([0-9.]+), '
                      r'1/cos a = ([0-9.]+)', stdout)
    low, high, cos_a, inverse = (float(v) for v in ratio.groups())
    assert cos_a - 1e-6 <= low < high <= inverse + 1e-6
    assert cos_a == pytest.approx(math.cos(math.radians(30.0)), abs=1e-6)


def test_replay_picks_one_joint_of_many_beside_other_topics(tmp_path, capsys):
    rng = np.random.default_rng(13)
    stamps, phi, omega, torque = shaft_motion(900, rng)
    names = ['front_wheel', 'drive_shaft', 'steering']
    encode_orientation = cdr.QuaternionStampedEncoder('imu').encode
    string_type = TYPESTORE.types['std_msgs/msg/String']
    messages = []
    for k, (t, p, w, m) in enumerate(zip(stamps, phi, omega, torque)):
        messages.append(('/joint_states', joint_state(
            t, names, [0.1 * k, p, -0.2], [1.0, w, 0.0], [0.0, m, 0.5], frame_id='base'),
            t + 300_000))
        if k % 10 == 0:
            messages.append(('/imu/orientation', encode_orientation(
                *divmod(t, 1_000_000_000), 0.0, 0.0, math.sin(k), math.cos(k)), t + 100_000))
        if k % 100 == 0:
            status = TYPESTORE.serialize_cdr(string_type(data=f'lap {k}'),
                                             'std_msgs/msg/String')
            messages.append(('/status', bytes(status), t + 150_000))
    messages.sort(key=lambda message: message[2])
    bag = write_bag(tmp_path / 'robot.mcap', messages, {
        '/imu/orientation': 'geometry_msgs/msg/QuaternionStamped',
        '/status': 'std_msgs/msg/String'})
    params = params_file(tmp_path / 'params.yaml', input_joint='drive_shaft',
                         output_joint='propeller_shaft', base_frame='chassis',
                         cross_frame='spider', shaft_angle=0.4, yoke_phase=0.3)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out, '--params-file', params)
    assert code == 0, stderr
    values = default_values(input_joint='drive_shaft', output_joint='propeller_shaft',
                            base_frame='chassis', cross_frame='spider', shaft_angle=0.4,
                            yoke_phase=0.3)
    expected, pipeline = reference(bag, '/joint_states', values)
    assert pipeline.accepted == 900
    assert_outputs_match(out, expected)
    found, _ = read_with_anyreader(out)
    assert set(found) == set(OUTPUTS)   # outputs only: nothing of the input copied
    assert found['/output_joint_states'][0][4][0] == ['propeller_shaft']
    assert {row[3] for row in found['/cross_wrench']} == {'spider'}
    assert '900 inputs on /joint_states' in stdout


def test_repeated_params_files_merge_in_order_later_values_winning(tmp_path, capsys):
    """Two --params-file (issue 28): merged as ROS merges them, not the last one alone."""
    rng = np.random.default_rng(21)
    stamps, phi, omega, torque = shaft_motion(300, rng)
    bag = write_bag(tmp_path / 'robot.mcap', [
        ('/joint_states', joint_state(t, ['wheel', 'drive_shaft'], [0.0, p], [0.0, w], [0.0, m]),
         t) for t, p, w, m in zip(stamps, phi, omega, torque)])
    mine = tmp_path / 'mine.yaml'   # the joint's name, and a geometry the second file changes
    mine.write_text('/**:\n  ros__parameters:\n    input_joint: drive_shaft\n'
                    '    shaft_angle: 0.4\n    output_joint: prop\n')
    identified = tmp_path / 'identified.yaml'   # what ujoint_identify writes: geometry alone
    identified.write_text('/**:\n  ros__parameters:\n    shaft_angle: 0.2\n'
                          '    yoke_phase: 0.3\n')
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out, '--params-file', mine,
                                      '--params-file', identified)
    assert code == 0, stderr
    assert 'answered  300 inputs' in stdout   # input_joint from the first file
    assert f'shaft angle {math.degrees(0.2):.3f} deg' in stdout   # the second file's a
    expected, _ = reference(bag, '/joint_states', default_values(
        input_joint='drive_shaft', output_joint='prop', shaft_angle=0.2, yoke_phase=0.3))
    assert_outputs_match(out, expected)
    # The other order: the first file's shaft_angle now wins.
    code, stdout, stderr = run_replay(capsys, bag, '-o', out, '--force', '--params-file',
                                      identified, '--params-file', mine)
    assert code == 0 and f'shaft angle {math.degrees(0.4):.3f} deg' in stdout, stderr
    # The Python API takes the list too.
    row = replay.replay_file(bag, tmp_path / 'api.mcap', [mine, identified])
    assert row['status'] == 'ok' and row['shaft_angle'] == 0.2 and row['answered'] == 300


def test_replay_drops_and_repairs_bad_inputs_as_the_node_counts_them(tmp_path, capsys):
    rng = np.random.default_rng(14)
    stamps, phi, omega, torque = shaft_motion(400, rng)
    good = [joint_state(t, ['input_shaft'], [p], [w], [m])
            for t, p, w, m in zip(stamps, phi, omega, torque)]
    nan, inf = float('nan'), float('inf')
    t = stamps[150]
    bad = {
        100: joint_state(t + 1, ['input_shaft'], [1.0])[:20],              # malformed
        110: joint_state(t + 2, [], []),                                   # empty
        120: joint_state(t + 3, ['input_shaft'], [1.0, 2.0]),              # length mismatch
        130: joint_state(t + 4, ['a', 'b'], [1.0, 2.0]),                   # not single joint
        140: joint_state(t + 5, ['input_shaft'], [nan], [1.0]),            # non-finite position
        160: joint_state(stamps[159], ['input_shaft'], [phi[159]], [omega[159]]),  # duplicate
        170: joint_state(0, ['input_shaft'], [phi[170]], [omega[170]], [1.0]),     # zero stamp
        180: joint_state(stamps[180], ['input_shaft'], [phi[180]], [nan], [1.0]),  # NaN speed
        190: joint_state(stamps[190], ['input_shaft'], [phi[190]], [omega[190]], [inf]),
        200: joint_state(stamps[100], ['input_shaft'], [phi[200]], [omega[200]]),  # backwards
        300: joint_state(stamps[300] + 2_000_000_000, ['input_shaft'], [phi[300]]),  # gap
    }
    messages = []
    for k, data in enumerate(good):
        if k in bad:
            messages.append(('/joint_states', bad[k], stamps[k] + 500_000))
        messages.append(('/joint_states', data, stamps[k] + 600_000))
    bag = write_bag(tmp_path / 'bad_inputs.mcap', messages)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out)
    assert code == 0, stderr
    expected, pipeline = reference(bag, '/joint_states', default_values())
    assert_outputs_match(out, expected)
    # Every rule fired at least once, so the comparison below is not vacuous.
    assert set(pipeline.drops) >= {'malformed', 'empty', 'length_mismatch', 'not_single_joint',
                                   'non_finite_position', 'duplicate_stamp'}
    assert set(pipeline.repairs) >= {'zero_stamp', 'non_finite_velocity', 'non_finite_effort',
                                     'stamp_backwards', 'gap'}
    assert summary_counts(stdout, 'dropped') == dict(pipeline.drops)
    assert summary_counts(stdout, 'repaired') == dict(pipeline.repairs)
    assert summary_number(stdout, r'read +(\d+) messages') == len(messages)
    assert summary_number(stdout, r'answered +(\d+) inputs') == pipeline.accepted
    # The zero-stamped input is answered with its log time as the stamp.
    zero_log_time = stamps[170] + 500_000
    state_rows = read_with_anyreader(out)[0]['/output_joint_states']
    row = next(r for r in state_rows if r[0] == zero_log_time)
    assert (row[1], row[2]) == divmod(zero_log_time, 1_000_000_000)
    # The input with an infinite effort has no torque: no shaft wrench, no effort.
    log_time = stamps[190] + 500_000
    assert log_time not in [r[0] for r in read_with_anyreader(out)[0]['/input_shaft_wrench']]


def test_replay_streams_in_blocks_with_the_same_result(tmp_path, capsys, monkeypatch):
    rng = np.random.default_rng(15)
    stamps, phi, omega, torque = shaft_motion(1000, rng)
    # Efforts on some inputs only, so that blocks mix both kinds of JointState output.
    messages = [('/joint_states', joint_state(t, ['input_shaft'], [p], [],
                                              [m] if k % 7 else []), t + 1000)
                for k, (t, p, m) in enumerate(zip(stamps, phi, torque))]
    bag = write_bag(tmp_path / 'run.mcap', messages, chunk_size=4096)
    monkeypatch.setattr(replay_engine, 'BLOCK_SIZE', 97)
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out)
    assert code == 0, stderr
    expected, _ = reference(bag, '/joint_states', default_values())
    assert_outputs_match(out, expected)


def test_copy_input_copies_every_topic_unchanged(tmp_path, capsys):
    rng = np.random.default_rng(16)
    stamps, phi, omega, torque = shaft_motion(500, rng)
    encode_wrench = cdr.WrenchStampedEncoder('load_cell').encode
    messages = []
    for k, (t, p, w, m) in enumerate(zip(stamps, phi, omega, torque)):
        messages.append(('/joint_states', joint_state(t, ['input_shaft'], [p], [w], [m]),
                         t + 400_000, t + 100_000))
        if k % 5 == 0:
            messages.append(('/load', encode_wrench(*divmod(t, 1_000_000_000), 1.0, 2.0, 3.0,
                                                    float(k), 0.0, -1.0),
                             t + 400_000, t + 50_000))   # the same log time as an input
    bag = tmp_path / 'copy.mcap'
    with BagWriter(bag) as writer:
        joint_channel = writer.add_topic('/joint_states', JOINT_STATE, 'best_effort', 7)
        load_channel = writer.add_topic('/load', 'geometry_msgs/msg/WrenchStamped')
        writer.add_topic('/never_published', 'std_msgs/msg/String', depth=3)
        for topic, data, log_time, publish_time in messages:
            writer.write(joint_channel if topic == '/joint_states' else load_channel, data,
                         log_time, publish_time)
    out = tmp_path / 'out.mcap'
    code, stdout, stderr = run_replay(capsys, bag, '-o', out, '--copy-input')
    assert code == 0, stderr
    expected, _ = reference(bag, '/joint_states', default_values())
    assert_outputs_match(out, expected)

    inputs, input_channels = read_with_mcap(bag)
    outputs, output_channels = read_with_mcap(out)
    copied = [m for m in outputs if m[0] not in OUTPUTS]
    assert [m[:4] for m in copied] == [m[:4] for m in inputs]   # topics, types and both times
    for (_, _, _, _, got), (_, _, _, _, want) in zip(copied, inputs):
        assert repr(got) == repr(want)   # every decoded field, arrays included
    for topic in ('/joint_states', '/load', '/never_published'):
        channel, schema = output_channels[topic]
        input_channel, input_schema = input_channels[topic]
        assert (schema.name, schema.encoding, schema.data) == (
            input_schema.name, input_schema.encoding, input_schema.data)
        assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == yaml.safe_load(
            input_channel.metadata['offered_qos_profiles'])
    # Each input comes before its outputs, with the same log time.
    order = [m[0] for m in outputs if m[2] == messages[0][2]]
    assert order == ['/joint_states', *OUTPUTS, '/load']
    assert f'copied {len(messages)} input messages' in stdout
    _, connections = read_with_anyreader(out)
    assert connections['/joint_states'].ext.offered_qos_profiles[0].depth == 7


def test_copy_input_refuses_a_bag_that_has_the_output_topics(tmp_path, capsys):
    # A bag recorded with the live node running holds its outputs too: copying it would put two
    # sources on one topic, unless the replay's outputs go under a namespace of their own.
    bag = write_bag(tmp_path / 'live.mcap', [
        ('/joint_states', joint_state(T0, ['input_shaft'], [0.0], [1.0]), T0),
        ('/cross_orientation', cdr.QuaternionStampedEncoder('b').encode(1, 0, 0., 0., 0., 1.),
         T0)], {'/cross_orientation': 'geometry_msgs/msg/QuaternionStamped'})
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out, '--copy-input')
    assert code == 1
    assert '/cross_orientation' in stderr and '--namespace' in stderr
    assert not out.exists()
    code, _, stderr = run_replay(capsys, bag, '-o', out, '--copy-input', '--namespace',
                                 'replayed')
    assert code == 0, stderr
    found = open_both_ways(out)
    assert len(found['/cross_orientation']) == len(found['/replayed/cross_orientation']) == 1


def test_namespace_qualifies_the_outputs_and_selects_its_parameters(tmp_path, capsys):
    rng = np.random.default_rng(18)
    bag = single_joint_bag(tmp_path / 'run.mcap', 300, rng, topic='/front/input_joint_states')
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'shaft_angle': 0.3, 'qos_depth': 250}},
        '/rear/ujoint': {'ros__parameters': {'shaft_angle': 0.5}},
    }))
    out = tmp_path / 'out.mcap'
    code, _, stderr = run_replay(capsys, bag, '-o', out, '--params-file', params,
                                 '--namespace', 'rear')
    assert code == 0, stderr
    topics = [f'/rear{name}' for name in OUTPUTS]
    expected, _ = reference(bag, '/front/input_joint_states',
                            default_values(shaft_angle=0.5, qos_depth=250))
    assert_outputs_match(out, expected, topics)
    _, channels = read_with_mcap(out)
    assert set(channels) == set(topics)
    for topic in topics:
        profiles = yaml.safe_load(channels[topic][0].metadata['offered_qos_profiles'])
        assert (profiles[0]['reliability'], profiles[0]['depth']) == ('reliable', 250)
    normalize = replay_engine.normalize_namespace
    assert normalize('/rear/') == normalize('rear') == '/rear'
    assert replay_engine.output_topics('/a/b')['cross_wrench'] == '/a/b/cross_wrench'


@pytest.mark.parametrize('namespace', ['1rear', 'rear axle', 'a//b', 'a/-b'])
def test_an_invalid_namespace_is_a_usage_error(tmp_path, capsys, namespace):
    bag = single_joint_bag(tmp_path / 'run.mcap', 5, np.random.default_rng(19))
    code, stdout, stderr = run_replay(capsys, bag, '--namespace', namespace)
    assert code == 2
    assert 'invalid namespace' in stderr and 'Traceback' not in stderr
    assert not (tmp_path / 'run_ujoint.mcap').exists()


def test_the_input_topic_defaults_to_the_only_or_the_usual_joint_state_topic(tmp_path, capsys):
    t = T0
    data = joint_state(t, ['input_shaft'], [0.0], [1.0])
    cases = [
        (['/robot/joints'], '/robot/joints'),
        (['/joint_states', '/input_joint_states'], '/input_joint_states'),
        (['/arm/joint_states', '/joint_states'], '/joint_states'),
    ]
    for k, (topic_names, chosen) in enumerate(cases):
        bag = write_bag(tmp_path / f'case{k}.mcap',
                        [(name, data, t + i) for i, name in enumerate(topic_names)])
        code, stdout, stderr = run_replay(capsys, bag)
        assert code == 0, stderr
        assert f'1 inputs on {chosen}' in stdout
        found = open_both_ways(tmp_path / f'case{k}_ujoint.mcap')
        assert len(found['/cross_orientation']) == 1
    bag = write_bag(tmp_path / 'two.mcap', [('/a', data, t), ('/b', data, t + 1)])
    code, _, stderr = run_replay(capsys, bag)
    assert code == 1
    assert str(bag) in stderr and '/a, /b' in stderr and '--input-topic' in stderr
    code, stdout, stderr = run_replay(capsys, bag, '--input-topic', 'b', '--force')
    assert code == 0, stderr
    assert '1 inputs on /b' in stdout
    assert open_both_ways(tmp_path / 'two_ujoint.mcap')['/cross_wrench'][0][0] == t + 1


def test_the_output_goes_beside_the_input_by_default(tmp_path, capsys):
    rng = np.random.default_rng(20)
    bag = single_joint_bag(tmp_path / 'drive_test.mcap', 50, rng)
    code, _, stderr = run_replay(capsys, bag, '--quiet')
    assert code == 0, stderr
    assert len(open_both_ways(tmp_path / 'drive_test_ujoint.mcap')['/cross_wrench']) == 50
    # A rosbag2 directory: metadata.yaml as rosbag2 writes it, from the file's own record.
    directory = tmp_path / 'recording'
    directory.mkdir()
    single_joint_bag(directory / 'recording_0.mcap', 60, rng)
    with open(directory / 'recording_0.mcap', 'rb') as stream:
        # The last rosbag2 record: the writer's first one, on open, counts no messages yet.
        record = [m for m in make_reader(stream).iter_metadata() if m.name == 'rosbag2'][-1]
    metadata = yaml.safe_load(record.metadata['serialized_metadata'])
    (directory / 'metadata.yaml').write_text(
        yaml.safe_dump({'rosbag2_bagfile_information': metadata}))
    code, stdout, stderr = run_replay(capsys, directory)
    assert code == 0, stderr
    out = tmp_path / 'recording_ujoint.mcap'
    assert f'-> {out}' in stdout
    expected, _ = reference(directory, '/joint_states', default_values())
    assert_outputs_match(out, expected)
    assert sorted(p.name for p in directory.iterdir()) == ['metadata.yaml', 'recording_0.mcap']


def test_the_replay_refuses_to_overwrite(tmp_path, capsys):
    rng = np.random.default_rng(21)
    bag = single_joint_bag(tmp_path / 'run.mcap', 30, rng)
    original = bag.read_bytes()
    existing = tmp_path / 'existing.mcap'
    existing.write_bytes(b'keep me')
    link = tmp_path / 'link.mcap'
    link.symlink_to(bag)
    hard = tmp_path / 'hard.mcap'
    os.link(bag, hard)
    for target, force, problem in [
            (existing, (), 'already exists; pass --force'),
            (bag, ('--force',), 'is the input'),
            (tmp_path / '.' / 'run.mcap', ('--force',), 'is the input'),
            (link, ('--force',), 'is the input'),
            (hard, ('--force',), 'is the input'),
            (tmp_path, (), 'is a directory'),
            (tmp_path / 'no_such_dir' / 'out.mcap', (), 'no directory')]:
        code, _, stderr = run_replay(capsys, bag, '-o', target, *force)
        assert code == 1, (target, stderr)
        assert problem in stderr and stderr.count('\n') == 1, stderr
        assert 'Traceback' not in stderr
    assert bag.read_bytes() == original
    assert existing.read_bytes() == b'keep me'
    # A rosbag2 directory's own files are the input too.
    directory = tmp_path / 'bagdir'
    directory.mkdir()
    single_joint_bag(directory / 'bagdir_0.mcap', 10, rng)
    (directory / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': {
        'version': 9, 'storage_identifier': 'mcap', 'relative_file_paths': ['bagdir_0.mcap']}}))
    for name in ('bagdir_0.mcap', 'metadata.yaml'):
        code, _, stderr = run_replay(capsys, directory, '-o', directory / name, '--force')
        assert code == 1 and 'is the input' in stderr, stderr


def test_force_replaces_an_existing_output(tmp_path, capsys):
    rng = np.random.default_rng(22)
    bag = single_joint_bag(tmp_path / 'run.mcap', 40, rng)
    out = tmp_path / 'run_ujoint.mcap'
    out.write_bytes(b'an old, broken output')
    code, _, stderr = run_replay(capsys, bag, '--force', '--quiet')
    assert code == 0, stderr
    expected, _ = reference(bag, '/joint_states', default_values())
    assert_outputs_match(out, expected)


def test_quiet_prints_nothing_and_help_exits_zero(tmp_path, capsys):
    bag = single_joint_bag(tmp_path / 'run.mcap', 10, np.random.default_rng(23))
    assert run_replay(capsys, bag, '--quiet') == (0, '', '')
    assert len(open_both_ways(tmp_path / 'run_ujoint.mcap')['/output_joint_states']) == 10
    code, stdout, _ = run_replay(capsys, '--help')
    assert code == 0 and '--copy-input' in stdout
    code, _, stderr = run_replay(capsys, bag, '--no-such-option')
    assert code == 2 and 'usage:' in stderr


# Draws every update of the bar over a 3000-message replay.
@pytest.mark.slow
def test_progress_bar_goes_to_stderr_when_asked(tmp_path, capsys, monkeypatch):
    bag = single_joint_bag(tmp_path / 'run.mcap', 3000, np.random.default_rng(24))
    monkeypatch.setattr(replay_engine, 'PROGRESS_STEP', 500)
    # Draw every update, however fast. Not TQDM_MININTERVAL: tqdm reads it when it is first
    # imported, and an earlier test of the session may have imported it already.
    import tqdm
    monkeypatch.setattr(tqdm, 'tqdm', functools.partial(tqdm.tqdm, mininterval=0))
    summary = replay_engine.replay(replay_engine.ReplaySettings(input_path=bag, progress=True))
    captured = capsys.readouterr()
    assert captured.out == ''
    assert 'ujoint_replay' in captured.err and '3.00k/3.00k' in captured.err
    assert summary.read == 3000 and summary.outputs_written == 6 * 3000
    assert summary.error is None
    expected, _ = reference(bag, '/joint_states', default_values())
    assert_outputs_match(tmp_path / 'run_ujoint.mcap', expected)
