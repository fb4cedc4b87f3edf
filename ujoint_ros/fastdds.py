# SPDX-License-Identifier: Apache-2.0
"""
The Fast DDS profile that ``ujoint_node`` loads for its own process unless told otherwise.

Why: with Fast DDS's default ``nackSupressionDuration`` of 0 s, every sample a reliable writer
sends schedules an event at once on the participant's event thread (``dds.ev``), which wakes
and then waits for the writer's lock that the publishing thread still holds: a wake-up and a
lock hand-off per sample. ``config/fastdds_profile.xml`` sets 5 ms, so one event serves the
samples of 5 ms; at 1 kHz the node's CPU falls by about a sixth (see the README's Benchmarks).
What it costs: for 5 ms after a sample is sent, a NACK for it is ignored, and the reader asks
again after a later heartbeat of the writer, so a sample lost on the way is repaired later, not
never. Every ROS QoS (reliability, history, depth) still comes from the node's parameters.

Fast DDS reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` once, when the first participant is created,
for the whole process: so :func:`use_package_profile` must run before ``rclpy.init``, and only
in a process that holds this node alone (its ``main``). It steps aside, leaving Fast DDS to its
own configuration, whenever the user has chosen one: a profiles file in the environment or a
``DEFAULT_FASTRTPS_PROFILES.xml`` in the working directory, QoS taken from XML, another RMW,
or ``UJOINT_FASTDDS_PROFILE=off``.
"""

import os
from pathlib import Path

from ujoint_ros.parameters import config_path

#: Environment variable that turns the package's profile off (``off``, ``0``, ``false``, ``no``).
SWITCH = 'UJOINT_FASTDDS_PROFILE'
#: Where Fast DDS looks for a profiles file: Fast DDS 2 (Jazzy), and Fast DDS 3.
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
#: The files Fast DDS loads from the working directory by itself.
WORKING_DIRECTORY_FILES = ('DEFAULT_FASTRTPS_PROFILES.xml', 'DEFAULT_FASTDDS_PROFILES.xml')
_OFF = ('off', '0', 'false', 'no', 'none')


def use_package_profile(environ=None, working_directory=None):
    """
    Point Fast DDS at the package's profile in ``environ`` (``os.environ``) unless not wanted.

    Returns ``(path, why)``: the profile now in ``FASTRTPS_DEFAULT_PROFILES_FILE``, or None and
    the reason it was left alone, for the node to log once it has a logger.
    """
    environ = os.environ if environ is None else environ
    directory = Path.cwd() if working_directory is None else Path(working_directory)
    if environ.get(SWITCH, '').strip().lower() in _OFF:
        return None, f'{SWITCH}={environ[SWITCH]}'
    rmw = environ.get('RMW_IMPLEMENTATION', '')
    if rmw and not rmw.startswith('rmw_fastrtps'):
        return None, f'RMW_IMPLEMENTATION={rmw}'
    for variable in PROFILE_VARIABLES:
        if environ.get(variable):
            return None, f'{variable}={environ[variable]}'
    for name in WORKING_DIRECTORY_FILES:
        if (directory / name).is_file():
            return None, f'{name} in {directory}'
    if environ.get('RMW_FASTRTPS_USE_QOS_FROM_XML', '') == '1':
        return None, 'RMW_FASTRTPS_USE_QOS_FROM_XML=1'
    profile = config_path('fastdds_profile.xml')
    if not profile.is_file():
        return None, f'{profile} is missing'
    environ[PROFILE_VARIABLES[0]] = str(profile)
    return profile, None
