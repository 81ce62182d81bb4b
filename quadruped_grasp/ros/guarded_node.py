"""``GuardedNode``: an rclpy Node whose every callback has a last line of defence.

Each subscription, service and timer callback the node creates (its own and rclpy's parameter
services) runs inside a guard. An exception that escapes the callback never reaches the
executor, which would end the node: it is logged once per callback with its traceback (later
ones throttled, without it), counted in ``faults`` (``quadruped_grasp.faults``), and the node is
sent to its safe state (``enter_safe_state``: the controllers hold, jtp stops the arm, gdc drops
the frame). A service answers with ``success = False`` and the error where its response has
those fields. The node then goes on serving. ``report`` publishes the node's /diagnostics
status with the fault counts; while a fault is recent its level is ERROR.

Shutdown is quiet: once the context is shut down no callback runs (a callback that starts
publishing on an invalid context would raise), and ``publish_if_ok`` publishes only while
the context is valid.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from quadruped_grasp import names
from quadruped_grasp.faults import CallbackFaults
from quadruped_grasp.ros.diagnostics import diagnostic_array
from quadruped_grasp.ros.qos import RELIABLE

FAULT_LOG_THROTTLE_S = 5.0


class GuardedNode(Node):
    def __init__(self, node_name: str, **kwargs) -> None:
        self.faults = CallbackFaults()
        super().__init__(node_name, **kwargs)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, RELIABLE)

    # --- the safe state (subclasses) -------------------------------------------------------
    def enter_safe_state(self, where: str) -> None:
        """Called after an unexpected exception in ``where``: stop what could be unsafe (the
        default: nothing to stop)."""

    # --- the guard -------------------------------------------------------------------------
    def guard(self, where: str, callback: Callable, default: Callable | None = None) -> Callable:
        """``callback`` behind the last line of defence; ``default(*args)`` gives the return
        value after a fault (a service's response)."""

        @functools.wraps(callback)
        def guarded(*args):
            if not self.context.ok():
                return default(*args) if default is not None else None  # shutting down
            try:
                return callback(*args)
            except Exception as exc:  # noqa: BLE001 - the last line of defence
                self._fault(where, exc)
                return default(*args) if default is not None else None

        return guarded  # its signature is the callback's (wraps): rclpy reads it

    def _fault(self, where: str, exc: Exception) -> None:
        if not self.context.ok():
            return  # shutting down: what fails now is the teardown's, not the robot's
        first = self.faults.record(where, exc)
        log = self.get_logger()
        if first:
            log.error(
                f"unexpected {type(exc).__name__} in {where} (the node goes on, in its safe "
                f"state): {exc}\n{self.faults.last_traceback}"
            )
        else:
            log.error(
                f"unexpected exception again: {self.faults.message()}",
                throttle_duration_sec=FAULT_LOG_THROTTLE_S,
            )
        try:
            self.enter_safe_state(where)
        except Exception as inner:  # noqa: BLE001 - the safe state must not end the node either
            self.faults.safe_state_failures += 1
            log.error(
                f"the safe state after a fault in {where} failed too: {inner!r}",
                throttle_duration_sec=FAULT_LOG_THROTTLE_S,
            )

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        return super().create_subscription(
            msg_type, topic, self.guard(f"subscription {topic}", callback), qos_profile, **kwargs
        )

    def create_service(self, srv_type, srv_name, callback, **kwargs):
        callback = _PARAMETER_CHECKS.get(srv_type, lambda cb: cb)(callback)
        return super().create_service(
            srv_type, srv_name, self.guard_service(srv_name, callback), **kwargs
        )

    def guard_service(self, srv_name: str, callback: Callable) -> Callable:
        """A service callback behind the guard: after a fault it answers ``success = False``."""
        return self.guard(f"service {srv_name}", callback, default=_failed_response)

    def create_timer(self, timer_period_sec, callback, *args, **kwargs):
        name = getattr(callback, "__name__", "timer")
        return super().create_timer(
            timer_period_sec, self.guard(f"timer {name}", callback), *args, **kwargs
        )

    # --- parameters ------------------------------------------------------------------------
    def set_parameters(self, parameter_list):
        results = super().set_parameters(parameter_list)
        return [self._why_refused(p, r) for p, r in zip(parameter_list, results, strict=False)]

    def set_parameters_atomically(self, parameter_list):
        result = super().set_parameters_atomically(parameter_list)
        read_only = [p for p in parameter_list if self._read_only(p.name)]
        return self._why_refused(read_only[0], result) if read_only else result

    def _read_only(self, name: str) -> bool:
        return self.has_parameter(name) and self.describe_parameter(name).read_only

    def _why_refused(self, parameter, result):
        """rclpy's refusal of a read-only parameter, with what its descriptor says of it (how
        to change it: ``additional_constraints``), as ``ros2 param set`` shows it."""
        if not result.successful and self._read_only(parameter.name):
            constraints = self.describe_parameter(parameter.name).additional_constraints
            if constraints:
                result.reason = f"{result.reason} {constraints}"
        return result

    # --- outputs ---------------------------------------------------------------------------
    def publish_if_ok(self, publisher, msg) -> bool:
        """Publish unless the context is shut down (then quietly nothing)."""
        if not self.context.ok():
            return False
        publisher.publish(msg)
        return True

    def report(
        self,
        status_name: str,
        message: str,
        values: Mapping[str, object],
        stamp,
        level: bytes = DiagnosticStatus.OK,
        hardware_id: str = names.ROBOT_HARDWARE_ID,
    ) -> None:
        """The node's /diagnostics status, with the callback faults: ERROR while one is recent."""
        values = {**values, **self.faults.values()}
        if self.faults.active:
            level, message = DiagnosticStatus.ERROR, f"{self.faults.message()}; {message}"
        self.publish_if_ok(
            self.diagnostics_pub,
            diagnostic_array(status_name, message, values, stamp, level, hardware_id),
        )


def _failed_response(request, response):
    """A service's answer after a fault in its callback."""
    if hasattr(response, "success"):
        response.success = False
    if hasattr(response, "message"):
        response.message = "internal error (logged; see /diagnostics)"
    return response


# --- rclpy's parameter services -----------------------------------------------------------------
# rclpy 7.1's SetParameters callbacks convert each rcl_interfaces/Parameter with
# Parameter.from_parameter_msg, which raises on legal messages it cannot convert (a type number
# that names no type; an empty byte_array_value, which it reads as bytes, not a list): a node
# would die of one set_parameters call. Such a parameter is refused with its reason here, the
# others go to rclpy as before.


def _parameter_problem(msg) -> str | None:
    from rclpy.parameter import Parameter

    try:
        Parameter.from_parameter_msg(msg)
    except (ValueError, TypeError) as exc:
        return f"parameter '{msg.name}': not a valid parameter value ({exc})"
    return None


def _checked_set_parameters(callback: Callable) -> Callable:
    from rcl_interfaces.msg import SetParametersResult
    from rcl_interfaces.srv import SetParameters

    def checked(request, response):
        problems = [_parameter_problem(p) for p in request.parameters]
        valid = [p for p, why in zip(request.parameters, problems, strict=True) if why is None]
        inner = callback(SetParameters.Request(parameters=valid), SetParameters.Response())
        results = iter(inner.results)
        response.results = [
            next(results) if why is None else SetParametersResult(successful=False, reason=why)
            for why in problems
        ]
        return response

    return checked


def _checked_set_parameters_atomically(callback: Callable) -> Callable:
    from rcl_interfaces.msg import SetParametersResult

    def checked(request, response):
        problems = [why for p in request.parameters if (why := _parameter_problem(p))]
        if problems:
            response.result = SetParametersResult(successful=False, reason="; ".join(problems))
            return response
        return callback(request, response)

    return checked


def _parameter_checks() -> dict:
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically

    return {
        SetParameters: _checked_set_parameters,
        SetParametersAtomically: _checked_set_parameters_atomically,
    }


_PARAMETER_CHECKS = _parameter_checks()
