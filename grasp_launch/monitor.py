"""The launcher's own /diagnostics status: each node's process, its exits and respawns.

A node that exited is not there to report itself, so the supervisor does: once a second (steady
clock) one DiagnosticStatus ``grasp_launch: processes (<its nodes>)`` with, per node, whether it runs (and
its pid), its exits, respawns and last exit code. ERROR while a node is down, WARN for
``RECENT_S`` after a respawn, else OK. The harness's episode record keeps the last of these
statuses, as it keeps every node's.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Sequence

from diagnostic_msgs.msg import DiagnosticStatus

from quadruped_grasp import names

STATUS_NAME = "grasp_launch: processes"
RECENT_S = 10.0


def launch_health(statuses: Sequence) -> tuple[bytes, str, dict[str, str]]:
    """(level, message, values) of the launcher's children (``Launcher.status()``)."""
    values: dict[str, str] = {}
    down, recent = [], []
    for c in statuses:
        if c.running:
            state = f"running (pid {c.pid})"
        elif c.respawn_in_s is not None:
            state = f"down: exited with code {c.last_exit_code}, respawn in {c.respawn_in_s:.1f} s"
        else:
            state = f"down: exited with code {c.last_exit_code}"
        values[c.name] = state
        values[f"{c.name}_exits"] = str(c.exits)
        values[f"{c.name}_respawns"] = str(c.respawns)
        if c.last_exit_code is not None:
            values[f"{c.name}_last_exit_code"] = str(c.last_exit_code)
        if not c.running:
            down.append(c.name)
        elif c.respawns and c.since_change_s <= RECENT_S:
            recent.append(c.name)
    if down:
        return DiagnosticStatus.ERROR, f"down: {', '.join(down)}", values
    if recent:
        return DiagnosticStatus.WARN, f"respawned: {', '.join(recent)}", values
    return DiagnosticStatus.OK, f"{len(statuses)} nodes running", values


class LaunchMonitor:
    """A small rclpy node of the launcher's, spun in a thread of its own."""

    def __init__(self, launcher) -> None:
        import rclpy
        from rclpy.clock import Clock, ClockType
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from quadruped_grasp.ros.guarded_node import GuardedNode

        self.launcher = launcher
        self.status_name = f"{STATUS_NAME} ({', '.join(c.name for c in launcher.specs)})"
        self.context = Context()
        # the launcher's own handlers forward the stop signals: rclpy must not take them
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = GuardedNode(f"grasp_launch_{os.getpid()}", context=self.context)
        self.node.create_timer(1.0, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)

    @classmethod
    def start(cls, launcher) -> LaunchMonitor:
        monitor = cls(launcher)
        monitor._thread.start()
        return monitor

    def _spin(self) -> None:
        while not self._stopping.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.1)

    def publish(self) -> None:
        level, message, values = launch_health(self.launcher.status())
        self.node.report(
            self.status_name,
            message,
            values,
            self.node.get_clock().now().to_msg(),
            level,
            hardware_id=names.ROBOT_HARDWARE_ID,
        )

    def stop(self) -> None:
        """One last status (every node stopped, so a listener sees the end), then down."""
        self._stopping.set()
        self._thread.join(timeout=2.0)
        self.publish()
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
