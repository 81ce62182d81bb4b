"""Every input of every node, generated from its message type (issue 27; test/fuzz_harness.py).

Each node runs in-process; every subscription and service it created gets messages drawn by
``msg_strategies.message`` (any value the type allows, plus almost-right ones built from the
robot's names and clock). Nothing may reach the node's guard, nothing unsafe may leave it, and a
valid message is still served afterwards. ``make test`` runs the derandomised "ci" profile,
``make fuzz`` the long one and prints the examples run per input.
"""

from __future__ import annotations

from pathlib import Path

import fuzz_harness as fh
import pytest
from hypothesis import given
from hypothesis import strategies as st
from msg_strategies import camera_infos, images, message, stamps
from rclpy.context import Context
from rclpy.parameter import Parameter
from ros_helpers import active

from quadruped_grasp import names
from quadruped_grasp.params import load_parameters_file

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]


def config_overrides(node: str, **changes) -> list[Parameter]:
    flat = load_parameters_file(REPO / "config" / f"{node}.yaml", node)
    flat.pop("use_sim_time", None)  # no /clock here
    flat.update(changes)
    return [Parameter(k, value=v) for k, v in flat.items()]


class Adapter:
    """How to build one node, feed it a valid input and see that it was served."""

    name: str

    def make(self, context):
        raise NotImplementedError

    def feed(self, node, t: float) -> None:
        fh.state_callback(node)(fh.valid_state(t))

    def served(self, node, t: float) -> bool:
        raise NotImplementedError

    def after(self, node) -> bool:
        """After each generated message (the bridge steps its physics; a managed node is
        brought back to active); False when the node can no longer serve (finalized)."""
        return True

    def effort_limits(self, node) -> dict[str, float] | None:
        return None

    def extra_endpoints(self, node) -> list[fh.Endpoint]:
        return []


class ControllerAdapter(Adapter):
    def __init__(self, name: str, cls_path: str):
        self.name = name
        self.cls_path = cls_path

    def make(self, context):
        module, cls = self.cls_path.rsplit(".", 1)
        node_cls = getattr(__import__(module, fromlist=[cls]), cls)
        return node_cls(context=context, parameter_overrides=config_overrides(self.name))

    def served(self, node, t):
        return node.controller.last_time == pytest.approx(t, abs=1e-9)

    def effort_limits(self, node):
        return dict(zip(node.joints, node.controller.limits.effort, strict=True))


class ManagedAdapter(Adapter):
    """gdc and jtp: brought up as their launcher does; after a lifecycle request that left
    them elsewhere, brought back to active (and their new publishers watched too)."""

    def after(self, node) -> bool:
        up = fh.back_to_active(node)
        fh.capture(node, node._fuzz_outputs)
        return up


class JtpAdapter(ManagedAdapter):
    name = names.JTP_NODE

    def make(self, context):
        from jtp_planner.jtp_node import JtpNode

        return active(JtpNode(context=context, parameter_overrides=config_overrides(self.name)))

    def served(self, node, t):
        return node.planner.joints.stamp == pytest.approx(t, abs=1e-9)


class GdcAdapter(ManagedAdapter):
    name = names.GDC_NODE

    def make(self, context):
        from des_lgcnn_grasp.gdc_node import GdcNode

        return active(GdcNode(context=context, parameter_overrides=config_overrides(self.name)))

    def served(self, node, t):
        latest = node.controller.history.latest
        return latest is not None and latest[0] == pytest.approx(t, abs=1e-9)

    def extra_endpoints(self, node):
        """The three camera topics as one frame: colour, depth and info with one stamp, the
        way a driver sends them (random stamps alone rarely meet)."""
        color, depth, info = (
            next(s.callback for s in node.subscriptions if s.topic_name.endswith("/" + topic))
            for topic in (names.COLOR_IMAGE, names.DEPTH_IMAGE, names.COLOR_CAMERA_INFO)
        )

        def call(frame):
            c, d, i = frame
            for msg in (d, i, c):
                msg.header.stamp = c.header.stamp
            for cb, msg in ((depth, d), (info, i), (color, c)):
                cb(msg)

        frame_type = type("CameraFrame", (), {})
        return [fh.Endpoint(self.name, "frame", "camera (colour+depth+info)", frame_type, call)]


class BridgeAdapter(Adapter):
    name = names.SIM_BRIDGE_NODE

    def make(self, context):
        from sim_bridge.sim_bridge_node import SimBridgeNode

        node = SimBridgeNode(context=context, parameter_overrides=config_overrides(self.name))
        publish = node.joint_pub.publish

        def remember(msg):  # the newest state's stamp, as the controllers copy it
            self._stamp = msg.header.stamp
            publish(msg)

        node.joint_pub.publish = remember
        node.publish_state()
        return node

    def feed(self, node, t):
        """A valid leg command answering the newest state (the bridge's own stamp)."""
        from sensor_msgs.msg import JointState

        cb = next(
            s.callback
            for s in node.subscriptions
            if s.topic_name.endswith("/" + names.LEG_COMMANDS)
        )
        msg = JointState(name=list(names.LEG_JOINTS), effort=[0.0] * len(names.LEG_JOINTS))
        msg.header.stamp = self._stamp
        cb(msg)

    def served(self, node, t):
        cmd = node.sim.actuation.groups[names.LEG_CONTROLLER_NODE].command
        return cmd.received == node.sim.time

    def after(self, node):
        node.advance()
        assert fh.finite_array(node.sim.data.qpos) and fh.finite_array(node.sim.data.qvel)
        return True


class StatePublisherAdapter(Adapter):
    name = names.ROBOT_STATE_PUBLISHER_NODE

    def make(self, context):  # the ground truth's inputs too (off by default)
        from state_publisher.robot_state_publisher_node import RobotStatePublisherNode

        overrides = config_overrides(self.name, publish_ground_truth=True)
        return RobotStatePublisherNode(context=context, parameter_overrides=overrides)

    def served(self, node, t):
        return node.frames.last_stamp == pytest.approx(t, abs=1e-9)


ADAPTERS = {
    a.name: a
    for a in (
        BridgeAdapter(),
        ControllerAdapter(
            names.LEG_CONTROLLER_NODE, "leg_joint_controller.leg_controller_node.LegControllerNode"
        ),
        ControllerAdapter(
            names.ARM_CONTROLLER_NODE,
            "manipulator_joint_controller.arm_controller_node.ArmControllerNode",
        ),
        GdcAdapter(),
        JtpAdapter(),
        StatePublisherAdapter(),
    )
}


@pytest.fixture
def node_under_fuzz(request, ros_domain):
    adapter = ADAPTERS[request.param]
    context = Context()
    import rclpy

    rclpy.init(context=context, domain_id=ros_domain)
    node = adapter.make(context)
    try:
        yield adapter, node
    finally:
        node.destroy_node()
        context.try_shutdown()


def strategy_for(ep: fh.Endpoint):
    if ep.kind == "frame":
        return st.tuples(images(), images(), camera_infos())
    return message(ep.msg_type)


def fuzz(adapter: Adapter, node, ep: fh.Endpoint, clock: fh.Clock) -> None:
    outputs = fh.capture(node) if not hasattr(node, "_fuzz_outputs") else node._fuzz_outputs
    node._fuzz_outputs = outputs
    limits = adapter.effort_limits(node)

    @given(strategy_for(ep))
    def one(msg):
        fh.COUNTS[(adapter.name, ep.key)] += 1
        before = node.faults.total
        outputs.clear()
        ep.call(msg)
        serving = adapter.after(node)
        assert node.faults.total == before, node.faults.last_traceback
        fh.check_outputs(outputs, limits)
        outputs.clear()
        if not serving:
            return  # finalized by a lifecycle request: it serves nothing, by design
        assert fh.stays_served(
            lambda t: adapter.served(node, t), lambda t: adapter.feed(node, t), clock
        ), f"{adapter.name} no longer serves a valid input after {ep.key}"
        fh.check_outputs(outputs, limits)

    one()


@pytest.mark.parametrize("node_under_fuzz", list(ADAPTERS), indirect=True)
def test_every_input_of_the_node_survives_generated_messages(node_under_fuzz):
    adapter, node = node_under_fuzz
    clock = fh.Clock()
    assert fh.stays_served(
        lambda t: adapter.served(node, t), lambda t: adapter.feed(node, t), clock
    )
    eps = fh.lifecycle_last(fh.endpoints(node) + adapter.extra_endpoints(node))
    assert {e.kind for e in eps} >= {"topic", "service"}
    failed = {}
    for ep in eps:  # each input on its own: one that fails does not hide the next
        try:
            fuzz(adapter, node, ep, clock)
        except Exception as exc:  # noqa: BLE001 - reported below, all together
            failed[ep.key] = exc
    assert not failed, "\n\n".join(f"{k}: {type(e).__name__}: {e}" for k, e in failed.items())
    assert node.faults.total == 0
    ran = {k for (n, k) in fh.COUNTS if n == adapter.name}
    assert ran == {e.key for e in eps}, "an input of the node was not fuzzed"


def test_stamps_strategy_reaches_every_verdict_of_the_timeline():
    """The generated stamps are not all on time: they cover late, ahead, and invalid."""
    from hypothesis import find

    from quadruped_grasp.ros.stamps import stamp_seconds
    from quadruped_grasp.timeline import Stamp, Timeline

    def verdict(stamp):
        tl = Timeline()
        tl.observe(fh.Clock().t)
        return tl.observe(stamp_seconds(stamp))

    for wanted in (Stamp.ON_TIME, Stamp.OLD, Stamp.AHEAD):
        find(stamps(), lambda s, w=wanted: verdict(s) is w)
