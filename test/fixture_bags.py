# SPDX-License-Identifier: Apache-2.0
"""The MCAP fixtures of test/fixtures (``make fixtures`` records them), read and decoded."""

import functools
from pathlib import Path

from geometry_msgs.msg import QuaternionStamped, WrenchStamped
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from ujoint_ros import cdr
from ujoint_ros.bag import BagReader
import yaml

FIXTURES = Path(__file__).resolve().parent / 'fixtures'
MANIFEST = yaml.safe_load((FIXTURES / 'manifest.yaml').read_text(encoding='utf-8'))
ENTRIES = {entry['name']: entry for entry in MANIFEST['fixtures']}
OUTPUT_TOPICS = {
    'output_joint_states': 'sensor_msgs/msg/JointState',
    'cross_orientation': 'geometry_msgs/msg/QuaternionStamped',
    'cross_wrench': 'geometry_msgs/msg/WrenchStamped',
    'input_shaft_wrench': 'geometry_msgs/msg/WrenchStamped',
    'output_shaft_wrench': 'geometry_msgs/msg/WrenchStamped',
}
MESSAGE_CLASSES = {
    'sensor_msgs/msg/JointState': JointState,
    'geometry_msgs/msg/QuaternionStamped': QuaternionStamped,
    'geometry_msgs/msg/WrenchStamped': WrenchStamped,
    'std_msgs/msg/String': String,
}


def output_topic(entry, relative):
    """Return the fully qualified name of one output topic of the fixture's node."""
    return f"{entry['namespace']}/{relative}"


def fixture_parameters(entry):
    """Return the ros__parameters of the fixture's parameters file, read as plain YAML."""
    document = yaml.safe_load((FIXTURES / entry['params_file']).read_text(encoding='utf-8'))
    return document['/**']['ros__parameters']


@functools.lru_cache(maxsize=None)
def bag_messages(path):
    """Return every message of a bag (BagMessage tuples), in log-time order."""
    with BagReader(path) as reader:
        return tuple(reader.messages())


def pairs(messages):
    """Return (topic, data) of each BagMessage."""
    return [(message.topic, message.data) for message in messages]


def _stamp(fields):
    return fields.sec * 1_000_000_000 + fields.nanosec


def decode_outputs(messages, entry):
    """
    Decode the five outputs among ``messages`` ((topic, CDR bytes) pairs) into columns.

    Returns {relative topic: (stamps int64 (n,), labels list, values (n, k), torque mask (k,))}:
    labels hold frame ids and joint names; the mask marks the columns compared relative to
    their peak (efforts, forces, torques); the others are angles, speeds or quaternions.
    """
    by_topic = {relative: [] for relative in OUTPUT_TOPICS}
    names = {output_topic(entry, relative): relative for relative in OUTPUT_TOPICS}
    for topic, data in messages:
        relative = names.get(topic)
        if relative is not None:
            by_topic[relative].append(bytes(data))
    decoded = {}
    for relative, raws in by_topic.items():
        if relative == 'output_joint_states':
            fields = [cdr.decode_joint_state(raw) for raw in raws]
            labels = [(f.frame_id, tuple(f.name), len(f.effort)) for f in fields]
            values = [(*f.position, *f.velocity, *f.effort) for f in fields]
            mask = [False, False, True]
        elif relative == 'cross_orientation':
            fields = [cdr.decode_quaternion_stamped(raw) for raw in raws]
            labels = [f.frame_id for f in fields]
            values = [(f.x, f.y, f.z, f.w) for f in fields]
            mask = [False] * 4
        else:
            fields = [cdr.decode_wrench_stamped(raw) for raw in raws]
            labels = [f.frame_id for f in fields]
            values = [(*f.force, *f.torque) for f in fields]
            mask = [True] * 6
        array = np.array(values, dtype=float).reshape(len(fields), -1)
        decoded[relative] = (np.array([_stamp(f) for f in fields], dtype=np.int64), labels,
                             array, np.array(mask[:array.shape[1]], dtype=bool))
    return decoded


@functools.lru_cache(maxsize=None)
def recorded(name):
    """
    Return the fixture's input and outputs as aligned arrays, one row per answered input.

    Keys: a, beta (rad), inertia (kg*m^2, (3,)), t (s from the first output), phi1 (rad),
    omega1 (rad/s, None without a velocity field), t1 (N*m), phi2, omega2, t2, quaternion
    (x, y, z, w), cross, input_shaft, output_shaft (torques, N*m, (n, 3)), input_t and
    input_phi (every input sample).
    """
    entry = ENTRIES[name]
    parameters = fixture_parameters(entry)
    messages = bag_messages(FIXTURES / entry['bag'])
    inputs = [cdr.decode_joint_state(bytes(m.data)) for m in messages
              if m.topic == entry['input_topic']]
    joint = parameters['input_joint']
    index = inputs[0].name.index(joint) if joint else 0
    input_stamps = np.array([_stamp(f) for f in inputs], dtype=np.int64)
    outputs = decode_outputs(pairs(messages), entry)
    stamps = outputs['output_joint_states'][0]
    rows = np.searchsorted(input_stamps, stamps)
    assert np.array_equal(input_stamps[rows], stamps), 'every output carries an input stamp'
    has_velocity = bool(inputs[0].velocity)
    state = outputs['output_joint_states'][2]
    t0 = input_stamps[0]
    return {
        'a': float(parameters['shaft_angle']),
        'beta': float(parameters['yoke_phase']),
        'inertia': np.array(parameters['cross_inertia'], dtype=float),
        't': (stamps - t0) * 1e-9,
        'phi1': np.array([inputs[k].position[index] for k in rows]),
        'omega1': (np.array([inputs[k].velocity[index] for k in rows]) if has_velocity
                   else None),
        't1': np.array([inputs[k].effort[index] for k in rows]),
        'phi2': state[:, 0], 'omega2': state[:, 1], 't2': state[:, 2],
        'quaternion': outputs['cross_orientation'][2],
        'cross': outputs['cross_wrench'][2][:, 3:],
        'input_shaft': outputs['input_shaft_wrench'][2][:, 3:],
        'output_shaft': outputs['output_shaft_wrench'][2][:, 3:],
        'input_t': (input_stamps - t0) * 1e-9,
        'input_phi': np.array([f.position[index] for f in inputs]),
    }
