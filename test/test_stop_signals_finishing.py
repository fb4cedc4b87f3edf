# SPDX-License-Identifier: Apache-2.0
"""
A second signal once the stop is finishing is only noted (issue 28).

Under ``ros2 launch`` one Ctrl-C reaches each node twice (the terminal's, and launch's
forwarded one); the second used to raise KeyboardInterrupt out of ``destroy_node``.
``test_ros2_launch.py`` sees it end to end; this is the unit.
"""

import signal

from ujoint_ros.stop_signals import StopSignals


def test_signals_after_finishing_raise_nothing():
    stop = StopSignals()
    try:
        signal.raise_signal(signal.SIGINT)
        stop.finishing()
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGTERM)
        assert stop.requested
    finally:
        stop.close()
