"""Walk to grasp in the planner (issue 18, item 3), without ROS or physics: a far target point
starts the walk (cmd_vel towards the standoff, the camera gazing at it), the standoff stops
it, standing legs and the arm back home hand over to Algorithm 1; near targets never walk;
a far grasp pose walks as a target point does; bad target points are
rejected; a target unseen too long is lost; nothing in view starts a scan. gdc sends a grasp
pose or a target point per frame, never both, so the planner's decision never depends on which
of two messages came first."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jtp_planner.gaze import gaze_angle, gaze_joints
from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.planner import JointTrajectoryPlanner
from jtp_planner.planner_config import PlannerConfig
from jtp_planner.walk_to import WalkToConfig, should_walk, walk_command
from quadruped_grasp import names
from quadruped_grasp.robot_model import ARM_HOME
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.wire import Phase, PlannerEvent

ARM_BASE = np.array([0.5, 0.0, 0.1])  # arm_base_link in base_link
GROUND_ARM_Z = -0.62 - 0.1 + 0.06  # the bag's top-ish height in arm_base_link, standing


def _state(planner, t, arm=None):
    pose = standing_joint_positions()
    if arm is not None:
        pose.update(dict(zip(names.ARM_JOINTS, arm, strict=True)))
    planner.on_joint_state(list(pose), list(pose.values()), t)


def _planner(**flat) -> JointTrajectoryPlanner:
    return JointTrajectoryPlanner(PlannerConfig.flat(**flat))


def _point(base_xy):
    """A target point on the ground at base_link (x, y), in arm_base_link."""
    return (base_xy[0] - ARM_BASE[0], base_xy[1] - ARM_BASE[1], GROUND_ARM_Z)


def test_the_walk_law_turns_first_then_walks_and_stops_at_the_standoff():
    c = WalkToConfig()
    cmd, arrived = walk_command(c, (0.5, 1.0))  # 63 deg to the left: turn in place
    assert not arrived and cmd[0] == 0.0 and cmd[2] > 0.0
    cmd, arrived = walk_command(c, (2.5, 0.05))  # ahead, far: forward, a little turn
    assert not arrived and cmd[0] > 0.0 and 0.0 < cmd[2] < 0.05
    cmd, arrived = walk_command(c, (c.standoff + 0.02, 0.0))
    assert arrived and not np.any(cmd)
    assert not should_walk(c, (1.3, 0.3)) and not should_walk(c, (1.2, -0.35))  # static / dts
    assert should_walk(c, (2.0, 0.0)) and should_walk(c, (0.8, 0.8))


def test_gaze_points_the_camera_at_targets_far_and_to_the_side():
    kin = ArmKinematics()
    for target in [(1.5, 0.0, -0.66), (2.5, 0.8, -0.66), (0.6, -0.9, -0.66)]:
        theta, angle = gaze_joints(kin, target)
        assert angle < math.radians(1.0)
        assert gaze_angle(kin, theta, target) == pytest.approx(angle)
        assert np.all(kin.within_limits(theta))
    with pytest.raises(ValueError):
        gaze_joints(kin, (math.nan, 0.0, 0.0))


def test_a_far_target_is_walked_to_then_grasped():
    p = _planner()
    t = 0.0
    _state(p, t)
    target = np.array([2.2, -0.4])  # base_link, on the ground
    out = p.on_target_point(_point(target), t)
    assert p.phase is Phase.WALK and out.event is PlannerEvent.WALKING and p.stats.walks == 1
    # a grasp pose while walking steers the walk, it is not planned on
    pose = GraspPose.top_down(*(float(v) for v in _point(target)))
    assert p.on_grasp(pose, t).arm_trajectory is None and p.phase is Phase.WALK
    # walk: the base's commands in the world turn the target into base_link; the gait's
    # motion is integrated kinematically
    x = y = yaw = 0.0
    arm = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
    gazed = False
    for k in range(1, 6000):
        t = k * 0.02
        c, s = math.cos(yaw), math.sin(yaw)
        rel = np.array([[c, s], [-s, c]]) @ (target - [x, y])
        _state(p, t, arm)
        p.on_target_point(_point(rel), t)
        out = p.update(t)
        if out.arm_trajectory is not None:
            arm = out.arm_trajectory.positions[-1]
            gazed = gazed or p.phase is Phase.WALK
        if p.phase is Phase.WALK:
            v = out.base_velocity
            assert v is not None
            v = np.array([np.clip(v[0], -0.055, 0.055), 0.0, np.clip(v[2], -0.045, 0.045)])
            x += v[0] * math.cos(yaw) * 0.02
            y += v[0] * math.sin(yaw) * 0.02
            yaw += v[2] * 0.02
        if p.phase is Phase.IDLE:
            break
    assert gazed and p.phase is Phase.IDLE and p.stats.walks_arrived == 1
    b, r = math.atan2(rel[1], rel[0]), math.hypot(*rel)
    assert abs(r - p.config.walk.standoff) < p.config.walk.stop_distance * 1.5
    assert abs(b) < p.config.walk.stop_bearing * 1.5
    assert np.allclose(arm, [ARM_HOME[j] for j in names.ARM_JOINTS])  # home before grasping
    # now a grasp pose with its target point plans Algorithm 1 from the standoff
    t += 0.02
    _state(p, t, arm)
    near = GraspPose.top_down(*(float(v) for v in _point(rel)))
    p.on_target_point(_point(rel), t)
    out = p.on_grasp(near, t)
    assert p.phase is Phase.APPROACH and out.arm_trajectory is not None


def test_a_near_target_is_grasped_without_walking_and_a_far_pose_walks():
    grasp = GraspPose.top_down(0.75, 0.05, -0.30)  # the static layout's: 1.25 m from the base
    p = JointTrajectoryPlanner()
    _state(p, 1.0)
    assert p.on_target_point((grasp.x, grasp.y, grasp.z + 0.03), 1.0) is not None  # near
    assert p.phase is Phase.IDLE
    out = p.on_grasp(grasp, 1.02)
    assert p.phase is Phase.APPROACH and out.arm_trajectory is not None and p.stats.walks == 0
    far = JointTrajectoryPlanner()  # a grasp pose 2 m from the base: walk, no lean reaches
    _state(far, 1.0)
    out = far.on_grasp(GraspPose.top_down(1.5, 0.0, -0.6), 1.0)
    assert far.phase is Phase.WALK and out.event is PlannerEvent.WALKING
    lean = JointTrajectoryPlanner()  # 1.65 m: beyond the walk trigger, the lean reaches it
    _state(lean, 1.0)
    out = lean.on_grasp(GraspPose.top_down(1.15, 0.0, -0.6), 1.0)
    assert lean.phase is Phase.APPROACH and lean.stats.leans == 1 and lean.stats.walks == 0


def test_bad_target_points_are_rejected_and_counted():
    p = _planner()
    _state(p, 1.0)
    for point, frame in [
        ((math.nan, 0.0, 0.0), names.ARM_BASE_FRAME),
        ((2.0, 0.0, -0.6), "camera_link"),
        ((0.5, 0.0, -2.9), names.ARM_BASE_FRAME),  # 2.9 m below: byte-swapped
        ((30.0, 0.0, -0.6), names.ARM_BASE_FRAME),
    ]:
        out = p.on_target_point(point, 1.0, frame)
        assert out.event is PlannerEvent.POSE_REJECTED
    assert p.stats.rejected_target_points == 4 and p.phase is Phase.IDLE


def test_a_target_unseen_while_walking_stops_the_base_then_is_lost():
    p = _planner(target_timeout=1.0, lost_timeout=3.0)
    _state(p, 0.0)
    p.on_target_point(_point((2.5, 0.0)), 0.0)
    assert p.phase is Phase.WALK
    _state(p, 0.5)
    assert p.update(0.5).base_velocity[0] > 0.0  # seen 0.5 s ago: walk
    _state(p, 1.5)
    assert not np.any(p.update(1.5).base_velocity)  # 1.5 s: stand and look
    _state(p, 3.5)
    out = p.update(3.5)
    assert p.phase is Phase.FAILED and not np.any(out.base_velocity)


def test_nothing_in_view_scans_and_a_far_sighting_walks():
    p = _planner(scan_after=2.0)
    for k in range(150):  # 3 s of nothing
        t = k * 0.02
        _state(p, t)
        out = p.update(t)
    assert p.phase is Phase.SCAN and p.stats.scans == 1
    assert out is not None
    p.on_target_point(_point((2.8, 0.9)), 3.0)
    assert p.phase is Phase.WALK
    # scanning is off unless asked for (the default): idle stays idle
    q = _planner()
    for k in range(250):
        _state(q, k * 0.02)
        q.update(k * 0.02)
    assert q.phase is Phase.IDLE


def test_a_grasp_out_of_reach_but_not_far_walks_closer_instead_of_failing():
    """far seed 114 of the first bench: the bag 1.43 m from the base (inside the walk trigger)
    and out of the arm's reach: jtp failed. Now the torso leans to it (whole-body reach); with
    the lean off it walks the 0.3 m to the standoff; with walking off too it still fails."""
    grasp = GraspPose.top_down(0.933, -0.13, -0.52)
    lean = JointTrajectoryPlanner()
    _state(lean, 1.0)
    out = lean.on_grasp(grasp, 1.0)
    assert lean.phase is Phase.APPROACH and out.leg_trajectory is not None
    assert lean.plan.torso is not None and lean.stats.leans == 1
    p = _planner(whole_body=False)
    _state(p, 1.0)
    out = p.on_grasp(grasp, 1.0)
    assert p.phase is Phase.WALK and out.event is PlannerEvent.WALKING
    off = _planner(whole_body=False, walk_trigger_distance=0.0)
    _state(off, 1.0)
    assert off.on_grasp(grasp, 1.0).phase is Phase.FAILED
