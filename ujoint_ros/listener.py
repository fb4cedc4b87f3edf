# SPDX-License-Identifier: Apache-2.0
"""
A small rclpy node of its own, for the programs that talk to ``ujoint_node`` from outside it.

The tests' probe (``test/dds.py``), the fixture recorder (``tools/record_fixtures.py``), the
soak (``tools/soak.py``) and the benchmark driver (``benchmarks/driver.py``) each need the
same few things: a node in a context of its own on a given ROS domain (so that several share
a process without sharing a graph), subscriptions that keep what they receive, publishers,
spinning for a while or until something holds, waiting until both ends of a topic have
matched, and a clean close. It lives in the package (not beside the tools) because the demo,
an installed executable, is one of its users.

Why a wait for both ends and then a pause: a writer sees a reader a moment before the reader
accepts the writer, and what is published in that moment is lost even with reliable QoS; a
busy machine makes the moment longer.
"""

import time
from typing import Any, Callable, List, Optional, Sequence, Tuple, Type

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy


def reliable_qos(depth: int) -> QoSProfile:
    """Return a reliable, volatile, keep-last QoS profile of history ``depth`` (messages)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE)


#: A reader deep enough that the listener, not a full queue, decides what it keeps.
RELIABLE_DEEP = reliable_qos(5000)


class Listener:
    """
    An rclpy node in a context of its own on ``domain_id``, with the executor that spins it.

    ``domain_id`` None is ROS_DOMAIN_ID's (0 without it), as for ``rclpy.init``;
    ``executor_class`` is any rclpy executor taking ``context=`` (default
    ``SingleThreadedExecutor``); ``args`` goes to ``rclpy.init`` (``[]``: ignore
    ``sys.argv``'s ``--ros-args``). Usable as a context manager, which closes it.
    """

    def __init__(self, domain_id: Optional[int], name: str,
                 executor_class: Type[Any] = SingleThreadedExecutor,
                 args: Optional[List[str]] = None) -> None:
        self.context = rclpy.Context()
        rclpy.init(args=args, context=self.context, domain_id=domain_id)
        try:
            self.node = rclpy.create_node(name, context=self.context)
            self.executor = executor_class(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise

    def subscribe(self, msg_type: Any, topic: str, callback: Callable[[Any], None],
                  qos: QoSProfile = RELIABLE_DEEP, raw: bool = False) -> Any:
        """Return a subscription on ``topic`` calling ``callback`` (with bytes when ``raw``)."""
        return self.node.create_subscription(msg_type, topic, callback, qos, raw=raw)

    def collect(self, msg_type: Any, topic: str, qos: QoSProfile = RELIABLE_DEEP,
                raw: bool = False) -> List[Any]:
        """Subscribe to ``topic`` and return the list its messages (or bytes) are appended to."""
        received: List[Any] = []
        self.subscribe(msg_type, topic, received.append, qos, raw)
        return received

    def publisher(self, msg_type: Any, topic: str, qos: QoSProfile = RELIABLE_DEEP) -> Any:
        """Return a publisher on ``topic``."""
        return self.node.create_publisher(msg_type, topic, qos)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` (s)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))

    def spin_until(self, predicate: Callable[[], Any], timeout: float = 10.0) -> Any:
        """Process callbacks until ``predicate()`` holds or ``timeout`` (s) passes; return it."""
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def wait_for_match(self, publishers: Sequence[Tuple[Any, int]] = (),
                       subscriptions: Sequence[Tuple[Any, int]] = (), timeout: float = 20.0,
                       settle: float = 0.5) -> bool:
        """
        Wait until each publisher has a subscriber and each subscription a publisher.

        ``publishers`` and ``subscriptions`` are sequences of ``(entity, count)`` pairs: the
        least number of matches each needs. Once all are matched, callbacks are processed for
        ``settle`` s more, so that the far sides accept the matches too. Returns whether they
        matched within ``timeout`` s (the caller says what it waited for).
        """
        def matched() -> bool:
            return (all(p.get_subscription_count() >= n for p, n in publishers)
                    and all(s.get_publisher_count() >= n for s, n in subscriptions))

        if not self.spin_until(matched, timeout):
            return False
        self.spin_for(settle)
        return True

    def close(self, timeout_sec: Optional[float] = None) -> None:
        """Stop the executor (waiting up to ``timeout_sec``), destroy the node, end the context."""
        self.executor.shutdown(timeout_sec=timeout_sec)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> 'Listener':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
