# SPDX-License-Identifier: Apache-2.0
"""
A real-looking log whose chunks compress far beyond 1000:1 is read, not refused (issue 28, 9).

``/joint_states`` at 1 kHz (a motor and a wheel encoder, as ``ujoint_identify`` needs) beside a
camera topic of black 640x480 rgb8 frames at 30 Hz, written by ``rosbags`` with zstd chunk
compression, as a robot's recorder would: each chunk of about 1 MiB holds two black frames and
some 60 JointStates and compresses about 1,000:1; and a map topic, an empty 2000x2000
``nav_msgs/OccupancyGrid`` at 1 Hz, whose chunks compress 20,000:1. It replays with and
without ``--copy-input`` (the copy holds the camera frames byte for byte, checked with the
``mcap`` library's reader), plots, and is identified.
"""

import math

from mcap.reader import make_reader
import numpy as np
import pytest
from ujoint_ros import cdr, identify_cli, plot, replay
from ujoint_ros.bag import BagError, BagReader, BagWriter

T0 = 1_717_000_000 * 10**9   # ns
DURATION = 2.0   # s
JOINT_RATE = 1000.0   # Hz
CAMERA_RATE = 30.0   # Hz
WIDTH, HEIGHT = 640, 480
SPEED = 10.0   # rad/s of the motor: 3 turns in the log
SHAFT_ANGLE = math.radians(25.0)
CAMERA_TOPIC = '/camera/image_raw'
MAP_TOPIC = '/map'
MAP_SIZE = 2000   # cells a side
MAP_RATE = 1.0   # Hz
PARAMETERS = f"""\
/**:
  ros__parameters:
    input_joint: motor
    shaft_angle: {SHAFT_ANGLE!r}
"""


def wheel_angle(phi1, a):
    """
    Output angle (rad) of a Cardan joint bent by ``a``, yoke phase 0, unwrapped.

    The textbook law tan(phi2) = tan(phi1) / cos(a) (Mityushov & Misyura's first case),
    written with atan2 so that it is continuous over turns.
    """
    return np.unwrap(np.arctan2(np.sin(phi1), np.cos(phi1) * np.cos(a)))


def camera_frame(typestore, stamp):
    """Return the CDR bytes of a black 640x480 rgb8 sensor_msgs/Image."""
    Image = typestore.types['sensor_msgs/msg/Image']
    Header = typestore.types['std_msgs/msg/Header']
    Time = typestore.types['builtin_interfaces/msg/Time']
    message = Image(header=Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9),
                                  frame_id='camera'),
                    height=HEIGHT, width=WIDTH, encoding='rgb8', is_bigendian=0,
                    step=3 * WIDTH, data=np.zeros(3 * WIDTH * HEIGHT, dtype=np.uint8))
    return bytes(typestore.serialize_cdr(message, 'sensor_msgs/msg/Image'))


def empty_map(typestore, stamp):
    """Return the CDR bytes of an empty (all unknown, -1) nav_msgs/OccupancyGrid."""
    types = typestore.types
    time = types['builtin_interfaces/msg/Time'](sec=stamp // 10**9, nanosec=stamp % 10**9)
    pose = types['geometry_msgs/msg/Pose'](
        position=types['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
        orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    grid = types['nav_msgs/msg/OccupancyGrid'](
        header=types['std_msgs/msg/Header'](stamp=time, frame_id='map'),
        info=types['nav_msgs/msg/MapMetaData'](map_load_time=time, resolution=0.05,
                                               width=MAP_SIZE, height=MAP_SIZE, origin=pose),
        data=np.full(MAP_SIZE * MAP_SIZE, -1, dtype=np.int8))
    return bytes(typestore.serialize_cdr(grid, 'nav_msgs/msg/OccupancyGrid'))


def write_camera_log(path):
    """Write the log with rosbags (zstd, its 1 MiB chunks); return the camera frames' bytes."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    counts = 4096
    events = []
    for k in range(int(DURATION * JOINT_RATE)):
        t = k / JOINT_RATE
        phi1 = SPEED * t
        motor = round(phi1 / (2 * math.pi) * counts) * 2 * math.pi / counts
        wheel = round(float(wheel_angle(np.array([0.0, phi1]), SHAFT_ANGLE)[-1])
                      / (2 * math.pi) * counts) * 2 * math.pi / counts
        events.append((T0 + round(t * 1e9), 0, (motor, wheel)))
    for k in range(int(DURATION * CAMERA_RATE)):
        events.append((T0 + round(k / CAMERA_RATE * 1e9), 1, None))
    for k in range(int(DURATION * MAP_RATE)):
        events.append((T0 + round(k / MAP_RATE * 1e9) + 500_000, 2, None))
    events.sort(key=lambda event: (event[0], event[1]))
    frames = []
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        joints = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                       typestore=typestore)
        camera = writer.add_connection(CAMERA_TOPIC, 'sensor_msgs/msg/Image',
                                       typestore=typestore)
        grids = writer.add_connection(MAP_TOPIC, 'nav_msgs/msg/OccupancyGrid',
                                      typestore=typestore)
        for stamp, kind, positions in events:
            if kind == 0:
                data = cdr.encode_joint_state(stamp // 10**9, stamp % 10**9, '',
                                              ['motor', 'wheel'], list(positions), [], [])
                writer.write(joints, stamp, data)
            elif kind == 2:
                writer.write(grids, stamp, empty_map(typestore, stamp))
            else:
                data = camera_frame(typestore, stamp)
                frames.append(data)
                writer.write(camera, stamp, data)
    return frames


@pytest.fixture(scope='module')
def camera_log(tmp_path_factory):
    """Return (the rosbag2 directory, its parameters file, the camera frames written)."""
    directory = tmp_path_factory.mktemp('camera_log')
    frames = write_camera_log(directory / 'robot_log')
    params = directory / 'robot_log.yaml'
    params.write_text(PARAMETERS, encoding='utf-8')
    return directory / 'robot_log', params, frames


def chunk_ratios(mcap_path):
    """Return the declared over compressed size of each chunk, from the mcap library's index."""
    with open(mcap_path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    return [index.uncompressed_size / index.compressed_size
            for index in summary.chunk_indexes]


def test_the_log_compresses_as_real_black_frames_do(camera_log):
    bag, _, frames = camera_log
    ratios = chunk_ratios(next(bag.glob('*.mcap')))
    assert len(frames) == 60
    # Every full chunk holds JointStates beside black frames, at about the old 1000:1 guard;
    # those with a map far above it.
    assert len(ratios) > 20, ratios
    assert np.median(ratios) > 900 and max(ratios) > 15_000, ratios


def run(capsys, main, *args):
    code = main([str(arg) for arg in args])
    captured = capsys.readouterr()
    return code, captured.err


def messages_of(mcap_path, topic):
    """Return [(log time, data)] of ``topic`` read with the mcap library."""
    with open(mcap_path, 'rb') as stream:
        return [(message.log_time, bytes(message.data)) for _, _, message in
                make_reader(stream).iter_messages(topics=[topic])]


def test_replay_without_copy_input(camera_log, tmp_path, capsys):
    bag, params, _ = camera_log
    output = tmp_path / 'out.mcap'
    code, err = run(capsys, replay.main, bag, '-o', output, '--params-file', params, '--quiet',
                    '--input-topic', '/joint_states')
    assert code == 0, err
    assert len(messages_of(output, '/output_joint_states')) == DURATION * JOINT_RATE - 1
    assert messages_of(output, CAMERA_TOPIC) == []


# Copies every camera frame of the log through the replay.
@pytest.mark.slow
def test_replay_with_copy_input_copies_the_frames(camera_log, tmp_path, capsys):
    bag, params, frames = camera_log
    output = tmp_path / 'copy.mcap'
    code, err = run(capsys, replay.main, bag, '-o', output, '--params-file', params, '--quiet',
                    '--input-topic', '/joint_states', '--copy-input')
    assert code == 0, err
    assert [data for _, data in messages_of(output, CAMERA_TOPIC)] == frames
    assert len(messages_of(output, '/joint_states')) == DURATION * JOINT_RATE
    # What the replay writes compresses as well, and the plot reads it back.
    assert max(chunk_ratios(output)) > 15_000
    picture = tmp_path / 'joint.png'
    code, err = run(capsys, plot.main, output, '-o', picture, '--params-file', params)
    assert code == 0, err
    assert picture.stat().st_size > 10_000


def test_identify(camera_log, tmp_path, capsys):
    bag, _, _ = camera_log
    identified = tmp_path / 'identified.yaml'
    code = identify_cli.main([str(bag), '--input-topic', '/joint_states', '--input-joint',
                              'motor', '--output-joint', 'wheel', '-o', str(identified)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    for line in captured.out.splitlines():
        if ' a ' in line and '=' in line:
            assert abs(float(line.split('=')[1].split('deg')[0]) - 25.0) < 0.1, line
            break
    else:
        raise AssertionError(f'no a in:\n{captured.out}')


def camera_chunk_log(path):
    """
    Write 200 JointStates with two big frames in the middle; return the JointStates' times.

    ``BagWriter`` cuts a chunk after the message that takes it past 4 KiB: the first frame ends
    the chunk of JointStates it joins, the second has a chunk of its own, as its message index
    says.
    """
    with BagWriter(path, chunk_size=4096) as bag:
        joints = bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        camera = bag.add_topic(CAMERA_TOPIC, 'sensor_msgs/msg/Image')
        times = []
        for k in range(200):
            stamp = T0 + k * 1_000_000
            if k == 100:
                bag.write(camera, bytes(64_000), stamp)
                bag.write(camera, bytes(64_000), stamp)
            bag.write(joints, cdr.encode_joint_state(stamp // 10**9, stamp % 10**9, '',
                                                     ['motor'], [0.01 * k], [], []), stamp)
            times.append(stamp)
    return times


def corrupt_camera_chunk(path, summary):
    """Flip a byte of the frame's chunk; without ``summary``, make the footer point to none."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        found = reader.get_summary()
    camera_id = next(cid for cid, channel in found.channels.items()
                     if channel.topic == CAMERA_TOPIC)
    index = next(index for index in found.chunk_indexes
                 if set(index.message_index_offsets) == {camera_id})
    data = bytearray(path.read_bytes())
    data[index.chunk_start_offset + index.chunk_length - index.compressed_size // 2] ^= 0x5A
    if not summary:
        footer = len(data) - 8 - 29   # the footer record: opcode, length, three fields
        data[footer + 9:footer + 9 + 8] = bytes(8)   # summary_start 0: no summary section
        data[footer + 9 + 16:footer + 9 + 20] = bytes(4)   # no summary CRC
    path.write_bytes(bytes(data))


@pytest.mark.parametrize('summary', [True, False], ids=['indexed', 'scanned'])
def test_a_chunk_of_topics_not_asked_for_is_not_decompressed(tmp_path, summary):
    path = tmp_path / 'frame_chunk.mcap'
    times = camera_chunk_log(path)
    corrupt_camera_chunk(path, summary)
    with BagReader(path) as bag:
        assert bag.topics()['/joint_states'].message_count == 200
        assert [m.log_time for m in bag.messages('/joint_states')] == times
        read = []
        with pytest.raises(BagError, match='corrupt chunk'):
            for message in bag.messages():
                read.append((message.topic, message.log_time))
    assert [stamp for topic, stamp in read if topic == '/joint_states'] == times[:100]
