"""The one `main()` idiom for every node (ros2/demos' talker): init, spin, clean shutdown on Ctrl-C.

Nodes spin on rclpy's ``EventsExecutor`` (C++): the Python ``SingleThreadedExecutor`` rebuilds
its wait set for every callback, which at 200 Hz of joint states cost a controller about a third
of its CPU. ``QUADRUPED_GRASP_EXECUTOR=single`` selects the Python one (to compare, or where the
events executor misbehaves). The events executor does not run timers on ROS time under
``use_sim_time`` correctly, so no node keeps one: planning ticks follow the joint-state stamps
and the periodic reports use the steady clock.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from quadruped_grasp.ros.managed_node import ManagedNode
from quadruped_grasp.ros.params import unknown_overrides
from quadruped_grasp.signals import unblock_stop_signals

EXECUTOR_ENV = "QUADRUPED_GRASP_EXECUTOR"

# A quiet stop: SIGINT and SIGTERM only set this; the spin loops see it between callbacks, then
# the node is destroyed and the context shut down. (rclpy's own handlers let Python raise
# KeyboardInterrupt wherever the main thread was, in the middle of a callback's publish, and
# shut the context down under callbacks still running: "publisher's context is invalid".)
_stop = threading.Event()


def running(context: Context | None = None) -> bool:
    """The process should go on: its context is valid and no stop signal came."""
    return not _stop.is_set() and rclpy.ok(context=context)


def _install_stop_handlers() -> None:
    def request_stop(_signum, _frame) -> None:
        _stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, request_stop)


def make_executor(context: Context | None = None):
    """The executor every node spins on (see the module docstring)."""
    kind = os.environ.get(EXECUTOR_ENV, "events")
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    if kind != "events":
        raise ValueError(f"{EXECUTOR_ENV} must be 'events' or 'single', got {kind!r}")
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


def spin(node: Node) -> None:
    """Spin ``node`` on :func:`make_executor`'s executor until the context shuts down.

    ``spin_once`` in a loop, not ``spin()``: rclpy 7.1's EventsExecutor.spin() never serves a
    service request (the e-stop), while spin_once does."""
    executor = make_executor(node.context)
    executor.add_node(node)
    try:
        while running(node.context):
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()


def spin_node(
    factory: Callable[[], Node],
    args: list[str] | None = None,
    run: Callable[[Node], None] | None = None,
) -> None:
    """Create the node with ``factory`` and spin it (or ``run(node)``, a node's own loop, e.g.
    the simulator's stepping, which checks :func:`running`) until SIGINT, SIGTERM or an
    external shutdown; then destroy it and shut down, quietly (no callback runs on a context
    that is going away).

    A managed node (``ManagedNode``) goes through its shutdown transition before it is
    destroyed. A ValueError raised while the node is built (a bad parameter), or a parameter override the
    node does not declare (a misspelled ``-p`` name), is logged as fatal and ends the process
    with exit code 2 instead of a traceback or silence. A RuntimeError from the executor after
    the context was shut down (SIGINT landing while a message is taken) is a clean stop too.
    """
    unblock_stop_signals()  # a node must stop on SIGINT whatever mask its parent had
    _install_stop_handlers()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        built = factory()
        unknown = unknown_overrides(built)
        if unknown:
            name = built.get_name()
            built.destroy_node()
            raise ValueError(
                f"unknown parameter(s) {unknown} for node '{name}' "
                "(docs/parameters.md lists each node's)"
            )
        node = built
        (run or spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
    except ValueError as exc:
        if node is not None:
            raise
        rclpy.logging.get_logger("quadruped_grasp").fatal(f"cannot start: {exc}")
        raise SystemExit(2) from None
    finally:
        if node is not None:
            if isinstance(node, ManagedNode) and node.context.ok():
                node.shutdown_transition()  # a managed node leaves the robot as deactivate does
            node.destroy_node()
        rclpy.try_shutdown()
