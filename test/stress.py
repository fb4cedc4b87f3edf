# SPDX-License-Identifier: Apache-2.0
"""
Helpers of the stress tests: pre-serialized JointState bytes, a flood publisher, raw collectors.

The bytes are made by rclpy's own serializer, once per template, and then patched in place
(stamp, position, velocity) at offsets found by searching the template for marker values: no
message objects on the hot path, and no code shared with ``ujoint_ros.cdr``.

Run as a script, this module is the flood publisher that the reliability tests start as their
own process (so that the test's probe keeps spinning while it floods)::

    python test/stress.py flood --domain 80 --seconds 3 --reliability reliable

It prints ``matched`` once the node's subscription is matched, ``flooding`` when it starts, and
at the end one line ``sent <count> <seconds>``.
"""

import argparse
import math
import os
import struct
import sys
import time

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from ujoint_ros.child_process import keep_discovery_local

keep_discovery_local(os.environ)

# Marker values, unlikely to occur in a message by chance, that locate the patched fields.
_POSITION_MARK = 1.2345678901234567e-123
_VELOCITY_MARK = -9.876543210987654e-211
_SEC_MARK, _NANOSEC_MARK = 0x5A5A1234, 0x0A5A4321
_pack_stamp = struct.Struct('<iI').pack_into
_pack_float64 = struct.Struct('<d').pack_into


def qos(reliability, depth=100):
    """Return a keep-last QoS profile of ``depth`` with 'reliable' or 'best_effort'."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=(ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort'
                     else ReliabilityPolicy.RELIABLE))


def _find_once(data, value, fmt, what):
    pattern = struct.pack(fmt, value)
    offset = data.find(pattern)
    if offset < 0 or data.find(pattern, offset + 1) >= 0:
        raise AssertionError(f'{what} marker found {data.count(pattern)} times in the template')
    return offset


class JointStateBytes:
    """
    One-joint JointState bytes with a given stamp, position and velocity, for floods and soaks.

    ``joint`` the joint name, ``effort`` the constant effort (N*m), or None for an empty effort
    array. :meth:`make` returns the CDR bytes of one message.
    """

    def __init__(self, joint='shaft', effort=1.0):
        message = JointState(name=[joint], position=[_POSITION_MARK],
                             velocity=[_VELOCITY_MARK],
                             effort=[] if effort is None else [float(effort)])
        message.header.stamp.sec = _SEC_MARK
        message.header.stamp.nanosec = _NANOSEC_MARK
        template = serialize_message(message)
        self._stamp_at = _find_once(template, _SEC_MARK, '<i', 'stamp')
        self._position_at = _find_once(template, _POSITION_MARK, '<d', 'position')
        self._velocity_at = _find_once(template, _VELOCITY_MARK, '<d', 'velocity')
        self._buffer = bytearray(template)

    def make(self, stamp_ns, position, velocity):
        """Return the bytes of one message stamped ``stamp_ns`` (int ns, >= 0)."""
        buffer = self._buffer
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        _pack_stamp(buffer, self._stamp_at, sec, nanosec)
        _pack_float64(buffer, self._position_at, position)
        _pack_float64(buffer, self._velocity_at, velocity)
        return bytes(buffer)

    def ramp(self, t0_ns, step_ns, count, speed=10.0, first=0):
        """Return messages ``first`` to ``first + count - 1`` at constant ``speed`` (rad/s)."""
        return [self.make(t0_ns + k * step_ns, speed * k * step_ns * 1e-9, speed)
                for k in range(first, first + count)]


def stamp_ns(message):
    """Return a message's header stamp in ns."""
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


class RawCollector:
    """
    A raw subscription that keeps every serialized message it gets; decoded on demand.

    The callback only appends bytes, so a probe keeps up with a flood of outputs.
    """

    def __init__(self, node, msg_type, topic, profile):
        self.msg_type = msg_type
        self.topic = topic
        self.raw = []
        node.create_subscription(msg_type, topic, self.raw.append, profile, raw=True)

    def __len__(self):
        return len(self.raw)

    def messages(self, start=0):
        """Return the messages from index ``start`` on, deserialized by rclpy."""
        return [deserialize_message(data, self.msg_type) for data in self.raw[start:]]


def non_finite_fields(message, prefix=''):
    """Return the dotted names of every float field of ``message`` that is not finite."""
    bad = []
    for name in message.get_fields_and_field_types():
        value = getattr(message, name)
        path = prefix + name
        if isinstance(value, float):
            if not math.isfinite(value):
                bad.append(f'{path}={value!r}')
        elif hasattr(value, 'get_fields_and_field_types'):
            bad += non_finite_fields(value, path + '.')
        elif not isinstance(value, (str, bytes, int)):
            try:
                items = list(value)
            except TypeError:
                continue
            bad += [f'{path}[{k}]={v!r}' for k, v in enumerate(items)
                    if isinstance(v, float) and not math.isfinite(v)]
    return bad


def flood(domain_id, seconds, reliability, depth=100, t0_ns=1_000_000_000_000_000_000,
          step_ns=1_000, topic='input_joint_states', out=sys.stdout):
    """
    Publish a one-joint ramp as fast as rclpy can for ``seconds`` s; return the count sent.

    Stamps are ``t0_ns + k * step_ns`` for k = 0, 1, ...; each message carries a velocity and an
    effort, so every one the node receives is answered.
    """
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node('flood', context=context)
        publisher = node.create_publisher(JointState, topic, qos(reliability, depth))
        deadline = time.monotonic() + 20.0
        while publisher.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                raise SystemExit(f'no subscriber on {topic} after 20 s')
            time.sleep(0.01)
        # The reader accepts the writer a moment after the writer sees the reader.
        time.sleep(0.5)
        print('matched', file=out, flush=True)
        encoder = JointStateBytes()
        publish = publisher.publish
        chunk = 5000
        sent = 0
        print('flooding', file=out, flush=True)
        started = time.monotonic()
        stop = started + seconds
        while time.monotonic() < stop:
            for data in encoder.ramp(t0_ns, step_ns, chunk, first=sent):
                publish(data)
            sent += chunk
        elapsed = time.monotonic() - started
        # Give a reliable writer time to deliver or repair what it still holds.
        time.sleep(0.5)
        print(f'sent {sent} {elapsed:.3f}', file=out, flush=True)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return sent


def main(argv=None):
    """Command line of the flood publisher (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    flood_parser = sub.add_parser('flood', help='publish pre-serialized JointState, fast')
    flood_parser.add_argument('--domain', type=int, required=True)
    flood_parser.add_argument('--seconds', type=float, default=3.0)
    flood_parser.add_argument('--reliability', choices=('reliable', 'best_effort'),
                              default='reliable')
    flood_parser.add_argument('--depth', type=int, default=100)
    flood_parser.add_argument('--t0-ns', type=int, default=1_000_000_000_000_000_000)
    flood_parser.add_argument('--step-ns', type=int, default=1_000)
    args = parser.parse_args(argv)
    flood(args.domain, args.seconds, args.reliability, args.depth, args.t0_ns, args.step_ns)
    return 0


if __name__ == '__main__':
    sys.exit(main())
