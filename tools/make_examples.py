# SPDX-License-Identifier: Apache-2.0
"""
Write the example logs installed under ``share/ujoint_ros/examples/``, from the model.

Both logs are rosbag2 directories (MCAP storage, zstd chunks) written by rosbags' writer (not
this package's), with stamps from a fixed origin, so a rerun gives the same messages:

- ``driveline/``: 5 s of a rear-wheel drive's ``/joint_states`` at 100 Hz, as
  joint_state_broadcaster publishes it (every joint's position, velocity and effort in one
  message, joints in name order): ``prop_shaft_joint`` ramps up to 20 rad/s with 12 N*m, and
  the rear wheels turn with the Cardan joint's output (this package's model, through a 3.5:1
  axle), the steering joint swings; ``driveline.yaml`` beside it is the node's parameters
  file for it (``input_joint: prop_shaft_joint``).
- ``fleet/run_a/``, ``fleet/run_b/``: two more runs of that driveline, 2 s each (a ramp, a
  sine-speed run), for a fleet replay with the same parameters file.
- ``two_encoders/``: 6 s of ``/joint_states`` at 500 Hz with the joints ``motor`` (input
  shaft) and ``wheel`` (output shaft), two 4096-count encoders wrapped into [-pi, pi), no
  speeds, the input at 2 rev/s +- 30 %: for ``ujoint_identify``. The output angle is the
  model's for the bend and yoke phase in :data:`TWO_ENCODER_GEOMETRY`, which examples/README.md
  states; the wheel encoder sits 0.5 rad off the output's zero.

Run from the repository: ``.venv/bin/python tools/make_examples.py`` (writes ``examples/``;
``--output-dir`` elsewhere).
"""

import argparse
import math
from pathlib import Path
import shutil
import sys

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from ujoint_ros import cdr  # noqa: E402
from ujoint_ros.drive import measured_position, profile_state, ProfileSettings  # noqa: E402
from ujoint_ros.model import CardanJoint  # noqa: E402

T0 = 1_735_689_600 * 10**9   # 2025-01-01T00:00:00Z, ns
#: Joints of the driveline log, in the order joint_state_broadcaster lists them (by name).
DRIVELINE_JOINTS = ('front_steering_joint', 'prop_shaft_joint', 'rear_left_wheel_joint',
                    'rear_right_wheel_joint')
DRIVELINE_GEOMETRY = {'shaft_angle': 0.2, 'yoke_phase': 0.0}
AXLE_RATIO = 3.5
TWO_ENCODER_GEOMETRY = {'shaft_angle': math.radians(20.0), 'yoke_phase': 0.6}
COUNTS = 4096
WHEEL_ENCODER_OFFSET = 0.5   # rad

SPDX = '# SPDX-License-Identifier: Apache-2.0\n'
DRIVELINE_PARAMETERS = SPDX + f"""\
# ujoint_node's parameters for examples/driveline (tools/make_examples.py wrote both).
/**:
  ros__parameters:
    input_joint: prop_shaft_joint
    output_joint: rear_axle_input
    shaft_angle: {DRIVELINE_GEOMETRY['shaft_angle']!r}
    yoke_phase: {DRIVELINE_GEOMETRY['yoke_phase']!r}
"""


def driveline_messages(duration=5.0, profile='ramp', start=T0):
    """Yield ``(stamp ns, CDR bytes)`` of a driveline log: ``profile`` of the prop shaft."""
    rate = 100.0
    t = np.arange(int(rate * duration)) / rate
    phi1, omega1, epsilon1 = profile_state(profile, t, ProfileSettings(
        speed=20.0, ramp_time=3.0, amplitude=6.0, frequency=0.5))
    torque1 = np.full_like(t, 12.0)
    joint = CardanJoint(**DRIVELINE_GEOMETRY)
    s = joint.solve(phi1, omega1, epsilon1, torque1)
    wheel_angle, wheel_speed = s.output_angle / AXLE_RATIO, s.output_speed / AXLE_RATIO
    wheel_torque = 0.5 * AXLE_RATIO * s.output_torque
    steering = 0.2 * np.sin(2.0 * math.pi * 0.4 * t)
    steering_speed = 0.2 * 2.0 * math.pi * 0.4 * np.cos(2.0 * math.pi * 0.4 * t)
    for k in range(t.size):
        stamp = start + int(round(t[k] * 1e9))
        yield stamp, cdr.encode_joint_state(
            stamp // 10**9, stamp % 10**9, '', list(DRIVELINE_JOINTS),
            [steering[k], phi1[k], wheel_angle[k], wheel_angle[k]],
            [steering_speed[k], omega1[k], wheel_speed[k], wheel_speed[k]],
            [0.0, torque1[k], wheel_torque[k], wheel_torque[k]])


def two_encoder_messages():
    """Yield ``(stamp ns, CDR bytes)`` of the two-encoder log."""
    rate, duration = 500.0, 6.0
    t = np.arange(int(rate * duration)) / rate
    speed = 4.0 * math.pi
    phi1, omega1, _ = profile_state('sine', t, ProfileSettings(
        speed=speed, amplitude=0.3 * speed, frequency=0.3))
    phi2 = CardanJoint(**TWO_ENCODER_GEOMETRY).solve(phi1, omega1).output_angle
    motor = measured_position(phi1, COUNTS, wrap=True)
    wheel = measured_position(phi2 + WHEEL_ENCODER_OFFSET, COUNTS, wrap=True)
    for k in range(t.size):
        stamp = T0 + int(round(t[k] * 1e9))
        yield stamp, cdr.encode_joint_state(stamp // 10**9, stamp % 10**9, '',
                                            ['motor', 'wheel'], [motor[k], wheel[k]], [], [])


def write_log(path, messages):
    """Write ``messages`` on ``/joint_states`` into the new rosbag2 directory ``path``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import get_typestore, Stores

    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        connection = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                           typestore=get_typestore(Stores.ROS2_JAZZY))
        for stamp, data in messages:
            writer.write(connection, stamp, data)


def main(argv=None):
    """Write both example logs and the driveline's parameters file; print what was written."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--output-dir', type=Path, default=HERE.parent / 'examples',
                        help="where to write (default: the repository's examples/)")
    args = parser.parse_args(argv)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    day = 86_400 * 10**9
    for name, messages in (('driveline', driveline_messages()),
                           ('two_encoders', two_encoder_messages()),
                           ('fleet/run_a', driveline_messages(2.0, 'ramp', T0 + day)),
                           ('fleet/run_b', driveline_messages(2.0, 'sine', T0 + 2 * day))):
        path = args.output_dir / name
        if path.exists():
            shutil.rmtree(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_log(path, messages)
        # The project's license on every file it ships (test_spdx.py); a comment in YAML.
        metadata = path / 'metadata.yaml'
        metadata.write_text(SPDX + metadata.read_text())
        size = sum(f.stat().st_size for f in path.iterdir())
        print(f'wrote {path} ({size / 1024:.0f} KiB)')
    (args.output_dir / 'driveline.yaml').write_text(DRIVELINE_PARAMETERS)
    print(f'wrote {args.output_dir / "driveline.yaml"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
