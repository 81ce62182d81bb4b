"""sim_bridge: the MuJoCo stand-in for the SDU-150 hardware (simulation, scenarios, the node).

Headless rendering (EGL) is the default; it must be chosen before mujoco is first imported.
Software OpenGL (Mesa's llvmpipe, no GPU) renders in the calling thread (LP_NUM_THREADS=0): its
worker threads cost more CPU per frame (17 vs 15 ms at 640 x 480) and fight the control loop
for the two cores.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ.setdefault("LP_NUM_THREADS", "0")
