"""The crawl (leg_joint_controller.crawl) driven through the leg PID controller in MuJoCo, no
ROS: the first closed-loop try of issue 18's gait, kept as the command of its figure.

    MUJOCO_GL=egl .venv/bin/python scripts/crawl_mujoco_try.py VX VY YAW_RATE SECONDS

It streams one-point trajectories of the crawl's leg IK to the controller every control period
and prints where the base went, the worst roll and pitch, and when the roll passed 20 degrees.
At commit c463f5e+ (0.055 m/s forward): the robot fell 3.4 s in (roll past 20 deg during the
right hind leg's swing, tracking error 0.08 rad): the plan is statically stable, its execution
is not yet (tracking lag in the sway and swing, no foot-contact feedback).
"""

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
import numpy as np
import pinocchio as pin
from test_controller_closed_loop import CONTROL_DT, ClosedLoop

from leg_joint_controller.crawl import CrawlConfig, CrawlGait
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import default_leg_geometry, feet_in_base
from quadruped_grasp.robot_model import RobotModel, standing_joint_positions

r = RobotModel()
com = pin.centerOfMass(r.model, r.model.createData(), r.q_from_joints(standing_joint_positions()))[
    :2
]
loop = ClosedLoop()
loop.run(1.0)  # settle
geom = default_leg_geometry()
cmd = tuple(float(v) for v in sys.argv[1:4]) if len(sys.argv) > 3 else (0.1, 0.0, 0.0)
seconds = float(sys.argv[4]) if len(sys.argv) > 4 else 10.0
ref = dict(zip(names.LEG_JOINTS, loop.leg.q_ref, strict=True))
gait = CrawlGait(geom, feet_in_base(geom, ref), CrawlConfig(), com_xy=com)
gait.command(*cmd)
bid = loop.model.body("base_link").id
p0 = loop.data.xpos[bid].copy()
R0 = loop.data.xmat[bid].reshape(3, 3).copy()
yaw0 = math.atan2(R0[1, 0], R0[0, 0])
worst_roll = worst_pitch = 0.0
min_h = 9
max_h = 0
for k in range(round(seconds / CONTROL_DT)):
    feet, stance, body = gait.step(CONTROL_DT)
    joints = gait.joints(feet)
    names_ = list(joints)
    q = [joints[j] for j in names_]
    t = loop.time
    reason = loop.leg.set_trajectory(names_, [CONTROL_DT], [q])
    if reason:
        print("rejected", reason)
        break
    loop.step()
    R = loop.data.xmat[bid].reshape(3, 3)
    roll = abs(math.atan2(R[2, 1], R[2, 2]))
    if roll > math.radians(20) and worst_roll <= math.radians(20):
        print(
            f"roll beyond 20 deg at {k * CONTROL_DT:.2f} s of walking, swing {gait.state.swing}, track err {np.abs(loop.leg.q_ref - loop.positions(names.LEG_JOINTS)).max():.3f} rad"
        )
    worst_roll = max(worst_roll, roll)
    worst_pitch = max(worst_pitch, abs(math.asin(-R[2, 0])))
    h = loop.data.xpos[bid][2]
    min_h = min(min_h, h)
    max_h = max(max_h, h)
# stop and settle
gait.command(0, 0, 0)
for _ in range(round(2.0 / CONTROL_DT)):
    feet, stance, body = gait.step(CONTROL_DT)
    joints = gait.joints(feet)
    loop.leg.set_trajectory(list(joints), [CONTROL_DT], [list(joints.values())])
    loop.step()
p = loop.data.xpos[bid]
R = loop.data.xmat[bid].reshape(3, 3)
yaw = math.atan2(R[1, 0], R[0, 0])
d = R0.T @ (p - p0)
print(
    f"cmd {cmd} for {seconds} s: planned body {body.round(3)}; moved (in start frame) {d.round(3)}, yaw {math.degrees(yaw - yaw0):.1f} deg; worst roll {math.degrees(worst_roll):.1f} pitch {math.degrees(worst_pitch):.1f} deg; height {min_h:.3f}-{max_h:.3f} m"
)
