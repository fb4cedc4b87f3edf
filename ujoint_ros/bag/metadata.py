# SPDX-License-Identifier: Apache-2.0
"""
What rosbag2 records beside the messages: offered QoS profiles and the bag metadata.

In the layout of Jazzy's rosbag2 (metadata version 9, QoS enums as strings), so that
``ros2 bag info`` and ``ros2 bag play`` read what :class:`ujoint_ros.bag.writer.BagWriter`
writes.
"""

import os
from typing import Any, Dict, Iterable, List, Optional, Protocol

from ujoint_ros.bag.storage import MESSAGE_ENCODING

# rosbag2's metadata format of Jazzy; version 9 stores QoS enums as strings.
METADATA_VERSION = 9
# Written into the rosbag2 metadata record; the distro whose messages this package targets.
ROS_DISTRO = os.environ.get('ROS_DISTRO') or 'jazzy'
# rmw's RMW_DURATION_INFINITE, which rosbag2 writes for unset deadlines and lifespans.
_INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}
RELIABILITIES = ('reliable', 'best_effort')

#: One offered QoS profile, as rosbag2 serializes it (a YAML mapping).
QosProfile = Dict[str, Any]


class RecordedTopic(Protocol):
    """What the bag metadata says of one topic written."""

    name: str
    msgtype: str
    qos: List[QosProfile]
    type_hash: str
    count: int


def qos_profile(reliability: str, depth: int) -> QosProfile:
    """Return one offered QoS profile as rosbag2 (metadata version 9) serializes it."""
    return {
        'history': 'keep_last',
        'depth': depth,
        'reliability': reliability,
        'durability': 'volatile',
        'deadline': dict(_INFINITE_DURATION),
        'lifespan': dict(_INFINITE_DURATION),
        'liveliness': 'automatic',
        'liveliness_lease_duration': dict(_INFINITE_DURATION),
        'avoid_ros_namespace_conventions': False,
    }


def qos_yaml(profiles: List[QosProfile]) -> str:
    """Emit QoS profiles as yaml-cpp's ``YAML::Dump`` does for rosbag2's channel metadata."""
    lines = []
    for profile in profiles:
        prefix = '- '
        for key, value in profile.items():
            if isinstance(value, dict):
                lines.append(f'{prefix}{key}:')
                lines.extend(f'    {k}: {v}' for k, v in value.items())
            else:
                text = ('true' if value else 'false') if isinstance(value, bool) else value
                lines.append(f'{prefix}{key}: {text}')
            prefix = '  '
    return '\n'.join(lines)


def bag_metadata(file_name: str, topics: Iterable[RecordedTopic], message_count: int,
                 start_time: Optional[int], end_time: Optional[int]) -> Dict[str, Any]:
    """
    Return the bag metadata in rosbag2's layout (``rosbag2_storage::BagMetadata``).

    Of a bag of one MCAP file ``file_name`` holding ``message_count`` messages whose log times
    (ns) run from ``start_time`` to ``end_time`` (None when there are none yet).
    """
    start = start_time if start_time is not None else 0
    duration = end_time - start if end_time is not None else 0
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': message_count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name,
                                'type': t.msgtype,
                                'serialization_format': MESSAGE_ENCODING,
                                'offered_qos_profiles': t.qos,
                                'type_description_hash': t.type_hash},
             'message_count': t.count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name,
                   'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration},
                   'message_count': message_count}],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }
