"""The bag stays in the closed jaw while the robot crawls with it in the carry pose (issue 33).

MuJoCo and both controllers in one process (``grasp_eval.closed_loop.WalkLoop``, no ROS): the
arm goes to the carry pose of ``jtp_planner.phases.placing`` (``jaw_level`` at ``carry_x``,
``carry_z``: the tool level, the jaw closing vertically), the bag is put between the open
fingers, held still while they close at the controller's ``gripper_max_effort``, and the robot
then crawls forward. The bag lies on the lower finger. In the first carry pose (the tool pointing
down, the bag hanging between the pads) MuJoCo's soft contact let it creep out of the jaw under
its own weight, about 2.4 mm per second: 5.5 cm in this test's 10 s, and out of the pads within
a minute's carry. The bound: 1 cm in 10 s of crawl, the grasp 8 cm off the bag's centre (its
weight also twists it in the jaw).
"""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from grasp_eval.closed_loop import WalkLoop
from jtp_planner.kinematics import ArmKinematics
from jtp_planner.phases.placing import jaw_level
from jtp_planner.place import PlaceConfig
from manipulator_joint_controller.gripper import DEFAULT_GRIPPER_MAX_EFFORT, Gripper
from quadruped_grasp import names
from quadruped_grasp.robot_model import ARM_HOME
from quadruped_grasp.world_model import TARGET_BODY

CLOSE_STEPS = 100  # control periods (0.5 s) the bag is held while the fingers close


def bag_in_jaw(along_bag: float) -> tuple[WalkLoop, callable]:
    """The robot standing with the arm in the carry pose and the bag in its closed jaw, the
    grasp ``along_bag`` m from the bag's centre; and the bag's centre in the tool frame."""
    walk = WalkLoop(settle_s=1.0)
    loop = walk.loop
    m, d = loop.model, loop.data
    place = PlaceConfig()
    home = np.array([ARM_HOME[j] for j in names.ARM_JOINTS])
    carry = jaw_level(
        SimpleNamespace(kin=ArmKinematics()), (place.carry_x, 0.0, place.carry_z), home
    )
    assert carry is not None
    gripper = Gripper(loop.arm, DEFAULT_GRIPPER_MAX_EFFORT)
    gripper.command(0.14)  # wide open
    assert loop.arm.set_trajectory(names.ARM_JOINTS, [2.0], [carry]) is None
    loop.run(3.0)
    site, body = m.site("ee_link").id, m.body(TARGET_BODY)
    tool, rot = d.site_xpos[site].copy(), d.site_xmat[site].reshape(3, 3).copy()
    # the bag's width (its y) across the jaw, its length (x) along the pads, its top 3 cm
    # above the tool point (a grasp 3 cm deep, as gdc's grasp points are)
    centre = tool + 0.03 * rot[:, 0] + along_bag * rot[:, 2]
    frame = np.column_stack([rot[:, 2], rot[:, 1], np.cross(rot[:, 2], rot[:, 1])])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, frame.flatten())
    qpos, dof = m.jnt_qposadr[body.jntadr[0]], m.jnt_dofadr[body.jntadr[0]]
    d.qpos[qpos : qpos + 3], d.qpos[qpos + 3 : qpos + 7] = centre, quat
    mujoco.mj_forward(m, d)
    held = d.qpos[qpos : qpos + 7].copy()
    gripper.command(0.0)
    for _ in range(CLOSE_STEPS):  # the bag held still while the fingers reach it
        d.qpos[qpos : qpos + 7], d.qvel[dof : dof + 6] = held, 0.0
        loop.step()
    loop.run(1.0)

    def in_tool() -> np.ndarray:
        r = d.site_xmat[site].reshape(3, 3)
        return r.T @ (d.xpos[body.id] - d.site_xpos[site])

    return walk, in_tool


@pytest.mark.parametrize("along_bag", [0.0, 0.08])
def test_the_bag_stays_in_the_jaw_while_the_robot_crawls_with_it(along_bag):
    walk, in_tool = bag_in_jaw(along_bag)
    start = in_tool()
    opening = 2.0 * walk.loop.positions([names.GRIPPER_JOINT])[0]
    assert 0.14 < opening < 0.16  # closed on the bag's 0.15 m width
    assert abs(start[2] - along_bag) < 0.01 and abs(start[0] - 0.03) < 0.01
    record = walk.run([(10.0, (0.1, 0.0, 0.0))], settle_s=0.0)
    assert record.moved[0] > 0.4  # it walked
    slip = float(np.linalg.norm(in_tool() - start))
    assert slip < 0.01, f"the bag slid {100 * slip:.1f} cm in the jaw in 10 s of crawl"
