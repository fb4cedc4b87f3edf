# SPDX-License-Identifier: Apache-2.0
"""The README's main job, shortened: node and drive over DDS, summary checked against the model."""

import json
import math
import subprocess
import sys

from dds import ros_env
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from ujoint_ros.demo import _wait_for_publishers, main as demo_main, Summary
from ujoint_ros.drive import profile_state, ProfileSettings
from ujoint_ros.model import CardanJoint
from ujoint_ros.parameters import check_parameters, defaults


def test_demo_summary_agrees_with_the_model(tmp_path, ros_domain):
    """A 2 s sine run: every input answered, ratios in [cos a, 1/cos a], the model's peaks."""
    summary_file = tmp_path / 'summary.json'
    rate, duration, speed = 200.0, 2.0, 3.0
    completed = subprocess.run(
        [sys.executable, '-m', 'ujoint_ros.demo', '--duration', str(duration), '--rate',
         str(rate), '--speed', str(speed), '--summary-json', str(summary_file)],
        env=ros_env(ros_domain), capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert 'Summary' in completed.stdout and 'Traceback' not in completed.stderr
    summary = json.loads(summary_file.read_text())

    joint, _ = check_parameters(defaults())
    alpha = joint.shaft_angle
    # Every input is answered, the first ones too: the drive starts only once the listener has
    # found the node's outputs (volatile QoS would not deliver what came before).
    assert summary['unanswered'] == 0, summary
    assert summary['inputs_before_first_output'] == 0, summary
    assert summary['inputs'] == summary['outputs'], summary
    assert summary['outputs'] > 0, summary
    # Every ratio lies in [cos a, 1/cos a], and each extreme is the closed-form ratio
    # cos a / (1 - sin^2 a sin^2 theta) at the input position where it was seen. How near the
    # extremes come to cos a and 1/cos a depends on how densely the drive's timer sampled,
    # which a busy machine thins out: printed, not asserted.

    def closed_form_ratio(theta):
        return math.cos(alpha) / (1.0 - math.sin(alpha) ** 2 * math.sin(theta) ** 2)

    assert math.cos(alpha) - 1e-12 <= summary['ratio_min'] <= summary['ratio_max'] <= (
        1 / math.cos(alpha) + 1e-12)
    for extreme in ('ratio_min', 'ratio_max'):
        assert summary[extreme] == pytest.approx(
            closed_form_ratio(summary[f'{extreme}_position']), rel=1e-9), summary
    print(f"ratio extremes {summary['ratio_min']:.7f} (cos a {math.cos(alpha):.7f}), "
          f"{summary['ratio_max']:.7f} (1/cos a {1 / math.cos(alpha):.7f}) over "
          f"{summary['inputs']} inputs")

    # The drive's sine profile as the demo sets it up, on a fine grid over the run (the drive
    # publishes t < duration): each observed peak is at most the true one, and near it.
    settings = ProfileSettings(speed=speed, amplitude=1.0, frequency=0.5)
    t = np.linspace(0.0, duration, 20_001)
    phi, omega, epsilon = profile_state('sine', t, settings)
    # The node estimates epsilon from the velocities; the torques' inertial part is tiny
    # beside T1 tan a, so the peaks agree to well under a percent.
    expected = joint.solve(phi, omega, epsilon, np.full_like(t, 2.0))
    d = np.array([0.0, math.sin(alpha), math.cos(alpha)])
    across_in = np.hypot(expected.input_shaft_moment[:, 0], expected.input_shaft_moment[:, 1])
    out = expected.output_shaft_moment
    across_out = np.linalg.norm(out - np.outer(out @ d, d), axis=1)
    assert summary['peak_input_torque'] == pytest.approx(2.0)
    # The output torque peaks at theta = 0, the first sample, whatever the sampling.
    assert summary['peak_output_torque'] == pytest.approx(np.abs(expected.output_torque).max(),
                                                          rel=5e-3)
    # The secondary couples peak near theta = pi/2 (mod pi), as |sin theta|: a gap of g rad in
    # the samples there costs at most g^2 / 8, within 5e-2 up to g = 0.6 rad (200 ms at
    # 3 rad/s); never above the true peak.
    for name, true_peak in (('input', across_in.max()), ('output', across_out.max())):
        observed = summary[f'peak_{name}_secondary_couple']
        assert observed <= true_peak * (1 + 5e-3), (name, observed, true_peak)
        assert observed == pytest.approx(true_peak, rel=5e-2), (name, observed, true_peak)
    # Massless-cross classics bound them: T1 tan a and T2 tan a.
    assert summary['peak_input_secondary_couple'] <= 2.0 * math.tan(alpha) * 1.01


def test_offline_demo_prints_one_revolution(capsys):
    """Without ROS: one revolution of the shipped config, extremes at cos a and 1/cos a."""
    assert demo_main(['--offline']) == 0
    text = capsys.readouterr().out
    rows = [line.split() for line in text.splitlines()[2:-1]]
    ratios = [float(row[2]) for row in rows]
    alpha = math.radians(30.0)
    assert min(ratios) == pytest.approx(math.cos(alpha), abs=1e-5)
    assert max(ratios) == pytest.approx(1 / math.cos(alpha), abs=1e-5)
    assert CardanJoint(alpha).shaft_angle == alpha


def test_summary_pairs_inputs_and_outputs_in_either_order():
    """An output may reach the listener before its input; inputs before the first output."""
    joint = CardanJoint(0.5)

    def state(stamp_ns, position, velocity):
        message = JointState(name=['j'], position=[position], velocity=[velocity])
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        return message

    summary = Summary(joint)
    summary.on_input(state(1_000, 0.0, 2.0))                 # answered before we listened
    summary.on_output(state(3_000, 0.1, 2.0 * math.cos(0.5)))   # before its input
    summary.on_input(state(3_500, 0.15, 2.0))                # after the first output: none
    summary.on_input(state(3_000, 0.1, 2.0))
    summary.on_input(state(4_000, 0.2, 2.0))
    summary.on_output(state(4_000, 0.2, 2.0 / math.cos(0.5)))
    counts = summary.as_dict()
    assert (counts['inputs'], counts['outputs']) == (4, 2)
    assert counts['inputs_before_first_output'] == 1
    assert counts['unanswered'] == 1, 'the input at 3.5 us has no output'
    assert counts['ratio_min'] == pytest.approx(math.cos(0.5))
    assert counts['ratio_max'] == pytest.approx(1.0 / math.cos(0.5))


class _Process:
    """A child process as Popen shows it: ``poll()`` None while it runs, else its code."""

    def __init__(self, returncode=None):
        self.returncode = returncode

    def poll(self):
        return self.returncode


class _Subscription:
    def __init__(self, publishers):
        self.publishers = publishers

    def get_publisher_count(self):
        return self.publishers


class _Listener:
    """A ujoint_ros.listener.Listener whose spinning finds ``found``'s publishers at last."""

    def __init__(self, found=None):
        self.found, self.spins = found, 0
        self.executor = self

    def spin_once(self, timeout_sec):
        self.spins += 1
        if self.found is not None and self.spins == 3:
            self.found.publishers = 1


def test_drive_waits_for_every_output_and_a_dead_or_silent_node_is_named():
    """The demo starts the drive once each output has a publisher; else it says why not."""
    late = _Subscription(0)
    listener = _Listener(found=late)
    assert _wait_for_publishers(listener, [_Subscription(1), late], _Process(), 5.0) is None
    assert listener.spins == 3, 'it spun until the last output was found'

    problem = _wait_for_publishers(_Listener(), [_Subscription(0)], _Process(2), 5.0)
    assert problem == 'ujoint_node exited with code 2 before it published'
    problem = _wait_for_publishers(_Listener(), [_Subscription(0)], _Process(), 0.01)
    assert problem == 'ujoint_node published no outputs within 0 s'
