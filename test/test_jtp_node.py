"""jtp_node over DDS: a valid grasp pose gives trajectories; bad ones are counted and ignored;
an unreachable one gives phase `failed`."""

from __future__ import annotations

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from ros_helpers import active, spin_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from trajectory_msgs.msg import JointTrajectory

from jtp_planner.jtp_node import JtpNode
from quadruped_grasp import names
from quadruped_grasp.ros.qos import LATCHED
from quadruped_grasp.standing import standing_joint_positions

pytestmark = pytest.mark.ros


@pytest.fixture
def graph(rclpy_context):
    jtp = active(JtpNode(context=rclpy_context))
    probe = Node("probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(jtp)
    executor.add_node(probe)
    got: dict[str, list] = {"arm": [], "leg": [], "gripper": [], "phase": [], "vis": [], "diag": []}
    probe.create_subscription(JointTrajectory, names.ARM_TRAJECTORY, got["arm"].append, 10)
    probe.create_subscription(JointTrajectory, names.LEG_TRAJECTORY, got["leg"].append, 10)
    probe.create_subscription(JointTrajectory, names.GRIPPER_TRAJECTORY, got["gripper"].append, 10)
    probe.create_subscription(String, names.JTP_PHASE, got["phase"].append, LATCHED)
    probe.create_subscription(Float64, names.JTP_VISIBILITY, got["vis"].append, 10)
    probe.create_subscription(DiagnosticArray, names.DIAGNOSTICS, got["diag"].append, 10)
    pose_pub = probe.create_publisher(PoseStamped, names.GDC_GRASP_POSE, 10)
    state_pub = probe.create_publisher(JointState, names.JOINT_STATES, 10)
    yield jtp, probe, executor, got, pose_pub, state_pub
    executor.shutdown()
    jtp.destroy_node()
    probe.destroy_node()


def publish_state(state_pub, t: float = 1.0, nanosec: int = 0) -> None:
    pose = standing_joint_positions()
    msg = JointState()
    msg.header.stamp.sec = int(t)
    msg.header.stamp.nanosec = nanosec
    msg.name = list(names.ALL_JOINTS)
    msg.position = [pose[j] for j in names.ALL_JOINTS]
    state_pub.publish(msg)


def grasp_msg(x, y, z, frame=names.ARM_BASE_FRAME, quat=(0.0, 0.7071068, 0.0, 0.7071068), stamp=1):
    """A top-down grasp (pitch -pi/2: R = Ry(pi/2)) at (x, y, z) in arm_base_link."""
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec = int(stamp)
    msg.header.stamp.nanosec = int(round((stamp - int(stamp)) * 1e9))
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quat
    return msg


def connect(probe, executor, pose_pub, state_pub, got) -> None:
    assert spin_until(
        probe,
        executor,
        lambda: pose_pub.get_subscription_count() > 0 and state_pub.get_subscription_count() > 0,
        10,
    )
    assert spin_until(probe, executor, lambda: got["phase"] and got["phase"][-1].data == "idle", 10)
    publish_state(state_pub)
    spin_until(probe, executor, lambda: False, 0.3)


def test_reachable_grasp_pose_gives_an_arm_trajectory_and_opens_the_gripper(graph):
    jtp, probe, executor, got, pose_pub, state_pub = graph
    connect(probe, executor, pose_pub, state_pub, got)
    pose_pub.publish(grasp_msg(0.75, 0.05, -0.35))
    assert spin_until(probe, executor, lambda: len(got["arm"]) > 0, 10)
    traj = got["arm"][0]
    assert tuple(traj.joint_names) == names.ARM_JOINTS
    times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in traj.points]
    # eq. 15's 30 waypoints to the pre-grasp pose, then the descent along the jaw's axis
    assert len(times) > 30 and all(b > a for a, b in zip(times, times[1:], strict=False))
    assert all(len(p.positions) == 5 and all(map(math.isfinite, p.positions)) for p in traj.points)
    assert spin_until(probe, executor, lambda: got["phase"][-1].data == "approach", 5)
    grip = got["gripper"]  # the jaw opened: one finger's travel, half the opening, stamped
    assert grip and list(grip[-1].joint_names) == [names.GRIPPER_JOINT]
    assert grip[-1].points[-1].positions[0] == pytest.approx(names.GRIPPER_MAX_OPENING_M / 2)
    assert grip[-1].header.stamp.sec == 1
    assert spin_until(probe, executor, lambda: len(got["vis"]) > 0, 5)


@pytest.mark.parametrize(
    "msg, reason",
    [
        (grasp_msg(float("nan"), 0.0, -0.3), "not finite"),
        (grasp_msg(0.7, 0.0, -0.3, quat=(0.0, 0.0, 0.0, 0.0)), "malformed"),
        (grasp_msg(0.7, 0.0, -0.3, frame="camera_link"), "frame"),
        (grasp_msg(0.7, 0.0, -0.3, stamp=1001), "after the joint state"),  # a future stamp
    ],
    ids=["nan", "zero-quaternion", "wrong-frame", "future-stamp"],
)
def test_bad_grasp_pose_is_rejected_counted_and_ignored(graph, msg, reason):
    jtp, probe, executor, got, pose_pub, state_pub = graph
    connect(probe, executor, pose_pub, state_pub, got)
    pose_pub.publish(msg)
    assert spin_until(probe, executor, lambda: jtp.planner.stats.rejected_poses == 1, 10)
    spin_until(probe, executor, lambda: False, 0.3)
    assert got["arm"] == [] and got["leg"] == [], "no motion for a rejected grasp"
    assert got["phase"][-1].data == "idle"
    assert reason in jtp.last_rejection

    def diagnosed() -> bool:  # /diagnostics carries it too (grasp_scenario reports it)
        values = [{kv.key: kv.value for kv in st.values} for m in got["diag"] for st in m.status]
        return any(reason in v.get("last_rejection", "") for v in values)

    assert spin_until(probe, executor, diagnosed, 3)
    pose_pub.publish(grasp_msg(0.75, 0.05, -0.35))  # a good pose after it is planned
    assert spin_until(probe, executor, lambda: len(got["arm"]) > 0, 10)


def test_an_unreachable_grasp_pose_fails_with_a_reason_and_no_motion(graph):
    jtp, probe, executor, got, pose_pub, state_pub = graph
    connect(probe, executor, pose_pub, state_pub, got)
    pose_pub.publish(grasp_msg(0.0, 0.0, 1.8))  # above the arm, beyond its reach (not walkable)
    assert spin_until(probe, executor, lambda: got["phase"][-1].data == "failed", 10)
    spin_until(probe, executor, lambda: False, 0.3)
    assert got["arm"] == [] and got["leg"] == []
    assert jtp.planner.stats.failures == 1 and "unreachable" in jtp.last_rejection


def test_duplicate_joint_names_are_rejected_and_a_reset_returns_to_idle(graph):
    """Attack cases 1 and 5 over DDS: a state naming arm_joint_2 twice is counted, not used;
    after a simulator reset (time 87 -> 0 s) jtp is idle and plans the next pose."""
    jtp, probe, executor, got, pose_pub, state_pub = graph
    connect(probe, executor, pose_pub, state_pub, got)
    pose = standing_joint_positions()
    dup = JointState()
    dup.header.stamp.sec = 1
    dup.name = [*names.ALL_JOINTS, "arm_joint_2"]
    dup.position = [*(pose[j] for j in names.ALL_JOINTS), 1.5]
    state_pub.publish(dup)
    assert spin_until(probe, executor, lambda: jtp.planner.stats.rejected_joint_states == 1, 10)
    assert jtp.planner.theta_real[1] == pytest.approx(pose["arm_joint_2"])
    for k in range(3):  # 86 s ahead: a clock that jumped, once it is seen 3 times in a row
        publish_state(state_pub, 87.0, nanosec=k)
    assert spin_until(probe, executor, lambda: jtp.planner.timeline.leaps == 1, 10)
    pose_pub.publish(grasp_msg(0.75, 0.05, -0.35, stamp=87))
    assert spin_until(probe, executor, lambda: got["phase"][-1].data == "approach", 10)
    for k in range(3):
        publish_state(state_pub, 0.0, nanosec=5_000_000 * k)
    assert spin_until(probe, executor, lambda: got["phase"][-1].data == "idle", 10)
    assert jtp.planner.stats.time_resets == 1
    n = len(got["arm"])
    pose_pub.publish(grasp_msg(0.75, 0.05, -0.35, stamp=0.01))
    assert spin_until(probe, executor, lambda: len(got["arm"]) > n, 10)
    assert spin_until(probe, executor, lambda: got["phase"][-1].data == "approach", 10)


def test_rviz_gets_the_planned_path_target_d_min_and_frustum_in_base_link(graph):
    """jtp/planned_path is the plan's EE path (FK of its waypoints) in base_link, and
    jtp/markers the grasp target, the d_min sphere round it and the camera's frustum."""
    import numpy as np
    from nav_msgs.msg import Path
    from visualization_msgs.msg import MarkerArray

    from quadruped_grasp.ros.qos import MARKERS

    jtp, probe, executor, got, pose_pub, state_pub = graph
    paths, markers = [], []
    probe.create_subscription(Path, names.JTP_PLANNED_PATH, paths.append, MARKERS)
    probe.create_subscription(MarkerArray, names.JTP_MARKERS, markers.append, MARKERS)
    assert spin_until(probe, executor, lambda: jtp.path_pub.get_subscription_count() > 0, 10)
    connect(probe, executor, pose_pub, state_pub, got)
    pose_pub.publish(grasp_msg(0.75, 0.05, -0.35))
    assert spin_until(probe, executor, lambda: paths and got["arm"], 10)
    for k in range(2, 40):  # ticks of jtp's update rate, each with the frustum
        publish_state(state_pub, 1.0, k * 25_000_000)
        if spin_until(probe, executor, lambda: any(len(m.markers) == 3 for m in markers), 0.05):
            break
    path = paths[0]
    # one pose per waypoint of the arm's plan (eq. 15's, then the descent along the axis)
    assert path.header.frame_id == names.BASE_FRAME
    assert len(path.poses) == len(got["arm"][0].points)
    q_last = np.array(got["arm"][0].points[-1].positions)
    expected = jtp.visuals.to_base(jtp.planner.kin.frame_pose(q_last).translation)
    p = path.poses[-1].pose.position
    assert np.allclose([p.x, p.y, p.z], expected)
    full = next(m for m in markers if len(m.markers) == 3).markers
    frustum, target, d_min = full
    assert frustum.type == frustum.LINE_LIST and len(frustum.points) == 16
    assert all(m.header.frame_id == names.BASE_FRAME for m in full)
    t = jtp.visuals.to_base([0.75, 0.05, -0.35])
    assert np.allclose([target.pose.position.x, target.pose.position.y, target.pose.position.z], t)
    assert d_min.scale.x == pytest.approx(2 * jtp.planner.config.plan.d_min)


def request_rig(jtp, context):
    """A probe beside ``jtp`` on one executor: it records jtp's arm trajectories, phases and
    results, and publishes grasp poses and joint states."""
    probe = Node("probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (jtp, probe):
        executor.add_node(n)
    got = {"arm": [], "phase": [], "result": []}
    probe.create_subscription(JointTrajectory, names.ARM_TRAJECTORY, got["arm"].append, 10)
    probe.create_subscription(String, names.JTP_PHASE, got["phase"].append, LATCHED)
    probe.create_subscription(String, names.JTP_RESULT, got["result"].append, LATCHED)
    pose_pub = probe.create_publisher(PoseStamped, names.GDC_GRASP_POSE, 10)
    state_pub = probe.create_publisher(JointState, names.JOINT_STATES, 10)
    return probe, executor, got, pose_pub, state_pub


def call_service(probe, executor, client, request):
    assert spin_until(probe, executor, client.service_is_ready, 10)
    future = client.call_async(request)
    assert spin_until(probe, executor, future.done, 10)
    return future.result()


def test_a_grasp_request_starts_cancels_and_reports_its_result(rclpy_context):
    """auto_start false: poses are ignored until jtp/start; jtp/cancel holds the arm where it
    is (a one-point trajectory to the measured joints) and reports ``canceled`` on jtp/result;
    jtp/reset is refused while a grasp runs."""
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    jtp = active(
        JtpNode(context=rclpy_context, parameter_overrides=[Parameter("auto_start", value=False)])
    )
    probe, executor, got, pose_pub, state_pub = request_rig(jtp, rclpy_context)
    clients = {k: probe.create_client(Trigger, f"jtp/{k}") for k in ("start", "cancel", "reset")}

    def call(kind: str) -> Trigger.Response:
        return call_service(probe, executor, clients[kind], Trigger.Request())

    try:
        connect(probe, executor, pose_pub, state_pub, got)
        pose_pub.publish(grasp_msg(0.75, 0.05, -0.35))
        spin_until(probe, executor, lambda: False, 0.5)
        assert got["arm"] == [] and got["phase"][-1].data == "idle"  # not requested: ignored
        assert call("start").success
        pose_pub.publish(grasp_msg(0.75, 0.05, -0.35, stamp=1))
        assert spin_until(probe, executor, lambda: len(got["arm"]) == 1, 10)
        assert not call("start").success  # one grasp at a time
        assert not call("reset").success  # running: cancel it first
        r = call("cancel")
        assert r.success, r.message
        assert spin_until(probe, executor, lambda: len(got["arm"]) == 2, 10)
        hold = got["arm"][-1]
        assert len(hold.points) == 1  # the measured joints, where the arm is
        assert spin_until(
            probe, executor, lambda: got["result"] and got["result"][-1].data == "canceled", 5
        )
        assert got["phase"][-1].data == "idle"
        pose_pub.publish(grasp_msg(0.75, 0.05, -0.35, stamp=1))
        spin_until(probe, executor, lambda: False, 0.5)
        assert len(got["arm"]) == 2  # canceled: no new grasp without a start
        assert call("reset").success
    finally:
        executor.shutdown()
        jtp.destroy_node()
        probe.destroy_node()


def test_a_far_target_point_walks_the_base_with_the_camera_on_it(graph):
    """gdc/target_point 2.5 m ahead: phase walk, cmd_vel forward at each tick, a gaze
    trajectory for the arm; a zero cmd_vel once jtp stops walking (a reset)."""
    from geometry_msgs.msg import PointStamped, Twist

    jtp, probe, executor, got, pose_pub, state_pub = graph
    cmds = []
    probe.create_subscription(Twist, names.CMD_VEL, cmds.append, 10)
    point_pub = probe.create_publisher(PointStamped, names.GDC_TARGET_POINT, 10)
    connect(probe, executor, pose_pub, state_pub, got)
    assert spin_until(probe, executor, lambda: point_pub.get_subscription_count() > 0, 10)
    msg = PointStamped()
    msg.header.frame_id = names.ARM_BASE_FRAME
    msg.header.stamp.sec = 1
    msg.point.x, msg.point.y, msg.point.z = 2.0, 0.0, -0.66  # 2.5 m from the base origin
    point_pub.publish(msg)
    assert spin_until(probe, executor, lambda: got["phase"][-1].data == "walk", 10)
    for k in range(1, 6):
        publish_state(state_pub, 1, nanosec=k * 20_000_000)
        spin_until(probe, executor, lambda k=k: len(cmds) >= k, 5)
    assert len(cmds) >= 5 and all(c.linear.x > 0.0 for c in cmds)
    assert spin_until(probe, executor, lambda: len(got["arm"]) >= 1, 5)  # the gaze
    for k in range(3):  # time goes back (a reset): idle, the base stopped
        publish_state(state_pub, 0, nanosec=5_000_000 * k)
    assert spin_until(probe, executor, lambda: got["phase"][-1].data == "idle", 10)
    assert spin_until(probe, executor, lambda: cmds[-1].linear.x == 0.0, 5)


def test_a_stamped_cmd_vel_carries_the_state_it_answers_and_is_announced_in_lockstep(
    rclpy_context,
):
    """cmd_vel_stamped with lockstep_ack: each walking command is a TwistStamped stamped with
    the joint state it answers, announced on /lockstep/ack (names.CMD_VEL_SENT, same stamp)
    before jtp acknowledges that state, so the bridge knows to wait for its receipt."""
    from geometry_msgs.msg import PointStamped, TwistStamped
    from rclpy.parameter import Parameter
    from std_msgs.msg import Header

    jtp = active(
        JtpNode(
            context=rclpy_context,
            parameter_overrides=[
                Parameter("cmd_vel_stamped", value=True),
                Parameter("lockstep_ack", value=True),
            ],
        )
    )
    probe = Node("probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (jtp, probe):
        executor.add_node(n)
    cmds, acks, phase = [], [], []
    probe.create_subscription(TwistStamped, names.CMD_VEL, cmds.append, 10)
    probe.create_subscription(Header, names.LOCKSTEP_ACK, acks.append, 50)
    probe.create_subscription(String, names.JTP_PHASE, phase.append, LATCHED)
    state_pub = probe.create_publisher(JointState, names.JOINT_STATES, 10)
    point_pub = probe.create_publisher(PointStamped, names.GDC_TARGET_POINT, 10)
    # what jtp waits for before its first ack: gdc's poses and both controllers' trajectories
    probe.create_publisher(PoseStamped, names.GDC_GRASP_POSE, 10)
    for topic in (names.ARM_TRAJECTORY, names.LEG_TRAJECTORY, names.GRIPPER_TRAJECTORY):
        probe.create_subscription(JointTrajectory, topic, lambda m: None, 10)
    try:
        assert spin_until(probe, executor, lambda: point_pub.get_subscription_count() > 0, 10)
        assert spin_until(probe, executor, lambda: state_pub.get_subscription_count() > 0, 10)
        publish_state(state_pub)
        spin_until(probe, executor, lambda: False, 0.3)
        msg = PointStamped()
        msg.header.frame_id = names.ARM_BASE_FRAME
        msg.header.stamp.sec = 1
        msg.point.x, msg.point.y, msg.point.z = 2.0, 0.0, -0.66
        point_pub.publish(msg)
        assert spin_until(probe, executor, lambda: phase and phase[-1].data == "walk", 10)
        for k in range(1, 6):
            publish_state(state_pub, 1, nanosec=k * 20_000_000)
            spin_until(probe, executor, lambda k=k: len(cmds) >= k, 5)
        assert len(cmds) >= 5 and all(c.twist.linear.x > 0.0 for c in cmds)
        assert all(c.header.frame_id == names.BASE_FRAME for c in cmds)

        def sent_acks():
            return [a for a in acks if a.frame_id == names.CMD_VEL_SENT]

        last = (cmds[-1].header.stamp.sec, cmds[-1].header.stamp.nanosec)
        assert spin_until(
            probe,
            executor,
            lambda: any(
                a.frame_id == names.JTP_NODE and (a.stamp.sec, a.stamp.nanosec) == last
                for a in acks
            ),
            5,
        )
        sent = sent_acks()
        assert [(a.stamp.sec, a.stamp.nanosec) for a in sent] == [
            (c.header.stamp.sec, c.header.stamp.nanosec) for c in cmds
        ]
        for c in cmds[-4:]:  # announced before that state's own ack
            key = (c.header.stamp.sec, c.header.stamp.nanosec)
            order = [a.frame_id for a in acks if (a.stamp.sec, a.stamp.nanosec) == key]
            assert order[:2] == [names.CMD_VEL_SENT, names.JTP_NODE], [
                (a.frame_id, a.stamp.sec, a.stamp.nanosec) for a in acks
            ]
    finally:
        executor.shutdown()
        jtp.destroy_node()
        probe.destroy_node()


def test_no_scan_while_no_grasp_is_requested(rclpy_context):
    """auto_start false and scan_after set: with nothing in view jtp stays idle (it scanned,
    moving the arm, before: the scan's guard was only refreshed by target points)."""
    from rclpy.parameter import Parameter

    jtp = active(
        JtpNode(
            context=rclpy_context,
            parameter_overrides=[
                Parameter("auto_start", value=False),
                Parameter("scan_after", value=0.5),
            ],
        )
    )
    probe = Node("probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (jtp, probe):
        executor.add_node(n)
    state_pub = probe.create_publisher(JointState, names.JOINT_STATES, 10)
    try:
        assert spin_until(probe, executor, lambda: state_pub.get_subscription_count() > 0, 10)
        for k in range(60):  # 1.2 s of states, nothing seen
            publish_state(state_pub, 1 + k // 50, nanosec=(k % 50) * 20_000_000)
            spin_until(probe, executor, lambda k=k: jtp.planner.joints.stamp > 0.9 + 0.02 * k, 2)
        assert jtp.planner.phase.value == "idle" and jtp.planner.stats.scans == 0
    finally:
        executor.shutdown()
        jtp.destroy_node()
        probe.destroy_node()


def test_every_transition_through_the_live_node_and_deactivate_holds_the_arm(rclpy_context):
    """jtp's lifecycle over its change_state service: unconfigured it plans nothing and reads
    no input; configure builds it (outputs exist, still no input); activate plans; deactivate
    while a plan runs holds the arm at the measured joints, cancels the grasp and unsubscribes;
    activate plans again; cleanup removes its outputs; shutdown finalizes it. A transition the
    state does not have is refused, and nothing reaches the guard."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    jtp = JtpNode(context=rclpy_context)
    probe, executor, got, pose_pub, state_pub = request_rig(jtp, rclpy_context)
    change = probe.create_client(ChangeState, "jtp/change_state")
    get_state = probe.create_client(GetState, "jtp/get_state")

    def transition(tid: int) -> bool:
        request = ChangeState.Request(transition=Transition(id=tid))
        return call_service(probe, executor, change, request).success

    def state() -> str:
        return call_service(probe, executor, get_state, GetState.Request()).current_state.label

    def settle(s: float = 0.5) -> None:
        spin_until(probe, executor, lambda: False, s)

    try:
        assert state() == "unconfigured" and jtp.planner is None
        assert not transition(Transition.TRANSITION_ACTIVATE)  # not from unconfigured
        settle()
        assert state() == "unconfigured" and state_pub.get_subscription_count() == 0
        assert probe.count_publishers(names.ARM_TRAJECTORY) == 0

        assert transition(Transition.TRANSITION_CONFIGURE) and state() == "inactive"
        assert spin_until(
            probe, executor, lambda: probe.count_publishers(names.ARM_TRAJECTORY) == 1, 5
        )
        settle()
        assert state_pub.get_subscription_count() == 0 and got["phase"] == []  # no input yet

        assert transition(Transition.TRANSITION_ACTIVATE) and state() == "active"
        connect(probe, executor, pose_pub, state_pub, got)
        pose_pub.publish(grasp_msg(0.75, 0.05, -0.35))
        assert spin_until(probe, executor, lambda: len(got["arm"]) == 1, 10)
        assert spin_until(probe, executor, lambda: got["phase"][-1].data == "approach", 5)

        assert transition(Transition.TRANSITION_DEACTIVATE) and state() == "inactive"
        assert spin_until(probe, executor, lambda: len(got["arm"]) == 2, 5)
        hold = got["arm"][-1]  # one point: the measured arm joints, where the arm is
        standing = standing_joint_positions()
        assert len(hold.points) == 1 and list(hold.joint_names) == list(names.ARM_JOINTS)
        assert list(hold.points[0].positions) == pytest.approx(
            [standing[j] for j in names.ARM_JOINTS]
        )
        assert spin_until(probe, executor, lambda: got["phase"][-1].data == "idle", 5)
        assert spin_until(
            probe, executor, lambda: got["result"] and got["result"][-1].data == "canceled", 5
        )
        assert spin_until(probe, executor, lambda: pose_pub.get_subscription_count() == 0, 5)
        pose_pub.publish(grasp_msg(0.75, 0.05, -0.35))
        settle()
        assert len(got["arm"]) == 2, "inactive: no plan"

        assert transition(Transition.TRANSITION_ACTIVATE) and state() == "active"
        connect(probe, executor, pose_pub, state_pub, got)
        pose_pub.publish(grasp_msg(0.75, 0.05, -0.35))
        assert spin_until(probe, executor, lambda: len(got["arm"]) == 3, 10), "plans again"

        assert transition(Transition.TRANSITION_DEACTIVATE)
        assert transition(Transition.TRANSITION_CLEANUP) and state() == "unconfigured"
        assert jtp.planner is None
        assert spin_until(
            probe, executor, lambda: probe.count_publishers(names.ARM_TRAJECTORY) == 0, 5
        )
        assert transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert state() == "finalized"
        assert jtp.faults.total == 0, jtp.faults.last_traceback
    finally:
        executor.shutdown()
        jtp.destroy_node()
        probe.destroy_node()
