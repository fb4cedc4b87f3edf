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

from ujoint_ros import cdr
from ujoint_ros.bag import BagReader, BagWriter
from ujoint_ros.plot import cross_roll, estimate_shaft_angle, main, plot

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
