"""robot_state_publisher's logic without ROS (state_publisher.robot_state): which joint states
go on tf, and the simulator's ground truth as world -> odom."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from quadruped_grasp import names
from quadruped_grasp.robot_model import robot_urdf_path
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.urdf_tree import UrdfTree
from state_publisher.robot_state import GroundTruthOdom, JointStateFrames


@pytest.fixture(scope="module")
def tree() -> UrdfTree:
    return UrdfTree.from_file(robot_urdf_path())


def state(tree_joints=names.ALL_JOINTS, **changes):
    pose = {**standing_joint_positions(), **changes}
    return list(tree_joints), [pose[j] for j in tree_joints]


def test_joint_states_go_on_tf_at_the_publish_rate_and_bad_ones_are_refused(tree):
    frames = JointStateFrames(tree, publish_period=0.02)
    names_, positions = state()
    due = [frames.update(1.0 + 0.005 * k, names_, positions) for k in range(8)]
    assert [d is not None for d in due] == [True, False, False, False] * 2  # 200 Hz -> 50 Hz
    assert {t.child for t in due[0]} == {j.child for j in tree.moving}
    nan = positions.copy()
    nan[names_.index("arm_joint_3")] = float("nan")
    assert "non-finite" in frames.update(1.04, names_, nan)
    assert "more than once" in frames.update(1.04, [*names_, "arm_joint_1"], [*positions, 0.0])
    assert frames.update(0.0, names_, positions) is None  # late: ignored, never published
    assert frames.counters.rejected == 2 and frames.counters.late == 1
    legs_only = frames.update(1.04, list(names.LEG_JOINTS), positions[:12])
    leg_links = {j.child for j in tree.moving if j.name in names.LEG_JOINTS}
    assert {t.child for t in legs_only} == leg_links
    every = JointStateFrames(tree, publish_period=0.0)
    assert all(every.update(2.0 + 0.001 * k, names_, positions) for k in range(5))


def test_the_ground_truth_world_to_odom_puts_the_base_where_it_truly_is():
    rng = np.random.default_rng(4)
    world = GroundTruthOdom()
    out = []
    truth, estimate = {}, {}
    for k in range(6):
        t = 1.0 + 0.02 * k
        truth[t] = pin.SE3(pin.exp3(rng.normal(size=3) * 0.1), rng.normal(size=3))
        estimate[t + 0.005] = pin.SE3(pin.exp3(rng.normal(size=3) * 0.1), rng.normal(size=3))
        out += world.odometry(t + 0.005, estimate[t + 0.005])  # nearest, past the stamp
        out += world.ground_truth(t, truth[t])
        assert [s for s, _ in out] == [1.0 + 0.02 * i for i in range(k + 1)]  # paired at once
    assert world.ground_truth(2.0, truth[1.0]) == []  # waits for an estimate after 2.0 s
    assert world.odometry(2.1, estimate[1.005]) == [] and world.pairs.dropped == 1  # none near
    for t, transform in out:
        assert (transform.parent, transform.child) == (names.WORLD_FRAME, names.ODOM_FRAME)
        assert (transform.pose * estimate[t + 0.005]).isApprox(truth[t], 1e-9)
