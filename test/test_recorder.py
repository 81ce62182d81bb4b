"""The episode recorder (grasp_scenario) never crashes on a malformed message: it counts it."""

from __future__ import annotations

import pytest
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from grasp_eval.episode_recorder import EpisodeRecorder
from quadruped_grasp import names
from quadruped_grasp.camera import camera_fovy_deg
from quadruped_grasp.ros.stamps import time_msg
from quadruped_grasp.standing import standing_joint_positions

pytestmark = pytest.mark.ros


@pytest.fixture
def recorder(rclpy_context):
    rec = EpisodeRecorder(camera_fovy_deg(), context=rclpy_context)
    yield rec
    rec.destroy_node()


def test_a_short_trajectory_is_counted_not_fatal(recorder):
    """Attack case 7: 3 positions for the 5 arm joints raised ValueError (zip strict)."""
    msg = JointTrajectory(joint_names=list(names.ARM_JOINTS))
    msg.points.append(JointTrajectoryPoint(positions=[0.0, 0.1, 0.2]))
    recorder._on_traj(msg)
    nan = JointTrajectory(joint_names=list(names.ARM_JOINTS))
    nan.points.append(JointTrajectoryPoint(positions=[0.0, float("nan"), 0.0, 0.0, 0.0]))
    recorder._on_traj(nan)
    assert recorder.malformed[names.ARM_TRAJECTORY] == 2 and recorder.plans == []
    good = JointTrajectory(joint_names=list(names.ARM_JOINTS))
    good.points.append(JointTrajectoryPoint(positions=[0.0] * 5))
    recorder._on_traj(good)
    assert len(recorder.plans) == 1


def test_malformed_states_and_poses_are_counted_not_recorded(recorder):
    pose = standing_joint_positions()
    for bad_names, bad_positions in (
        ([*pose, "arm_joint_2"], [*pose.values(), 1.5]),
        ([], []),
        (list(pose)[:3], [0.0]),
    ):
        msg = JointState(name=bad_names, position=bad_positions)
        msg.header.stamp.sec = 3
        recorder._on_state(msg)
    assert recorder.malformed[names.JOINT_STATES] == 3 and recorder.now == 0.0
    p = PoseStamped()
    p.pose.position.x = float("nan")
    recorder._on_grasp(p)
    assert recorder.malformed[names.GDC_GRASP_POSE] == 1 and recorder.grasp_poses == 0


class _Acks:
    def __init__(self):
        self.sent: list[float] = []

    def publish(self, msg):
        self.sent.append(msg.stamp.sec + msg.stamp.nanosec * 1e-9)


def _state(t: float) -> JointState:
    pose = standing_joint_positions()
    msg = JointState(name=list(pose), position=list(pose.values()))
    msg.header.stamp = time_msg(t)
    return msg


def _truth(t: float) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = time_msg(t)
    msg.pose.orientation.w = 1.0
    return msg


def test_lockstep_ack_waits_for_the_ground_truth_of_the_state(rclpy_context, monkeypatch):
    """A state is acknowledged once the recorder holds its time's ground truth: time cannot run
    on while a ground-truth sample is late, so none is ever scored with the one before."""
    rec = EpisodeRecorder(camera_fovy_deg(), lockstep_ack=True, context=rclpy_context)
    try:
        monkeypatch.setattr(rec, "wired", lambda: True)
        rec.ack_pub = acks = _Acks()
        rec._on_base(_truth(0.0))
        rec._on_target(_truth(0.0))
        for k in range(1, 4):  # 5-15 ms: the ground truth of 0 is theirs
            rec._on_state(_state(0.005 * k))
        assert acks.sent == pytest.approx([0.005, 0.01, 0.015])
        rec._on_state(_state(0.02))  # its ground truth (20 ms) is due with it: not yet acked
        rec._on_base(_truth(0.02))
        assert len(acks.sent) == 3  # half of it is no ground truth
        rec._on_target(_truth(0.02))
        assert acks.sent[-1] == pytest.approx(0.02)
        rec._on_state(_state(0.04))  # 20 ms sample lost for good would hang here, not mis-score
        assert len(acks.sent) == 4
    finally:
        rec.destroy_node()


def _odom(t: float, x: float):
    from nav_msgs.msg import Odometry

    msg = Odometry()
    msg.header.stamp = time_msg(t)
    msg.pose.pose.position.x = x
    return msg


def test_the_odometry_error_does_not_depend_on_when_odom_was_first_heard(rclpy_context):
    """One recorder hears /odom from its first message (t = 0), the other from the second
    (its subscription matched 20 ms late, as under load): the same odometry_error. A 10 Hz
    thinning from the first sample heard gave them different samples to score."""
    import numpy as np

    errors = []
    for first in (0, 1):
        rec = EpisodeRecorder(camera_fovy_deg(), context=rclpy_context)
        try:
            rec.t = [0.02 * k for k in range(200)]  # 4 s of ground truth, the base at 1 cm/s
            rec.base = [np.array([0.0002 * k, 0, 0.3, 0, 0, 0]) for k in range(200)]
            rec.now = rec.t[-1]
            for k in range(first, 200):  # odometry 10 % short of the truth
                rec._on_odometry(_odom(0.02 * k, 0.9 * 0.0002 * k))
            errors.append(rec.odometry_error())
        finally:
            rec.destroy_node()
    assert errors[0] == errors[1]
    assert errors[0] == pytest.approx(0.1 * 0.0002 * 174, rel=1e-6)  # at 3.48 s = 3.98 - 0.5


def test_the_odometry_height_error_is_against_the_base_s_height_change(rclpy_context):
    """The record's odometry_height_error_m: |odometry z - the base's height change since the
    start| (the odometry starts at 0, the base at its standing height)."""
    import numpy as np

    rec = EpisodeRecorder(camera_fovy_deg(), context=rclpy_context)
    try:
        rec.t = [0.02 * k for k in range(100)]
        rec.base = [np.array([0.0, 0.0, 0.6 - 0.0001 * k, 0, 0, 0]) for k in range(100)]
        rec.now = rec.t[-1]
        for k in range(100):  # the odometry's height 1 cm above the truth's change at the end
            msg = _odom(0.02 * k, 0.0)
            msg.pose.pose.position.z = -0.0001 * k + 0.01 * k / 99
            rec._on_odometry(msg)
        # scored at 1.48 s (the newest sample 0.5 s old): index 74
        assert rec.odometry_height_error() == pytest.approx(0.01 * 74 / 99, rel=1e-6)
        assert rec.odometry_error() == pytest.approx(0.0)
    finally:
        rec.destroy_node()
