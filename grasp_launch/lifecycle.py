"""The launcher's lifecycle manager: it brings the managed nodes (gdc, jtp) up, configure then
activate, through their ``change_state`` services, after every start and every respawn.

This is nav2's ``lifecycle_manager`` with ``autostart: true``, not an ``autostart`` parameter
of the nodes: a node that activates itself is not managed. A ROS user expects a managed node
to wait, unconfigured, for whoever manages it (nav2's servers, realsense-ros's lifecycle
build, launch_ros's ``LifecycleNode``), and ``ros2 lifecycle set /jtp deactivate`` to be
obeyed. ``grasp_launch --no-autostart`` leaves them unconfigured for the user to drive.

The manager asks each node for its state and sends the transitions from there to active, so
an answer lost on the way (a transition done, its reply lost) is repaired by asking again. A
transition the node refuses (configure failing: a model file it cannot read) ends the graph
with exit code 2, as a node that cannot start with its parameters does. A node that does not
answer within ``ANSWER_TIMEOUT_S`` (``CONFIGURE_TIMEOUT_S`` for a transition: gdc loads its
networks) is asked again.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Sequence

ANSWER_TIMEOUT_S = 5.0  # wall s for a get_state answer
CONFIGURE_TIMEOUT_S = 60.0  # wall s for a transition's answer (gdc loads its networks)
SILENT_WARNING_S = 30.0  # a node without lifecycle services this long after its start: said

# From each primary state, the transitions (lifecycle_msgs/Transition ids) to active.
CONFIGURE, ACTIVATE = 1, 3
TO_ACTIVE: dict[str, tuple[int, ...]] = {
    "unconfigured": (CONFIGURE, ACTIVATE),
    "inactive": (ACTIVATE,),
    "active": (),
}
TRANSITION_LABELS = {CONFIGURE: "configure", ACTIVATE: "activate"}
EXIT_REFUSED = 2  # the graph's exit code: as a node that cannot start with its parameters


def service_name(namespace: str | None, node: str, service: str) -> str:
    """A node's lifecycle service, e.g. ``/robot1/jtp/change_state``."""
    prefix = (namespace or "").rstrip("/")
    return f"{prefix}/{node}/{service}"


class LifecycleManager:
    """A small rclpy node of the launcher's, in a thread of its own (as ``LaunchMonitor``)."""

    def __init__(self, launcher, nodes: Sequence[str], namespace: str | None = None) -> None:
        import rclpy
        from lifecycle_msgs.srv import ChangeState, GetState
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions

        self.launcher = launcher
        self.context = Context()
        # the launcher's own handlers forward the stop signals: rclpy must not take them
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(f"grasp_launch_lifecycle_{os.getpid()}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clients = {
            name: (
                self.node.create_client(GetState, service_name(namespace, name, "get_state")),
                self.node.create_client(ChangeState, service_name(namespace, name, "change_state")),
            )
            for name in nodes
        }
        self.active: dict[str, int] = {}  # node -> the pid that was brought up
        self._warned: set[int] = set()  # pids said to have no lifecycle services yet
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @classmethod
    def start(cls, launcher, nodes: Sequence[str], namespace: str | None = None):
        manager = cls(launcher, nodes, namespace)
        manager._thread.start()
        return manager

    def stop(self) -> None:
        self._stopping.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    # --- the loop ---------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stopping.is_set() and self.context.ok():
            for child in self.launcher.status():
                if (
                    child.name in self.clients
                    and child.running
                    and self.active.get(child.name) != child.pid
                ):
                    self._bring_up(child.name, child.pid, child.since_change_s)
            self.executor.spin_once(timeout_sec=0.1)

    def _pid_of(self, name: str) -> int | None:
        for child in self.launcher.status():
            if child.name == name and child.running:
                return child.pid
        return None

    def _call(self, client, request, timeout_s: float, name: str, pid: int):
        """The answer, or None (no server yet, no answer in time, or the process went)."""
        if not client.service_is_ready():
            return None
        future = client.call_async(request)
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if self._stopping.is_set() or time.monotonic() > deadline or self._pid_of(name) != pid:
                client.remove_pending_request(future)
                return None
            self.executor.spin_once(timeout_sec=0.05)
        return future.result()

    def _bring_up(self, name: str, pid: int, up_for_s: float) -> None:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState, GetState

        get_state, change_state = self.clients[name]
        answer = self._call(get_state, GetState.Request(), ANSWER_TIMEOUT_S, name, pid)
        if answer is None:
            if up_for_s > SILENT_WARNING_S and pid not in self._warned:
                self._warned.add(pid)
                self.launcher.message(
                    f"{name} (pid {pid}) offers no {get_state.srv_name} after "
                    f"{SILENT_WARNING_S:.0f} s: still waiting to configure and activate it"
                )
            return
        state = answer.current_state.label
        if state not in TO_ACTIVE:  # finalized, or a transition under way: not ours to drive
            return
        for transition in TO_ACTIVE[state]:
            label = TRANSITION_LABELS[transition]
            request = ChangeState.Request(transition=Transition(id=transition))
            done = self._call(change_state, request, CONFIGURE_TIMEOUT_S, name, pid)
            if done is None:
                return  # asked again from its state on the next round
            if not done.success:
                self.active[name] = pid
                self.launcher.request_stop(
                    f"{name} refused to {label} (its log says why): the graph cannot run",
                    exit_code=EXIT_REFUSED,
                )
                return
        self.active[name] = pid
        self.launcher.message(f"{name} (pid {pid}) configured and active")
