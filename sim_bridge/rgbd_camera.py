"""The wrist RGB-D camera: colour and aligned depth from one MuJoCo render.

``RgbdCamera`` renders the scene once and reads both the colour and the depth buffer of that
pass (``mujoco.Renderer`` renders twice, once more with segmentation colours for the depth): on
this machine's software OpenGL that halves a 640 x 480 frame, 16 -> 8 ms. Depth is linearised
from the reverse-Z buffer the way ``mujoco.Renderer`` does (float32, metres along the optical
axis), so the images are those of ``mujoco.Renderer`` (``test_simulation`` compares them).

``RenderJob`` is what the simulator hands its camera process (``sim_bridge.camera_process``)
for one frame: the step's positions, its time and its stamp.
"""

from __future__ import annotations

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
            self.model,
            data,
            self._option,
            None,
            self._camera,
            mujoco.mjtCatBit.mjCAT_ALL.value,
            self._scene,
        )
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
