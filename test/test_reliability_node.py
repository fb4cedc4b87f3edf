# SPDX-License-Identifier: Apache-2.0
"""
The live node under stress: a flood of inputs far above what it can answer, and bad YAML.

The node is the installed ``lib/ujoint_ros/ujoint_node``, started as its own process on a
domain of its own; the flood comes from a second process (``test/stress.py flood``) so
that the probe in this process keeps spinning, asking for parameters and counting outputs while
the flood runs.
"""

import sys
import time

from dds import assert_start_refused, NodeProcess, Probe, ros_env, run_to_exit
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
import psutil
import pytest
from sensor_msgs.msg import JointState
import stress

FLOOD_SECONDS = 3.0
T0_NS = 1_000_000_000 * 1_000_000_000      # 2001-09-09, far from the wall clock
STEP_NS = 1_000
#: Longest wait (s) for a parameter service answer during the flood (2 cores, shared). Round
#: trips here took up to 6.8 s, in steps of about 3 s, Fast DDS's heartbeat period (a request
#: or answer the flood crowded out waits for the next heartbeat); a loaded machine (every core
#: busy besides) adds more: 30 s is a wait, not a figure.
ANSWER_TIMEOUT = 30.0
OUTPUTS = (
    (JointState, 'output_joint_states'),
    (QuaternionStamped, 'cross_orientation'),
    (WrenchStamped, 'cross_wrench'),
    (WrenchStamped, 'input_shaft_wrench'),
    (WrenchStamped, 'output_shaft_wrench'),
)


def node_command(colcon_install, *ros_args):
    """Return the command line of the installed node with the installed config and ``ros_args``."""
    executable = colcon_install / 'lib' / 'ujoint_ros' / 'ujoint_node'
    config = colcon_install / 'share' / 'ujoint_ros' / 'config' / 'ujoint.yaml'
    return [str(executable), '--ros-args', '--params-file', str(config), *ros_args]


def status_values(arrays, node_name='/ujoint'):
    """Return the key/values of every DiagnosticStatus of ``node_name`` in ``arrays``, in order."""
    found = []
    for array in arrays:
        for status in array.status:
            if status.name == node_name:
                found.append({kv.key: kv.value for kv in status.values})
    return found


def counts_after(probe, diagnostics, after, timeout=30.0):
    """Wait for a /diagnostics report of /ujoint stamped after ``after`` (s, system clock)."""
    def report():
        for array in reversed(diagnostics):
            if array.header.stamp.sec + 1e-9 * array.header.stamp.nanosec <= after:
                return None
            found = status_values([array])
            if found:
                return found[-1]
        return None

    assert probe.spin_until(lambda: report() is not None, timeout), (
        f'no /diagnostics of /ujoint stamped after the last answer in {timeout} s; last: '
        f'{status_values(diagnostics)[-1:]}')
    return {k: (int(v) if v.isdigit() else v) for k, v in report().items()}


# Alone (serial): a second pytest worker beside the flood took the node's CPU share.
@pytest.mark.serial
@pytest.mark.parametrize('reliability, dds_profile', [
    ('reliable', False), ('best_effort', False), ('reliable', True)])
def test_flood_leaves_node_responsive_and_every_input_accounted_for(
        colcon_install, colcon_install_env, tmp_path, reliability, dds_profile, ros_domain):
    """
    A flood of ~3 s as fast as rclpy publishes: parameters answer, /diagnostics keeps coming.

    Every input the node received is answered (the node loses nothing of its own); every
    output is finite and answers a distinct input stamp. Of the inputs that never reached the
    node, ``qos.lost_messages`` counts at most all (when it counts at all); the test prints
    both: most are lost silently, overwritten in the keep-last history (qos_depth) that the node's
    callback does not empty fast enough, which Fast DDS does not report as lost. After the
    flood a paced stream is answered one for one.

    ``dds_profile``: the node runs with the installed ``config/fastdds_profile.xml`` (its
    writers ignore NACKs for 5 ms after a send), which must load without an error and must not
    cost a reliable output.
    """
    domain = ros_domain
    env = ros_env(domain, colcon_install_env)
    node_env = dict(env)
    if dds_profile:
        node_env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(
            colcon_install / 'share' / 'ujoint_ros' / 'config' / 'fastdds_profile.xml')
    profile = stress.qos(reliability, depth=5000)
    command = node_command(colcon_install, '-p', f'qos_reliability:={reliability}')
    with NodeProcess(command, node_env, log_path=tmp_path / 'node.log') as node, \
            Probe(domain) as probe:
        collectors = {topic: stress.RawCollector(probe.node, msg_type, topic, profile)
                      for msg_type, topic in OUTPUTS}
        diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
        probe.wait_for_publishers('/output_shaft_wrench')
        probe.spin_until(lambda: status_values(diagnostics), 5.0)

        flooder = NodeProcess(
            [sys.executable, stress.__file__, 'flood', '--domain', str(domain),
             '--seconds', str(FLOOD_SECONDS), '--reliability', reliability,
             '--t0-ns', str(T0_NS), '--step-ns', str(STEP_NS)],
            env, ready='flooding', log_path=tmp_path / 'flood.log')
        with flooder:
            # The node stamps /diagnostics with its clock, the system's: reports stamped within
            # the flood were published during it, however late the busy probe takes them.
            flood_start = time.time()
            rss_before = psutil.Process(node.process.pid).memory_info().rss
            answers, round_trips = [], []
            while flooder.process.poll() is None and 'sent ' not in flooder.output():
                # A get and a set of a run-time parameter, each answered in a few seconds.
                asked = time.monotonic()
                try:
                    answers.append(probe.get_parameters('/ujoint', ['stale_timeout'],
                                                        timeout=ANSWER_TIMEOUT))
                    results = probe.set_parameters(
                        '/ujoint', {'stale_timeout': 2.0 + len(answers)},
                        timeout=ANSWER_TIMEOUT)
                    round_trips.append(time.monotonic() - asked)
                except AssertionError as error:
                    raise AssertionError(
                        f'the node stopped answering during the flood ({error}) after '
                        f'{len(answers)} round trips:\n{node.output()[-3000:]}') from None
                assert all(r.successful for r in results), results
                probe.spin_for(0.2)
            assert flooder.process.wait(30) == 0, flooder.output()
            flood_end = time.time()
            sent = int(flooder.output().split('sent ')[1].split()[0])
        rss_growth = psutil.Process(node.process.pid).memory_info().rss - rss_before

        # Recovery: a paced stream, stamped after the flood, answered one for one.
        publisher = probe.publisher(JointState, 'input_joint_states', stress.qos(reliability))
        probe.wait_for_subscribers(publisher)
        # The node's reader accepts this new writer a moment after the writer sees the reader,
        # longer on a busy machine; what is published before is not delivered (volatile). So
        # sentinels, one every 0.1 s, until one is answered.
        states = collectors['output_joint_states']
        sentinel_stamps, encoder = set(), stress.JointStateBytes()
        seen, deadline = len(states), time.monotonic() + 30.0

        def sentinel_answered():
            nonlocal seen
            new, seen = states.messages(seen), len(states)
            return any(stress.stamp_ns(m) in sentinel_stamps for m in new)

        while not sentinel_answered():
            assert time.monotonic() < deadline, 'no sentinel answered after 30 s of them'
            stamp = T0_NS + (sent + 100 + len(sentinel_stamps)) * STEP_NS
            sentinel_stamps.add(stamp)
            publisher.publish(next(iter(encoder.ramp(stamp, STEP_NS, 1))))
            probe.spin_for(0.1)
        paced = 200
        paced_t0 = T0_NS + (sent + 1000) * STEP_NS
        for data in stress.JointStateBytes().ramp(paced_t0, 2_000_000, paced):
            publisher.publish(data)
            probe.spin_for(0.002)
        paced_stamps = [paced_t0 + k * 2_000_000 for k in range(paced)]
        # Flood outputs may still be on their way to the probe, and may come after a paced
        # one: wait until every output topic holds the answer to the last paced input.
        missing = set(collectors)
        checked = dict.fromkeys(collectors, 0)

        def last_paced_answered():
            for topic in list(missing):
                collector = collectors[topic]
                new, checked[topic] = collector.messages(checked[topic]), len(collector)
                if any(stress.stamp_ns(m) == paced_stamps[-1] for m in new):
                    missing.discard(topic)
            return not missing

        assert probe.spin_until(last_paced_answered, 30.0), (
            f'the last paced input was not answered on {sorted(missing)} after 30 s')
        # The node has taken every input it will ever get (the flood's writer is gone, the
        # sentinels and the paced ones came after it): a report from now on counts them all.
        counts = counts_after(probe, diagnostics, time.time())
        # Counted only now: the busy probe may take the reports published during the flood long
        # after it (behind the flood's outputs); one writer, reliable, in order, so every report
        # stamped before the last one is here now. Their stamps say when the node published.
        diagnostics_during = sum(
            1 for array in diagnostics
            if flood_start <= array.header.stamp.sec + 1e-9 * array.header.stamp.nanosec
            <= flood_end and any(status.name == '/ujoint' for status in array.status))
        code = node.interrupt()
        output = node.output()
    assert code == 0 and 'Traceback' not in output, output
    assert 'XMLPARSER' not in output, output   # how Fast DDS reports a profile it cannot read

    flood_stamps = {T0_NS + k * STEP_NS for k in range(sent)}
    # Sentinel answers came before the paced ones (one writer, reliable): all are here.
    sentinels_answered = sum(1 for m in collectors['output_joint_states'].messages(0)
                             if stress.stamp_ns(m) in sentinel_stamps)
    flood_accepted = counts['accepted'] - sentinels_answered - paced
    outputs_seen = {}
    for topic, collector in collectors.items():
        messages = collector.messages(0)
        stamps = [stress.stamp_ns(m) for m in messages]
        recovered = [stamp for stamp in stamps if stamp >= paced_t0]
        assert recovered == paced_stamps, (
            f'{topic}: {len(recovered)} of {paced} paced inputs answered after the flood')
        messages = [m for m, stamp in zip(messages, stamps)
                    if stamp < paced_t0 and stamp not in sentinel_stamps]
        stamps = [stamp for stamp in stamps if stamp < paced_t0 and stamp not in sentinel_stamps]
        assert len(set(stamps)) == len(stamps), f'{topic}: an input answered twice'
        assert set(stamps) <= flood_stamps, f'{topic}: outputs that answer no input'
        bad = [(stress.stamp_ns(m), field) for m in messages
               for field in stress.non_finite_fields(m)]
        assert not bad, f'{topic}: non-finite outputs {bad[:5]}'
        assert len(messages) <= flood_accepted, topic
        outputs_seen[topic] = len(messages)

    dropped = {k: v for k, v in counts.items() if k.startswith('dropped.') and v}
    # Every input the node received was answered: no drop of its own, no warm-up (velocity given).
    assert not dropped, dropped
    assert counts['accepted'] == counts['received'], counts
    # What the flood gave it: the counts less the sentinels it answered and the paced inputs.
    received = counts['received'] - sentinels_answered - paced
    lost = counts['qos.lost_messages']
    # The flood sends whole chunks of 5000 (stress.flood), so on any machine at least one.
    assert sent > 10 * paced, f'a flood of only {sent} messages'
    assert received <= sent
    # What never reached the node: lost in the DDS layer, reported as lost or not.
    print(f'\n{reliability}: sent {sent} in {FLOOD_SECONDS} s, node received {received}, '
          f'answered {flood_accepted}, qos.lost_messages {lost}, not received '
          f'{sent - received}, outputs seen by the probe {outputs_seen}, '
          f'/diagnostics during the flood {diagnostics_during}, parameter get+set round '
          f'trips {len(round_trips)} (longest {max(round_trips, default=0):.2f} s), node RSS '
          f'{rss_growth / 2 ** 20:+.1f} MiB over the flood')
    if isinstance(lost, int):
        assert lost <= sent - received, 'more reported lost than missing'
    # At least one report (1 Hz) within the flood's >= 3.5 s: the timer is not starved. How
    # many is a figure of the machine's load, printed above.
    assert diagnostics_during >= 1, (
        f'{diagnostics_during} /diagnostics stamped during the {flood_end - flood_start:.1f} s '
        'flood')
    assert answers, 'no parameter round trip during the flood'


BAD_YAML = [
    ('shaft_angle: 1.6', 'shaft_angle'),
    ('shaft_angle: 1.5707963267948966', 'shaft_angle'),
    ('cross_inertia: [-1.0e-4, 2.0e-4, 2.0e-4]', 'cross_inertia'),
    ('cross_inertia: [1.0e-4, 1.0e-4, 3.0e-4]', 'cross_inertia'),
    ('shaft_angle: "steep"', 'shaft_angle'),
    ('shaft_angle: steep', 'shaft_angle'),
    ('cross_inertia: [2.0e-4, 3.8e-4]', 'cross_inertia'),
    ('cross_inertia: [2.0e-4, 3.8e-4, 2.0e-4, 1.0e-4]', 'cross_inertia'),
    ('cross_inertia: 2.0e-4', 'cross_inertia'),
    ('qos_reliability: sometimes', 'qos_reliability'),
    ('qos_depth: 5.5', 'qos_depth'),
    ('qos_depth: 0', 'qos_depth'),
    ('estimator_bandwidth: -3.0', 'estimator_bandwidth'),
    ('max_stamp_gap: .nan', 'max_stamp_gap'),
    ('publish_markers: "yes please"', 'publish_markers'),
]


@pytest.mark.parametrize('line, words', BAD_YAML, ids=[line for line, _ in BAD_YAML])
def test_bad_parameter_in_yaml_exits_with_a_message(colcon_install, colcon_install_env,
                                                    tmp_path, line, words, ros_domain):
    """A params file the node cannot run with: a message naming the parameter, exit 1."""
    params = tmp_path / 'params.yaml'
    params.write_text(f'ujoint:\n  ros__parameters:\n    {line}\n')
    command = node_command(colcon_install, '--params-file', str(params))
    code, output = run_to_exit(command, ros_env(ros_domain, colcon_install_env),
                               tmp_path / 'bad.log')
    assert_start_refused(code, output, 'cannot start', words)


@pytest.mark.parametrize('text', [
    'ujoint:\n  ros__parameters:\n    cross_inertia: [1.0e-4, "a", 2.0e-4]\n',
    'ujoint:\n  ros__parameters:\n    shaft_angle: [0.5\n',
], ids=['mixed-type list', 'yaml syntax error'])
def test_unparseable_params_file_exits_with_a_message(colcon_install, colcon_install_env,
                                                      tmp_path, text, ros_domain):
    """A params file that rcl cannot parse: a message naming the file, exit 1, no traceback."""
    params = tmp_path / 'params.yaml'
    params.write_text(text)
    command = node_command(colcon_install, '--params-file', str(params))
    code, output = run_to_exit(command, ros_env(ros_domain, colcon_install_env),
                               tmp_path / 'bad.log')
    assert_start_refused(code, output, str(params))
