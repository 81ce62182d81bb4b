"""Driving a node's every input with generated messages, in-process (issue 27).

``endpoints(node)`` lists every subscription, service and action server the node created (its
own and rclpy's parameter services): the fuzz covers what the node serves, not a list someone
wrote. Each generated message goes to the node's callback as the executor would call it
(through the node's guard; an action goal to the goal entry its execute callback calls). After each one:

- no exception reached the guard (``node.faults`` unchanged: the guard is the last line of
  defence, the fuzz proves it is never needed);
- whatever the node published is safe (``check_outputs``): finite, within the robot's joint
  and effort limits, unit quaternions;
- a valid message is still served (the node's ``Adapter.served``), within a few of them (a
  confirmed reset of time takes ``Timeline.confirm`` states).

``COUNTS`` gathers the examples run per node and endpoint; ``make fuzz`` prints them.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quadruped_grasp import names
from quadruped_grasp.robot_model import RobotModel

COUNTS: Counter = Counter()  # (node, endpoint) -> examples run
VALID_STEP = 0.005  # s between the valid states the harness feeds (the control period)


@dataclass(frozen=True)
class Endpoint:
    node: str
    kind: str  # "topic" | "service" | "action" | "frame" (gdc's matched colour, depth and info)
    name: str
    msg_type: type  # the message, or the service's request type
    call: Callable

    @property
    def key(self) -> str:
        return f"{self.kind} {self.name}"


# A managed node's lifecycle services, fuzzed after its other inputs (a change_state may leave
# it finalized, where it serves nothing) and in this order.
LIFECYCLE_SERVICES = (
    "get_state",
    "get_available_states",
    "get_available_transitions",
    "get_transition_graph",
    "change_state",
)


def _lifecycle_rank(ep: Endpoint) -> int:
    last = ep.name.rsplit("/", 1)[-1]
    return (
        1 + LIFECYCLE_SERVICES.index(last)
        if ep.kind == "service" and last in LIFECYCLE_SERVICES
        else 0
    )


def endpoints(node) -> list[Endpoint]:
    """Every subscription and service of ``node``, with how to call it; a managed node's
    lifecycle services last."""
    out = []
    for sub in node.subscriptions:
        out.append(Endpoint(node.get_name(), "topic", sub.topic_name, sub.msg_type, sub.callback))
    for srv in node.services:

        def call(request, srv=srv):
            response = srv.callback(request, srv.srv_type.Response())
            assert isinstance(response, srv.srv_type.Response), response
            return response

        out.append(Endpoint(node.get_name(), "service", srv.srv_name, srv.srv_type.Request, call))
    for action in getattr(node, "action_servers", ()):
        # a goal as its execute callback takes it in (the goal's tolerances then run at each
        # valid state the harness feeds), and the session's first report
        def start(goal, action=action):
            session = action.start(goal)
            if session is not None:  # None: it failed (the guard counted it)
                session.ending()
                session.feedback()

        out.append(Endpoint(node.get_name(), "action", action.name, action.action_type.Goal, start))
    return lifecycle_last(out)


def lifecycle_last(eps: list[Endpoint]) -> list[Endpoint]:
    """``eps`` with the lifecycle services last, in ``LIFECYCLE_SERVICES``' order."""
    return sorted(eps, key=_lifecycle_rank)


def back_to_active(node) -> bool:
    """A managed node brought back to active from the state a lifecycle request left it in, as
    its manager would (configure, activate); False once finalized (it cannot come back)."""
    if node.lifecycle_state == "unconfigured":
        node.trigger_configure()
    if node.lifecycle_state == "inactive":
        node.trigger_activate()
    return node.lifecycle_state == "active"


# --- what a node may send ------------------------------------------------------------------


@dataclass
class Outputs:
    """Everything the node published since ``clear()``, by topic."""

    sent: list[tuple[str, object]] = field(default_factory=list)

    def clear(self) -> None:
        self.sent.clear()


def capture(node, out: Outputs | None = None) -> Outputs:
    """Record every message ``node`` publishes (they still go out); again for a node that
    made new publishers (a managed node configured again), into the same ``out``."""
    out = Outputs() if out is None else out
    for pub in node.publishers:
        if getattr(pub, "_fuzz_captured", False):
            continue
        pub._fuzz_captured = True
        publish = pub.publish

        def recorded(msg, topic=pub.topic_name, publish=publish):
            out.sent.append((topic, msg))
            publish(msg)

        pub.publish = recorded
    return out


_ROBOT = RobotModel()
_ALL = _ROBOT.limits(names.ALL_JOINTS)
_LOWER = dict(zip(names.ALL_JOINTS, _ALL.lower, strict=True))
_UPPER = dict(zip(names.ALL_JOINTS, _ALL.upper, strict=True))
_EFFORT = dict(zip(names.ALL_JOINTS, _ALL.effort, strict=True))


def _finite(values) -> bool:
    return all(math.isfinite(float(v)) for v in values)


def check_outputs(outputs: Outputs, effort_limits: dict[str, float] | None = None) -> None:
    """Assert that nothing unsafe left the node."""
    from geometry_msgs.msg import PointStamped, PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage
    from trajectory_msgs.msg import JointTrajectory

    limits = effort_limits or _EFFORT
    for topic, msg in outputs.sent:
        if isinstance(msg, JointState):
            assert _finite(msg.position) and _finite(msg.velocity) and _finite(msg.effort), topic
            if topic.endswith(("effort_command", "drive_command")):
                for j, e in zip(msg.name, msg.effort, strict=True):
                    assert abs(e) <= limits[j] * (1 + 1e-9), f"{topic}: {j} effort {e}"
        elif isinstance(msg, JointTrajectory):
            for p in msg.points:
                assert _finite(p.positions) and _finite(p.velocities), topic
                t = p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                assert t >= 0.0, f"{topic}: time_from_start {t}"
                for j, q in zip(msg.joint_names, p.positions, strict=True):
                    if j == names.GRIPPER_JOINT:
                        continue  # the gripper's travel is clamped by its controller
                    assert _LOWER[j] - 1e-6 <= q <= _UPPER[j] + 1e-6, f"{topic}: {j} = {q}"
        elif hasattr(msg, "reference") and hasattr(msg, "feedback"):  # controller_state
            for point in (msg.reference, msg.feedback, msg.error, msg.output):
                assert _finite(point.positions) and _finite(point.velocities), topic
                assert _finite(point.effort), topic
        elif isinstance(msg, Twist):
            v = (
                msg.linear.x,
                msg.linear.y,
                msg.linear.z,
                msg.angular.x,
                msg.angular.y,
                msg.angular.z,
            )
            assert _finite(v) and max(abs(c) for c in v) <= 1.0, f"{topic}: {v}"
        elif isinstance(msg, PoseStamped):
            p, o = msg.pose.position, msg.pose.orientation
            assert _finite((p.x, p.y, p.z, o.x, o.y, o.z, o.w)), topic
            assert abs(math.hypot(o.x, o.y, o.z, o.w) - 1.0) < 1e-6, f"{topic}: quaternion {o}"
        elif isinstance(msg, PointStamped):
            assert _finite((msg.point.x, msg.point.y, msg.point.z)), topic
        elif isinstance(msg, TFMessage):
            for tf in msg.transforms:
                p, o = tf.transform.translation, tf.transform.rotation
                assert _finite((p.x, p.y, p.z, o.x, o.y, o.z, o.w)), topic
                assert abs(math.hypot(o.x, o.y, o.z, o.w) - 1.0) < 1e-6, f"{topic}: {o}"
        elif isinstance(msg, Odometry):
            o = msg.pose.pose.orientation
            assert _finite((*msg.pose.covariance, *msg.twist.covariance)), topic
            assert abs(math.hypot(o.x, o.y, o.z, o.w) - 1.0) < 1e-6, f"{topic}: {o}"


# --- valid inputs ----------------------------------------------------------------------------


def valid_state(t: float, joints=names.ALL_JOINTS, velocities: bool = True):
    """A standing robot's joint state stamped ``t`` (the bridge's layout)."""
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState

    from quadruped_grasp.standing import standing_joint_positions

    pose = standing_joint_positions()
    msg = JointState(name=list(joints), position=[pose[j] for j in joints])
    if velocities:
        msg.velocity = [0.0] * len(joints)
    msg.header.stamp = Time(sec=int(t), nanosec=int(round((t % 1.0) * 1e9)) % 10**9)
    return msg


def state_callback(node) -> Callable:
    """The node's own /joint_states callback (the first one: the controllers have two)."""
    for sub in node.subscriptions:
        if sub.topic_name.endswith("/" + names.JOINT_STATES):
            return sub.callback
    raise AssertionError(f"{node.get_name()} has no joint-state subscription")


@dataclass
class Clock:
    """The valid stream's time: one control period further each call."""

    t: float = 100.0

    def next(self) -> float:
        self.t += VALID_STEP
        return self.t


def stays_served(
    served: Callable[[float], bool], feed: Callable[[float], None], clock: Clock, tries: int = 5
) -> bool:
    """A valid input is served within ``tries`` of them (a confirmed reset of time needs 3)."""
    for _ in range(tries):
        t = clock.next()
        feed(t)
        if served(t):
            return True
    return False


def finite_array(values) -> bool:
    return bool(np.all(np.isfinite(np.asarray(values, dtype=float))))
