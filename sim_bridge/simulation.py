"""MuJoCo simulation of the robot and its world, without ROS.

`Simulation` owns the MuJoCo model/data of ``models/robot/world.xml``: it applies effort
commands per controller group, steps one control period of physics at a time, reports joint
states, renders the wrist RGB-D camera and gives ground-truth poses. The ROS node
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
from quadruped_grasp.robot_model import (
    NOMINAL_TORSO_HEIGHT,
    standing_joint_positions,
    world_mjcf_path,
)
from quadruped_grasp.world_model import (
    SORTING_BOX_BODY,
    TARGET_BODY,
    distractor_geometry,
    sorting_box_rest_height,
)
from sim_bridge.rgbd_camera import RgbdCamera

CAMERA_NAME = WRIST_CAMERA_NAME

# Command groups: topic owner -> joint order of its effort vector.
COMMAND_GROUPS: dict[str, tuple[str, ...]] = {
    names.LEG_CONTROLLER_NODE: names.LEG_JOINTS,
    names.ARM_CONTROLLER_NODE: names.ARM_CONTROLLER_JOINTS,
}


@dataclass(frozen=True)
class ImuSample:
    orientation: np.ndarray  # quaternion x, y, z, w (world)
    angular_velocity: np.ndarray  # rad/s, base_link
    linear_acceleration: np.ndarray  # m/s^2, base_link, specific force (gravity included)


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
    # A lost command stream (command_timeout without one) never means zero effort: the drives
    # hold, the way a hydraulic valve that closes keeps its cylinder's pressure (the force it was
    # carrying) and locks the piston. Modelled at the physics rate as the last effort plus a
    # stiff, damped servo on the position where the stream was lost ("hold"); before the first
    # command, the same servo on the starting position. "zero" (no effort) is there for
    # experiments only.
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
    # An effort beyond a joint's actuator limit (the description's actuatorfrcrange) is
    # saturated to it and counted, as a drive's current limiter does; one beyond
    # implausible_effort_factor x the limit is not a control law's output (a unit error, an
    # attack): the whole command is rejected and counted, the previous one stays.
    implausible_effort_factor: float = field(
        default=10.0,
        metadata=param("efforts beyond this x the actuator limit are rejected", min=1.0),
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
class _Command:
    """One controller's command as its drives see it."""

    efforts: np.ndarray
    received: float = -math.inf  # sim time it arrived; never: the drives are not enabled yet
    stamp: float = -math.inf  # the stamp of the state it answers (ordering, latency)
    hold_q: np.ndarray | None = None  # the position held since the stream was lost


@dataclass
class DriveCounters:
    """What the drives of one command group did (the bridge's /diagnostics)."""

    rejected: int = 0  # commands refused (size, names, non-finite, implausible)
    saturated: int = 0  # commands with an effort clipped to the actuator limit
    out_of_order: int = 0  # commands older than the one in force (ignored)
    stale_timeline: int = 0  # commands answering a state from before a reset (ignored)
    fallbacks: int = 0  # times the stream was lost and the drives fell back
    fallback_periods: int = 0  # control periods spent in the fallback
    stale_zeroed: int = 0  # the same with command_loss zero
    startup_hold_periods: int = 0  # control periods held before the first command


@dataclass
class WorldLayout:
    """Where the free bodies start: the target bag, the sorting box (None = parked) and the
    distractors placed on the ground as (body, x, y, yaw) (the others stay parked)."""

    target_xyz_yaw: tuple[float, float, float, float] = (1.55, 0.0, 0.06, 0.0)
    sorting_box_xy_yaw: tuple[float, float, float] | None = None
    distractors: tuple[tuple[str, float, float, float], ...] = ()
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
        self._commands = {
            g: _Command(np.zeros(len(joints))) for g, joints in COMMAND_GROUPS.items()
        }
        self._ctrl_idx = {
            g: np.array([self._actuator[j] for j in joints]) for g, joints in COMMAND_GROUPS.items()
        }
        self.drives = {g: DriveCounters() for g in COMMAND_GROUPS}
        self._orders: dict[str, tuple[tuple[str, ...], np.ndarray]] = {}
        self._qpos_of = {
            g: np.array([self._joint_qpos(j) for j in joints])
            for g, joints in COMMAND_GROUPS.items()
        }
        self._qvel_of = {
            g: np.array([self._joint_dof(j) for j in joints])
            for g, joints in COMMAND_GROUPS.items()
        }
        frc = {
            j: self.model.jnt_actfrcrange[self._id(mujoco.mjtObj.mjOBJ_JOINT, j)]
            for j in self._joint_names
        }
        self.effort_limits = {
            g: np.array([min(-frc[j][0], frc[j][1]) for j in joints])
            for g, joints in COMMAND_GROUPS.items()
        }
        cfg = self.config
        self._hold_gains = {
            names.LEG_CONTROLLER_NODE: (
                np.full(len(names.LEG_JOINTS), cfg.leg_hold_stiffness),
                np.full(len(names.LEG_JOINTS), cfg.leg_hold_damping),
            ),
            names.ARM_CONTROLLER_NODE: (  # the gripper keeps its last force, undamped
                np.array([cfg.arm_hold_stiffness] * len(names.ARM_JOINTS) + [0.0]),
                np.array([cfg.arm_hold_damping] * len(names.ARM_JOINTS) + [0.0]),
            ),
        }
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
        self.data.xfrc_applied[:] = 0.0
        for cmd in self._commands.values():
            cmd.efforts[:] = 0.0
            cmd.received = cmd.stamp = -math.inf
            cmd.hold_q = None
        self.data.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    # --- commands ----------------------------------------------------------------------
    @property
    def rejected_commands(self) -> dict[str, int]:
        return {g: d.rejected for g, d in self.drives.items()}

    @property
    def stale_zeroed(self) -> dict[str, int]:
        return {g: d.stale_zeroed for g, d in self.drives.items()}

    def holding(self, group: str) -> bool:
        """The group's drives are in the fallback hold now."""
        return self._commands[group].hold_q is not None

    def commanded(self, group: str) -> bool:
        """The group has had a command since the last reset (else it holds its start)."""
        return self._commands[group].received != -math.inf

    def set_command(
        self,
        group: str,
        efforts: Sequence[float],
        joint_names: Sequence[str] | None = None,
        stamp: float | None = None,
    ) -> bool:
        """Store a controller's efforts (in the group's joint order, or named by
        ``joint_names``), answering the state of ``stamp``. Raises CommandRejected (counted)
        with the reason; returns True when an effort was saturated to its actuator limit."""
        try:
            values = self._check_command(group, efforts, joint_names)
        except CommandRejected:
            if group in self.drives:
                self.drives[group].rejected += 1
            raise
        cmd = self._commands[group]
        drive = self.drives[group]
        stamp = self.time if stamp is None else float(stamp)
        if stamp < cmd.stamp:  # an older state's answer overtook by a newer one: not applied
            drive.out_of_order += 1
            return False
        limit = self.effort_limits[group]
        clipped = np.clip(values, -limit, limit)
        saturated = bool(np.any(clipped != values))
        drive.saturated += saturated
        cmd.efforts[:] = clipped
        cmd.received = self.time
        cmd.stamp = stamp
        return saturated

    def _check_command(
        self, group: str, efforts: Sequence[float], joint_names: Sequence[str] | None
    ) -> np.ndarray:
        if group not in self._commands:
            raise CommandRejected(f"unknown command group '{group}'")
        joints = COMMAND_GROUPS[group]
        values = np.asarray(efforts, dtype=float)
        expected = len(joints)
        if values.shape != (expected,):
            raise CommandRejected(
                f"{group} command has {values.size} values, expected {expected} "
                f"({', '.join(joints)})"
            )
        if joint_names is not None and len(joint_names):
            values = values[self._command_order(group, tuple(joint_names))]
        if not np.all(np.isfinite(values)):
            raise CommandRejected(f"{group} command contains non-finite values")
        bound = self.config.implausible_effort_factor * self.effort_limits[group]
        if np.any(np.abs(values) > bound):
            k = int(np.argmax(np.abs(values) / bound))
            raise CommandRejected(
                f"{group} command asks {values[k]:.3g} for {joints[k]}, more than "
                f"{self.config.implausible_effort_factor:g} x its actuator limit "
                f"({self.effort_limits[group][k]:g}): not applied"
            )
        return values

    def _command_order(self, group: str, joint_names: tuple[str, ...]) -> np.ndarray:
        """Indices that put a command's named efforts in the group's joint order (the last
        name list is remembered: controllers send the same one every time)."""
        cached = self._orders.get(group)
        if cached is not None and cached[0] == joint_names:
            return cached[1]
        joints = COMMAND_GROUPS[group]
        if len(joint_names) != len(joints) or sorted(joint_names) != sorted(joints):
            raise CommandRejected(
                f"{group} command names {list(joint_names)}, expected each of {list(joints)} once"
            )
        order = {n: i for i, n in enumerate(joint_names)}
        rows = np.array([order[j] for j in joints])
        self._orders[group] = (joint_names, rows)
        return rows

    def apply_body_force(self, body: str, force_xyz: Sequence[float]) -> None:
        """External force at a body's centre of mass (e.g. the scripted drag of the box)."""
        bid = self._id(mujoco.mjtObj.mjOBJ_BODY, body)
        self.data.xfrc_applied[bid, :3] = force_xyz

    def _apply_commands(self) -> None:
        """Fresh commands drive the actuators; a group whose stream was lost falls back."""
        cfg = self.config
        for group, cmd in self._commands.items():
            drive = self.drives[group]
            never = cmd.received == -math.inf
            if not never and self.time - cmd.received <= cfg.command_timeout:
                cmd.hold_q = None
                self.data.ctrl[self._ctrl_idx[group]] = cmd.efforts
            elif cfg.command_loss == "zero":
                if np.any(cmd.efforts):
                    cmd.efforts[:] = 0.0
                    drive.stale_zeroed += 1
                self.data.ctrl[self._ctrl_idx[group]] = cmd.efforts
            else:
                # Before the first command the valves are closed too: the drives hold the
                # position they started in (power-on), with no effort to carry but the servo's.
                # Only a stream that was there and got lost counts as a fallback.
                if cmd.hold_q is None:
                    cmd.hold_q = self.data.qpos[self._qpos_of[group]].copy()
                    if not never:
                        drive.fallbacks += 1
                if never:
                    drive.startup_hold_periods += 1
                else:
                    drive.fallback_periods += 1

    def _apply_holds(self) -> None:
        """The drive hold of every falling-back group, at the physics rate: the last effort
        plus a damped servo on the held position, within the actuator limits."""
        for group, cmd in self._commands.items():
            if cmd.hold_q is None:
                continue
            kp, kd = self._hold_gains[group]
            q = self.data.qpos[self._qpos_of[group]]
            qd = self.data.qvel[self._qvel_of[group]]
            tau = cmd.efforts + kp * (cmd.hold_q - q) - kd * qd
            limit = self.effort_limits[group]
            self.data.ctrl[self._ctrl_idx[group]] = np.clip(tau, -limit, limit)

    # --- stepping ----------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def step_control(self) -> None:
        """Advance one control period (``substeps`` physics steps with constant efforts)."""
        self._apply_commands()
        holding = any(cmd.hold_q is not None for cmd in self._commands.values())
        for _ in range(self.config.substeps):
            if holding:
                self._apply_holds()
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
        c = self.config
        return RgbdCamera(
            self.model, self._camera_id, c.camera_width, c.camera_height,
            shadows=c.shadows, hidden_geoms=self._target_geoms(),
        )  # fmt: skip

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
