# SPDX-License-Identifier: Apache-2.0
"""
Regression against the MCAP fixtures in test/fixtures, recorded from the live node.

``make fixtures`` (``python tools/record_fixtures.py``) records them; these tests only
read them. Each fixture is a bag of the scripted input and the node's five outputs, a
parameters file ``<name>.yaml`` the node ran with, and an entry in ``manifest.yaml`` (namespace,
input topic, node arguments). Three kinds of tests:

- the live node (the colcon install, over DDS, a domain per fixture) and the offline replay
  (``ujoint_ros.replay``) fed the recorded input reproduce the recorded outputs message for
  message: same count, same header stamps (log times are receive times and differ), frames and
  names equal, angles, speeds and quaternions within 1e-9, torques within 1e-9 of the peak;
- the recorded outputs agree with references that share no code with ``ujoint_ros.model``
  (the pin geometry of test_model_reference with scipy's Rotation, Euler's equations written
  out, the power balance), so that a fixture cannot freeze a bug;
- the files stay small and readable by rosbags and by the mcap reader with CRC checks.
"""

import importlib.util
import math
import time

from dds import NodeProcess, Probe, RELIABLE_DEEP, ros_env
from diagnostic_msgs.msg import DiagnosticArray
from fixture_bags import (bag_messages, decode_outputs, ENTRIES, fixture_parameters, FIXTURES,
                          MESSAGE_CLASSES, output_topic, OUTPUT_TOPICS, pairs, recorded)
from mcap.reader import make_reader
from model_reference import central_difference, pin_frames, signed_angle_about
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation
from ujoint_ros import cdr
from ujoint_ros.bag import BagReader

NAMES = list(ENTRIES)

#: Angles (rad), speeds (rad/s), quaternion components: absolute tolerance.
ANGLE_TOLERANCE = 1e-9
#: Torques: tolerance relative to the peak magnitude on the topic.
TORQUE_TOLERANCE = 1e-9
MAX_FIXTURE_BYTES = 100 * 1024


# -- reading ---------------------------------------------------------------------------------

def assert_same_outputs(actual, expected, what):
    """Assert two :func:`decode_outputs` results agree message for message."""
    for relative, (stamps, labels, values, torque) in expected.items():
        got_stamps, got_labels, got_values, _ = actual[relative]
        assert len(got_stamps) == len(stamps), (
            f'{what}: {len(got_stamps)} messages on {relative}, recorded {len(stamps)}')
        assert np.array_equal(got_stamps, stamps), f'{what}: header stamps differ on {relative}'
        assert got_labels == labels, f'{what}: frame ids or joint names differ on {relative}'
        assert got_values.shape == values.shape, (
            f'{what}: {relative} has fields of shape {got_values.shape}, recorded '
            f'{values.shape}')
        np.testing.assert_allclose(got_values[:, ~torque], values[:, ~torque], rtol=0.0,
                                   atol=ANGLE_TOLERANCE, err_msg=f'{what}: {relative}')
        peak = np.abs(values[:, torque]).max(initial=0.0)
        np.testing.assert_allclose(got_values[:, torque], values[:, torque], rtol=0.0,
                                   atol=TORQUE_TOLERANCE * peak, err_msg=f'{what}: {relative}')


def recorded_outputs(name):
    """Return the decoded outputs recorded in fixture ``name``."""
    entry = ENTRIES[name]
    return decode_outputs(pairs(bag_messages(FIXTURES / entry['bag'])), entry)


def pins_of(data):
    """Return the reference pins at the recorded input angles, per unit input speed."""
    return pin_frames(data['phi1'] + data['beta'], data['a'], 1.0)


def input_speed(data):
    """
    Return the input speed (rad/s) the node worked with.

    The recorded velocity if the input has one; else (an encoder) the speed that the recorded
    output speed implies through the pins' speed ratio, which is never below cos a > 0.
    """
    if data['omega1'] is not None:
        return data['omega1']
    return data['omega2'] / pins_of(data)['output_speed']


def euler_decomposition(data):
    """
    Split the recorded cross moment by Euler's equations on the reference body rate.

    The body rate is ``Omega = omega1 b(theta)`` with ``b`` the pins' rate per unit input speed,
    so ``Omega' = omega1^2 b'(theta) + epsilon1 b`` and ``M = I Omega' + Omega x I Omega`` is
    ``M0 + epsilon1 I b`` with ``M0 = omega1^2 (I b' + b x I b)``. The node's own epsilon1 is
    not published: it is what remains along ``I b``. Returns (epsilon1 (rad/s^2, (n,)), the
    residual across ``I b`` (N*m, (n, 3)), b, b' (per rad)).
    """
    theta = data['phi1'] + data['beta']
    inertia = data['inertia']
    b = pin_frames(theta, data['a'], 1.0)['body_rate']
    b_prime = central_difference(lambda x: pin_frames(x, data['a'], 1.0)['body_rate'],
                                 theta, 1e-3)
    omega1 = input_speed(data)
    inertia_b = inertia * b
    m0 = omega1[:, None] ** 2 * (inertia * b_prime + np.cross(b, inertia_b))
    residual = data['cross'] - m0
    epsilon1 = np.sum(residual * inertia_b, axis=-1) / np.sum(inertia_b * inertia_b, axis=-1)
    across = residual - epsilon1[:, None] * inertia_b
    return epsilon1, across, b, b_prime


def wrapped(angle):
    """Return angles (rad) wrapped into (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(angle)))


def has_velocity(name):
    """Return whether the fixture's input messages carry a velocity field."""
    return recorded(name)['omega1'] is not None


#: Fixtures with a fixed bend: the references below take their parameters' shaft angle (the
#: moving bend's fixture has its own references in test_moving_bend_integration.py).
FIXED = [name for name in NAMES
         if not fixture_parameters(ENTRIES[name]).get('shaft_angle_joint')]
WITH_VELOCITY = [name for name in FIXED if has_velocity(name)]


# -- the files -------------------------------------------------------------------------------

def test_every_fixture_is_listed_with_its_parameters_and_small():
    """Each .mcap is in the manifest with a parameters file, and stays below 100 KiB."""
    bags = sorted(path.name for path in FIXTURES.glob('*.mcap'))
    assert bags == sorted(entry['bag'] for entry in ENTRIES.values())
    for entry in ENTRIES.values():
        size = (FIXTURES / entry['bag']).stat().st_size
        assert size < MAX_FIXTURE_BYTES, f"{entry['bag']} is {size / 1024:.1f} KiB"
        assert (FIXTURES / entry['params_file']).is_file(), entry['params_file']


@pytest.mark.parametrize('name', NAMES)
def test_fixture_holds_the_manifest_counts_and_passes_mcap_crc_checks(name):
    """The mcap reader with CRC validation reads every message the manifest counts."""
    entry = ENTRIES[name]
    counts = {}
    with open(FIXTURES / entry['bag'], 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts == entry['message_counts']
    outputs = entry['outputs']
    for relative in OUTPUT_TOPICS:
        assert counts[output_topic(entry, relative)] == outputs, relative
    assert counts[entry['input_topic']] == entry['inputs']


@pytest.mark.parametrize('name', NAMES)
def test_fixture_decodes_with_rosbags_anyreader(name):
    """rosbags, which shares no code with ujoint_ros, decodes every message of the fixture."""
    entry = ENTRIES[name]
    counts = {}
    with AnyReader([FIXTURES / entry['bag']]) as reader:
        for connection, _, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == output_topic(entry, 'cross_orientation'):
                q = message.quaternion
                assert abs(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2 - 1.0) < 1e-12
    assert counts == entry['message_counts']


# -- replays ---------------------------------------------------------------------------------

@pytest.mark.parametrize('name', NAMES)
def test_live_node_reproduces_the_recorded_outputs(name, colcon_install, colcon_install_env,
                                                   tmp_path, ros_domain):
    """The installed node, fed the recorded input bytes over DDS, publishes the same outputs."""
    entry = ENTRIES[name]
    domain = ros_domain
    messages = bag_messages(FIXTURES / entry['bag'])
    with BagReader(FIXTURES / entry['bag']) as reader:
        types = {topic: info.msgtype for topic, info in reader.topics().items()}
    outputs = {output_topic(entry, relative) for relative in OUTPUT_TOPICS}
    inputs = [m for m in messages if m.topic not in outputs]
    executable = colcon_install / 'lib' / 'ujoint_ros' / 'ujoint_node'
    # The fixture's qos_depth (100) is less than its inputs: a node that a busy machine slows
    # could fall behind that far and lose some. A depth above the count loses none, whatever
    # the load, and changes no output.
    command = [str(executable), '--ros-args', '--params-file',
               str(FIXTURES / entry['params_file']), *entry['node_arguments'],
               '-p', f'qos_depth:={max(1000, 2 * len(inputs))}']
    node_name = (entry['namespace'] or '') + '/ujoint'
    received = []
    with NodeProcess(command, ros_env(domain, colcon_install_env),
                     log_path=tmp_path / 'node.log') as node:
        with Probe(domain) as probe:
            subscriptions = [
                probe.node.create_subscription(
                    MESSAGE_CLASSES[types[topic]], topic,
                    lambda data, topic=topic: received.append((topic, data)),
                    RELIABLE_DEEP, raw=True)
                for topic in sorted(outputs)]
            publishers = {topic: probe.publisher(MESSAGE_CLASSES[types[topic]], topic)
                          for topic in sorted({m.topic for m in inputs})}
            assert probe.spin_until(
                lambda: all(s.get_publisher_count() >= 1 for s in subscriptions), 15.0), (
                "the node's outputs were not matched")
            # Then the input. The node's reader accepts the probe's writer a moment after the
            # writer sees the reader (longer on a busy machine), and drops what comes before:
            # empty JointStates (dropped as empty, which changes no state) until the node's
            # /diagnostics has counted one received.
            input_publisher = publishers[entry['input_topic']]
            probe.wait_for_subscribers(input_publisher)
            diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
            empty = cdr.encode_joint_state(0, 0, '', [], [], [], [])

            def node_received():
                return any(status.name == node_name and any(
                    kv.key == 'received' and kv.value != '0' for kv in status.values)
                    for array in diagnostics for status in array.status)

            probe.publish_until(lambda k: input_publisher.publish(empty), node_received,
                                f'{node_name} to count one of the empty JointStates',
                                period=0.1)
            for message in inputs:
                publishers[message.topic].publish(bytes(message.data))
                # Paced; the node's queue holds every input anyway, and the probe's own queues
                # (depth 5000) hold the outputs until it spins.
                time.sleep(0.0005)
                probe.executor.spin_once(timeout_sec=0.0)
            # The outputs arriving show the inputs did (wait_for_all_acked would wait for
            # Fast DDS's next heartbeat, up to 3 s).
            want = len(outputs) * entry['outputs']
            probe.spin_until(lambda: len(received) >= want, 30.0)
            probe.spin_for(0.2)
        code = node.interrupt()
        assert code == 0 and 'Traceback' not in node.output(), node.output()
    replayed = decode_outputs(received, entry)
    assert_same_outputs(replayed, recorded_outputs(name), f'live node on {name}')


def run_replay(entry, output):
    """Run the offline replay on a fixture, as ``ujoint_replay`` would; return its exit code."""
    if importlib.util.find_spec('ujoint_ros.replay') is None:
        pytest.fail('ujoint_ros/replay.py does not exist yet: the offline replay '
                    '(ujoint_replay INPUT -o OUTPUT --params-file F --input-topic T --namespace '
                    'NS --force) must reproduce every fixture', pytrace=False)
    from ujoint_ros import replay
    argv = [str(FIXTURES / entry['bag']), '-o', str(output),
            '--params-file', str(FIXTURES / entry['params_file']),
            '--input-topic', entry['input_topic'], '--force']
    if entry['namespace']:
        argv += ['--namespace', entry['namespace']]
    try:
        code = replay.main(argv)
    except SystemExit as exit_:
        code = exit_.code
    return 0 if code is None else code


@pytest.mark.parametrize('name', NAMES)
def test_offline_replay_reproduces_the_recorded_outputs(name, tmp_path):
    """ujoint_replay on the fixture's input writes the outputs the live node recorded."""
    entry = ENTRIES[name]
    output = tmp_path / 'replayed.mcap'
    code = run_replay(entry, output)
    assert code == 0, f'ujoint_replay exited with {code}'
    with BagReader(output) as reader:
        topics = reader.topics()
        missing = [output_topic(entry, r) for r in OUTPUT_TOPICS
                   if output_topic(entry, r) not in topics]
        assert not missing, f'the replay wrote no {missing}; it has {sorted(topics)}'
        messages = list(reader.messages())
    assert_same_outputs(decode_outputs(pairs(messages), entry), recorded_outputs(name),
                        f'offline replay of {name}')


# -- independent references ------------------------------------------------------------------

@pytest.mark.parametrize('name', FIXED)
def test_recorded_orientation_and_output_angle_follow_the_pin_geometry(name):
    """
    The cross frame is the pins' frame; the output angle is the output pin's turn about d.

    The quaternion, turned into a matrix by scipy's Rotation, has the input-yoke pin
    ``pa = Rz(theta) e1`` as x1 and the output-yoke pin ``pb`` (normal to pa and to the output
    shaft d) as x3; the output angle is the angle of pb about d from where it stands at
    input angle 0 (modulo 2 pi: inputs may be wrapped).
    """
    data = recorded(name)
    pins = pins_of(data)
    frames = Rotation.from_quat(data['quaternion']).as_matrix()
    np.testing.assert_allclose(frames, pins['frame'], rtol=0.0, atol=1e-9)
    at_zero = pin_frames(data['beta'], data['a'])['pb']
    expected = signed_angle_about(pins['d'], at_zero, pins['pb'])
    assert np.abs(wrapped(data['phi2'] - expected)).max() < 1e-9


def test_recorded_frames_and_joint_names_are_the_parameters():
    """Every output carries the frame or joint name its parameters file sets."""
    for name, entry in ENTRIES.items():
        parameters = fixture_parameters(entry)
        outputs = recorded_outputs(name)
        assert set(outputs['output_joint_states'][1]) == {
            ('', (parameters['output_joint'],), 1)}, name
        for relative in ('cross_orientation', 'input_shaft_wrench', 'output_shaft_wrench'):
            assert set(outputs[relative][1]) == {parameters['base_frame']}, (name, relative)
        assert set(outputs['cross_wrench'][1]) == {parameters['cross_frame']}, name
        forces = np.concatenate([outputs[r][2][:, :3] for r in OUTPUT_TOPICS if 'wrench' in r])
        assert not forces.any(), f'{name}: the joint applies pure couples'


@pytest.mark.parametrize('name', WITH_VELOCITY)
def test_recorded_output_speed_is_the_pin_rate_within_cos_a_and_its_inverse(name):
    """omega2 is the rate of the output pin about d; omega2 / omega1 spans [cos a, 1/cos a]."""
    data = recorded(name)
    pins = pin_frames(data['phi1'] + data['beta'], data['a'], data['omega1'])
    np.testing.assert_allclose(data['omega2'], pins['output_speed'], rtol=1e-12, atol=1e-9)
    moving = np.abs(data['omega1']) > 1e-6
    ratio = data['omega2'][moving] / data['omega1'][moving]
    low, high = math.cos(data['a']), 1.0 / math.cos(data['a'])
    assert ratio.min() >= low * (1.0 - 1e-12) and ratio.max() <= high * (1.0 + 1e-12)
    theta = (data['phi1'] + data['beta'])[moving]
    # Where a sample lies within 0.05 rad of theta = 0 or pi/2 (mod pi), the ratio reaches
    # the bound there to 0.05^2 tan^2 a (the ratio is flat at its extremes).
    slack = 0.05 ** 2 * max(math.tan(data['a']) ** 2, math.sin(data['a']) ** 2) + 1e-12
    if (np.abs(np.sin(theta)) < 0.05).any():
        assert ratio.min() <= low * (1.0 + slack)
    if (np.abs(np.cos(theta)) < 0.05).any():
        assert ratio.max() >= high * (1.0 - slack)


@pytest.mark.parametrize('name', FIXED)
def test_recorded_cross_moment_obeys_euler_on_the_pin_body_rate(name):
    """
    The cross moment is Euler's moment of the pins' body rate, for one acceleration per sample.

    The part across ``I b`` must vanish (1e-9 of the peak); the acceleration along it is 0 at
    a constant measured speed and otherwise follows the measured speed's slope. That last
    check is loose (a quarter of the peak, after 50 ms): the node estimates epsilon1 with a
    filter whose acceleration lags by 2 / (2 pi 20 Hz) = 16 ms when the velocity is given, a
    fifth of a 2 Hz swing; the first samples are its start-up.
    """
    data = recorded(name)
    epsilon1, across, _, _ = euler_decomposition(data)
    peak = np.abs(data['cross']).max()
    assert np.abs(across).max() <= 1e-9 * peak
    omega1 = data['omega1']
    if omega1 is None:
        return
    if np.ptp(omega1) == 0.0:
        assert np.abs(epsilon1).max() < 1e-6
        return
    slope = np.gradient(omega1, data['t'])
    settled = data['t'] > 0.05
    assert np.abs(epsilon1 - slope)[settled].max() <= 0.25 * np.abs(slope).max()


@pytest.mark.parametrize('name', FIXED)
def test_recorded_output_torque_closes_the_power_balance(name):
    """
    T1 omega1 - T2 omega2 = dK/dt, the rate of the cross's kinetic energy.

    Exactly (1e-9 of the peak input power) with ``dK/dt = Omega . I Omega'`` from the pins'
    body rate and the acceleration of the Euler split; and, with the velocity given, against
    K of body rates measured from the recorded orientations alone (central differences of the
    rotation matrices, then of K): within 5 % of the peak dK/dt at constant speed (the
    differences' own error at 0.05 rad per sample) and 35 % otherwise (the node's estimated
    acceleration lags the real one, see the test above).
    """
    data = recorded(name)
    omega1 = input_speed(data)
    epsilon1, _, b, b_prime = euler_decomposition(data)
    inertia = data['inertia']
    power = data['t1'] * omega1 - data['t2'] * data['omega2']
    energy_rate = (omega1 ** 3 * np.sum(b * inertia * b_prime, axis=-1)
                   + omega1 * epsilon1 * np.sum(b * inertia * b, axis=-1))
    assert np.abs(power - energy_rate).max() <= 1e-9 * np.abs(data['t1'] * omega1).max()
    if data['omega1'] is None:
        return
    frames = Rotation.from_quat(data['quaternion']).as_matrix()
    skew = np.swapaxes(frames, -1, -2) @ np.gradient(frames, data['t'], axis=0)
    body_rate = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
    measured_rate = np.gradient(0.5 * np.sum(inertia * body_rate ** 2, axis=-1), data['t'])
    inner = slice(3, -3)
    share = 0.05 if np.ptp(omega1) == 0.0 else 0.35
    assert (np.abs(power - measured_rate)[inner].max()
            <= share * np.abs(measured_rate[inner]).max())


@pytest.mark.parametrize('name', FIXED)
def test_recorded_shaft_couples_balance_the_cross_and_spare_the_pins(name):
    """
    The shaft moments are the yokes' moments: statics of the cross, no moment about a pin.

    The joint applies ``-MA`` to the input shaft and ``-MB`` to the output shaft; then
    ``-MA . e3 = -T1``, ``MA . pa = 0`` (a pin turns freely in its yoke), ``-MB . d = T2``,
    ``MB . pb = 0``, and ``MA + MB`` is the cross moment turned into the base frame.
    """
    data = recorded(name)
    pins = pins_of(data)
    on_input, on_output = data['input_shaft'], data['output_shaft']
    tolerance = 1e-9 * max(np.abs(on_input).max(), np.abs(on_output).max())
    np.testing.assert_allclose(on_input[:, 2], -data['t1'], rtol=0.0, atol=tolerance)
    np.testing.assert_allclose(np.sum(on_input * pins['pa'], axis=-1), 0.0, atol=tolerance)
    np.testing.assert_allclose(np.sum(on_output * pins['d'], axis=-1), data['t2'], rtol=0.0,
                               atol=tolerance)
    np.testing.assert_allclose(np.sum(on_output * pins['pb'], axis=-1), 0.0, atol=tolerance)
    frames = Rotation.from_quat(data['quaternion']).as_matrix()
    cross_in_base = np.einsum('nij,nj->ni', frames, data['cross'])
    np.testing.assert_allclose(cross_in_base + on_input + on_output, 0.0, atol=tolerance)


def test_encoder_fixture_speed_follows_the_counts():
    """
    Without a velocity field the node's speed follows the encoder counts.

    The speed implied by the recorded output speed is compared, after 50 ms of settling, with
    the slope of a local quadratic fit over 21 counts (+-10 ms): within 0.6 rad/s of 36 rad/s.
    The fit's own noise from the 1.53 mrad counts is about 0.03 rad/s; the rest is the
    estimator's lag on the 2.5 Hz speed swing (its gain error 3 (2.5 / 20)^2 of 6 rad/s).
    """
    data = recorded('encoder_4096cpr')
    t_all, phi_all = data['input_t'], np.unwrap(data['input_phi'])
    half = 10
    fitted = {}
    for k in range(half, len(t_all) - half):
        window = slice(k - half, k + half + 1)
        fitted[round(t_all[k] * 1e6)] = np.polyfit(t_all[window] - t_all[k], phi_all[window],
                                                   2)[1]
    omega1 = input_speed(data)
    pairs = [(omega1[k], fitted[round(t * 1e6)]) for k, t in enumerate(data['t'])
             if t > 0.05 and round(t * 1e6) in fitted]
    assert len(pairs) > 100
    estimated, counted = np.array(pairs).T
    assert np.abs(estimated - counted).max() < 0.6
    assert len(data['t']) == len(data['input_t']) - 1, 'the first sample is warm-up'
