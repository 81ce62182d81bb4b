"""robot_state_publisher and the leg odometry's odom -> base_link over DDS, in-process: a tf
listener (test/tf_buffer.py) that joins late gets tf_static, and resolves ee_link in odom (and,
with the ground truth asked for, in world) from the live messages, as the robot's kinematics
put it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu
from test_controller_nodes import Rig, overrides
from tf_buffer import TfBuffer

from leg_joint_controller.leg_controller_node import LegControllerNode
from quadruped_grasp import names
from quadruped_grasp.frames import quaternion_xyzw_from_matrix
from quadruped_grasp.leg_kinematics import rotation_rpy
from quadruped_grasp.robot_model import ARM_HOME, RobotModel
from quadruped_grasp.ros.qos import IMU_RELIABLE, RELIABLE
from quadruped_grasp.ros.stamps import stamp_seconds
from state_publisher.robot_state_publisher_node import RobotStatePublisherNode

pytestmark = pytest.mark.ros


def test_a_tf_listener_resolves_ee_link_in_odom_and_world_from_live_messages(rclpy_context):
    leg = LegControllerNode(
        context=rclpy_context, parameter_overrides=overrides(names.LEG_CONTROLLER_NODE)
    )
    rsp = RobotStatePublisherNode(
        context=rclpy_context, parameter_overrides=[Parameter("publish_ground_truth", value=True)]
    )
    rig = Rig(rclpy_context, leg, rsp)
    imu = rig.node.create_publisher(Imu, names.IMU, IMU_RELIABLE)
    base = rig.node.create_publisher(PoseStamped, names.SIM_BASE_POSE, RELIABLE)
    odometry = []
    rig.node.create_subscription(Odometry, names.ODOM, odometry.append, RELIABLE)
    listener = Node("tf_listener", context=rclpy_context)  # joins after tf_static went out
    rig.executor.add_node(listener)
    tf = TfBuffer(listener)
    try:
        assert rig.until(rig.connected)
        assert rig.until(lambda: imu.get_subscription_count() > 0)
        assert rig.until(lambda: base.get_subscription_count() > 0)
        # every reader of what the two publish has matched (a sample sent before is lost)
        assert rig.until(lambda: leg.odom_pub.get_subscription_count() >= 2)  # probe, rsp
        assert rig.until(lambda: min(p.get_subscription_count() for p in (leg.tf_pub, rsp.tf_pub)))
        assert rig.until(lambda: {names.EE_FRAME, names.CAMERA_OPTICAL_FRAME} <= tf.static)
        arm = {**ARM_HOME, "arm_joint_1": 0.4, "arm_joint_3": -2.0, "arm_joint_5": 0.7}
        rig.pose.update(arm)
        yaw = rotation_rpy(0.0, 0.0, 0.3)
        world_T_base = pin.SE3(rotation_rpy(0.0, 0.0, 0.35), np.array([1.0, -0.5, 0.62]))
        for k in range(9):  # 40 ms of states at 200 Hz: tf and odometry at 50 Hz
            state = rig.state(2.0 + 0.005 * k)
            sample = Imu()
            sample.header.stamp = state.header.stamp
            o = sample.orientation
            o.x, o.y, o.z, o.w = quaternion_xyzw_from_matrix(yaw)
            sample.angular_velocity.z = 0.05
            imu.publish(sample)
            rig.states.publish(state)
            if k % 4 == 0:
                truth = PoseStamped()
                truth.header.stamp = state.header.stamp
                p, o = truth.pose.position, truth.pose.orientation
                p.x, p.y, p.z = world_T_base.translation
                o.x, o.y, o.z, o.w = quaternion_xyzw_from_matrix(world_T_base.rotation)
                base.publish(truth)
            t = pytest.approx(2.0 + 0.005 * k, abs=1e-9)
            assert rig.until(
                lambda t=t: rsp.frames.last_stamp == t and leg.controller.last_time == t
            )
        last = pytest.approx(2.04, abs=1e-9)  # the last state due at 50 Hz
        assert rig.until(lambda: odometry and stamp_seconds(odometry[-1].header.stamp) == last)
        assert rig.until(lambda: tf.stamps.get("arm_link_1") == last), tf.stamps.get("arm_link_1")
        assert rig.until(lambda: tf.stamps.get(names.ODOM_FRAME) == last)  # world -> odom
        assert tf.stamps[names.BASE_FRAME] == last  # odom -> base_link, the state's stamp
        robot = RobotModel()
        fk = robot.relative_pose(robot.q_from_joints(rig.pose), names.BASE_FRAME, names.EE_FRAME)
        last = odometry[-1].pose.pose
        o, p = last.orientation, last.position
        odom_T_base = pin.SE3(
            pin.Quaternion(o.w, o.x, o.y, o.z).toRotationMatrix(), np.array([p.x, p.y, p.z])
        )
        assert np.allclose(odom_T_base.rotation, yaw)
        expected_poses = {names.ODOM_FRAME: odom_T_base * fk, names.WORLD_FRAME: world_T_base * fk}
        for frame, expected in expected_poses.items():
            got = tf.lookup(frame, names.EE_FRAME)
            assert np.abs(got.translation - expected.translation).max() < 1e-6, frame
            assert np.abs(got.rotation - expected.rotation).max() < 1e-6, frame
        twist = odometry[-1].twist
        assert twist.twist.angular.z == pytest.approx(0.05)  # the IMU's gyro
        assert min(np.diag(np.reshape(odometry[-1].pose.covariance, (6, 6)))) > 0
        assert min(np.diag(np.reshape(twist.covariance, (6, 6)))) > 0
    finally:
        rig.close()
        listener.destroy_node()
