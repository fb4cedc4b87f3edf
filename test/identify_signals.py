# SPDX-License-Identifier: Apache-2.0
"""
Two encoders on a Cardan joint, simulated from the pin geometry (not the model), and a log.

The inputs of the identify tests (test_identify*.py, test_live_identify.py).
"""

import math

from model_reference import output_angle_sweep
import numpy as np
from ujoint_ros import cdr
from ujoint_ros.bag import BagWriter
from ujoint_ros.drive import measured_position, profile_state, ProfileSettings

COUNTS = 4096
STEP = 2.0 * math.pi / COUNTS
T0 = 1_717_000_000_000_000_000   # ns
JOINT_STATE = 'sensor_msgs/msg/JointState'


def true_output(phi1, a, beta):
    """
    Return the output angle (rad) of the pin geometry alone, zero at phi1 = 0.

    The sweep of ``output_angle_sweep`` starts at theta = 0, so it runs from 0 to beta in small
    steps first, then along beta + phi1 (which must start at 0 and move less than pi a step).
    """
    lead_in = np.linspace(0.0, beta, max(2, int(abs(beta) / 0.01) + 1))
    assert phi1[0] == 0.0
    sweep = output_angle_sweep(np.concatenate([lead_in, beta + phi1[1:]]), a)
    return sweep[lead_in.size - 1:] - sweep[lead_in.size - 1]


def drive_input(profile='sine', duration=10.0, rate=1000.0, **settings):
    """Return ``(t, phi1, omega1)`` of a drive profile sampled at ``rate`` (Hz)."""
    defaults = {'speed': 4.0 * math.pi, 'amplitude': 0.3 * 4.0 * math.pi, 'frequency': 0.3}
    defaults.update(settings)
    t = np.arange(int(round(duration * rate))) / rate
    phi1, omega1, _ = profile_state(profile, t, ProfileSettings(**defaults))
    return t, phi1, omega1


def encoders(phi1, phi2, counts=COUNTS, sign=1, offset=0.0, wrap=True):
    """Return what two encoders report: quantized (counts > 0) and wrapped into [-pi, pi)."""
    return (measured_position(phi1, counts, wrap=wrap),
            measured_position(sign * phi2 + offset, counts, wrap=wrap))


def write_one_topic(path, t, x, y, omega=None):
    """Write both joints in each message of /joint_states; speeds when ``omega`` is given."""
    with BagWriter(path) as bag:
        channel = bag.add_topic('/joint_states', JOINT_STATE)
        for k in range(t.size):
            stamp = T0 + int(round(t[k] * 1e9))
            speeds = [] if omega is None else [omega[k], omega[k]]
            bag.write(channel, cdr.encode_joint_state(
                stamp // 1_000_000_000, stamp % 1_000_000_000, '', ['motor', 'wheel'],
                [x[k], y[k]], speeds, []), stamp)
    return path
