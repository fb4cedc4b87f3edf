# SPDX-License-Identifier: Apache-2.0
"""
Write large logs for the replay's scale measurements, with rosbags' writer (not ours).

One 3-joint ``sensor_msgs/msg/JointState`` on ``/joint_states`` at 1 kHz (joints
``input_shaft``, ``wheel_left``, ``wheel_right``; the input shaft turns at 10 rad/s), in a
rosbag2 directory with zstd-compressed MCAP chunks, as rosbags writes them. Beside the bag goes
the parameters file the replay needs to pick the input joint out of the three::

    .venv/bin/python tools/scale_logs.py /tmp/scale_1M --messages 1000000
    /usr/bin/time -v .venv/bin/python -m ujoint_ros.replay /tmp/scale_1M -o /tmp/out.mcap
        --force --params-file /tmp/scale_1M.yaml --quiet

``--storage sqlite3`` writes rosbag2's sqlite3 storage instead (``.db3``, no compression).
"""

import argparse
from pathlib import Path
import struct
import sys

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from ujoint_ros import cdr  # noqa: E402

T0 = 1_700_000_000 * 10**9
PERIOD = 1_000_000  # ns: 1 kHz
JOINTS = ('input_shaft', 'wheel_left', 'wheel_right')
SPEED = 10.0  # rad/s of the input shaft
PARAMETERS = """\
/**:
  ros__parameters:
    input_joint: input_shaft
    shaft_angle: 0.5235987755982988
"""


def message_template():
    """Return (CDR bytes of one message, offset of its stamp, offset of its positions)."""
    sentinel = (1.25, 2.5, 3.75)
    data = cdr.encode_joint_state(1, 2, '', list(JOINTS), list(sentinel), [SPEED, 0.0, 0.0],
                                  [])
    stamp_at = 4  # after the CDR encapsulation header
    assert struct.unpack_from('<iI', data, stamp_at) == (1, 2)
    position_at = data.index(struct.pack('<3d', *sentinel))
    return bytearray(data), stamp_at, position_at


def write_log(path, count, storage='mcap'):
    """Write ``count`` messages into the rosbag2 directory ``path`` (must not exist)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import get_typestore, Stores

    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    if storage == 'mcap':
        # STORAGE mode on MCAP storage is chunk compression (zstd), as rosbag2 does it.
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    template, stamp_at, position_at = message_template()
    pack_stamp = struct.Struct('<iI').pack_into
    pack_positions = struct.Struct('<3d').pack_into
    with writer:
        connection = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                           typestore=typestore)
        for k in range(count):
            t = T0 + k * PERIOD
            pack_stamp(template, stamp_at, *divmod(t, 10**9))
            pack_positions(template, position_at, SPEED * k * 1e-3, 0.001 * k, -0.001 * k)
            writer.write(connection, t, bytes(template))


def main(argv=None):
    """Write the log and its parameters file; print their paths."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('path', type=Path, help='the rosbag2 directory to create')
    parser.add_argument('--messages', type=int, default=1_000_000)
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    args = parser.parse_args(argv)
    write_log(args.path, args.messages, args.storage)
    params = args.path.with_suffix('.yaml')
    params.write_text(PARAMETERS, encoding='utf-8')
    print(args.path, params)
    return 0


if __name__ == '__main__':
    sys.exit(main())
