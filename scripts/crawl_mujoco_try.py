"""The crawl driven from a velocity command through the leg PID controller in MuJoCo, no ROS
(the Walker as leg_controller_node runs it; grasp_eval.closed_loop.WalkLoop), for trying gait settings:

    MUJOCO_GL=egl .venv/bin/python scripts/crawl_mujoco_try.py VX VY YAW_RATE SECONDS [LO HI]

(LO HI: a real-time loop's state-to-command delay, jittered uniformly in [LO, HI] seconds, as
grasp_eval.closed_loop.Delays; without them, lockstep; the drive interface)

prints where the base went (ground truth, in its start frame), the leg odometry's estimate,
the worst roll and pitch and the torso's height range. History: with a 4.8 s cycle and the
stance feed-forward sharing the weight over four feet the robot fell 3.4 s in; with the
feed-forward on the three stance feet it walked but the feet slipped (0.92 m for 1.05 m
planned, 6.7 deg of roll: the sway accelerated the body at 3 m/s^2); with the 6 s cycle
(0.055 m/s) 0.998 m for 1 m, 0.8 deg of yaw, 1.9 deg of roll.
"""

import math
import sys

from grasp_eval.closed_loop import Delays, WalkLoop

cmd = tuple(float(v) for v in sys.argv[1:4]) if len(sys.argv) > 3 else (0.055, 0.0, 0.0)
seconds = float(sys.argv[4]) if len(sys.argv) > 4 else 10.0
delays = Delays(float(sys.argv[5]), float(sys.argv[6]), seed=1) if len(sys.argv) > 6 else None
rec = WalkLoop(delays=delays).run([(seconds, cmd)])
print(
    f"cmd {cmd} for {seconds} s, then stop: moved {rec.moved.round(3)} m, yaw "
    f"{math.degrees(rec.yaw):.1f} deg (start frame); odometry {rec.odometry.round(3)} m, "
    f"{math.degrees(rec.odometry_yaw):.1f} deg; worst roll {math.degrees(rec.worst_roll):.1f}, "
    f"pitch {math.degrees(rec.worst_pitch):.1f} deg; torso {rec.min_height:.3f}-"
    f"{rec.max_height:.3f} m; {rec.steps} steps{'; ' + rec.refused if rec.refused else ''}"
)
