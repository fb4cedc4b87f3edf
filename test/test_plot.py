# SPDX-License-Identifier: Apache-2.0
"""``ujoint_plot``: a readable PNG of a joint bag, and one clear line for a bag it cannot plot."""

import math
from pathlib import Path
import shutil
import struct
import zlib

from model_reference import pin_frames
import numpy as np
from PIL import Image
import pytest

from ujoint_ros import cdr, replay
from ujoint_ros.bag import BagReader, BagWriter
from ujoint_ros.plot import cross_roll, estimate_shaft_angle, load, main, plot

FIXTURES = Path(__file__).resolve().parent / 'fixtures'
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def png_size(path):
    """Return (width, height) from the IHDR chunk, checking the signature and the chunk CRC."""
    data = Path(path).read_bytes()
    assert data[:8] == PNG_SIGNATURE, 'not a PNG'
    length, kind = struct.unpack('>I4s', data[8:16])
    assert kind == b'IHDR' and length == 13
    assert struct.unpack('>I', data[29:33])[0] == zlib.crc32(data[12:29]), 'bad IHDR CRC'
    assert data.endswith(b'IEND\xaeB`\x82'), 'no IEND chunk: the file is cut off'
    return struct.unpack('>II', data[16:24])


def pixels(path):
    """Return the picture as an (h, w, 3) float array in [0, 1]."""
    with Image.open(path) as image:
        return np.asarray(image.convert('RGB'), dtype=float) / 255.0


def test_plot_of_a_fixture_is_a_1000_by_1200_png_with_ink_on_it(tmp_path, capsys):
    """10 x 12 in at 100 dpi; not blank: varied pixels, a few percent of them drawn."""
    output = tmp_path / 'joint.png'
    assert main([str(FIXTURES / 'constant_speed_30deg.mcap'), '-o', str(output)]) == 0
    assert png_size(output) == (1000, 1200)
    picture = pixels(output)
    assert picture.shape == (1200, 1000, 3)
    assert picture.std() > 0.05
    ink = (picture.min(axis=-1) < 0.8).mean()
    assert 0.03 < ink < 0.5, f'{ink:.1%} of the pixels are drawn'
    coloured = (np.ptp(picture, axis=-1) > 0.3).mean()
    assert coloured > 0.005, 'the curves are in colour'
    assert 'constant_speed_30deg.mcap' in capsys.readouterr().out


def test_plot_takes_the_shaft_angle_and_input_joint_from_the_recorded_parameters(tmp_path):
    """The multi-joint fixture: input_joint and a = 20 deg come from its .yaml beside it."""
    angle = plot(FIXTURES / 'multi_joint_remap.mcap', tmp_path / 'multi.png')
    assert angle == pytest.approx(math.radians(20.0), abs=1e-15)
    assert png_size(tmp_path / 'multi.png') == (1000, 1200)


def test_plot_without_recorded_parameters_estimates_the_shaft_angle(tmp_path):
    """A copy without its .yaml: a from the speed-ratio extremes, within 0.2 deg of 60 deg."""
    bag = tmp_path / 'steep.mcap'
    shutil.copy(FIXTURES / 'steep_60deg.mcap', bag)
    angle = plot(bag, tmp_path / 'steep.png')
    assert abs(math.degrees(angle) - 60.0) < 0.2
    assert plot(bag, tmp_path / 'given.png', shaft_angle=1.0) == 1.0


def test_plot_of_outputs_alone_takes_the_input_speed_from_the_cross(tmp_path):
    """A bag with only the node's outputs (as ujoint_replay writes) still plots, a estimated."""
    bag = tmp_path / 'outputs.mcap'
    with BagReader(FIXTURES / 'reversal_40deg.mcap') as reader, BagWriter(bag) as writer:
        topics = {topic: info for topic, info in reader.topics().items()
                  if topic != '/input_joint_states'}
        channels = {topic: writer.add_topic(topic, info.msgtype) for topic, info in
                    topics.items()}
        for message in reader.messages(list(topics)):
            writer.write(channels[message.topic], message.data, message.log_time)
    angle = plot(bag, tmp_path / 'outputs.png')
    assert abs(math.degrees(angle) - 40.0) < 0.5
    assert png_size(tmp_path / 'outputs.png') == (1000, 1200)


def test_cross_roll_is_the_pin_reference_roll():
    """The roll gamma of the recorded quaternions is the output pin's roll about pa."""
    with BagReader(FIXTURES / 'steep_60deg.mcap') as reader:
        inputs = [cdr.decode_joint_state(m.data)
                  for m in reader.messages('/input_joint_states')]
        quaternions = [cdr.decode_quaternion_stamped(m.data)
                       for m in reader.messages('/cross_orientation')]
    theta = np.array([f.position[0] for f in inputs]) + 0.25
    expected = pin_frames(theta, math.radians(60.0))['roll']
    measured = cross_roll(np.array([(q.x, q.y, q.z, q.w) for q in quaternions]))
    np.testing.assert_allclose(measured, expected, rtol=0.0, atol=1e-9)
    assert measured.min() == pytest.approx(math.radians(30.0), abs=1e-3)


def test_estimate_shaft_angle_inverts_cos_a_and_its_inverse():
    """A ratio sweeping [cos a, 1/cos a] gives a back; a ratio of 1 gives 0."""
    theta = np.linspace(0.0, 2.0 * math.pi, 2001)
    for degrees in (5.0, 30.0, 70.0):
        a = math.radians(degrees)
        ratio = math.cos(a) / (1.0 - math.sin(a) ** 2 * np.sin(theta) ** 2)
        assert math.degrees(estimate_shaft_angle(ratio)) == pytest.approx(degrees, abs=0.05)
    assert estimate_shaft_angle(np.ones(50)) == 0.0
    assert estimate_shaft_angle(np.array([np.nan, np.nan])) is None


def test_bag_without_the_node_outputs_exits_1_with_one_line_naming_it(tmp_path, capsys):
    """A bag of other topics: exit 1, one line on stderr with the file name, no PNG."""
    bag = tmp_path / 'chatter.mcap'
    with BagWriter(bag) as writer:
        channel = writer.add_topic('/chatter', 'std_msgs/msg/String')
        writer.write(channel, b'\x00\x01\x00\x00\x06\x00\x00\x00hello\x00', 1)
    output = tmp_path / 'chatter.png'
    assert main([str(bag), '-o', str(output)]) == 1
    error = capsys.readouterr().err
    assert error.count('\n') == 1 and str(bag) in error and 'no ujoint_node outputs' in error
    assert not output.exists()


@pytest.mark.parametrize('make_path', [
    lambda tmp: tmp / 'missing.mcap',
    lambda tmp: (tmp / 'text.mcap').write_text('not a bag') and tmp / 'text.mcap',
])
def test_unreadable_bag_exits_1_with_one_line_naming_it(tmp_path, capsys, make_path):
    """A missing file or one that is not MCAP: exit 1, one line naming it."""
    bag = make_path(tmp_path)
    assert main([str(bag), '-o', str(tmp_path / 'x.png')]) == 1
    error = capsys.readouterr().err
    assert error.count('\n') == 1 and str(bag) in error


def test_wrong_namespace_names_the_namespaces_it_looked_for(tmp_path, capsys):
    """--namespace that the bag lacks: exit 1, naming the topic it looked for."""
    code = main([str(FIXTURES / 'multi_joint_remap.mcap'), '-o', str(tmp_path / 'x.png'),
                 '--namespace', 'front_axle'])
    assert code == 1
    error = capsys.readouterr().err
    assert '/front_axle/output_joint_states' in error and error.count('\n') == 1


# A replay, then a matplotlib plot of its output.
@pytest.mark.slow
def test_plot_of_the_readme_replay_output_with_its_params_file(tmp_path, capsys):
    """
    The README's replay line, then its plot line, with one params file (issue 28).

    The replay's output holds no input (no --copy-input): the plot draws the outputs alone,
    never taking cross_joint_states for the input. omega1 then comes from the cross's turn
    and T1 from input_shaft_wrench: checked here against the log's own speed and effort.
    """
    count, dt = 3000, 0.001
    t = np.arange(count) * dt
    speed = 10.0 + 3.0 * np.sin(2.0 * math.pi * t)
    position = 10.0 * t - 3.0 / (2.0 * math.pi) * np.cos(2.0 * math.pi * t)   # speed's integral
    effort = 2.0 + np.cos(3.0 * t)
    log = tmp_path / 'robot_log.mcap'
    with BagWriter(log) as writer:   # a multi-joint /joint_states, as a broadcaster sends it
        channel = writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        for k in range(count):
            stamp = 1_700_000_000_000_000_000 + k * 1_000_000
            data = cdr.encode_joint_state(
                *divmod(stamp, 1_000_000_000), '', ['wheel', 'input_shaft'],
                [0.0, float(position[k])], [0.0, float(speed[k])], [0.0, float(effort[k])])
            writer.write(channel, data, stamp)
    params = tmp_path / 'my_joint.yaml'
    params.write_text('/**:\n  ros__parameters:\n    input_joint: input_shaft\n'
                      '    shaft_angle: 0.4\n')
    output = tmp_path / 'robot_log_ujoint.mcap'
    assert replay.main([str(log), '--params-file', str(params), '-o', str(output),
                        '--quiet']) == 0
    png = tmp_path / 'joint.png'
    assert main([str(output), '-o', str(png), '--params-file', str(params)]) == 0, \
        capsys.readouterr().err
    assert png_size(png) == (1000, 1200)

    data = load(output, input_joint='input_shaft')
    assert data.input_topic is None and 'cross' in data.omega1_source
    # The local quadratic fit over 21 samples (20 ms) lags the speed's 1 Hz wave by its third
    # derivative: about A w^3 W^2 / 10 = 3 (2 pi)^3 (0.01 s)^2 / 10 = 7e-3 rad/s at most.
    inner = slice(20, -20)   # the fit's window is whole there
    np.testing.assert_allclose(data.omega1[inner], speed[inner], rtol=0.0, atol=7e-3)
    np.testing.assert_allclose(data.torque1, effort, rtol=1e-12, atol=1e-12)
    assert plot(output, tmp_path / 'again.png', params_file=params) == pytest.approx(0.4)


def test_repeated_params_files_merge_in_order_for_the_plot(tmp_path, capsys):
    """Two --params-file (issue 28): the joint from one, a from the later, as ROS merges them."""
    bag = tmp_path / 'multi.mcap'   # no .yaml beside it: the files given are all it has
    shutil.copy(FIXTURES / 'multi_joint_remap.mcap', bag)
    joint = tmp_path / 'joint.yaml'
    joint.write_text('/**:\n  ros__parameters:\n    input_joint: drive_shaft\n'
                     '    shaft_angle: 0.1\n')
    geometry = tmp_path / 'geometry.yaml'
    geometry.write_text('/**:\n  ros__parameters:\n    shaft_angle: 0.3490658503988659\n')
    png = tmp_path / 'multi.png'
    assert main([str(bag), '-o', str(png), '--params-file', str(joint), '--params-file',
                 str(geometry)]) == 0, capsys.readouterr().err
    assert plot(bag, png, params_file=[joint, geometry]) == 0.3490658503988659
    assert plot(bag, png, params_file=[geometry, joint]) == 0.1   # the later one wins
    # Without the file that names the joint, the three-joint input cannot be read.
    assert main([str(bag), '-o', str(png), '--params-file', str(geometry)]) == 1
    assert 'several joints' in capsys.readouterr().err
