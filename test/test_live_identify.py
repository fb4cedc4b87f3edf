# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_ros.live_identify``: the node's sliding-window identification, without ROS.

Samples from the drive's profiles through the pin-geometry reference (see ``test_identify``);
a bend that moves uses the design's moving-bend law (``tan psi = cos a(t) tan theta``, the
output read from the housing), written here from ``shared/design/model.md``.
"""

import math

from identify_signals import drive_input, encoders, true_output, write_one_topic
import numpy as np
import pytest
from ujoint_ros.live_identify import closest_yoke_phase, diagnostics_pairs, LiveIdentifier


def feed(identifier, t, x, y):
    for k in range(t.size):
        identifier.record(int(round(t[k] * 1e9)), float(x[k]), float(y[k]))


def test_window_keeps_only_the_last_seconds_and_converges():
    a, beta = math.radians(30.0), 0.4
    t, phi1, _ = drive_input(duration=5.0)
    x, y = encoders(phi1, true_output(phi1, a, beta))
    identifier = LiveIdentifier('motor', 'wheel', window=2.0, converged_sigma=math.radians(0.1))
    feed(identifier, t[:300], x[:300], y[:300])
    estimate = identifier.update()
    assert estimate.result is None and not estimate.converged
    assert estimate.reason.startswith('less than one input turn')
    feed(identifier, t[300:], x[300:], y[300:])
    estimate = identifier.update()
    assert estimate.converged
    assert estimate.samples == 2000
    assert abs(math.degrees(estimate.result.shaft_angle - a)) < 0.05


def test_drift_beyond_the_tolerance_is_a_warning():
    a, beta = math.radians(20.0), -0.3
    t, phi1, _ = drive_input(duration=3.0)
    x, y = encoders(phi1, true_output(phi1, a, beta))
    identifier = LiveIdentifier('motor', 'wheel', window=3.0, converged_sigma=math.radians(0.1))
    feed(identifier, t, x, y)
    estimate = identifier.update()
    pairs, problem = diagnostics_pairs(estimate, a, beta + math.pi, math.radians(0.5))
    assert problem is None   # beta + pi is the same joint
    assert dict(pairs)['identify.status'] == 'converged'
    _, problem = diagnostics_pairs(estimate, a + math.radians(1.0), beta, math.radians(0.5))
    assert problem.startswith('identified geometry drifted from the parameters: a -1.0')


def test_closest_yoke_phase_picks_the_representative_modulo_pi():
    assert closest_yoke_phase(0.2, 3.3) == pytest.approx(0.2 + math.pi)
    assert closest_yoke_phase(0.2, -0.1) == pytest.approx(0.2)
    assert closest_yoke_phase(1.5, -1.5) == pytest.approx(1.5 - math.pi)


def test_record_read_takes_the_two_joints_of_a_message_and_counts_the_rest():
    from ujoint_ros import cdr
    identifier = LiveIdentifier('motor', 'wheel', window=1.0, converged_sigma=1.0)
    both = cdr.encode_joint_state(1, 5, '', ['wheel', 'motor'], [0.5, 0.25], [], [])
    one = cdr.encode_joint_state(1, 6, '', ['motor'], [0.3], [], [])
    for data in (both, one, both):
        identifier.record_read(*cdr.read_joint_state(data))
    assert identifier.missing == 1
    assert list(identifier._pending) == [(1_000_000_005, 0.25, 0.5)] * 2


def test_a_slowly_moving_bend_is_followed_with_a_lag_of_half_the_window():
    """
    A bend of 25 +- 5 deg at 0.2 Hz, 1 s windows: each estimate is a at the window's middle.

    Within the smoothing that a window's mean makes of a sine, ``5 deg (1 - sinc)`` with
    ``sinc = sin(pi f T) / (pi f T)``, 0.32 deg here; against a at the window's end (what the
    node reports then) the error is the lag of half a window, several times larger.
    """
    t, phi1, _ = drive_input(duration=10.0)
    beta = 0.5
    bend = math.radians(25.0) + math.radians(5.0) * np.sin(2.0 * math.pi * 0.2 * t)
    theta = phi1 + beta
    # The housing's output angle: psi with tan psi = cos a(t) tan theta, on theta's branch.
    q = np.tan(0.5 * bend) ** 2
    psi = theta - np.angle(1.0 + q * np.exp(2j * theta))
    x, y = encoders(phi1, psi, offset=0.1)
    identifier = LiveIdentifier('motor', 'wheel', window=1.0, converged_sigma=1.0)
    to_middle, to_end = [], []
    for end in range(250, t.size + 1, 250):
        feed(identifier, t[end - 250:end], x[end - 250:end], y[end - 250:end])
        estimate = identifier.update()
        if end < 1000:
            continue
        to_middle.append(estimate.result.shaft_angle - bend[end - 500])
        to_end.append(estimate.result.shaft_angle - bend[end - 1])
    smoothing = 5.0 * (1.0 - math.sin(0.2 * math.pi) / (0.2 * math.pi))
    assert np.max(np.abs(np.degrees(to_middle))) < smoothing + 0.05
    assert np.max(np.abs(np.degrees(to_end))) > 3.0 * smoothing


def test_replay_writes_the_identification_the_node_reports(tmp_path, capsys):
    """ujoint_replay with identify_output_joint: /diagnostics with identify.* in its output."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    from ujoint_ros import replay

    a, beta = math.radians(25.0), 0.6
    t, phi1, _ = drive_input(duration=6.0)
    x, y = encoders(phi1, true_output(phi1, a, beta), offset=0.5)
    bag = write_one_topic(tmp_path / 'run.mcap', t, x, y)
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    input_joint: motor\n'
                      '    identify_output_joint: wheel\n    identify_window: 2.0\n'
                      '    shaft_angle: 0.3\n')
    out = tmp_path / 'out.mcap'
    code = replay.main([str(bag), '--params-file', str(params), '-o', str(out)])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert 'identification (converged, last 2.0 s): a = 25.0' in printed.out
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        connections = [c for c in reader.connections if c.topic == '/diagnostics']
        statuses = [reader.deserialize(data, c.msgtype).status[0]
                    for c, _, data in reader.messages(connections=connections)]
    # One fit per 0.5 s of stamps (identify_rate 2 Hz) after the first.
    assert len(statuses) == 11
    last = {kv.key: kv.value for kv in statuses[-1].values}
    assert statuses[-1].name == '/ujoint'
    assert last['identify.converged'] == 'true'
    assert abs(math.degrees(float(last['identify.shaft_angle_rad']) - a)) < 0.05
    assert 'drifted' in statuses[-1].message
