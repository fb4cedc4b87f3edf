# SPDX-License-Identifier: Apache-2.0
"""Helpers of the many-log tests (``-j``, ``--dask``): long logs written fast, outputs read."""

from mcap.reader import make_reader
import numpy as np
from ujoint_ros import cdr
from ujoint_ros.bag import BagWriter


def messages(path):
    """Return [(topic, log_time, publish_time, data)] of a file, CRCs checked, in file order."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        return [(c.topic, m.log_time, m.publish_time, m.data)
                for _, c, m in reader.iter_messages(log_time_order=False)]


def without_times(row):
    """Return a summary row without what differs between two runs (elapsed, output path)."""
    return {key: value for key, value in row.items() if key not in ('elapsed', 'output')}


def write_long_log(path, count):
    """Write a log of ``count`` 1 kHz JointStates with velocity and effort, in one call."""
    index = np.arange(count)
    stamps = 1_700_000_000 * 10**9 + index * 1_000_000
    datas = cdr.JointStateEncoder('', 'input_shaft').encode_many(
        stamps // 10**9, stamps % 10**9, np.mod(0.01 * index, 2 * np.pi) - np.pi,
        np.full(count, 10.0), np.full(count, 1.5))
    with BagWriter(path) as bag:
        channel = bag.add_topic('/input_joint_states', 'sensor_msgs/msg/JointState')
        bag.write_many([channel] * count, datas, stamps.tolist())
