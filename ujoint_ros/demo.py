# SPDX-License-Identifier: Apache-2.0
"""
``ujoint_demo``: the node at work on a simulated input shaft, with a live readout and a summary.

Starts ``ujoint_node`` (with ``config/ujoint.yaml``) and ``ujoint_drive`` as their own
processes, the way a launch file would, listens to their topics, prints a one-line readout, and
on exit a summary: the observed extremes of omega2/omega1 beside cos a and 1/cos a, the peak
torques and the peak secondary couples (the shaft moments' components across each shaft).
``--offline`` prints the joint's state over one revolution from the model alone, without ROS.
"""

import argparse
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Any, Dict, List, Optional, Sequence, TextIO, Tuple, TYPE_CHECKING

import numpy as np

from ujoint_ros.child_process import ChildProcess
from ujoint_ros.model import CardanJoint
from ujoint_ros.parameters import check_parameters, config_path, load_params_file
from ujoint_ros.stop_signals import StopSignals

if TYPE_CHECKING:   # imported in run_live, beside the ROS messages: --offline needs none
    from ujoint_ros.listener import Listener


def print_revolution(joint: CardanJoint, speed: float = 1.0, torque: float = 1.0,
                     steps: int = 12, stream: Optional[TextIO] = None) -> None:
    """Print the joint over one input turn at constant ``speed`` (rad/s) and ``torque`` (N*m)."""
    stream = stream or sys.stdout
    phi1 = np.linspace(0.0, 2.0 * math.pi, steps + 1)
    # Any: arrays, phi1 being one (JointSolution's fields say float or array).
    s: Any = joint.solve(phi1, speed, 0.0, torque)
    alpha = joint.shaft_angle
    print(f'Cardan joint, shaft angle {math.degrees(alpha):.1f} deg, yoke phase '
          f'{joint.yoke_phase:.3f} rad, inertia {list(joint.inertia)} kg*m^2, '
          f'omega1 = {speed} rad/s, T1 = {torque} N*m', file=stream)
    print(f'{"phi1 deg":>9} {"phi2 deg":>9} {"w2/w1":>8} {"gamma deg":>9} '
          f'{"T2 N*m":>8} {"|Min| N*m":>9} {"|Mout| N*m":>10}', file=stream)
    d = np.array([0.0, math.sin(alpha), math.cos(alpha)])
    for k in range(steps + 1):
        m_in = s.input_shaft_moment[k]
        m_out = s.output_shaft_moment[k]
        across_in = math.hypot(m_in[0], m_in[1])
        across_out = np.linalg.norm(m_out - np.dot(m_out, d) * d)
        print(f'{math.degrees(phi1[k]):9.1f} {math.degrees(s.output_angle[k]):9.2f} '
              f'{s.output_speed[k] / speed:8.5f} {math.degrees(s.cross_roll[k]):9.3f} '
              f'{s.output_torque[k]:8.4f} {across_in:9.4f} {across_out:10.4f}', file=stream)
    print(f'omega2/omega1 stays within [cos a, 1/cos a] = [{math.cos(alpha):.5f}, '
          f'{1.0 / math.cos(alpha):.5f}]; |Min|, |Mout| are the secondary couples.', file=stream)


class Summary:
    """Running extremes over the demo's topics."""

    def __init__(self, joint: CardanJoint) -> None:
        self.joint = joint
        #: input stamp (ns) -> (position (rad), speed (rad/s)) of inputs awaiting their output
        self.inputs: Dict[int, Tuple[float, float]] = {}
        self.ratio_min = math.inf
        self.ratio_max = -math.inf
        # Input position (rad) at which each extreme was seen: a check of the ratio there
        # holds however sparsely a busy machine let the drive sample.
        self.ratio_min_position = self.ratio_max_position = math.nan
        self.peak = dict.fromkeys(
            ('input_torque', 'output_torque', 'cross_moment', 'input_secondary_couple',
             'output_secondary_couple'), 0.0)
        self.counts = dict.fromkeys(('inputs', 'outputs'), 0)
        #: (phi1, omega1, phi2, omega2, ratio, T2) of the last pair
        self.last: Optional[Tuple[float, float, float, float, float, float]] = None
        # Stamp (ns) of the earliest output: inputs before it were answered before this
        # listener's output subscription had matched the node (volatile QoS: never delivered).
        self.first_output_ns: Optional[int] = None
        # outputs that arrived before their input: stamp -> values
        self._outputs_first: Dict[int, Tuple[float, float, float]] = {}
        alpha = joint.shaft_angle
        self._d = (0.0, math.sin(alpha), math.cos(alpha))

    def on_input(self, message: Any) -> None:
        """Keep the input speed by stamp, to pair it with its output."""
        self.counts['inputs'] += 1
        if message.velocity:
            stamp, entry = _stamp_ns(message), (message.position[0], message.velocity[0])
            output = self._outputs_first.pop(stamp, None)
            if output is None:
                self.inputs[stamp] = entry
            else:
                self._pair(entry, output)
        if message.effort:
            self.peak['input_torque'] = max(self.peak['input_torque'], abs(message.effort[0]))

    def on_output(self, message: Any) -> None:
        """Pair an output with its input and update the speed-ratio extremes."""
        self.counts['outputs'] += 1
        stamp = _stamp_ns(message)
        if self.first_output_ns is None or stamp < self.first_output_ns:
            self.first_output_ns = stamp
        output = (message.position[0], message.velocity[0],
                  message.effort[0] if message.effort else math.nan)
        entry = self.inputs.pop(stamp, None)
        if entry is None:
            # The node's output can reach this listener before the drive's input does.
            self._outputs_first[stamp] = output
        else:
            self._pair(entry, output)
        if message.effort:
            self.peak['output_torque'] = max(self.peak['output_torque'], abs(message.effort[0]))

    def _pair(self, entry: Tuple[float, float], output: Tuple[float, float, float]) -> None:
        phi1, omega1 = entry
        phi2, omega2, torque2 = output
        if abs(omega1) > 1e-9:
            ratio = omega2 / omega1
            if ratio < self.ratio_min:
                self.ratio_min, self.ratio_min_position = ratio, phi1
            if ratio > self.ratio_max:
                self.ratio_max, self.ratio_max_position = ratio, phi1
            self.last = (phi1, omega1, phi2, omega2, ratio, torque2)

    def on_cross(self, message: Any) -> None:
        """Peak magnitude of the Euler moment on the cross."""
        t = message.wrench.torque
        self.peak['cross_moment'] = max(self.peak['cross_moment'], math.sqrt(
            t.x * t.x + t.y * t.y + t.z * t.z))

    def on_input_wrench(self, message: Any) -> None:
        """Peak secondary couple on the input shaft: the moment's part across x3."""
        t = message.wrench.torque
        self.peak['input_secondary_couple'] = max(
            self.peak['input_secondary_couple'], math.hypot(t.x, t.y))

    def on_output_wrench(self, message: Any) -> None:
        """Peak secondary couple on the output shaft: the moment's part across d."""
        t = message.wrench.torque
        d = self._d
        along = t.x * d[0] + t.y * d[1] + t.z * d[2]
        across = (t.x - along * d[0], t.y - along * d[1], t.z - along * d[2])
        self.peak['output_secondary_couple'] = max(
            self.peak['output_secondary_couple'], math.sqrt(sum(c * c for c in across)))

    def readout(self, elapsed: float) -> str:
        """Return the live one-line readout."""
        if self.last is None:
            return f't={elapsed:5.1f} s  waiting for outputs...'
        phi1, w1, phi2, w2, ratio, t2 = self.last
        return (f't={elapsed:5.1f} s  phi1={phi1:8.3f} rad  w1={w1:7.3f}  w2={w2:7.3f} rad/s  '
                f'w2/w1={ratio:7.5f}  T2={t2:7.4f} N*m  outputs={self.counts["outputs"]}')

    def inputs_without_output(self) -> Tuple[int, int]:
        """Return how many inputs have no output: ``(before the first output, after it)``."""
        first = self.first_output_ns
        before = sum(1 for stamp in self.inputs if first is None or stamp < first)
        return before, len(self.inputs) - before

    def awaits_outputs(self) -> bool:
        """Return whether outputs are still due: none has come yet, or an input lacks one."""
        if self.first_output_ns is None:
            return bool(self.inputs)
        return self.inputs_without_output()[1] > 0

    def as_dict(self) -> Dict[str, Any]:
        """Return the summary as plain numbers."""
        alpha = self.joint.shaft_angle
        early, unanswered = self.inputs_without_output()
        return {
            # inputs (with a velocity) without an output: before the first output, and after
            'inputs_before_first_output': early, 'unanswered': unanswered,
            'shaft_angle': alpha, 'cos_alpha': math.cos(alpha),
            'inverse_cos_alpha': 1.0 / math.cos(alpha),
            'ratio_min': self.ratio_min, 'ratio_max': self.ratio_max,
            'ratio_min_position': self.ratio_min_position,
            'ratio_max_position': self.ratio_max_position,
            **{f'peak_{k}': v for k, v in self.peak.items()}, **self.counts}

    def report(self, stream: Optional[TextIO] = None) -> None:
        """Print the summary."""
        stream = stream or sys.stdout
        s = self.as_dict()
        print('\nSummary', file=stream)
        print(f'  inputs {s["inputs"]}, outputs {s["outputs"]}; unanswered {s["unanswered"]}'
              f' (and {s["inputs_before_first_output"]} answered before the outputs reached '
              'this listener)', file=stream)
        print(f'  omega2/omega1 observed in [{s["ratio_min"]:.6f}, {s["ratio_max"]:.6f}]; '
              f'cos a = {s["cos_alpha"]:.6f}, 1/cos a = {s["inverse_cos_alpha"]:.6f}',
              file=stream)
        print(f'  peak torques: input {s["peak_input_torque"]:.4f} N*m, output '
              f'{s["peak_output_torque"]:.4f} N*m, on the cross {s["peak_cross_moment"]:.6f} N*m',
              file=stream)
        print(f'  peak secondary couples: input shaft {s["peak_input_secondary_couple"]:.4f} '
              f'N*m, output shaft {s["peak_output_secondary_couple"]:.4f} N*m', file=stream)


def _stamp_ns(message: Any) -> int:
    stamp: int = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
    return stamp


def run_live(args: argparse.Namespace) -> int:
    """Run node and drive as processes; read out their topics until the drive ends."""
    env = dict(os.environ)
    # Loopback only unless the user asked for more: a demo should not talk to the lab's robots.
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update(env)
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState
    from ujoint_ros.listener import Listener, reliable_qos

    config = config_path()
    joint, _ = check_parameters(load_params_file(config))
    summary = Summary(joint)
    python = sys.executable
    node_cmd = [python, '-m', 'ujoint_ros.node', '--ros-args', '--params-file', str(config),
                '-p', 'publish_markers:=true']
    drive_cmd = [python, '-m', 'ujoint_ros.drive', '--ros-args', '-p', f'profile:={args.profile}',
                 '-p', f'rate:={float(args.rate)}', '-p', f'duration:={float(args.duration)}',
                 '-p', f'speed:={float(args.speed)}', '-p', 'amplitude:=1.0',
                 '-p', 'frequency:=0.5', '-p', 'ramp_time:=2.0', '-p', 'reversal_period:=4.0',
                 '-p', 'torque:=2.0', '-p', 'wait_for_subscribers:=2']
    print(f'config {config}\nstarting: {" ".join(node_cmd[1:])}\nstarting: '
          f'{" ".join(drive_cmd[1:])}', flush=True)
    # Ctrl-C (SIGINT, also SIGTERM) only sets a flag that the loops below look at, every 20 ms.
    # rclpy's handler shut the context down under whatever ran (creating the listener, a
    # spin_once: RCLError, ExternalShutdownException), and a KeyboardInterrupt raised inside a
    # subscription's take came out as RuntimeError: tracebacks, exit 1, for how a user ends
    # the demo.
    stop = StopSignals()
    stop.finishing()   # never raise: every signal is a request, the loops answer it
    processes: List[ChildProcess] = []
    code = 0
    listener = None
    try:
        # A context of its own on ROS_DOMAIN_ID's domain (the node's and the drive's), which
        # installs none of rclpy's signal handlers (rclpy.init does so for the default one only).
        listener = Listener(None, 'ujoint_demo')
        qos = reliable_qos(1000)
        listener.subscribe(JointState, 'input_joint_states', summary.on_input, qos)
        outputs = [
            listener.subscribe(JointState, 'output_joint_states', summary.on_output, qos),
            listener.subscribe(WrenchStamped, 'cross_wrench', summary.on_cross, qos),
            listener.subscribe(WrenchStamped, 'input_shaft_wrench', summary.on_input_wrench,
                               qos),
            listener.subscribe(WrenchStamped, 'output_shaft_wrench', summary.on_output_wrench,
                               qos)]
        node = ChildProcess(node_cmd, env, name='ujoint_node')
        processes.append(node)
        # The drive starts once this listener has found every output of the node: with
        # volatile QoS, what the node publishes before its writers have matched the listener
        # never reaches it, and a drive started beside the node lost the listener up to its
        # first 3 s of outputs on a loaded machine.
        problem = _wait_for_publishers(listener, outputs, node.process, NODE_START_TIMEOUT,
                                       stop)
        if problem:
            print(problem, file=sys.stderr)
            code = 1
        elif not stop.requested:
            processes.insert(0, ChildProcess(drive_cmd, env, name='ujoint_drive'))
            code = _read_out(listener, summary, node.process, processes[0].process, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        interrupted = stop.requested
        for process in processes:
            process.interrupt(timeout=10.0)
            process.close()
            if args.verbose or code:
                _print_log(process)
        if listener is not None:
            listener.close()
        stop.close()
    summary.report()
    if args.summary_json:
        Path(args.summary_json).write_text(json.dumps(summary.as_dict(), indent=2) + '\n')
    if summary.counts['outputs'] == 0 and not interrupted:
        print('no outputs arrived: is DDS working on this machine?', file=sys.stderr)
        code = 1
    return code


def _print_log(process: ChildProcess) -> None:
    """Print what a child process printed, headed by its name."""
    print(f'--- {process.name} ---\n{process.output().rstrip()}', file=sys.stderr)


#: Seconds the demo waits for the node's outputs to appear before it gives up.
NODE_START_TIMEOUT = 30.0


def _wait_for_publishers(listener: 'Listener', subscriptions: Sequence[Any],
                         node: 'subprocess.Popen[bytes]', timeout: float,
                         stop: Optional[StopSignals] = None) -> Optional[str]:
    """
    Spin ``listener`` until each subscription has a publisher; return None or the problem.

    ``node`` is the ujoint_node process. Not ``Listener.wait_for_match``, which would wait out
    ``timeout`` for a node that died or a user who pressed Ctrl-C.

    A stop requested (``stop.requested``, Ctrl-C) ends the wait too, with None.
    """
    deadline = time.monotonic() + timeout
    while not all(subscription.get_publisher_count() for subscription in subscriptions):
        if stop is not None and stop.requested:
            return None
        if node.poll() is not None:
            return f'ujoint_node exited with code {node.returncode} before it published'
        if time.monotonic() > deadline:
            return f'ujoint_node published no outputs within {timeout:.0f} s'
        listener.executor.spin_once(timeout_sec=0.05)
    return None


def _read_out(listener: 'Listener', summary: Summary, node: 'subprocess.Popen[bytes]',
              drive: 'subprocess.Popen[bytes]', stop: StopSignals) -> int:
    """
    Print the readout until the drive ends, then let the last outputs arrive; return a code.

    A stop requested (``stop.requested``, Ctrl-C) ends it as the drive's end does.
    """
    tty = sys.stdout.isatty()
    started = time.monotonic()
    last_print = 0.0
    while listener.context.ok() and drive.poll() is None and not stop.requested:
        listener.executor.spin_once(timeout_sec=0.02)
        now = time.monotonic()
        if now - last_print >= (0.1 if tty else 1.0):
            last_print = now
            line = summary.readout(now - started)
            print('\r' + line.ljust(110) if tty else line, end='' if tty else '\n', flush=True)
        if node.poll() is not None and not stop.requested:
            print(f'\nujoint_node exited with code {node.returncode}', file=sys.stderr)
            return 1
    # Let the last outputs arrive (a sample repaired after a loss may take a heartbeat).
    listener.spin_until(lambda: not summary.awaits_outputs() or stop.requested, 3.0)
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the demo; see ``--help``."""
    parser = argparse.ArgumentParser(
        prog='ujoint_demo', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--duration', type=float, default=10.0,
                        help='seconds of simulated input (default 10)')
    parser.add_argument('--profile', default='sine',
                        choices=('constant', 'ramp', 'sine', 'reversal'),
                        help='input speed profile (default sine)')
    parser.add_argument('--rate', type=float, default=200.0,
                        help='input rate in Hz (default 200)')
    parser.add_argument('--speed', type=float, default=3.0,
                        help='mean input speed in rad/s (default 3)')
    parser.add_argument('--offline', action='store_true',
                        help='print one revolution from the model alone; no ROS needed')
    parser.add_argument('--summary-json', metavar='FILE',
                        help='also write the summary as JSON to FILE')
    parser.add_argument('--verbose', action='store_true',
                        help="print the node's and the drive's own log output when they end "
                        '(printed anyway when the demo fails)')
    args = parser.parse_args(argv)
    if args.offline:
        joint, _ = check_parameters(load_params_file(config_path()))
        print_revolution(joint)
        return 0
    return run_live(args)


if __name__ == '__main__':
    sys.exit(main())
