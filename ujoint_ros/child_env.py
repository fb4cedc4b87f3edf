# SPDX-License-Identifier: Apache-2.0
"""
The environment of a ROS child process that the tools and the tests start.

Every such process (a node under test, a recorded fixture's node, a soak's or a benchmark's
subject) keeps DDS discovery on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, no
static peers), so that nothing it sends leaves loopback, runs on a domain of its caller's
choosing, and prints unbuffered, so its ``ready:`` line reaches whoever waits for it.
"""

import os


def keep_discovery_local(env):
    """Set ``env`` (a dict, or ``os.environ`` for this process) to discover on localhost only."""
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    return env


def child_environment(domain_id=None, base=None, source_tree=None):
    """
    Return a copy of ``base`` (default ``os.environ``) for a ROS child process.

    Discovery on localhost only and unbuffered output always; ``ROS_DOMAIN_ID`` set when
    ``domain_id`` is given; ``source_tree`` (a path) first on ``PYTHONPATH`` when given.
    """
    env = keep_discovery_local(dict(os.environ if base is None else base))
    env['PYTHONUNBUFFERED'] = '1'
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    if source_tree is not None:
        rest = [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p]
        env['PYTHONPATH'] = os.pathsep.join([str(source_tree)] + rest)
    return env
