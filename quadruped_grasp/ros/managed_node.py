"""``ManagedNode``: a ``GuardedNode`` with ROS 2's node lifecycle (``rclpy.lifecycle``).

gdc and jtp are managed nodes, as nav2's servers and realsense-ros's lifecycle build are: they
start *unconfigured*, serving only their parameters, the lifecycle services
(``~/change_state``, ``~/get_state``, ...) and /diagnostics, and a manager (grasp_launch, the
launch file's autostart) moves them on. Each transition calls one hook of the subclass:

====================  ==========  =========================================================
transition            hook        what it does
====================  ==========  =========================================================
configure             ``load``    read the models, create the (lifecycle) publishers
activate              ``start``   publishers enabled, then the subscriptions created
deactivate            ``stop``    the node's safe stop (publishers still on), subscriptions
                                  destroyed, publishers disabled
cleanup               ``release`` the models dropped, publishers and services destroyed
shutdown (any state)  the above   ``stop`` if active, ``release`` if configured
====================  ==========  =========================================================

rclpy has no managed subscriptions: the subscriptions of ``subscribe`` exist only while the
node is active, so an inactive node is not matched on its inputs (a lockstep simulator, which
waits for its readers, does not start time for it). Services created with
``create_configured_service`` exist while configured; the subclass refuses their requests
while inactive, as nav2's inactive action servers refuse goals.

Every transition runs behind the guard: an exception is a fault (logged, counted, the safe
state) and the transition's ERROR, after which ``on_error`` releases what was loaded and the
node is unconfigured again. The lifecycle services run behind it too, and a ``change_state``
that names a transition the current state does not have is answered ``success = False``
(rclpy itself would raise in the executor and end the node).
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn
from rclpy.lifecycle.publisher import LifecyclePublisher

from quadruped_grasp.ros.guarded_node import GuardedNode

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR


class ManagedNode(LifecycleNodeMixin, GuardedNode):
    def __init__(self, node_name: str, **kwargs) -> None:
        GuardedNode.__init__(self, node_name, **kwargs)
        LifecycleNodeMixin.__init__(self)
        self._callbacks = {
            state: self._guarded_transition(callback) for state, callback in self._callbacks.items()
        }
        change_state = self._service_change_state
        change_state.callback = self._checked_change_state(change_state.callback)
        for service in (
            change_state,
            self._service_get_state,
            self._service_get_available_states,
            self._service_get_available_transitions,
            self._service_get_transition_graph,
        ):
            service.callback = self.guard_service(service.srv_name, service.callback)
        self._started = False
        self._active_subscriptions: list = []
        self._configured_services: list = []

    # --- the subclass's hooks ---------------------------------------------------------------
    def load(self) -> str | None:
        """configure: read what the node works with; a reason when it cannot (the transition
        fails and the node stays unconfigured), else None."""
        return None

    def start(self) -> None:
        """activate: the publishers are enabled; create the subscriptions (``subscribe``)."""

    def stop(self) -> None:
        """deactivate (and shutdown while active): leave the robot safe; publishers still on."""

    def release(self) -> None:
        """cleanup (and shutdown, error): drop what ``load`` read; may run after a partial load."""

    # --- state ------------------------------------------------------------------------------
    @property
    def lifecycle_state(self) -> str:
        """The current state's label: unconfigured, inactive, active, finalized (or a
        transition's, while one runs)."""
        return self._state_machine.current_state[1]

    @property
    def is_active(self) -> bool:
        return self._started

    def available_transition_ids(self) -> set[int]:
        return {t[0] for t in self._state_machine.available_transitions}

    # --- what exists only in some states ----------------------------------------------------
    def subscribe(self, msg_type, topic: str, callback: Callable, qos_profile):
        """A subscription that exists while the node is active (created in ``start``); a
        message the executor took before a deactivate is dropped, not read."""

        def while_active(msg) -> None:
            if self._started:
                callback(msg)

        sub = self.create_subscription(msg_type, topic, while_active, qos_profile)
        self._active_subscriptions.append(sub)
        return sub

    def create_configured_service(self, srv_type, srv_name: str, callback: Callable):
        """A service that exists while the node is configured (created in ``load``)."""
        srv = self.create_service(srv_type, srv_name, callback)
        self._configured_services.append(srv)
        return srv

    # --- transitions ------------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        reason = self.load()
        if reason is not None:
            self.get_logger().error(f"configure failed: {reason}")
            self._release_all()
            return FAILURE
        return super().on_configure(state)

    def on_activate(self, state) -> TransitionCallbackReturn:
        result = super().on_activate(state)  # the lifecycle publishers on
        if result == SUCCESS:
            self._started = True
            self.start()
        return result

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._stop_all(state)
        return SUCCESS

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._release_all()
        return SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self._stop_all(state)
        self._release_all()
        return SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        """After a transition's ERROR: down to unconfigured, releasing what was there."""
        self._stop_all(state)
        self._release_all()
        return SUCCESS

    def _stop_all(self, state) -> None:
        if self._started:
            self._started = False
            self.stop()
        for sub in self._active_subscriptions:
            self.destroy_subscription(sub)
        self._active_subscriptions.clear()
        super().on_deactivate(state)  # the lifecycle publishers off

    def _release_all(self) -> None:
        self.release()
        for entity in list(self._managed_entities):
            if isinstance(entity, LifecyclePublisher):
                self.destroy_lifecycle_publisher(entity)
        for srv in self._configured_services:
            self.destroy_service(srv)
        self._configured_services.clear()

    def shutdown_transition(self) -> None:
        """The shutdown transition from whatever primary state the node is in (the process is
        stopping: the node leaves the robot as ``stop`` does); nothing once finalized."""
        if self.lifecycle_state in ("unconfigured", "inactive", "active"):
            self.trigger_shutdown()

    # --- the guard --------------------------------------------------------------------------
    def _guarded_transition(self, callback: Callable) -> Callable:
        where = f"transition {callback.__name__}"

        def guarded(state):
            try:
                return callback(state)
            except Exception as exc:  # noqa: BLE001 - the last line of defence
                self._fault(where, exc)
                return ERROR

        return guarded

    def _checked_change_state(self, change_state: Callable) -> Callable:
        def checked(request, response):
            transition = request.transition
            if not transition.label and transition.id not in self.available_transition_ids():
                response.success = False  # rclpy would raise: no such transition from here
                return response
            return change_state(request, response)

        return checked
