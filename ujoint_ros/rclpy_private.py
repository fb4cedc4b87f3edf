# SPDX-License-Identifier: Apache-2.0
"""
The private rclpy APIs of this package, in one place, each with its public fallback.

A new rclpy may change or drop any of them without notice; nothing else in the package touches
them. They were checked on :data:`CHECKED_ON` (``ros-jazzy-rclpy`` from PyPI, the same code as
ROS 2 Jazzy's rclpy 7.1). Each is used only when it is there and when
``UJOINT_RCLPY_PUBLIC`` (a comma-separated list of ``publish``, ``wait``, or ``all``) does not
ask for the public path; the benchmarks set that variable to measure one against the other.

- **publish**: ``Publisher.handle.publish_raw(bytes)``, the C binding that ``Publisher.publish``
  calls for serialized bytes (Jazzy's ``Publisher.publish`` takes ``bytes`` too) after a type
  check and a handle context of its own. Kept because it is measurably faster: the public call
  took 1.65-1.77 x as long (``benchmarks/private_rclpy.py``), the node's CPU 1.05 x (paired),
  figures in benchmarks/NOTES.md, 2026-12-22; the node publishes up to six outputs per input.
- **wait**: ``rclpy.impl.implementation_singleton.rclpy_implementation.WaitSet`` with the
  subscription handle's ``take_message``, which let :class:`ujoint_ros.input_thread.InputThread`
  wait on one subscription on a thread of its own. rclpy 7.1 has no public wait set; the public
  path is the executor (the subscription served by the node's ``SingleThreadedExecutor``, as a
  plain rclpy node does), which cost 2.1 x the node's CPU and 2.9 x the bare relay's (paired,
  NOTES.md, 2026-12-22).
"""

from importlib import metadata
import os
from typing import Any, Callable, cast, Mapping, Optional

#: rclpy versions (``ros-jazzy-rclpy`` distribution, else ``rclpy``) these APIs were checked on.
CHECKED_ON = ('7.1.6',)
#: Environment variable that selects the public path for some (or ``all``) of the uses.
PUBLIC_ENV = 'UJOINT_RCLPY_PUBLIC'
_USES = ('publish', 'wait')


def rclpy_version() -> Optional[str]:
    """Return the installed rclpy's version, or None if no distribution metadata names it."""
    for distribution in ('ros-jazzy-rclpy', 'rclpy'):
        try:
            return metadata.version(distribution)
        except metadata.PackageNotFoundError:
            continue
    return None


def public_requested(use: str, environ: Optional[Mapping[str, str]] = None) -> bool:
    """Return whether ``UJOINT_RCLPY_PUBLIC`` asks for the public path for ``use``."""
    if use not in _USES:
        raise ValueError(f'unknown use {use!r}; one of {_USES}')
    words = (environ if environ is not None else os.environ).get(PUBLIC_ENV, '')
    chosen = {word.strip() for word in words.split(',') if word.strip()}
    unknown = chosen - {*_USES, 'all'}
    if unknown:
        raise ValueError(f'{PUBLIC_ENV}={words!r}: unknown {sorted(unknown)}; '
                         f'use a comma-separated list of {", ".join(_USES)} or all')
    return use in chosen or 'all' in chosen


def bytes_publisher(publisher: Any,
                    environ: Optional[Mapping[str, str]] = None) -> Callable[[bytes], Any]:
    """
    Return a function that publishes serialized CDR bytes (``bytes``) on ``publisher``.

    The private ``publisher.handle.publish_raw`` when rclpy has it, else (or when the public
    path is asked for) ``publisher.publish``. The caller keeps ``publisher.handle`` in use
    while it calls the private one from another thread (``InputThread(keep_in_use=...)``).
    """
    if not public_requested('publish', environ):
        publish_raw = getattr(getattr(publisher, 'handle', None), 'publish_raw', None)
        if publish_raw is not None:
            return cast(Callable[[bytes], Any], publish_raw)
    return cast(Callable[[bytes], Any], publisher.publish)


def _private_wait_set() -> Any:
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation
    except ImportError:
        return None
    return getattr(rclpy_implementation, 'WaitSet', None)


def wait_set_class(environ: Optional[Mapping[str, str]] = None) -> Any:
    """
    Return rclpy's private ``WaitSet`` class, or None: then serve the subscription publicly.

    Its constructor is ``WaitSet(subscriptions, guard_conditions, timers, clients, services,
    events, context_handle)``, with ``clear_entities``, ``add_subscription``,
    ``add_guard_condition`` and ``wait(timeout_ns)``; a subscription handle then has
    ``take_message(msg_type, raw)``.
    """
    if public_requested('wait', environ):
        return None
    return _private_wait_set()
