# SPDX-License-Identifier: Apache-2.0
"""
The ``main`` of every node executable, in one place: help, signals, start, serve, tear down.

``ujoint_node``, ``ujoint_command``, ``ujoint_driveline_node`` and ``ujoint_drive`` each call
:func:`run_node` with their name, their ``--help`` text, how to make their node and how to
serve it. What it does, in order, and the exit codes every one of them has:

1. ``--help`` or ``-h`` anywhere (also after ``--ros-args``, where rcl would refuse it): print
   the help, exit 0, before ``rclpy.init``: no context, no DDS participant.
2. :class:`~ujoint_ros.stop_signals.StopSignals`, then ``rclpy.init`` without rclpy's signal
   handlers (the module ``ujoint_ros.stop_signals`` says why). A RuntimeError there is rcl
   refusing the arguments or a params file it cannot parse: one ``[ERROR] [name]: cannot
   start: ...`` line on stderr (rcl's words, which name the file, joined), exit 1.
3. Make the node and serve it until a stop is requested (SIGINT or SIGTERM: exit 0), the
   context is shut down (exit 0) or the node's own end. An error of ``startup_errors`` (a
   parameter the node cannot run with) is logged as ``cannot start: ...``, exit 1, with no
   traceback. A second signal before the teardown raises KeyboardInterrupt: exit 0.
4. :meth:`StopSignals.tear_down <ujoint_ros.stop_signals.StopSignals.tear_down>`, always: the
   node destroyed, then the context shut down; a second Ctrl-C (``ros2 launch`` forwards one)
   can no longer interrupt it.
"""

import sys
from typing import Any, Callable, Mapping, Optional, Sequence, Tuple, Type, TypeVar

from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from ujoint_ros.cli_args import error_reason, print_to_a_reader, wants_help
from ujoint_ros.input_thread import InputThread, spin as spin_with_input_thread, SPIN_BACKSTOP
from ujoint_ros.stop_signals import StopSignals

#: The node an executable makes and serves.
NodeType = TypeVar('NodeType', bound=Node)


def run_node(args: Optional[list[str]], name: str, help_text: Callable[[], str],
             make_node: Callable[[], NodeType],
             serve: Callable[[NodeType, Callable[[], bool]], None],
             startup_errors: Tuple[Type[Exception], ...] = ()) -> int:
    """
    Run one node executable (see the module's docstring); return its exit code, 0 or 1.

    ``args`` are the command line's (``sys.argv`` when None), ``name`` the node's name for the
    messages, ``help_text()`` what ``--help`` prints. ``make_node()`` is called once ROS is
    initialised; ``serve(node, stop_requested)`` then returns when ``stop_requested()`` is true
    (the node's executor is woken when it becomes so) or when the node is done. An exception of
    ``startup_errors`` out of either is a node that cannot start.
    """
    if wants_help(sys.argv if args is None else args):
        print_to_a_reader(help_text())
        return 0
    stop = StopSignals()
    node: Optional[NodeType] = None
    try:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except RuntimeError as error:   # rclpy's RCLError: a params file that rcl cannot parse
            # rcl's words span lines (its YAML parser's position, then its call stack)
            print(f'[ERROR] [{name}]: cannot start: {error_reason(error)}', file=sys.stderr)
            return 1
        node = make_node()
        stop.wake(node)
        serve(node, lambda: stop.requested)
    except startup_errors as error:
        rclpy.logging.get_logger(name).error(f'cannot start: {error}')
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):   # a second signal, or a shutdown
        pass
    finally:
        stop.tear_down(node)   # a second Ctrl-C (launch forwards it) cannot interrupt it
    return 0


def spin_until(node: Node, done: Callable[[], bool]) -> None:
    """
    Serve ``node`` on a ``SingleThreadedExecutor`` until ``done()`` or a shutdown.

    For a node without an input thread; the executor waits at most ``SPIN_BACKSTOP`` s at a
    time, and is shut down before this returns (its guard conditions go on this thread).
    """
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not done():
            executor.spin_once(timeout_sec=SPIN_BACKSTOP)
    finally:
        executor.shutdown()


def spin_with_input(node: Node, input_thread: InputThread,
                    stop_requested: Callable[[], bool]) -> None:
    """
    Serve ``node`` until a stop or a shutdown: ``input_thread`` takes inputs, an executor the rest.

    A ``SingleThreadedExecutor`` waits for parameter requests and timers (see
    :func:`ujoint_ros.input_thread.spin`, which also stops and joins the thread); it is shut
    down before this returns. If the input thread died of an exception, it is raised here.
    """
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        spin_with_input_thread(executor, input_thread, stop_requested)
    finally:
        executor.shutdown()   # its guard conditions go now, on this thread, not in a __del__


def check_parameter_change(values: Mapping[str, Any], parameters: Sequence[Any],
                           check: Callable[[dict[str, Any]], object]) -> Any:
    """
    Answer a node's on-set-parameters callback: accept the change only if the whole set is good.

    ``values`` are the node's current values by name, ``parameters`` the rclpy Parameters asked
    for (names the node does not hold are left to rclpy), ``check`` the node's check of a whole
    set, raising ValueError with the reason. Returns a ``SetParametersResult``: its ``reason``
    is the check's message, which ``ros2 param set`` prints.
    """
    candidate = dict(values)
    for parameter in parameters:
        if parameter.name in candidate:
            candidate[parameter.name] = parameter.value
    try:
        check(candidate)
    except ValueError as error:
        return SetParametersResult(successful=False, reason=str(error))
    return SetParametersResult(successful=True)
