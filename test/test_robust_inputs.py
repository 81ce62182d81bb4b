"""Issue 27's defects, each through the live nodes (in-process, over DDS where it matters):
the e-stop engaged and released many times, position-only joint states, a state that names no
known joint, another clock's stamp, an exception inside any callback."""

from __future__ import annotations

import math
from pathlib import Path

import fuzz_harness as fh
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import active, spin_until
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from quadruped_grasp import names
from quadruped_grasp.params import load_parameters_file
from quadruped_grasp.ros.qos import RELIABLE

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]


def overrides(node: str, **changes) -> list[Parameter]:
    flat = load_parameters_file(REPO / "config" / f"{node}.yaml", node)
    flat.pop("use_sim_time", None)
    flat.update(changes)
    return [Parameter(k, value=v) for k, v in flat.items()]


def leg_node(context, **changes):
    from leg_joint_controller.leg_controller_node import LegControllerNode

    return LegControllerNode(
        context=context, parameter_overrides=overrides(names.LEG_CONTROLLER_NODE, **changes)
    )


def arm_node(context, **changes):
    from manipulator_joint_controller.arm_controller_node import ArmControllerNode

    return ArmControllerNode(
        context=context, parameter_overrides=overrides(names.ARM_CONTROLLER_NODE, **changes)
    )


def jtp_node(context):
    from jtp_planner.jtp_node import JtpNode

    return active(JtpNode(context=context, parameter_overrides=overrides(names.JTP_NODE)))


def gdc_node(context):
    from des_lgcnn_grasp.gdc_node import GdcNode

    return active(GdcNode(context=context, parameter_overrides=overrides(names.GDC_NODE)))


def test_the_estop_engages_and_releases_many_times_through_the_running_nodes(rclpy_context):
    """The operator's most routine action: /estop true, false, true, ... jtp answers each call,
    the controllers follow each one, and every node is still alive and fault-free."""
    leg, arm, jtp = leg_node(rclpy_context), arm_node(rclpy_context), jtp_node(rclpy_context)
    probe = Node("estop_operator", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (leg, arm, jtp, probe):
        executor.add_node(n)
    client = probe.create_client(SetBool, names.ESTOP)
    try:
        assert spin_until(
            probe,
            executor,
            lambda: (
                client.service_is_ready()
                and all(c.service_is_ready() for c in jtp._estop_clients.values())
            ),
            10,
        )
        for k in range(6):
            engage = k % 2 == 0
            future = client.call_async(SetBool.Request(data=engage))
            assert spin_until(probe, executor, future.done, 10), f"call {k} not answered"
            assert future.result().success, future.result().message
            assert spin_until(
                probe,
                executor,
                lambda e=engage: (
                    leg.controller.estop_engaged is e and arm.controller.estop_engaged is e
                ),
                10,
            )
            assert jtp.estop_engaged is engage
            assert spin_until(probe, executor, lambda: all(jtp.estop_confirmed.values()), 10)
        assert [n.faults.total for n in (leg, arm, jtp)] == [0, 0, 0]
    finally:
        executor.shutdown()
        for n in (leg, arm, jtp, probe):
            n.destroy_node()


def test_position_only_joint_states_are_served_by_both_controllers(rclpy_context):
    """joint_state_publisher and many drivers send positions only: each state gets a command,
    controller_state carries the controller's velocity estimate, nothing is subtracted as None."""
    leg = leg_node(rclpy_context, state_publish_rate=50.0)
    arm = arm_node(rclpy_context, state_publish_rate=50.0)
    feedback = []
    arm.create_subscription(
        JointState,
        f"{names.ARM_CONTROLLER_NODE}/{names.CONTROLLER_STATE}/feedback",
        feedback.append,
        RELIABLE,
    )
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (leg, arm):
        executor.add_node(n)
    try:
        for k in range(20):  # 20 position-only states at 20 Hz of stamps
            t = 1.0 + 0.05 * k
            msg = fh.valid_state(t, velocities=False)
            msg.position = [q + 0.001 * k for q in msg.position]  # moving: a real estimate
            for node in (leg, arm):
                fh.state_callback(node)(msg)
            executor.spin_once(timeout_sec=0.0)
        assert leg.published_commands == 20 and arm.published_commands == 20
        assert spin_until(arm, executor, lambda: len(feedback) >= 10, 5)
        v = np.array([m.velocity for m in feedback[1:]])
        assert np.all(np.isfinite(v)) and np.allclose(v, 0.001 / 0.05)  # estimated
        assert [n.faults.total for n in (leg, arm)] == [0, 0]
    finally:
        executor.shutdown()
        leg.destroy_node()
        arm.destroy_node()


def test_a_selector_that_requires_no_joint_reads_a_state_of_unknown_joints():
    """jtp's selector requires no joint: 18 unknown names give an empty reading, not an
    IndexError."""
    from quadruped_grasp.joint_states import JointStateSelector, MeasuredState

    select = JointStateSelector((), names.ALL_JOINTS)
    state = select([f"unknown_{k}" for k in range(18)], [0.0] * 18, [])
    assert isinstance(state, MeasuredState)
    assert state.positions.size == 0 and state.all_positions == {}
    state = select(list(names.ARM_JOINTS), [0.1] * 5, [])
    assert state.all_positions == {j: 0.1 for j in names.ARM_JOINTS}


def test_a_state_of_unknown_joints_is_harmless_to_jtp(rclpy_context):
    jtp = jtp_node(rclpy_context)
    try:
        fh.state_callback(jtp)(fh.valid_state(1.0))
        msg = JointState(name=[f"unknown_{k}" for k in range(18)], position=[0.0] * 18)
        msg.header.stamp = fh.valid_state(1.005).header.stamp
        fh.state_callback(jtp)(msg)
        fh.state_callback(jtp)(fh.valid_state(1.01))
        assert jtp.faults.total == 0 and jtp.planner.joints.stamp == pytest.approx(1.01)
    finally:
        jtp.destroy_node()


def test_another_clocks_stamp_is_dropped_and_resets_no_node(rclpy_context):
    """A state stamped with the wall clock while the graph runs on sim time (and one stamped
    1 s after the epoch): counted, ignored; jtp stays where it was, gdc keeps its gate, the
    controllers keep their trajectory, the odometry its estimate."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from quadruped_grasp.ros.stamps import duration_msg

    nodes = {
        "leg": leg_node(rclpy_context),
        "arm": arm_node(rclpy_context),
        "jtp": jtp_node(rclpy_context),
        "gdc": gdc_node(rclpy_context),
    }
    try:
        t = 10.0
        for _ in range(5):
            t += 0.005
            for n in nodes.values():
                fh.state_callback(n)(fh.valid_state(t))
        arm = nodes["arm"]
        traj = JointTrajectory(joint_names=["arm_joint_1"])
        traj.points.append(JointTrajectoryPoint(positions=[0.2], time_from_start=duration_msg(5.0)))
        assert arm.apply_trajectory(traj) is None
        fh.state_callback(arm)(fh.valid_state(t + 0.005))
        assert arm.controller.trajectory_active
        for foreign in (1.8e9, 1.0):  # the wall clock; just after the epoch
            for n in nodes.values():
                fh.state_callback(n)(fh.valid_state(foreign))
            for _ in range(4):
                t += 0.005
                for n in nodes.values():
                    fh.state_callback(n)(fh.valid_state(t))
        jtp, gdc = nodes["jtp"], nodes["gdc"]
        assert jtp.planner.stats.time_resets == 0 and jtp.planner.stats.old_joint_states == 2
        assert jtp.planner.joints.stamp == pytest.approx(t)
        assert (
            gdc.controller.counters["time_resets"] == 0
            and gdc.controller.counters["old_joint_states"] == 2
        )
        for c in (nodes["leg"], arm):
            assert c.counters.time_resets == 0 and c.counters.old_states == 2
        assert arm.controller.trajectory_active  # not aborted by a "reset"
        assert nodes["leg"].odometry.timeline.resets == 0
        assert all(n.faults.total == 0 for n in nodes.values())
    finally:
        for n in nodes.values():
            n.destroy_node()


# --- the last line of defence ---------------------------------------------------------------


class Injected(RuntimeError):
    """The fault a test puts into a callback."""


def _diagnostic(node) -> object:
    """The node's next /diagnostics status (its timer's callback, called now)."""
    out = fh.capture(node)
    for timer in node.timers:
        if getattr(timer.callback, "__name__", "") == "_publish_diagnostics":
            timer.callback()
    (msg,) = [m for topic, m in out.sent if topic == names.DIAGNOSTICS]
    return msg.status[0]


@pytest.mark.parametrize("which", ["leg", "arm", "jtp", "gdc"])
def test_an_exception_in_a_callback_is_caught_logged_counted_as_error_and_the_node_goes_on(
    rclpy_context, which, monkeypatch
):
    node = {"leg": leg_node, "arm": arm_node, "jtp": jtp_node, "gdc": gdc_node}[which](
        rclpy_context
    )
    try:
        state = fh.state_callback(node)
        state(fh.valid_state(1.0))
        # the fault: deep inside what the joint-state callback calls
        if which in ("leg", "arm"):
            target, attr = node.controller, "_advance"
        elif which == "jtp":
            target, attr = node.planner, "on_joint_state"
        else:
            target, attr = node.controller, "on_joint_state"
        if which in ("leg", "arm"):
            node.apply_trajectory(_arm_or_leg_trajectory(node))
            state(fh.valid_state(1.005))
            assert node.controller.trajectory_active
        original = getattr(target, attr)

        def broken(*args, **kwargs):
            raise Injected("injected by the test")

        monkeypatch.setattr(target, attr, broken)
        state(fh.valid_state(1.01))  # must not raise
        assert node.faults.total == 1 and "Injected" in node.faults.last
        status = _diagnostic(node)
        assert status.level == b"\x02", status.message  # ERROR
        values = {kv.key: kv.value for kv in status.values}
        assert (
            values["callback_errors"] == "1"
            and "injected by the test" in values["last_callback_error"]
        )
        if which in ("leg", "arm"):  # the safe state: a hold of the measured position
            assert not node.controller.trajectory_active
            assert node.controller.counters.fault_holds == 1
        monkeypatch.setattr(target, attr, original)
        state(fh.valid_state(1.015))  # served again
        assert node.faults.total == 1
        if which in ("leg", "arm"):
            assert node.controller.last_time == pytest.approx(1.015)
    finally:
        node.destroy_node()


def _arm_or_leg_trajectory(node):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from quadruped_grasp.ros.stamps import duration_msg
    from quadruped_grasp.standing import standing_joint_positions

    pose = standing_joint_positions()
    joint = node.joints[0]
    msg = JointTrajectory(joint_names=[joint])
    msg.points.append(
        JointTrajectoryPoint(positions=[pose[joint] + 0.05], time_from_start=duration_msg(5.0))
    )
    return msg


def test_a_faulted_service_still_answers_and_says_it_failed(rclpy_context, monkeypatch):
    jtp = jtp_node(rclpy_context)
    try:
        srv = next(s for s in jtp.services if s.srv_name.endswith(names.JTP_START))

        def broken():
            raise Injected("no start today")

        monkeypatch.setattr(jtp, "_to_idle", broken)
        monkeypatch.setattr(jtp.planner, "phase", type(jtp.planner.phase).FAILED)
        from std_srvs.srv import Trigger

        response = srv.callback(Trigger.Request(), Trigger.Response())
        assert response.success is False and "internal error" in response.message
        assert jtp.faults.total == 1
    finally:
        jtp.destroy_node()


def test_faults_count_and_hold_error_for_a_while():
    from quadruped_grasp.faults import CallbackFaults

    now = [0.0]
    f = CallbackFaults(error_hold_s=10.0, clock=lambda: now[0])
    assert not f.active and f.values() == {"callback_errors": "0"}
    assert f.record("subscription /x", ValueError("bad")) is True
    assert f.record("subscription /x", ValueError("bad")) is False
    assert f.active and f.total == 2 and f.by_site == {"subscription /x": 2}
    now[0] = 10.5
    assert not f.active and f.values()["callback_errors"] == "2"
    assert math.isfinite(now[0])


def test_a_graph_stopped_mid_traffic_is_quiet(child_env):
    """Ctrl-C (the launcher's SIGINT to each node) while states flow at 200 Hz in real time:
    every node exits 0 and none logs a publish on an invalid context, a traceback or a fatal
    executor error."""
    import subprocess
    import sys

    graph = ["--nodes", "sim_bridge,leg_controller,arm_controller,jtp", "--duration", "6"]
    proc = subprocess.run(
        [sys.executable, "-m", "grasp_launch.launch", *graph, "--no-monitor"],
        capture_output=True,
        text=True,
        env=child_env,
        timeout=120,
        cwd=REPO,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    for bad in ("context is invalid", "Traceback", "FATAL", "Exception in"):
        assert bad not in out, out[-3000:]
    for node in ("sim_bridge", "leg_controller", "arm_controller", "jtp"):
        assert f"{node} ended with code 0 (after SIGINT)" in out


def test_an_estop_answer_that_never_comes_is_asked_for_again(rclpy_context):
    """DDS can lose a service response: jtp asks a controller again after
    ESTOP_ANSWER_TIMEOUT_S (steady time) until it confirms; a stale answer to a reversed
    request is not taken for the new one."""
    from rclpy.task import Future
    from std_srvs.srv import SetBool

    from jtp_planner import jtp_node
    from jtp_planner.jtp_node import JtpNode

    class Client:
        def __init__(self):
            self.calls: list[tuple[bool, Future]] = []

        def service_is_ready(self) -> bool:
            return True

        def call_async(self, request) -> Future:
            self.calls.append((request.data, Future()))
            return self.calls[-1][1]

    node = active(JtpNode(context=rclpy_context))
    try:
        clients = {c: Client() for c in node._estop_clients}
        node._estop_clients = clients
        node._on_estop(SetBool.Request(data=True), SetBool.Response())
        assert set(node.estop_confirmed.values()) == {None}
        node._resend_estop()  # not yet due
        assert all(len(c.calls) == 1 for c in clients.values())
        for c in node._estop_sent:
            node._estop_sent[c] -= jtp_node.ESTOP_ANSWER_TIMEOUT_S + 0.1
        node._resend_estop()  # the first answers never came: asked again
        assert all(len(c.calls) == 2 for c in clients.values()) and node.estop_resends == 2
        for c in clients.values():
            c.calls[1][1].set_result(SetBool.Response(success=True))
        assert set(node.estop_confirmed.values()) == {True}
        # released, then the engage's late answer arrives: the release is still due
        node._on_estop(SetBool.Request(data=False), SetBool.Response())
        for c in clients.values():
            c.calls[0][1].set_result(SetBool.Response(success=True))
        assert set(node.estop_confirmed.values()) == {None}
        for c in clients.values():
            assert c.calls[-1][0] is False
            c.calls[-1][1].set_result(SetBool.Response(success=True))
        assert set(node.estop_confirmed.values()) == {True}
    finally:
        node.destroy_node()
