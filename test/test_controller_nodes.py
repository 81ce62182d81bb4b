"""leg_controller / arm_controller nodes over DDS, in-process: I/O, rejections, stale, e-stop."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import active, spin_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from leg_joint_controller.leg_controller_node import LegControllerNode
from manipulator_joint_controller.arm_controller_node import ArmControllerNode
from quadruped_grasp import names
from quadruped_grasp.params import load_parameters_file
from quadruped_grasp.ros.qos import RELIABLE
from quadruped_grasp.standing import standing_joint_positions

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
WAIT_S = 20.0  # generous: two test workers and node processes share two cores


def overrides(node: str, **changes) -> list[Parameter]:
    """The node's config; these tests read the effort interface's commands (the drive
    interface's: test_the_drive_interface_sends_set_points_and_its_gains_latched)."""
    flat = load_parameters_file(REPO / "config" / f"{node}.yaml", node)
    flat.pop("use_sim_time", None)  # no /clock here; the controllers run on joint-state stamps
    flat.setdefault("command_interface", "effort")
    flat.update(changes)
    return [Parameter(name, value=value) for name, value in flat.items()]


class Rig:
    """Probe node (publishers, command subscribers) + controllers in one executor."""

    def __init__(self, context, *controllers: Node):
        self.node = Node("controller_probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.controllers = controllers
        for n in (self.node, *controllers):
            self.executor.add_node(n)
        self.states = self.node.create_publisher(JointState, names.JOINT_STATES, RELIABLE)
        self.leg_traj = self.node.create_publisher(JointTrajectory, names.LEG_TRAJECTORY, 10)
        self.arm_traj = self.node.create_publisher(JointTrajectory, names.ARM_TRAJECTORY, 10)
        self.gripper = self.node.create_publisher(Float64, names.GRIPPER_COMMAND, 10)
        self.commands: dict[str, list[list[float]]] = {
            names.LEG_COMMANDS: [],
            names.ARM_COMMANDS: [],
        }
        self._command_subs = {
            topic: self.node.create_subscription(
                JointState, topic, lambda m, s=store: s.append(list(m.effort)), RELIABLE
            )
            for topic, store in self.commands.items()
        }
        self.pose = standing_joint_positions()

    def until(self, condition, timeout: float = WAIT_S) -> bool:
        return spin_until(self.node, self.executor, condition, timeout)

    def connected(self) -> bool:
        """Every controller matched our publishers and we matched its command publisher."""
        n = len(self.controllers)
        has_leg = any(isinstance(c, LegControllerNode) for c in self.controllers)
        has_arm = any(isinstance(c, ArmControllerNode) for c in self.controllers)
        return (
            self.states.get_subscription_count() >= n  # the leg controller: 2 (odometry)
            and (not has_leg or self.leg_traj.get_subscription_count() == 1)
            and (not has_leg or self._command_subs[names.LEG_COMMANDS].get_publisher_count() == 1)
            and (not has_arm or self.arm_traj.get_subscription_count() == 1)
            and (not has_arm or self.gripper.get_subscription_count() == 1)
            and (not has_arm or self._command_subs[names.ARM_COMMANDS].get_publisher_count() == 1)
        )

    def state(self, t: float, **changes: float) -> JointState:
        pose = dict(self.pose, **changes)
        msg = JointState()
        msg.header.stamp = Time(sec=int(t), nanosec=int(round((t % 1.0) * 1e9)))
        msg.name = list(names.ALL_JOINTS)
        msg.position = [pose[j] for j in names.ALL_JOINTS]
        msg.velocity = [0.0] * len(names.ALL_JOINTS)
        return msg

    def close(self) -> None:
        self.executor.shutdown()
        for n in (*self.controllers, self.node):
            n.destroy_node()


def trajectory(joints, times, positions) -> JointTrajectory:
    msg = JointTrajectory(joint_names=list(joints))
    for t, p in zip(times, positions, strict=True):
        sec = int(t)
        msg.points.append(
            JointTrajectoryPoint(
                positions=list(p), time_from_start=Duration(sec=sec, nanosec=int((t - sec) * 1e9))
            )
        )
    return msg


@pytest.fixture
def leg(rclpy_context):
    node = LegControllerNode(
        context=rclpy_context, parameter_overrides=overrides(names.LEG_CONTROLLER_NODE)
    )
    rig = Rig(rclpy_context, node)
    assert rig.until(rig.connected)
    yield rig, node
    rig.close()


def test_one_command_of_12_efforts_per_state(leg):
    rig, node = leg
    for k in range(5):
        rig.states.publish(rig.state(1.0 + 0.005 * k))
        assert rig.until(lambda k=k: len(rig.commands[names.LEG_COMMANDS]) == k + 1)
    commands = np.array(rig.commands[names.LEG_COMMANDS])
    assert commands.shape == (5, 12) and np.all(np.isfinite(commands))
    assert node.published_commands == 5
    # Standing at the measured pose: the efforts are the stance feed-forward (knees carry load).
    kfe = [names.LEG_JOINTS.index(f"{leg}_kfe") for leg in names.LEGS]
    assert np.all(np.abs(commands[-1, kfe]) > 50.0)


def test_bad_states_are_rejected_counted_and_answered_with_nothing(leg):
    rig, node = leg
    rig.states.publish(rig.state(1.0, lf_kfe=math.nan))
    # the controller keeps only the newest state (a burst collapses to it): one at a time
    assert rig.until(lambda: node.counters.rejected_states == 1)
    missing = rig.state(1.005)
    missing.name, missing.position = missing.name[1:], missing.position[1:]
    missing.velocity = missing.velocity[1:]
    rig.states.publish(missing)
    assert rig.until(lambda: node.counters.rejected_states == 2)
    rig.states.publish(rig.state(1.01))
    assert rig.until(lambda: len(rig.commands[names.LEG_COMMANDS]) == 1)
    assert node.counters.rejected_states == 2


def test_malformed_trajectories_are_rejected_with_a_reason_and_counted(leg):
    rig, node = leg
    rig.states.publish(rig.state(1.0))
    assert rig.until(lambda: node.controller.has_state)
    target = [rig.pose[j] for j in names.LEG_JOINTS]
    bad = [
        trajectory(["lf_haa", "no_such_joint"], [1.0], [[0.0, 0.0]]),
        trajectory(names.LEG_JOINTS, [1.0, 1.0], [target, target]),
        trajectory(names.LEG_JOINTS, [1.0], [target[:5]]),
    ]
    for msg in bad:
        rig.leg_traj.publish(msg)
    assert rig.until(lambda: node.counters.rejected_trajectories == 3)
    assert not node.controller.trajectory_active
    rig.leg_traj.publish(trajectory(["lf_hfe"], [0.5], [[0.5]]))
    assert rig.until(lambda: node.controller.trajectory_active)
    rig.states.publish(rig.state(1.25))
    assert rig.until(lambda: len(rig.commands[names.LEG_COMMANDS]) == 2)
    i = names.LEG_JOINTS.index("lf_hfe")
    assert node.controller.q_ref[i] == pytest.approx(0.5 * (rig.pose["lf_hfe"] + 0.5), abs=1e-6)


def test_stale_joint_states_abort_the_trajectory_and_hold(rclpy_context):
    node = LegControllerNode(
        context=rclpy_context,
        parameter_overrides=overrides(names.LEG_CONTROLLER_NODE, state_timeout=0.2),
    )
    rig = Rig(rclpy_context, node)
    try:
        assert rig.until(rig.connected)
        rig.states.publish(rig.state(1.0))
        assert rig.until(lambda: node.controller.has_state)
        rig.leg_traj.publish(trajectory(["lf_hfe"], [5.0], [[1.0]]))
        assert rig.until(lambda: node.controller.trajectory_active)
        rig.states.publish(rig.state(1.5, lf_hfe=0.7))
        assert rig.until(lambda: node.stale, timeout=WAIT_S)
        assert node.counters.stale_events == 1 and not node.controller.trajectory_active
        i = names.LEG_JOINTS.index("lf_hfe")
        assert node.controller.q_ref[i] == pytest.approx(0.7)
        # States resume 1.5 s later (a forward jump: followed once seen 3 times in a row, so a
        # stray stamp of another clock cannot move the controller's time): a command again, and
        # the last measured position is still the reference.
        for k in range(3):
            rig.states.publish(rig.state(3.0 + 0.005 * k))
            rig.until(
                lambda k=k: (
                    node.counters.old_states + len(rig.commands[names.LEG_COMMANDS]) >= 3 + k
                )
            )
        assert rig.until(lambda: len(rig.commands[names.LEG_COMMANDS]) == 3)
        assert node.counters.old_states == 2
        assert not node.stale and node.controller.q_ref[i] == pytest.approx(0.7)
    finally:
        rig.close()


def test_arm_commands_gripper_and_one_estop_call_engages_both(rclpy_context):
    leg = LegControllerNode(
        context=rclpy_context, parameter_overrides=overrides(names.LEG_CONTROLLER_NODE)
    )
    arm = ArmControllerNode(
        context=rclpy_context, parameter_overrides=overrides(names.ARM_CONTROLLER_NODE)
    )
    rig = Rig(rclpy_context, leg, arm)
    try:
        assert rig.until(rig.connected)
        rig.states.publish(rig.state(1.0))
        assert rig.until(lambda: all(len(c) == 1 for c in rig.commands.values()))
        assert len(rig.commands[names.ARM_COMMANDS][0]) == 6

        g = names.ARM_CONTROLLER_JOINTS.index(names.GRIPPER_JOINT)
        for opening in (0.1, math.nan, 1.0):
            rig.gripper.publish(Float64(data=opening))
        assert rig.until(lambda: arm.counters.rejected_gripper_commands == 1)
        assert rig.until(lambda: arm.controller.q_ref[g] == pytest.approx(0.15))

        clients = [
            rig.node.create_client(SetBool, names.controller_estop(c)) for c in names.CONTROLLERS
        ]
        assert rig.until(lambda: all(c.service_is_ready() for c in clients))

        def call_all(data: bool) -> None:
            futures = [c.call_async(SetBool.Request(data=data)) for c in clients]
            assert rig.until(lambda: all(f.done() for f in futures))
            assert all(f.result().success for f in futures)

        call_all(True)
        assert rig.until(lambda: leg.controller.estop_engaged and arm.controller.estop_engaged)
        rig.arm_traj.publish(trajectory(["arm_joint_1"], [1.0], [[0.3]]))
        assert rig.until(lambda: arm.counters.rejected_trajectories == 1)
        rig.states.publish(rig.state(1.005))
        assert rig.until(lambda: all(len(c) == 2 for c in rig.commands.values()))
        # Holding the measured pose with zero feed-forward: (almost) no effort.
        assert np.allclose(rig.commands[names.LEG_COMMANDS][-1], 0.0, atol=1e-6)

        call_all(False)
        assert rig.until(lambda: not (leg.controller.estop_engaged or arm.controller.estop_engaged))
        rig.arm_traj.publish(trajectory(["arm_joint_1"], [1.0], [[0.3]]))
        assert rig.until(lambda: arm.controller.trajectory_active)
    finally:
        rig.close()


def test_initial_pose_stand_ramps_to_the_standing_pose(rclpy_context):
    node = LegControllerNode(
        context=rclpy_context,
        parameter_overrides=overrides(
            names.LEG_CONTROLLER_NODE, initial_pose="stand", initial_pose_duration=1.0
        ),
    )
    rig = Rig(rclpy_context, node)
    try:
        assert rig.until(rig.connected)
        crouch = standing_joint_positions(0.45)
        rig.pose = dict(rig.pose, **{j: crouch[j] for j in names.LEG_JOINTS})
        rig.states.publish(rig.state(2.0))
        assert rig.until(lambda: node.controller.trajectory_active)
        for k in range(4):  # 0.5 s steps: each within the timeline's jump
            rig.states.publish(rig.state(2.5 + 0.5 * k))
            rig.until(lambda k=k: node.controller.last_time == 2.5 + 0.5 * k)
        assert rig.until(lambda: not node.controller.trajectory_active)
        stand = standing_joint_positions()
        np.testing.assert_allclose(node.controller.q_ref, [stand[j] for j in names.LEG_JOINTS])
    finally:
        rig.close()


def test_the_graph_estop_reaches_both_controller_processes(rclpy_context, child_env, tmp_path):
    """One server per name: each controller its own <controller>/estop, jtp the graph's
    estop, which calls both (two servers of one name, as before, is undefined in ROS 2)."""
    from ros_helpers import NodeProcess

    from jtp_planner.jtp_node import JtpNode

    processes = [
        NodeProcess(
            module,
            ["--params-file", str(REPO / "config" / f"{node}.yaml"), "-p", "use_sim_time:=false"],
            child_env,
            tmp_path / f"{node}.log",
        )
        for module, node in (
            ("leg_joint_controller.leg_controller_node", names.LEG_CONTROLLER_NODE),
            ("manipulator_joint_controller.arm_controller_node", names.ARM_CONTROLLER_NODE),
        )
    ]
    probe = Node("estop_probe", context=rclpy_context)
    jtp = active(JtpNode(context=rclpy_context))
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(probe)
    executor.add_node(jtp)
    try:
        client = probe.create_client(SetBool, names.ESTOP)

        def all_serving() -> bool:
            services = {s for s, _ in probe.get_service_names_and_types()}
            wanted = {"/" + names.controller_estop(c) for c in names.CONTROLLERS} | {"/estop"}
            return wanted <= services and all(
                c.service_is_ready() for c in jtp._estop_clients.values()
            )

        assert spin_until(probe, executor, all_serving, 60.0), [p.output() for p in processes]
        future = client.call_async(SetBool.Request(data=True))
        assert spin_until(probe, executor, future.done, WAIT_S)
        assert future.result().success, future.result().message
        assert spin_until(
            probe, executor, lambda: all("e-stop engaged" in p.output() for p in processes), WAIT_S
        ), [p.output() for p in processes]
        assert spin_until(
            probe, executor, lambda: set(jtp.estop_confirmed.values()) == {True}, WAIT_S
        )
        assert jtp.estop_engaged and jtp.planner.phase.value == "idle"
    finally:
        executor.shutdown()
        jtp.destroy_node()
        probe.destroy_node()
        codes = [p.stop() for p in processes]
    assert codes == [0, 0], [p.output() for p in processes]


def test_controller_state_publishes_reference_feedback_and_error(rclpy_context):
    """<controller>/controller_state/{reference,feedback,error}, as joint_trajectory_controller's
    controller_state, at state_publish_rate of the state stamps."""
    node = ArmControllerNode(
        context=rclpy_context,
        parameter_overrides=overrides(names.ARM_CONTROLLER_NODE, state_publish_rate=50.0),
    )
    rig = Rig(rclpy_context, node)
    got = {p: [] for p in ("reference", "feedback", "error")}
    for part, store in got.items():
        rig.node.create_subscription(
            JointState,
            f"{names.ARM_CONTROLLER_NODE}/{names.CONTROLLER_STATE}/{part}",
            store.append,
            RELIABLE,
        )
    try:
        assert rig.until(rig.connected)
        assert rig.until(lambda: node._state_pubs["error"].get_subscription_count() > 0)
        for k in range(9):  # 9 states 5 ms apart: 45 ms, so 3 at 50 Hz (0, 20, 40 ms)
            rig.states.publish(rig.state(1.0 + 0.005 * k))
            rig.until(lambda k=k: len(rig.commands[names.ARM_COMMANDS]) > k, 5.0)
        assert rig.until(lambda: all(len(v) == 3 for v in got.values()))
        ref, fb, err = (got[p][-1] for p in ("reference", "feedback", "error"))
        assert list(ref.name) == list(names.ARM_CONTROLLER_JOINTS)
        assert np.allclose(np.subtract(ref.position, fb.position), err.position)
        assert [m.header.stamp.nanosec for m in got["feedback"]] == [0, 20_000_000, 40_000_000]
    finally:
        rig.close()


def test_the_leg_controller_publishes_leg_odometry_from_joints_and_imu(rclpy_context):
    """odom (nav_msgs/Odometry, odom -> base_link) from the leg joints and the IMU only: a
    torso shift over planted feet, given as joint states, comes out as the shift."""
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    from quadruped_grasp.leg_kinematics import (
        TorsoPose,
        default_leg_geometry,
        legs_for_torso_pose,
    )

    node = LegControllerNode(
        context=rclpy_context, parameter_overrides=overrides(names.LEG_CONTROLLER_NODE)
    )
    rig = Rig(rclpy_context, node)
    imu = rig.node.create_publisher(Imu, names.IMU, qos_profile_sensor_data)
    got = []
    rig.node.create_subscription(Odometry, names.ODOM, got.append, RELIABLE)
    try:
        assert rig.until(rig.connected)
        assert rig.until(lambda: node.odom_pub.get_subscription_count() > 0)
        assert rig.until(lambda: imu.get_subscription_count() > 0)
        geom, stand = default_leg_geometry(), dict(rig.pose)
        for k in range(11):  # 0 .. 4 cm forward, 2 cm down, every 20 ms of state time
            pose = TorsoPose(x=0.004 * k, z=-0.002 * k)
            rig.pose = {**stand, **legs_for_torso_pose(geom, stand, pose)}
            state = rig.state(1.0 + 0.02 * k)
            level = Imu()  # the IMU of the state's stamp, as the bridge (a driver) sends it
            level.header.stamp = state.header.stamp
            level.orientation.w = 1.0
            if k % 2:  # either order: the odometry pairs them by stamp
                imu.publish(level)
                rig.states.publish(state)
            else:
                rig.states.publish(state)
                imu.publish(level)
            assert rig.until(lambda k=k: len(got) == k + 1, 5.0)
        last = got[-1]
        assert (last.header.frame_id, last.child_frame_id) == ("odom", "base_link")
        p = last.pose.pose.position
        assert (p.x, p.y, p.z) == pytest.approx((0.04, 0.0, -0.02), abs=1e-6)
        assert last.twist.twist.linear.x == pytest.approx(0.004 / 0.02, rel=1e-3)
    finally:
        rig.close()


@pytest.mark.parametrize("reliability", ["best_effort", "reliable"])
def test_the_imu_subscription_qos_is_chosen_and_unpaired_states_are_counted(
    rclpy_context, reliability
):
    """imu_reliability: best_effort (a robot's IMU driver) or reliable (the lockstep simulator:
    a sample lost under load changed the odometry, so the record); an odometry state whose
    IMU sample of its stamp never comes is counted on /diagnostics (odometry_unpaired)."""
    from rclpy.qos import ReliabilityPolicy
    from sensor_msgs.msg import Imu

    from quadruped_grasp.ros.qos import IMU_RELIABLE

    node = LegControllerNode(
        context=rclpy_context,
        parameter_overrides=overrides(names.LEG_CONTROLLER_NODE, imu_reliability=reliability),
    )
    rig = Rig(rclpy_context, node)
    imu = rig.node.create_publisher(Imu, names.IMU, IMU_RELIABLE)  # the bridge's
    try:
        assert rig.until(rig.connected)
        assert rig.until(lambda: imu.get_subscription_count() > 0)
        (info,) = rig.node.get_subscriptions_info_by_topic(names.IMU)
        want = (
            ReliabilityPolicy.RELIABLE
            if reliability == "reliable"
            else ReliabilityPolicy.BEST_EFFORT
        )
        assert info.qos_profile.reliability == want
        for k in range(3):  # odometry states 20 ms apart; the IMU of the second never comes
            state = rig.state(1.0 + 0.02 * k)
            rig.states.publish(state)
            if k != 1:
                sample = Imu()
                sample.header.stamp = state.header.stamp
                sample.orientation.w = 1.0
                imu.publish(sample)
            assert rig.until(lambda k=k: len(rig.commands[names.LEG_COMMANDS]) > k, 5.0)
        assert rig.until(lambda: node._odom_pairs.dropped == 1, 5.0)
        assert node.extra_diagnostics()["odometry_unpaired"] == 1
    finally:
        rig.close()


def test_an_unknown_imu_reliability_is_refused(rclpy_context):
    with pytest.raises(ValueError, match="imu_reliability"):
        LegControllerNode(
            context=rclpy_context,
            parameter_overrides=overrides(names.LEG_CONTROLLER_NODE, imu_reliability="fast"),
        )


def test_the_controllers_declare_every_parameter_from_their_config(rclpy_context):
    """Walking, odometry, the grip force and the gains come from the config dataclasses:
    declared with their descriptions, refused out of range at start-up and, but for the
    gains, at runtime."""
    with pytest.raises(ValueError, match="cmd_vel_timeout"):
        LegControllerNode(
            context=rclpy_context,
            parameter_overrides=overrides(names.LEG_CONTROLLER_NODE, cmd_vel_timeout=0.0),
        )
    leg = LegControllerNode(
        context=rclpy_context,
        parameter_overrides=overrides(names.LEG_CONTROLLER_NODE, cmd_vel_timeout=2),
    )
    arm = ArmControllerNode(
        context=rclpy_context,
        parameter_overrides=overrides(names.ARM_CONTROLLER_NODE, gripper_max_effort=150.0),
    )
    try:
        assert leg.walker.config.cmd_timeout == 2.0
        assert not leg.walker.config.drives_close_loop  # effort: a delayed loop slows the gait
        (described,) = leg.describe_parameters(["gains.kfe.p"])
        assert "PID gains per joint group" in described.description
        refused = leg.set_parameters([Parameter("odom_rate_hz", value=10.0)])[0]
        assert not refused.successful and "read-only" in refused.reason
        assert leg.odometry.height_from_feet  # the default: the height over the feet down
        integrated = LegControllerNode(
            context=rclpy_context,
            parameter_overrides=overrides(names.LEG_CONTROLLER_NODE, odom_height_from_feet=False),
        )
        assert not integrated.odometry.height_from_feet
        integrated.destroy_node()
        g = names.ARM_CONTROLLER_JOINTS.index(names.GRIPPER_JOINT)
        assert arm.controller.pid.config.effort_limit[g] == 150.0
        fixed = arm.set_parameters([Parameter("gripper_max_effort", value=100.0)])[0]
        assert not fixed.successful and "start-up" in fixed.reason
        assert arm.set_parameters([Parameter("gains.gripper_joint.d", value=30.0)])[0].successful
        assert arm.controller.pid.config.kd[g] == 30.0
    finally:
        leg.destroy_node()
        arm.destroy_node()


def test_cmd_vel_walks_the_legs_rejects_squats_meanwhile_and_times_out(leg):
    """cmd_vel (geometry_msgs/Twist) starts the crawl: the leg references follow the gait
    (the states here stand still: no physics, only the wiring); a leg trajectory is rejected
    while it walks; a command older than cmd_vel_timeout (0.5 s of state time) stops it; a
    non-finite command and one under e-stop are rejected and counted."""
    from geometry_msgs.msg import Twist

    rig, node = leg
    cmd = rig.node.create_publisher(Twist, names.CMD_VEL, RELIABLE)
    assert rig.until(lambda: cmd.get_subscription_count() > 0)
    t = [1.0]

    def states(n):
        for _ in range(n):
            t[0] += 0.005
            count = len(rig.commands[names.LEG_COMMANDS])
            rig.states.publish(rig.state(t[0]))
            assert rig.until(lambda c=count: len(rig.commands[names.LEG_COMMANDS]) == c + 1)

    states(2)
    standing = node.controller.q_ref.copy()
    forward = Twist()
    forward.linear.x = 0.05
    cmd.publish(forward)
    assert rig.until(lambda: node.walker.counters.commands == 1)
    states(90)  # 0.45 s: the first slot sways the body
    assert node.walker.walking and node.walker.counters.walks == 1
    assert np.max(np.abs(node.controller.q_ref - standing)) > 0.01
    rejected = node.counters.rejected_trajectories
    rig.leg_traj.publish(trajectory(names.LEG_JOINTS, [1.0], [list(standing)]))
    assert rig.until(lambda: node.counters.rejected_trajectories == rejected + 1)
    bad = Twist()
    bad.angular.z = math.nan
    cmd.publish(bad)
    assert rig.until(lambda: node.walker.counters.rejected_commands == 1)
    assert node.walker.counters.command_timeouts == 0
    states(12)  # the forward command is 0.51 s old now: it lapses
    assert rig.until(lambda: node.walker.counters.command_timeouts == 1)
    assert not node.walker.gait.moving  # finishing its step, then standing
    client = rig.node.create_client(SetBool, names.controller_estop(names.LEG_CONTROLLER_NODE))
    assert client.wait_for_service(timeout_sec=WAIT_S)
    future = client.call_async(SetBool.Request(data=True))
    assert rig.until(future.done)
    assert not node.walker.walking and node.walker.counters.aborted == 1
    cmd.publish(forward)
    assert rig.until(lambda: node.walker.counters.rejected_commands == 2)
    states(5)
    assert not node.walker.walking


def test_a_stamped_cmd_vel_is_acknowledged_and_starts_the_gait_at_the_state_after_it(
    rclpy_context,
):
    """cmd_vel_stamped: TwistStamped, each one acknowledged on /lockstep/ack with its stamp
    (the bridge counts them); it walks from the first state after its stamp, even when it came
    before the state it answers; another clock's stamp is refused and counted."""
    from geometry_msgs.msg import TwistStamped
    from std_msgs.msg import Header

    from quadruped_grasp.ros.stamps import time_msg

    node = LegControllerNode(
        context=rclpy_context,
        parameter_overrides=overrides(names.LEG_CONTROLLER_NODE, cmd_vel_stamped=True),
    )
    rig = Rig(rclpy_context, node)
    try:
        assert rig.until(rig.connected)
        acks = []
        rig.node.create_subscription(Header, names.LOCKSTEP_ACK, acks.append, RELIABLE)
        cmd = rig.node.create_publisher(TwistStamped, names.CMD_VEL, RELIABLE)
        assert rig.until(lambda: cmd.get_subscription_count() > 0)

        def state(t):
            count = len(rig.commands[names.LEG_COMMANDS])
            rig.states.publish(rig.state(t))
            assert rig.until(lambda: len(rig.commands[names.LEG_COMMANDS]) == count + 1)

        state(1.000)
        forward = TwistStamped()
        forward.twist.linear.x = 0.05
        forward.header.stamp = time_msg(1.005)  # answers a state the controller has not had
        cmd.publish(forward)
        assert rig.until(lambda: len(acks) == 1)
        assert acks[0].frame_id == names.CMD_VEL_RECEIVED
        assert abs(acks[0].stamp.nanosec * 1e-9 + acks[0].stamp.sec - 1.005) < 1e-9
        state(1.005)
        assert node.walker.counters.commands == 0  # not at its own state ...
        state(1.010)
        assert node.walker.counters.commands == 1 and node.walker.walking  # ... at the next
        other = TwistStamped()
        other.header.stamp = time_msg(1.7e9)
        cmd.publish(other)
        assert rig.until(lambda: node.walker.counters.rejected_commands == 1)
        assert rig.until(lambda: len(acks) == 2)
    finally:
        rig.close()


def test_the_drive_interface_sends_set_points_and_its_gains_latched(rclpy_context):
    """command_interface drive (the default): each state gives one drive command (position and
    velocity set-points, feed-forward effort, the state's stamp) and the drive's loop (stiffness
    = kp, damping = kd, the effort limits) is on <controller>/drive_gains, transient local."""
    from quadruped_grasp.ros.qos import LATCHED

    node = LegControllerNode(
        context=rclpy_context,
        parameter_overrides=overrides(names.LEG_CONTROLLER_NODE, command_interface="drive"),
    )
    probe = Node("drive_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (node, probe):
        executor.add_node(n)
    commands, gains = [], []
    probe.create_subscription(
        JointState, names.drive_command(names.LEG_CONTROLLER_NODE), commands.append, RELIABLE
    )
    probe.create_subscription(
        JointState, names.drive_gains(names.LEG_CONTROLLER_NODE), gains.append, LATCHED
    )
    states = probe.create_publisher(JointState, names.JOINT_STATES, RELIABLE)
    assert node.walker.config.drives_close_loop  # the gait keeps its speed in a delayed loop
    try:
        assert spin_until(probe, executor, lambda: bool(gains), WAIT_S)  # latched: late is fine
        g = gains[-1]
        assert list(g.name) == list(names.LEG_JOINTS)
        kfe = names.LEG_JOINTS.index("lf_kfe")
        assert g.position[kfe] == 4000.0 and g.velocity[kfe] == 60.0 and g.effort[kfe] == 900.0
        assert spin_until(probe, executor, lambda: states.get_subscription_count() > 0, WAIT_S)
        pose = standing_joint_positions()
        for k in range(3):
            msg = JointState(
                name=list(names.ALL_JOINTS),
                position=[pose[j] for j in names.ALL_JOINTS],
                velocity=[0.0] * len(names.ALL_JOINTS),
            )
            msg.header.stamp = Time(sec=1, nanosec=5_000_000 * k)
            states.publish(msg)
            assert spin_until(probe, executor, lambda k=k: len(commands) == k + 1, WAIT_S)
        c = commands[-1]
        assert c.header.stamp.nanosec == 10_000_000 and list(c.name) == list(names.LEG_JOINTS)
        assert c.position == pytest.approx([pose[j] for j in names.LEG_JOINTS])  # holding
        assert c.velocity == pytest.approx([0.0] * 12)
        assert np.all(np.abs(c.effort) <= 900.0) and np.any(np.abs(c.effort) > 1.0)  # stance ff
        # a gain changed at runtime reaches the drives
        node.set_parameters([Parameter("gains.kfe.p", value=3500.0)])
        assert spin_until(probe, executor, lambda: gains[-1].position[kfe] == 3500.0, WAIT_S)
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
