# SPDX-License-Identifier: Apache-2.0
"""
The installed executables' entry points (setup.py's console_scripts): import, then run ``main``.

Why not ``ujoint_ros.node:main`` itself: importing a node's module (rclpy, numpy, the ROS
messages) takes up to a second on a busy machine, before its ``main`` can take over SIGINT; a
Ctrl-C in that second (``ros2 launch`` started, then stopped at once) ended in a
KeyboardInterrupt traceback from deep inside an import, and ``ros2 launch`` reported the node
as died. Here such a Ctrl-C ends the executable quietly, with the exit code a Ctrl-C gives it
later: 0 for the nodes and the demo, 130 for the command lines. This module imports nothing
heavy, so the window left (Python's own start-up) is a few tens of milliseconds.

The command lines (``ujoint_plot``, ``ujoint_identify``, ``ujoint_driveline``) have no Ctrl-C
handling of their own; a Ctrl-C while they work also ends them with one line and 130 here
(``ujoint_replay`` handles its own: it prints the summary and exits 130).
"""

import importlib
import sys
from typing import Callable

#: Exit code of a command line stopped by Ctrl-C (128 + SIGINT), as a shell reports it.
EXIT_INTERRUPTED = 130


def _run_node(module_name: str) -> int:
    """Import ``module_name`` and run its ``main()``; 0 for a Ctrl-C during the import."""
    try:
        module = importlib.import_module(module_name)
    except KeyboardInterrupt:   # before the node's main could set its signal handlers
        return 0
    main: Callable[[], int] = module.main
    return main()


def _run_command_line(module_name: str, executable: str) -> int:
    """Import ``module_name`` and run its ``main()``; a Ctrl-C anywhere: one line, 130."""
    try:
        module = importlib.import_module(module_name)
        main: Callable[[], int] = module.main
        return main()
    except KeyboardInterrupt:
        print(f'{executable}: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED


def ujoint_node() -> int:
    """``ujoint_node``: the joint on live topics (:mod:`ujoint_ros.node`)."""
    return _run_node('ujoint_ros.node')


def ujoint_drive() -> int:
    """``ujoint_drive``: the simulated input shaft (:mod:`ujoint_ros.drive`)."""
    return _run_node('ujoint_ros.drive')


def ujoint_command() -> int:
    """``ujoint_command``: commands through the inverse (:mod:`ujoint_ros.command_node`)."""
    return _run_node('ujoint_ros.command_node')


def ujoint_driveline_node() -> int:
    """``ujoint_driveline_node``: the 3-D driveline live (:mod:`ujoint_ros.driveline_node`)."""
    return _run_node('ujoint_ros.driveline_node')


def ujoint_demo() -> int:
    """``ujoint_demo``: node and drive with a summary (:mod:`ujoint_ros.demo`)."""
    return _run_node('ujoint_ros.demo')


def ujoint_replay() -> int:
    """``ujoint_replay``: the node's work on recorded logs (:mod:`ujoint_ros.replay`)."""
    return _run_command_line('ujoint_ros.replay', 'ujoint_replay')


def ujoint_plot() -> int:
    """``ujoint_plot``: the plots of a log or a replay (:mod:`ujoint_ros.plot`)."""
    return _run_command_line('ujoint_ros.plot', 'ujoint_plot')


def ujoint_identify() -> int:
    """``ujoint_identify``: the joint's geometry from a log (:mod:`ujoint_ros.identify_cli`)."""
    return _run_command_line('ujoint_ros.identify_cli', 'ujoint_identify')


def ujoint_driveline() -> int:
    """``ujoint_driveline``: check and replay of a driveline (:mod:`ujoint_ros.driveline_cli`)."""
    return _run_command_line('ujoint_ros.driveline_cli', 'ujoint_driveline')
