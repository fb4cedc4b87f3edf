# SPDX-License-Identifier: Apache-2.0
"""
The simulated input shaft: its pure profile functions, then the node over real DDS.

The profiles are checked against numerical calculus (central differences, quadrature) and their
defining values; the node's samples against the closed forms written out here again, at the
node's own time base (``t`` = stamp - first stamp).
"""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from scipy.integrate import quad
from sensor_msgs.msg import JointState

from ujoint_ros.drive import DriveNode
from ujoint_ros.drive import measured_position
from ujoint_ros.drive import parameter_declarations
from ujoint_ros.drive import parameter_refusal
from ujoint_ros.drive import profile_state
from ujoint_ros.drive import PROFILES
from ujoint_ros.drive import ProfileSettings
from ujoint_ros.drive import wrap_angle

REPO_ROOT = Path(__file__).resolve().parent.parent
SETTINGS = ProfileSettings(speed=3.0, amplitude=1.25, frequency=0.7, ramp_time=1.5,
                           reversal_period=2.5)
TWO_PI = 2.0 * math.pi


def sample_times(rng, count=200, end=6.0):
    """Random times in (0.01, end) s, away from the ramp's corner at ramp_time."""
    t = rng.uniform(0.01, end, count)
    return t[np.abs(t - SETTINGS.ramp_time) > 1e-3]


# -- profile functions ----------------------------------------------------------------------

@pytest.mark.parametrize('profile', PROFILES)
def test_profile_speed_and_acceleration_are_derivatives(profile):
    rng = np.random.default_rng(11)
    h = 1e-5
    for t in sample_times(rng):
        phi_minus, omega_minus, _ = profile_state(profile, float(t - h), SETTINGS)
        phi_plus, omega_plus, _ = profile_state(profile, float(t + h), SETTINGS)
        _, omega, epsilon = profile_state(profile, float(t), SETTINGS)
        assert (phi_plus - phi_minus) / (2.0 * h) == pytest.approx(omega, abs=1e-7)
        assert (omega_plus - omega_minus) / (2.0 * h) == pytest.approx(epsilon, abs=1e-6)


@pytest.mark.parametrize('profile', PROFILES)
def test_profile_position_is_the_integral_of_speed_from_zero(profile):
    def speed(u):
        return profile_state(profile, u, SETTINGS)[1]

    for t in (0.0, 0.4, 1.5, 2.2, 5.0):
        integral, _ = quad(speed, 0.0, t, points=[SETTINGS.ramp_time] if t > 1.5 else None,
                           epsabs=1e-12, epsrel=1e-12)
        assert profile_state(profile, t, SETTINGS)[0] == pytest.approx(integral, abs=1e-10)


def test_ramp_reaches_speed_at_ramp_time_and_stays():
    half = profile_state('ramp', 0.5 * SETTINGS.ramp_time, SETTINGS)
    assert half[1] == pytest.approx(0.5 * SETTINGS.speed, rel=1e-15)
    assert half[2] == pytest.approx(SETTINGS.speed / SETTINGS.ramp_time, rel=1e-15)
    at_end = profile_state('ramp', SETTINGS.ramp_time, SETTINGS)
    assert at_end[1] == pytest.approx(SETTINGS.speed, rel=1e-15)
    assert at_end[2] == 0.0                    # the acceleration ends with the ramp
    later = profile_state('ramp', 3.0 * SETTINGS.ramp_time, SETTINGS)
    assert later[1] == SETTINGS.speed
    assert later[2] == 0.0
    # Half the ramp's distance is lost against starting at full speed.
    expected = SETTINGS.speed * (3.0 * SETTINGS.ramp_time - 0.5 * SETTINGS.ramp_time)
    assert later[0] == pytest.approx(expected, rel=1e-14)
    assert profile_state('ramp', 0.0, SETTINGS)[1] == 0.0


def test_reversal_passes_through_zero_speed_to_minus_speed_and_back():
    period = SETTINGS.reversal_period
    t = np.linspace(0.0, period, 2001)
    _, omega, _ = profile_state('reversal', t, SETTINGS)
    assert omega[0] == pytest.approx(SETTINGS.speed)
    assert omega.min() == pytest.approx(-SETTINGS.speed, rel=1e-6)
    assert omega[1000] == pytest.approx(-SETTINGS.speed)          # half the period
    assert omega[-1] == pytest.approx(SETTINGS.speed)
    assert np.count_nonzero(np.diff(np.sign(omega)) != 0) == 2     # through zero twice
    assert abs(profile_state('reversal', 0.25 * period, SETTINGS)[1]) < 1e-12
    # A full cycle ends where it started.
    assert profile_state('reversal', period, SETTINGS)[0] == pytest.approx(0.0, abs=1e-12)


def test_sine_speed_oscillates_about_the_mean_speed():
    period = 1.0 / SETTINGS.frequency
    phi, omega, _ = profile_state('sine', 3.0 * period, SETTINGS)
    assert phi == pytest.approx(3.0 * period * SETTINGS.speed, rel=1e-13)
    assert omega == pytest.approx(SETTINGS.speed, rel=1e-13)
    peak = profile_state('sine', 0.25 * period, SETTINGS)[1]
    assert peak == pytest.approx(SETTINGS.speed + SETTINGS.amplitude, rel=1e-14)


def test_degenerate_settings_give_a_constant_speed():
    flat = SETTINGS._replace(frequency=0.0, ramp_time=0.0)
    for profile in ('sine', 'ramp', 'constant'):
        assert profile_state(profile, 2.0, flat) == (6.0, 3.0, 0.0)


@pytest.mark.parametrize('profile', PROFILES)
def test_profile_of_an_array_matches_the_profile_of_each_float(profile):
    t = sample_times(np.random.default_rng(5), count=50)
    arrays = profile_state(profile, t, SETTINGS)
    for k, tk in enumerate(t):
        floats = profile_state(profile, float(tk), SETTINGS)
        for array, value in zip(arrays, floats):
            assert array.shape == t.shape
            assert array[k] == pytest.approx(value, rel=1e-15, abs=1e-15)


def test_profile_rejects_unknown_name_negative_time_and_zero_period():
    with pytest.raises(ValueError, match='profile must be one of'):
        profile_state('square', 1.0, SETTINGS)
    with pytest.raises(ValueError, match='>= 0 s'):
        profile_state('constant', -0.5, SETTINGS)
    with pytest.raises(ValueError, match='reversal_period'):
        profile_state('reversal', 1.0, SETTINGS._replace(reversal_period=0.0))


# -- encoder quantization and wrapping ------------------------------------------------------

def test_wrapped_angle_lies_in_half_open_range_and_differs_by_whole_turns():
    rng = np.random.default_rng(3)
    # The boundaries, odd multiples of pi, and their neighbours a few ulp either side.
    boundaries = (2.0 * np.arange(-60, 61) + 1.0) * math.pi
    near = [boundaries]
    below, above = boundaries, boundaries
    for _ in range(3):
        below, above = np.nextafter(below, -np.inf), np.nextafter(above, np.inf)
        near += [below, above]
    phi = np.concatenate([rng.uniform(-100.0, 100.0, 1000), [0.0, -1e-300], *near])
    for value in phi:
        wrapped = wrap_angle(float(value))
        assert -math.pi <= wrapped < math.pi
        turns = (value - wrapped) / TWO_PI
        assert turns == pytest.approx(round(turns), abs=1e-9)
    assert wrap_angle(math.pi) == -math.pi
    wrapped = wrap_angle(phi)
    assert np.all((wrapped >= -math.pi) & (wrapped < math.pi))
    assert np.array_equal(wrapped, [wrap_angle(float(value)) for value in phi])


@pytest.mark.parametrize('counts', [1, 3, 4, 1024, 4096])
@pytest.mark.parametrize('wrap', [False, True])
def test_encoder_position_is_a_whole_count_within_half_a_count(counts, wrap):
    rng = np.random.default_rng(counts)
    step = TWO_PI / counts
    phi = rng.uniform(-50.0, 50.0, 500)
    for value in phi:
        position = measured_position(float(value), counts, wrap)
        count = position / step
        assert count == pytest.approx(round(count), abs=1e-6)
        error = (position - value) / TWO_PI
        error_turns = error - round(error) if wrap else error
        assert abs(error_turns * TWO_PI) <= 0.5 * step * (1.0 + 1e-9)
        if wrap:
            assert -math.pi <= position < math.pi
    array = measured_position(phi, counts, wrap)
    assert array == pytest.approx([measured_position(float(v), counts, wrap) for v in phi])


def test_exact_encoder_passes_position_through():
    assert measured_position(12.5) == 12.5
    assert measured_position(12.5, 0, True) == pytest.approx(12.5 - 2.0 * TWO_PI)
    with pytest.raises(ValueError, match='encoder_counts'):
        measured_position(1.0, -1)


# -- the node over DDS ----------------------------------------------------------------------

class Subscriber:
    """An in-process subscription on its own context and domain (loopback discovery only)."""

    def __init__(self, domain_id, topic):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('drive_probe', context=self.context)
        self.messages = []
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, topic, self.messages.append, qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not predicate():
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.parametrize('name, value, reason', [
    ('profile', 'square',
     "profile must be one of ['constant', 'ramp', 'sine', 'reversal']; got 'square'"),
    ('qos_reliability', 'volatile',
     "qos_reliability must be one of ['reliable', 'best_effort']; got 'volatile'"),
    ('speed', math.nan, 'speed must be finite; got nan'),
    ('amplitude', -math.inf, 'amplitude must be finite; got -inf'),
    ('torque', math.inf, 'torque must be finite; got inf'),
    ('rate', 0.0, 'rate must be in [0.1, 10000.0]; got 0.0'),
    ('encoder_counts', -1, 'encoder_counts must be in [0, 1073741824]; got -1'),
    ('joint_name', '', 'joint_name must not be empty'),
    ('publish_effort', 1, 'publish_effort must be of type bool; got 1'),
])
def test_a_drive_parameter_it_cannot_run_with_is_refused_with_the_reason(name, value, reason):
    """The words of parameters.check_parameter_value, as every node; joint_name its own rule."""
    assert parameter_refusal(name, value) == reason


@pytest.mark.parametrize('name, value', [
    ('profile', 'reversal'), ('qos_reliability', 'best_effort'), ('speed', -3.0),
    ('torque', 0), ('rate', 10000.0), ('encoder_counts', 4096), ('joint_name', 'motor'),
    ('use_sim_time', True)])
def test_a_drive_parameter_within_its_spec_is_taken(name, value):
    assert parameter_refusal(name, value) is None


@pytest.fixture
def drive_subscriber(monkeypatch, ros_domain):
    """Return a function that opens a Subscriber on a domain of the test's own (ROS_DOMAIN_ID)."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
    opened = []

    def open_subscriber(topic):
        monkeypatch.setenv('ROS_DOMAIN_ID', str(ros_domain))
        subscriber = Subscriber(ros_domain, topic)
        opened.append(subscriber)
        return subscriber

    yield open_subscriber
    for subscriber in opened:
        subscriber.close()


def test_drive_node_rejects_profile_changes_and_bad_values_and_applies_a_new_rate(
        drive_subscriber):
    subscriber = drive_subscriber('input_joint_states')
    refused = r"profile must be one of \[.*\]; got 'square'"
    with pytest.raises(InvalidParameterValueException, match=refused):
        DriveNode(context=subscriber.context,
                  parameter_overrides=[Parameter('profile', value='square')])
    node = DriveNode(context=subscriber.context)
    try:
        results = node.set_parameters([
            Parameter('speed', value=5.0), Parameter('torque', value=math.nan),
            Parameter('rate', value=0.0), Parameter('rate', value=250.0),
            Parameter('torque', value=-2.5)])
        assert [result.successful for result in results] == [False, False, False, True, True]
        assert 'read-only' in results[0].reason
        assert results[1].reason == 'torque must be finite; got nan'
        assert node.get_parameter('speed').value == ProfileSettings().speed
        assert node._timer.timer_period_ns == 4_000_000
        descriptor = node.describe_parameter('rate')
        assert 'Hz' in descriptor.description
        assert descriptor.floating_point_range[0].from_value > 0.0
    finally:
        node.destroy_node()


def start_drive(tmp_path, *ros_args):
    """Start ``python -m ujoint_ros.drive`` with ``--ros-args``; output goes to a file."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO_ROOT), env.get('PYTHONPATH', '')])
    env['PYTHONUNBUFFERED'] = '1'
    log = open(tmp_path / 'drive.log', 'w+b')
    process = subprocess.Popen(
        [sys.executable, '-m', 'ujoint_ros.drive', '--ros-args', *ros_args], cwd=REPO_ROOT,
        env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
    process.log = log
    return process


def output_of(process):
    process.log.seek(0)
    return process.log.read().decode(errors='replace')


def stop(process):
    if process.poll() is None:
        process.kill()
        process.wait()
    process.log.close()


def stamp_ns(message):
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def test_a_bad_parameter_on_the_command_line_is_one_line_and_exit_1(
        tmp_path, monkeypatch, ros_domain):
    """As every node's main (node_main.run_node): before, ujoint_drive exited 2."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(ros_domain))
    process = start_drive(tmp_path, '-p', 'profile:=square')
    try:
        assert process.wait(timeout=60) == 1, output_of(process)
        lines = output_of(process).strip().splitlines()
        assert len(lines) == 1, lines
        assert lines[0].startswith('[ERROR] [')
        assert '[ujoint_drive]: cannot start: Invalid parameter value ' in lines[0], lines
        assert ("Reason: profile must be one of ['constant', 'ramp', 'sine', 'reversal']; "
                "got 'square'") in lines[0], lines
    finally:
        stop(process)


def test_drive_publishes_the_sine_profile_for_its_duration_then_exits_0(
        drive_subscriber, tmp_path):
    rate, duration = 200.0, 1.0
    speed, amplitude, frequency, torque = 3.0, 1.5, 2.0, 4.5
    subscriber = drive_subscriber('/rear_axle/input_joint_states')
    process = start_drive(
        tmp_path, '-r', '__ns:=/rear_axle', '-p', f'rate:={rate}', '-p', f'duration:={duration}',
        '-p', 'profile:=sine', '-p', f'speed:={speed}', '-p', f'amplitude:={amplitude}',
        '-p', f'frequency:={frequency}', '-p', f'torque:={torque}',
        '-p', 'joint_name:=rear_input', '-p', 'wait_for_subscribers:=1')
    try:
        assert subscriber.spin_until(lambda: process.poll() is not None, timeout=20.0), \
            f'ujoint_drive still running after 20 s:\n{output_of(process)}'
        subscriber.spin_until(lambda: False, timeout=0.3)      # deliver what is in flight
        log = output_of(process)
        assert process.returncode == 0, log
        assert 'Traceback' not in log
    finally:
        stop(process)

    messages = subscriber.messages
    expected = rate * duration
    # A late timer skips ticks (a busy machine: fewer samples), it never adds any.
    assert 2 <= len(messages) <= 1.1 * expected + 2, len(messages)
    stamps = np.array([stamp_ns(m) for m in messages])
    assert np.all(np.diff(stamps) > 0)
    t = (stamps - stamps[0]) * 1e-9
    assert t[-1] < duration
    w = TWO_PI * frequency
    for tk, message in zip(t, messages):
        assert list(message.name) == ['rear_input']
        phi = speed * tk + amplitude * (1.0 - math.cos(w * tk)) / w
        omega = speed + amplitude * math.sin(w * tk)
        model_phi, model_omega, _ = profile_state(
            'sine', float(tk), ProfileSettings(speed, amplitude, frequency))
        assert message.position[0] == pytest.approx(phi, abs=1e-9)
        assert message.position[0] == pytest.approx(model_phi, abs=1e-9)
        assert message.velocity[0] == pytest.approx(omega, abs=1e-9)
        assert message.velocity[0] == pytest.approx(model_omega, abs=1e-9)
        assert list(message.effort) == [torque]


def test_drive_exits_0_on_sigint_and_publishes_wrapped_encoder_counts(drive_subscriber, tmp_path):
    speed, counts = 20.0, 1024
    step = TWO_PI / counts
    subscriber = drive_subscriber('input_joint_states')
    process = start_drive(
        tmp_path, '-p', f'speed:={speed}', '-p', f'encoder_counts:={counts}',
        '-p', 'wrap_position:=true', '-p', 'publish_velocity:=false',
        '-p', 'publish_effort:=false', '-p', 'wait_for_subscribers:=1')
    try:
        received = subscriber.spin_until(lambda: len(subscriber.messages) >= 30, timeout=20.0)
        assert received, f'{len(subscriber.messages)} messages:\n{output_of(process)}'
        process.send_signal(signal.SIGINT)
        try:
            code = process.wait(timeout=15.0)
        except subprocess.TimeoutExpired:
            pytest.fail(f'ujoint_drive ignored SIGINT:\n{output_of(process)}')
        log = output_of(process)
        assert code == 0, log
        assert 'Traceback' not in log
    finally:
        stop(process)

    messages = subscriber.messages
    first = stamp_ns(messages[0])
    for message in messages:
        assert list(message.name) == ['input_shaft']
        assert len(message.velocity) == 0 and len(message.effort) == 0
        position = message.position[0]
        assert -math.pi <= position < math.pi
        assert position / step == pytest.approx(round(position / step), abs=1e-6)
        # The exact angle speed * t, rounded to the nearest count and wrapped, independently.
        t = (stamp_ns(message) - first) * 1e-9
        count = math.floor(speed * t / step + 0.5) % counts
        expected = (count - counts if count >= counts // 2 else count) * step
        assert position == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize('installed', [False, True])
def test_help_lists_every_parameter_and_exits_0_without_starting(installed, request):
    """``ujoint_drive --help``: usage and each parameter with its default; no node starts."""
    if installed:   # the entry point ros2 run starts
        prefix = request.getfixturevalue('colcon_install')
        command = [str(prefix / 'lib' / 'ujoint_ros' / 'ujoint_drive'), '--help']
        env = request.getfixturevalue('colcon_install_env')
    else:
        command = [sys.executable, '-m', 'ujoint_ros.drive', '--help']
        env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
            [str(REPO_ROOT), os.environ.get('PYTHONPATH', '')])}
    completed = subprocess.run(command, env=env, cwd=REPO_ROOT, capture_output=True, text=True,
                               stdin=subprocess.DEVNULL, timeout=60)
    assert completed.returncode == 0, completed.stdout + completed.stderr
    text = completed.stdout
    assert text.startswith('usage: ros2 run ujoint_ros ujoint_drive'), text
    lines = text.splitlines()
    for name, default, _ in parameter_declarations():
        (line,) = [line for line in lines if line.startswith(f'  {name} (')]
        assert f', {default!r}): ' in line, line   # after its type, as every node's --help
    assert 'profile on /' not in text + completed.stderr, 'the node started'   # its log line


def test_the_readme_lists_every_parameter_of_the_drive():
    readme = (REPO_ROOT / 'README.md').read_text()
    start = readme.index('The simulated shaft `ujoint_drive` takes')
    listed = readme[start:readme.index('\n\n', start)]
    missing = [name for name, _, _ in parameter_declarations() if f'`{name}`' not in listed]
    assert not missing, missing
