"""The wrist RGB-D camera: colour and aligned depth from one MuJoCo render, and a worker thread.

``RgbdCamera`` renders the scene once and reads both the colour and the depth buffer of that
pass (``mujoco.Renderer`` renders twice, once more with segmentation colours for the depth): on
this machine's software OpenGL that halves a 640 x 480 frame, 16 -> 8 ms. Depth is linearised
from the reverse-Z buffer the way ``mujoco.Renderer`` does (float32, metres along the optical
axis), so the images are those of ``mujoco.Renderer`` (``test_simulation`` compares them).

``CameraWorker`` renders and publishes in a thread of its own, as a real camera runs beside the
robot's control loop: the simulation thread hands it the state of a step (the joint positions,
copied) and keeps stepping; mujoco releases the GIL while it renders. One frame at a time: a
frame due while the previous is still being rendered waits (``wait=True``, lockstep) or is
skipped and counted (real time, a camera that cannot keep up).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np


class RgbdCamera:
    """Offscreen renderer of one MuJoCo camera; create and use it in one thread."""

    def __init__(
        self,
        model: mujoco.MjModel,
        camera_id: int,
        width: int,
        height: int,
        shadows: bool = False,
        hidden_geoms: set[int] | None = None,
    ):
        self.model = model
        self.camera_id = int(camera_id)
        self.width, self.height = int(width), int(height)
        self.hidden_geoms = hidden_geoms or set()
        self._gl = mujoco.GLContext(self.width, self.height)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model=model, maxgeom=10000)
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = self.camera_id
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        extent = model.stat.extent
        znear = np.float32(model.vis.map.znear * extent)
        zfar = np.float32(model.vis.map.zfar * extent)
        # Reverse-Z perspective (as mujoco.Renderer: float32 coefficients, float64 division).
        c = -(zfar + znear) / (zfar - znear)
        d = -(np.float32(2) * zfar * znear) / (zfar - znear)
        self._c = np.float32(-0.5) * c - np.float32(0.5)
        self._d = np.float32(-0.5) * d

    def render(
        self, data: mujoco.MjData, hide_target: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 metres) of the camera in ``data``;
        ``hide_target`` leaves the ``hidden_geoms`` out (a fault injection)."""
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self.model, data, self._option, None, self._camera,
            mujoco.mjtCatBit.mjCAT_ALL.value, self._scene,
        )  # fmt: skip
        if hide_target and self.hidden_geoms:
            for i in range(self._scene.ngeom):
                g = self._scene.geoms[i]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in self.hidden_geoms:
                    g.pos[:] = (0.0, 0.0, -100.0)  # far below the floor: not seen
        rgb = np.empty((self.height, self.width, 3), np.uint8)
        zbuf = np.empty((self.height, self.width), np.float32)
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(rgb, zbuf, self._rect, self._ctx)
        depth = (self._d / (zbuf.astype(np.float64) + self._c)).astype(np.float32)
        return np.flipud(rgb).copy(), np.flipud(depth).copy()

    def close(self) -> None:
        if self._gl is not None:
            self._ctx.free()
            self._gl.free()
            self._gl = None


@dataclass(frozen=True)
class RenderJob:
    qpos: np.ndarray  # the step's positions (the scene's pose)
    time: float
    hide_target: bool
    payload: object  # what the publisher needs with the frame (its stamp)


class CameraWorker:
    """Renders frames of ``RenderJob``s in a thread and hands each to ``deliver``."""

    def __init__(
        self,
        make_camera: Callable[[], RgbdCamera],
        model: mujoco.MjModel,
        deliver: Callable[[RenderJob, np.ndarray, np.ndarray], None],
    ):
        self._make_camera = make_camera
        self._data = mujoco.MjData(model)
        self._model = model
        self._deliver = deliver
        self._jobs: queue.Queue[RenderJob | None] = queue.Queue(maxsize=1)
        self._idle = threading.Event()
        self._idle.set()
        self.skipped = 0  # frames dropped because the previous was still being rendered
        self.errors: list[str] = []
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()

    def submit(self, job: RenderJob, wait: bool) -> bool:
        """Queue a frame; ``wait``: until the previous is done (else skip it when busy)."""
        if not wait and not self._idle.is_set():
            self.skipped += 1
            return False
        self._idle.wait()
        self._idle.clear()
        self._jobs.put(job)
        return True

    def wait_idle(self, timeout: float | None = None) -> bool:
        return self._idle.wait(timeout)

    def _run(self) -> None:
        camera = None
        try:
            camera = self._make_camera()
            while True:
                job = self._jobs.get()
                if job is None:
                    return
                try:
                    self._data.qpos[:] = job.qpos
                    self._data.time = job.time
                    mujoco.mj_kinematics(self._model, self._data)
                    mujoco.mj_camlight(self._model, self._data)
                    rgb, depth = camera.render(self._data, job.hide_target)
                    self._deliver(job, rgb, depth)
                except Exception as exc:  # a frame lost, the camera goes on (counted)
                    self.errors.append(repr(exc))
                finally:
                    self._idle.set()
        finally:
            if camera is not None:
                camera.close()

    def close(self, timeout: float = 5.0) -> None:
        if self._thread.is_alive():
            self._idle.wait(timeout)
            try:
                self._jobs.put(None, timeout=timeout)
            except queue.Full:
                pass
            self._thread.join(timeout)
