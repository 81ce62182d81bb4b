"""sim_bridge: the MuJoCo stand-in for the SDU-150 hardware (simulation, scenarios, the node).

Headless rendering (EGL) is the default; it must be chosen before mujoco is first imported, so
this package sets ``MUJOCO_GL`` when it is imported. Software OpenGL (Mesa's llvmpipe, no GPU)
renders in the calling thread (LP_NUM_THREADS=0): its worker threads cost more CPU per frame
(17 vs 15 ms at 640 x 480) and fight the control loop for the two cores. PyOpenGL's platform is
set by :func:`select_pyopengl_platform`, called before a renderer is made.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "0")


def select_pyopengl_platform() -> None:
    """PyOpenGL renders on the platform MuJoCo uses (``MUJOCO_GL``) unless one is set already;
    call it before the first GL context, and before starting a process that renders."""
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
