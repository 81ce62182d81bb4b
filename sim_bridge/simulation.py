"""MuJoCo simulation of the robot and its world, without ROS.

`Simulation` owns the MuJoCo model/data of ``models/robot/world.xml``: its drives
(``sim_bridge.drives``: the effort and the drive command interface, the hold on command loss)
take each controller group's commands, it steps one control period of physics at a time,
reports joint states, renders the wrist RGB-D camera and gives ground-truth poses. The ROS node
(`sim_bridge_node`) only wires this to topics, so tests and benchmarks can drive it directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from quadruped_grasp import names
from quadruped_grasp.camera import (
    WRIST_CAMERA_NAME,
    PinholeIntrinsics,
    camera_fovy_deg,
)
from quadruped_grasp.depth_sensor import (
    DEPTH_NOISE_MODELS,
    StereoDepthModel,
    draw_misregistration,
    simulate_stereo_depth,
)
from quadruped_grasp.params import param
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT, RobotModel, world_mjcf_path
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.world_model import (
    SORTING_BOX_BODY,
    TARGET_BODY,
    distractor_geometry,
    sorting_box_rest_height,
    supply_bag_body,
    target_half_height,
)
from sim_bridge import select_pyopengl_platform
from sim_bridge.drives import (  # noqa: F401 (COMMAND_GROUPS, CommandRejected: the bridge's API)
    COMMAND_GROUPS,
    CommandRejected,
    DriveConfig,
    DriveCounters,
    Drives,
    joint_velocity_limits,
)
from sim_bridge.rgbd_camera import RgbdCamera

CAMERA_NAME = WRIST_CAMERA_NAME


@dataclass(frozen=True)
class ImuSample:
    orientation: np.ndarray  # quaternion x, y, z, w (world)
    angular_velocity: np.ndarray  # rad/s, base_link
    linear_acceleration: np.ndarray  # m/s^2, base_link, specific force (gravity included)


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
    # What the depth camera makes of the rendered depth: a RealSense D435's stereo shadows,
    # range-dependent noise, edge dropout, holes on dark and saturated surfaces, minimum range,
    # a 1-3 px depth-to-colour misregistration and 1 mm steps (quadruped_grasp.depth_sensor),
    # seeded by the scenario seed and each frame's sim time; "off" gives the perfect depth.
    depth_noise: str = field(
        default="d435",
        metadata=param(
            "depth camera model: d435 (stereo noise and holes, seeded) | off (perfect depth)",
            choices=DEPTH_NOISE_MODELS,
            read_only=True,
        ),
    )
    command_timeout: float = field(
        default=0.05,
        metadata=param(
            "s of sim time without a command before the drives fall back (command_loss)", min=0.0
        ),
    )
    # A lost command stream: the drives hold (sim_bridge.drives); "zero" for experiments only.
    command_loss: str = field(
        default="hold",
        metadata=param(
            "hold (last effort + damped position hold) | zero", choices=("hold", "zero")
        ),
    )
    leg_hold_stiffness: float = field(
        default=6000.0, metadata=param("N*m/rad of the legs' drive hold", min=0.0)
    )
    leg_hold_damping: float = field(
        default=150.0, metadata=param("N*m*s/rad of the legs' drive hold", min=0.0)
    )
    arm_hold_stiffness: float = field(
        default=2000.0,
        metadata=param("N*m/rad of the arm's drive hold (the gripper keeps its force)", min=0.0),
    )
    arm_hold_damping: float = field(
        default=60.0, metadata=param("N*m*s/rad of the arm's drive hold", min=0.0)
    )
    # Saturated to the actuator limit, counted; beyond this factor rejected (sim_bridge.drives).
    implausible_effort_factor: float = field(
        default=10.0,
        metadata=param("efforts beyond this x the actuator limit are rejected", min=1.0),
    )
    drive_extrapolation_horizon: float = field(
        default=0.25,
        metadata=param(
            "s: the drive interface moves a set-point on along its velocity for at most this "
            "long after the state it answers",
            min=0.0,
        ),
    )
    drive_command_timeout: float = field(
        default=0.25,
        metadata=param(
            "s of sim time without a drive-interface command before the drives hold (its "
            "set-points stay valid for longer than an effort)",
            min=0.0,
        ),
    )

    def __post_init__(self) -> None:
        ratio = self.control_dt / self.physics_dt
        if self.physics_dt <= 0 or self.physics_dt > 0.002:
            raise ValueError("physics_dt must be in (0, 0.002] s (>= 500 Hz)")
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError("control_dt must be a whole multiple of physics_dt")
        if self.camera_width < 16 or self.camera_height < 16:
            raise ValueError("camera image must be at least 16x16")
        if self.depth_noise not in DEPTH_NOISE_MODELS:
            raise ValueError(f"depth_noise must be one of {list(DEPTH_NOISE_MODELS)}")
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
class WorldLayout:
    """Where the free bodies start: the target bag, the sorting box (None = parked), the
    distractors placed on the ground as (body, x, y, yaw) (the others stay parked) and, in the
    clear world only, more supply bags on the ground as (x, y, yaw): ``supply_bag_1``, ...
    (``quadruped_grasp.world_model.supply_bag_body``)."""

    target_xyz_yaw: tuple[float, float, float, float] = (1.55, 0.0, 0.06, 0.0)
    sorting_box_xy_yaw: tuple[float, float, float] | None = None
    distractors: tuple[tuple[str, float, float, float], ...] = ()
    bags: tuple[tuple[float, float, float], ...] = ()
    torso_height: float = NOMINAL_TORSO_HEIGHT
    joint_positions: dict[str, float] = field(default_factory=standing_joint_positions)


PARK_XY = (0.0, 6.0)


class Simulation:
    """The world, stepped one control period at a time."""

    def __init__(
        self, config: SimConfig | None = None, world_path: str | None = None, seed: int = 0
    ):
        """``seed`` seeds the depth camera's noise (with each frame's sim time)."""
        self.config = config or SimConfig()
        self.seed = int(seed)
        self.depth_model = StereoDepthModel(max_range_m=self.config.depth_max_m)
        self.depth_misregistration = draw_misregistration(np.random.default_rng((self.seed, 31)))
        self.model = mujoco.MjModel.from_xml_path(str(world_path or world_mjcf_path()))
        self.model.opt.timestep = self.config.physics_dt
        self.data = mujoco.MjData(self.model)
        self._joint_names = names.ALL_JOINTS
        self._qpos_idx = np.array([self._joint_qpos(j) for j in self._joint_names])
        self._qvel_idx = np.array([self._joint_dof(j) for j in self._joint_names])
        self._actuator = {j: self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, j) for j in self._joint_names}
        cfg = self.config
        hold_gains = {
            names.LEG_CONTROLLER_NODE: (
                np.full(len(names.LEG_JOINTS), cfg.leg_hold_stiffness),
                np.full(len(names.LEG_JOINTS), cfg.leg_hold_damping),
            ),
            names.ARM_CONTROLLER_NODE: (  # the gripper keeps its last force, undamped
                np.array([cfg.arm_hold_stiffness] * len(names.ARM_JOINTS) + [0.0]),
                np.array([cfg.arm_hold_damping] * len(names.ARM_JOINTS) + [0.0]),
            ),
        }
        self.actuation = Drives(
            self.model,
            self.data,
            DriveConfig(
                cfg.command_timeout,
                cfg.command_loss,
                hold_gains,
                cfg.implausible_effort_factor,
                cfg.drive_extrapolation_horizon,
                cfg.drive_command_timeout,
            ),
            joint_velocity_limits(RobotModel().limits(self._joint_names)),
            clock=lambda: self.time,
        )
        self._camera_id = self._id(mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        self.model.cam_fovy[self._camera_id] = self.config.fovy_deg
        self.model.vis.quality.offsamples = 4 if self.config.antialias else 0
        self._renderer: RgbdCamera | None = None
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

    def mujoco_warnings(self) -> dict[str, int]:
        """MuJoCo's own warnings since the last reset (``mjData.warning``: a bad control, an
        unstable simulation, ...), by name, those that happened only. Every control reaches
        MuJoCo within the actuator limits, so ``badctrl`` stays absent."""
        out = {}
        for name in dir(mujoco.mjtWarning):
            if name.startswith("mjWARN_"):
                n = int(self.data.warning[int(getattr(mujoco.mjtWarning, name))].number)
                if n:
                    out[name.removeprefix("mjWARN_").lower()] = n
        return out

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
        rest = distractor_geometry()
        for body, dx, dy, dyaw in lay.distractors:  # mj_resetData parked the others
            if body not in rest:
                raise ValueError(f"unknown distractor '{body}' (one of {sorted(rest)})")
            self._place_free(
                self._id(mujoco.mjtObj.mjOBJ_BODY, body), (dx, dy, rest[body][0]), dyaw
            )
        for k, (bx, by, byaw) in enumerate(lay.bags, start=1):  # the clear world's
            body = supply_bag_body(k)
            if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body) < 0:
                raise ValueError(f"{len(lay.bags) + 1} bags need the clear world (no '{body}')")
            on_ground = (bx, by, target_half_height())
            self._place_free(self._id(mujoco.mjtObj.mjOBJ_BODY, body), on_ground, byaw)
        self.data.xfrc_applied[:] = 0.0
        self.actuation.reset()
        mujoco.mj_forward(self.model, self.data)

    # --- commands (sim_bridge.drives) ---------------------------------------------------
    @property
    def drives(self) -> dict[str, DriveCounters]:
        """What each group's drives did (counters)."""
        return self.actuation.counters

    @property
    def effort_limits(self) -> dict[str, np.ndarray]:
        return self.actuation.effort_limits

    @property
    def rejected_commands(self) -> dict[str, int]:
        return {g: d.rejected for g, d in self.drives.items()}

    @property
    def stale_zeroed(self) -> dict[str, int]:
        return {g: d.stale_zeroed for g, d in self.drives.items()}

    def holding(self, group: str) -> bool:
        """The group's drives are in the fallback hold now."""
        return self.actuation.holding(group)

    def commanded(self, group: str) -> bool:
        """The group has had a command since the last reset (else it holds its start)."""
        return self.actuation.commanded(group)

    def set_command(self, group, efforts, joint_names=None, stamp=None) -> bool:
        """The effort interface (``Drives.set_command``)."""
        return self.actuation.set_command(group, efforts, joint_names, stamp)

    def set_drive_command(
        self, group, positions, velocities, efforts, joint_names=None, stamp=None
    ) -> bool:
        """The drive interface's set-points (``Drives.set_drive_command``)."""
        return self.actuation.set_drive_command(
            group, positions, velocities, efforts, joint_names, stamp
        )

    def has_drive_gains(self, group: str) -> bool:
        return self.actuation.has_gains(group)

    def set_drive_gains(self, group, stiffness, damping, max_effort, joint_names=None) -> None:
        """The drive interface's stiffness, damping and effort limit (``Drives``)."""
        self.actuation.set_drive_gains(group, stiffness, damping, max_effort, joint_names)

    def apply_body_force(self, body: str, force_xyz: Sequence[float]) -> None:
        """External force at a body's centre of mass (e.g. the scripted drag of the box)."""
        bid = self._id(mujoco.mjtObj.mjOBJ_BODY, body)
        self.data.xfrc_applied[bid, :3] = force_xyz

    # --- stepping ----------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def step_control(self) -> None:
        """Advance one control period (``substeps`` physics steps with constant efforts)."""
        python_hold = self.actuation.before_control_period()
        for _ in range(self.config.substeps):
            if python_hold:
                self.actuation.before_physics_step()
            mujoco.mj_step(self.model, self.data)
        self.actuation.after_control_period()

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

    def imu(self) -> ImuSample:
        """What an IMU at base_link's origin measures: orientation (x, y, z, w) in the world
        (a real IMU's is in its own world-fixed frame: yaw drifts; here it does not), angular
        velocity and specific force (linear acceleration minus gravity: +9.81 m/s^2 up at rest)
        in base_link. The free joint's qvel[3:6] is already in the body frame."""
        bid = self._id(mujoco.mjtObj.mjOBJ_BODY, names.BASE_FRAME)
        jnt = int(self.model.body_jntadr[bid])
        v = int(self.model.jnt_dofadr[jnt])
        rotation = self.data.xmat[bid].reshape(3, 3)
        accel_world = self.data.qacc[v : v + 3] - self.model.opt.gravity
        w, x, y, z = self.data.xquat[bid]
        return ImuSample(
            orientation=np.array([x, y, z, w]),
            angular_velocity=self.data.qvel[v + 3 : v + 6].copy(),
            linear_acceleration=rotation.T @ accel_world,
        )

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

    def make_camera(self) -> RgbdCamera:
        """A renderer of the wrist camera (create and use it in one thread)."""
        select_pyopengl_platform()
        c = self.config
        return RgbdCamera(
            self.model,
            self._camera_id,
            c.camera_width,
            c.camera_height,
            shadows=c.shadows,
            hidden_geoms=self._target_geoms(),
        )

    def frame(self, time: float, rgb: np.ndarray, depth: np.ndarray) -> CameraFrame:
        """A CameraFrame of a render: depth beyond the sensor's range (or none) is invalid;
        with ``depth_noise`` d435, what the stereo camera makes of it (seeded by sim time)."""
        depth[(depth <= 0.0) | (depth > self.config.depth_max_m)] = np.nan
        k = self.intrinsics()
        if self.config.depth_noise == "d435":
            rng = np.random.default_rng((self.seed, 37, round(time * 1e6)))
            depth = simulate_stereo_depth(
                depth, k.fx, rng, rgb, self.depth_model, self.depth_misregistration
            )
        return CameraFrame(time, rgb, depth, k.fx, k.fy, k.cx, k.cy)

    def camera_state(self) -> np.ndarray:
        """What a render of this instant needs (the positions), for a camera in another thread."""
        return self.data.qpos.copy()

    def render_camera(self, hide_target: bool = False) -> CameraFrame:
        """RGB and aligned depth (the same camera, so alignment is exact). ``hide_target``
        renders the scene without the target (a fault injection: the target out of sight)."""
        if self._renderer is None:
            self._renderer = self.make_camera()
        rgb, depth = self._renderer.render(self.data, hide_target)
        return self.frame(self.time, rgb, depth)

    def _target_geoms(self) -> set[int]:
        body = self._id(mujoco.mjtObj.mjOBJ_BODY, TARGET_BODY)
        return {g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] == body}

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
