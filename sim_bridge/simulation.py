"""MuJoCo simulation of the robot and its world, without ROS.

`Simulation` owns the MuJoCo model/data of ``models/robot/world.xml``: it applies effort
commands per controller group, steps one control period of physics at a time, reports joint
states, renders the wrist RGB-D camera and gives ground-truth poses. The ROS node
(`sim_bridge_node`) only wires this to topics, so tests and benchmarks can drive it directly.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

# Headless rendering by default (EGL); must be set before mujoco is imported.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from quadruped_grasp import names  # noqa: E402
from quadruped_grasp.camera import (  # noqa: E402
    WRIST_CAMERA_NAME,
    PinholeIntrinsics,
    camera_fovy_deg,
)
from quadruped_grasp.params import param  # noqa: E402
from quadruped_grasp.robot_model import (  # noqa: E402
    NOMINAL_TORSO_HEIGHT,
    standing_joint_positions,
    world_mjcf_path,
)
from quadruped_grasp.world_model import (  # noqa: E402
    SORTING_BOX_BODY,
    TARGET_BODY,
    sorting_box_rest_height,
)

CAMERA_NAME = WRIST_CAMERA_NAME

# Command groups: topic owner -> joint order of its effort vector.
COMMAND_GROUPS: dict[str, tuple[str, ...]] = {
    names.LEG_CONTROLLER_NODE: names.LEG_JOINTS,
    names.ARM_CONTROLLER_NODE: names.ARM_CONTROLLER_JOINTS,
}


class CommandRejected(ValueError):
    """An effort command that the simulator refuses (the previous good command stays)."""


@dataclass
class SimConfig:
    physics_dt: float = field(
        default=0.001, metadata=param("s, the physics step (>= 500 Hz)", read_only=True)
    )
    control_dt: float = field(  # one joint state out, one command in per period (200 Hz)
        default=0.005,
        metadata=param("s, the control period: one joint state per period", read_only=True),
    )
    camera_width: int = field(default=640, metadata=param("px", read_only=True, min=16))
    camera_height: int = field(default=480, metadata=param("px", read_only=True, min=16))
    camera_fov_deg: float = field(  # MuJoCo fovy
        default=0.0,
        metadata=param(
            "vertical FOV (deg); 0 = the robot description's wrist camera", read_only=True
        ),
    )
    shadows: bool = field(default=False, metadata=param("render shadows", read_only=True))
    antialias: bool = field(default=False, metadata=param("render with 4x MSAA", read_only=True))
    depth_max_m: float = 6.0  # farther pixels are reported as invalid (0 in 16UC1)
    command_timeout: float = field(
        default=0.05, metadata=param("s of sim time; older effort commands are zeroed", min=0.0)
    )

    def __post_init__(self) -> None:
        ratio = self.control_dt / self.physics_dt
        if self.physics_dt <= 0 or self.physics_dt > 0.002:
            raise ValueError("physics_dt must be in (0, 0.002] s (>= 500 Hz)")
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError("control_dt must be a whole multiple of physics_dt")
        if self.camera_width < 16 or self.camera_height < 16:
            raise ValueError("camera image must be at least 16x16")
        if not 10.0 <= self.fovy_deg <= 170.0:
            raise ValueError("camera_fov_deg must be 0 (the description's) or within [10, 170]")

    @property
    def fovy_deg(self) -> float:
        """The camera's vertical FOV: ``camera_fov_deg``, or the description's when it is 0."""
        return self.camera_fov_deg if self.camera_fov_deg != 0.0 else camera_fovy_deg()

    @property
    def substeps(self) -> int:
        return round(self.control_dt / self.physics_dt)


@dataclass
class JointStateSample:
    time: float
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass
class CameraFrame:
    time: float
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32 metres, NaN where invalid
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def intrinsics(self) -> PinholeIntrinsics:
        h, w = self.depth_m.shape
        return PinholeIntrinsics(self.fx, self.fy, self.cx, self.cy, w, h)

    def depth_mm(self) -> np.ndarray:
        """16UC1 depth in millimetres (0 = invalid), as a RealSense publishes it."""
        mm = np.nan_to_num(self.depth_m * 1000.0, nan=0.0)
        return np.clip(np.rint(mm), 0, 65535).astype(np.uint16)


@dataclass
class _Command:
    efforts: np.ndarray
    stamp: float = -math.inf


@dataclass
class WorldLayout:
    """Where the free bodies start: the target bag and the sorting box (None = parked)."""

    target_xyz_yaw: tuple[float, float, float, float] = (1.55, 0.0, 0.06, 0.0)
    sorting_box_xy_yaw: tuple[float, float, float] | None = None
    torso_height: float = NOMINAL_TORSO_HEIGHT
    joint_positions: dict[str, float] = field(default_factory=standing_joint_positions)


PARK_XY = (0.0, 6.0)


class Simulation:
    """The world, stepped one control period at a time."""

    def __init__(self, config: SimConfig | None = None, world_path: str | None = None):
        self.config = config or SimConfig()
        self.model = mujoco.MjModel.from_xml_path(str(world_path or world_mjcf_path()))
        self.model.opt.timestep = self.config.physics_dt
        self.data = mujoco.MjData(self.model)
        self._joint_names = names.ALL_JOINTS
        self._qpos_idx = np.array([self._joint_qpos(j) for j in self._joint_names])
        self._qvel_idx = np.array([self._joint_dof(j) for j in self._joint_names])
        self._actuator = {j: self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, j) for j in self._joint_names}
        self._commands = {
            g: _Command(np.zeros(len(joints))) for g, joints in COMMAND_GROUPS.items()
        }
        self._ctrl_idx = {
            g: np.array([self._actuator[j] for j in joints]) for g, joints in COMMAND_GROUPS.items()
        }
        self.rejected_commands = {g: 0 for g in COMMAND_GROUPS}
        self.stale_zeroed = {g: 0 for g in COMMAND_GROUPS}
        self._camera_id = self._id(mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        self.model.cam_fovy[self._camera_id] = self.config.fovy_deg
        self.model.vis.quality.offsamples = 4 if self.config.antialias else 0
        self._renderer: mujoco.Renderer | None = None
        self._target_body = self._id(mujoco.mjtObj.mjOBJ_BODY, TARGET_BODY)
        self._box_body = self._id(mujoco.mjtObj.mjOBJ_BODY, SORTING_BOX_BODY)
        self._base_body = self._id(mujoco.mjtObj.mjOBJ_BODY, names.BASE_FRAME)
        self.layout = WorldLayout()
        self.reset()

    # --- set-up ------------------------------------------------------------------------
    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        idx = mujoco.mj_name2id(self.model, kind, name)
        if idx < 0:
            raise KeyError(f"'{name}' not found in the MuJoCo model")
        return idx

    def _joint_qpos(self, joint: str) -> int:
        return int(self.model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, joint)])

    def _joint_dof(self, joint: str) -> int:
        return int(self.model.jnt_dofadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, joint)])

    def _free_qpos(self, body: int) -> int:
        return int(self.model.jnt_qposadr[self.model.body_jntadr[body]])

    def _place_free(self, body: int, xyz: Sequence[float], yaw: float) -> None:
        adr = self._free_qpos(body)
        self.data.qpos[adr : adr + 3] = xyz
        self.data.qpos[adr + 3 : adr + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]

    def reset(self, layout: WorldLayout | None = None) -> None:
        """Robot standing at the layout's torso height, props placed, time 0, commands zeroed."""
        if layout is not None:
            self.layout = layout
        lay = self.layout
        mujoco.mj_resetData(self.model, self.data)
        self._place_free(self._base_body, (0.0, 0.0, lay.torso_height), 0.0)
        for j, value in lay.joint_positions.items():
            self.data.qpos[self._joint_qpos(j)] = value
            if j == names.GRIPPER_JOINT:
                self.data.qpos[self._joint_qpos("gripper_mimic_joint")] = value
        x, y, z, yaw = lay.target_xyz_yaw
        if lay.sorting_box_xy_yaw is None:
            self._place_free(self._box_body, (*PARK_XY, sorting_box_rest_height()), 0.0)
        else:
            bx, by, byaw = lay.sorting_box_xy_yaw
            self._place_free(self._box_body, (bx, by, sorting_box_rest_height()), byaw)
        self._place_free(self._target_body, (x, y, z), yaw)
        self.data.xfrc_applied[:] = 0.0
        for cmd in self._commands.values():
            cmd.efforts[:] = 0.0
            cmd.stamp = -math.inf
        self.data.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    # --- commands ----------------------------------------------------------------------
    def set_command(self, group: str, efforts: Sequence[float]) -> None:
        """Store a controller's effort vector (its joint order); raises CommandRejected."""
        if group not in self._commands:
            raise CommandRejected(f"unknown command group '{group}'")
        values = np.asarray(efforts, dtype=float)
        expected = len(COMMAND_GROUPS[group])
        if values.shape != (expected,):
            raise CommandRejected(
                f"{group} command has {values.size} values, expected {expected} "
                f"({', '.join(COMMAND_GROUPS[group])})"
            )
        if not np.all(np.isfinite(values)):
            raise CommandRejected(f"{group} command contains non-finite values")
        cmd = self._commands[group]
        cmd.efforts[:] = values
        cmd.stamp = self.time

    def apply_body_force(self, body: str, force_xyz: Sequence[float]) -> None:
        """External force at a body's centre of mass (e.g. the scripted drag of the box)."""
        bid = self._id(mujoco.mjtObj.mjOBJ_BODY, body)
        self.data.xfrc_applied[bid, :3] = force_xyz

    def _apply_commands(self) -> None:
        for group, cmd in self._commands.items():
            fresh = self.time - cmd.stamp <= self.config.command_timeout
            if not fresh and np.any(cmd.efforts):
                cmd.efforts[:] = 0.0
                self.stale_zeroed[group] += 1
            self.data.ctrl[self._ctrl_idx[group]] = cmd.efforts

    # --- stepping ----------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def step_control(self) -> None:
        """Advance one control period (``substeps`` physics steps with constant efforts)."""
        self._apply_commands()
        for _ in range(self.config.substeps):
            mujoco.mj_step(self.model, self.data)

    # --- outputs -----------------------------------------------------------------------
    def joint_state(self) -> JointStateSample:
        d = self.data
        effort = np.array([d.actuator_force[self._actuator[j]] for j in self._joint_names])
        return JointStateSample(
            time=self.time,
            names=self._joint_names,
            position=d.qpos[self._qpos_idx].copy(),
            velocity=d.qvel[self._qvel_idx].copy(),
            effort=effort,
        )

    def body_pose(self, body: str) -> tuple[np.ndarray, np.ndarray]:
        """(position, quaternion [x, y, z, w]) of a body in the world."""
        bid = self._id(mujoco.mjtObj.mjOBJ_BODY, body)
        w, x, y, z = self.data.xquat[bid]
        return self.data.xpos[bid].copy(), np.array([x, y, z, w])

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.body_pose(names.BASE_FRAME)

    def target_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.body_pose(TARGET_BODY)

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation matrix) of the wrist camera (camera_link) in the world."""
        mujoco.mj_camlight(self.model, self.data)
        cid = self._camera_id
        return self.data.cam_xpos[cid].copy(), self.data.cam_xmat[cid].reshape(3, 3).copy()

    def intrinsics(self) -> PinholeIntrinsics:
        """The rendered image's pinhole model (square pixels, centre at (W-1)/2)."""
        c = self.config
        return PinholeIntrinsics.from_vertical_fov(c.fovy_deg, c.camera_width, c.camera_height)

    def render_camera(self, hide_target: bool = False) -> CameraFrame:
        """RGB and aligned depth (the same camera, so alignment is exact). ``hide_target``
        renders the scene without the target (a fault injection: the target out of sight)."""
        if self._renderer is None:
            self._renderer = mujoco.Renderer(
                self.model, self.config.camera_height, self.config.camera_width
            )
            flags = self._renderer.scene.flags
            flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.config.shadows
            flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        r = self._renderer
        r.update_scene(self.data, camera=self._camera_id)
        if hide_target:
            target_geoms = self._target_geoms()
            for i in range(r.scene.ngeom):
                g = r.scene.geoms[i]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in target_geoms:
                    g.pos[:] = (0.0, 0.0, -100.0)  # far below the floor: not seen
        rgb = r.render().copy()
        r.enable_depth_rendering()
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        depth[(depth <= 0.0) | (depth > self.config.depth_max_m)] = np.nan
        k = self.intrinsics()
        return CameraFrame(self.time, rgb, depth, k.fx, k.fy, k.cx, k.cy)

    def _target_geoms(self) -> set[int]:
        body = self._id(mujoco.mjtObj.mjOBJ_BODY, TARGET_BODY)
        return {g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] == body}

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
