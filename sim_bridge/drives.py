"""The robot's drives (no ROS): what each joint's actuator does with the command it was sent.

Two command interfaces per controller group (the leg and the arm controller), as on real
hardware, chosen by what the group last sent:

- **effort** (``set_command``): a torque per joint, held over the control period. The PD loop
  runs in the controller, across the middleware: its delay is the loop's delay.
- **drive** (``set_drive_command``, Unitree's and MIT Cheetah's low-level command, ros2_control's
  position + velocity + effort interfaces): per joint a position and a velocity set-point, a
  feed-forward effort, and the drive's stiffness and damping (``set_drive_gains``, with its
  effort limit). The drive closes the loop itself at the physics rate, on its own encoder:

      tau = clamp(kp (q* - q) + kd (qd* - qd) + tau_ff, -limit, limit),
      q* = clamp(q_des + qd_des * min(t - stamp, horizon))

  where ``stamp`` is the time of the state the set-point was computed for: the drive moves the
  position set-point on along its velocity while the next one is on its way, as a drive
  interpolates between set-points, so a delayed set-point still lands where the trajectory is.
  The loop delay then delays the outer loop only (integral, feed-forward, trajectory), never
  the robot's stiffness. It is MuJoCo's affine actuator, so the law runs in every physics
  step at no Python cost, and implicitly integrated (``implicitfast``).

A lost command stream (``command_timeout`` without one, ``drive_command_timeout`` for the drive
interface, whose set-points stay valid longer than an effort) never means zero effort: the drives
hold, the way a hydraulic valve that closes keeps its cylinder's pressure (the force it was
carrying) and locks the piston: the last effort (or feed-forward) plus a stiff, damped servo on
the position where the stream was lost; before the first command, the same servo on the
starting position. The effort interface's hold is computed here at the physics rate, as it
always was (lockstep episodes of the effort interface are those of before the drive
interface); the drive interface's hold is the drive law with the hold gains.

An effort beyond a joint's actuator limit (the description's ``actuatorfrcrange``) is saturated
to it and counted, as a drive's current limiter does; one beyond ``implausible_effort_factor``
x the limit is not a control law's output (a unit error, an attack): the whole command is
rejected and counted, the previous one stays. Drive commands are checked the same way, and a
drive set-point far outside the joint's range, a velocity far beyond its limit, or a stiffness
or damping that no drive has, is rejected too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np

from quadruped_grasp import names

# Command groups: topic owner -> joint order of its command vectors.
COMMAND_GROUPS: dict[str, tuple[str, ...]] = {
    names.LEG_CONTROLLER_NODE: names.LEG_JOINTS,
    names.ARM_CONTROLLER_NODE: names.ARM_CONTROLLER_JOINTS,
}
COMMAND_INTERFACES = ("effort", "drive")

MAX_STIFFNESS = 1e5  # N*m/rad: beyond any drive's position loop (the legs' is 4e3)
MAX_DAMPING = 1e4  # N*m*s/rad
POSITION_MARGIN = 0.5  # rad (m): a set-point this far outside the joint's range is refused
VELOCITY_FACTOR = 10.0  # a velocity set-point beyond this x the joint's limit is refused


class CommandRejected(ValueError):
    """A command the drives refuse (the previous good command stays)."""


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
    drive_commands: int = 0  # accepted commands of the drive interface
    saturated_periods: int = 0  # drive interface: control periods with a joint at its limit


@dataclass
class DriveGains:
    """The drive's loop of each joint of a group (group order)."""

    stiffness: np.ndarray
    damping: np.ndarray
    max_effort: np.ndarray  # within the description's limit


@dataclass
class _Command:
    """One group's command as its drives see it."""

    efforts: np.ndarray  # effort interface: the efforts; drive interface: the feed-forward
    received: float = -math.inf  # sim time it arrived; never: the drives are not enabled yet
    stamp: float = -math.inf  # the stamp of the state it answers (ordering, latency)
    hold_q: np.ndarray | None = None  # the position held since the stream was lost
    position: np.ndarray | None = None  # drive interface: set-points (None: effort interface)
    velocity: np.ndarray | None = None


@dataclass(frozen=True)
class DriveConfig:
    """The part of the simulator's configuration the drives read (SimConfig has them all)."""

    command_timeout: float
    command_loss: str
    hold_gains: Mapping[str, tuple[np.ndarray, np.ndarray]]
    implausible_effort_factor: float
    extrapolation_horizon: float = 0.25
    drive_command_timeout: float = 0.25  # the drive interface's command_timeout


@dataclass
class _Group:
    joints: tuple[str, ...]
    ctrl: np.ndarray  # actuator index per joint
    qpos: np.ndarray
    qvel: np.ndarray
    jnt: np.ndarray  # joint index per joint
    limit: np.ndarray  # the description's effort limit
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    command: _Command = field(init=False)
    gains: DriveGains | None = None
    counters: DriveCounters = field(default_factory=DriveCounters)
    order: tuple[tuple[str, ...], np.ndarray] | None = None  # the last name list's order

    def __post_init__(self) -> None:
        self.command = _Command(np.zeros(len(self.joints)))


class Drives:
    """Every group's drives on one MuJoCo model and data."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        config: DriveConfig,
        velocity_limits: Mapping[str, float],
        clock,
    ):
        self.model, self.data, self.config = model, data, config
        self._clock = clock  # () -> sim time
        self.groups: dict[str, _Group] = {}
        for g, joints in COMMAND_GROUPS.items():
            jnt = np.array([_id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints])
            frc = model.jnt_actfrcrange[jnt]
            self.groups[g] = _Group(
                joints=joints,
                ctrl=np.array([_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, j) for j in joints]),
                qpos=model.jnt_qposadr[jnt].copy(),
                qvel=model.jnt_dofadr[jnt].copy(),
                jnt=jnt,
                limit=np.minimum(-frc[:, 0], frc[:, 1]),
                lower=model.jnt_range[jnt, 0].copy(),
                upper=model.jnt_range[jnt, 1].copy(),
                velocity_limit=np.array([velocity_limits.get(j, math.inf) for j in joints]),
            )
        # every actuator is affine: force = ctrl + b1 q + b2 qd (b = 0: the effort interface)
        model.actuator_biastype[:] = mujoco.mjtBias.mjBIAS_AFFINE
        model.actuator_biasprm[:] = 0.0
        self._frcrange = model.jnt_actfrcrange.copy()

    # --- state -----------------------------------------------------------------------------
    @property
    def counters(self) -> dict[str, DriveCounters]:
        return {g: grp.counters for g, grp in self.groups.items()}

    @property
    def effort_limits(self) -> dict[str, np.ndarray]:
        return {g: grp.limit for g, grp in self.groups.items()}

    def interface(self, group: str) -> str:
        """The command interface the group uses now (the kind of its last command)."""
        return "effort" if self.groups[group].command.position is None else "drive"

    def holding(self, group: str) -> bool:
        return self.groups[group].command.hold_q is not None

    def has_gains(self, group: str) -> bool:
        """The drive interface's gains are in (a drive command can run)."""
        return group in self.groups and self.groups[group].gains is not None

    def commanded(self, group: str) -> bool:
        return self.groups[group].command.received != -math.inf

    def reset(self) -> None:
        """Commands cleared; the drive gains kept (a drive keeps its configuration when the world
        is reset, and the controllers send their latched gains once)."""
        self.model.actuator_biasprm[:] = 0.0
        self.model.jnt_actfrcrange[:] = self._frcrange
        for grp in self.groups.values():
            grp.command = _Command(np.zeros(len(grp.joints)))
            if grp.gains is not None:
                cap = grp.gains.max_effort
                self.model.jnt_actfrcrange[grp.jnt] = np.column_stack([-cap, cap])
        self.data.ctrl[:] = 0.0

    # --- commands --------------------------------------------------------------------------
    def _group(self, group: str) -> _Group:
        if group not in self.groups:
            raise CommandRejected(f"unknown command group '{group}'")
        return self.groups[group]

    def _reject(self, group: str, why: str) -> CommandRejected:
        if group in self.groups:
            self.groups[group].counters.rejected += 1
        return CommandRejected(why)

    def _vector(self, group: str, what: str, values, joint_names) -> np.ndarray:
        """``values`` in the group's joint order (named by ``joint_names``), checked for size
        and finiteness."""
        grp = self._group(group)
        v = np.asarray(values, dtype=float)
        if v.shape != (len(grp.joints),):
            raise self._reject(
                group,
                f"{group} {what} has {v.size} values, expected "
                f"{len(grp.joints)} ({', '.join(grp.joints)})",
            )
        if joint_names is not None and len(joint_names):
            v = v[self._order(group, tuple(joint_names))]
        if not np.all(np.isfinite(v)):
            raise self._reject(group, f"{group} {what} contains non-finite values")
        return v

    def _order(self, group: str, joint_names: tuple[str, ...]) -> np.ndarray:
        """Indices that put named values in the group's joint order (the last name list is
        remembered: controllers send the same one every time)."""
        grp = self.groups[group]
        if grp.order is not None and grp.order[0] == joint_names:
            return grp.order[1]
        if len(joint_names) != len(grp.joints) or sorted(joint_names) != sorted(grp.joints):
            raise self._reject(
                group,
                f"{group} command names {list(joint_names)}, expected each "
                f"of {list(grp.joints)} once",
            )
        index = {n: i for i, n in enumerate(joint_names)}
        rows = np.array([index[j] for j in grp.joints])
        grp.order = (joint_names, rows)
        return rows

    def _plausible_efforts(self, group: str, values: np.ndarray, bound: np.ndarray) -> None:
        grp = self.groups[group]
        limit = self.config.implausible_effort_factor * bound
        if np.any(np.abs(values) > limit):
            k = int(np.argmax(np.abs(values) / limit))
            raise self._reject(
                group,
                f"{group} command asks {values[k]:.3g} for {grp.joints[k]}, more than "
                f"{self.config.implausible_effort_factor:g} x its actuator limit "
                f"({bound[k]:g}): not applied",
            )

    def _accept(self, group: str, stamp: float | None) -> _Command | None:
        """The group's command to overwrite for a command answering ``stamp``, or None when
        an older state's answer overtook by a newer one (counted, not applied)."""
        grp = self.groups[group]
        cmd = grp.command
        stamp = self._clock() if stamp is None else float(stamp)
        if stamp < cmd.stamp:
            grp.counters.out_of_order += 1
            return None
        cmd.received = self._clock()
        cmd.stamp = stamp
        return cmd

    def set_command(self, group, efforts, joint_names=None, stamp=None) -> bool:
        """The effort interface: efforts in the group's joint order (or named by
        ``joint_names``) answering the state of ``stamp``. Raises CommandRejected (counted)
        with the reason; returns True when an effort was saturated to its actuator limit."""
        grp = self._group(group)
        values = self._vector(group, "command", efforts, joint_names)
        self._plausible_efforts(group, values, grp.limit)
        cmd = self._accept(group, stamp)
        if cmd is None:
            return False
        clipped = np.clip(values, -grp.limit, grp.limit)
        saturated = bool(np.any(clipped != values))
        grp.counters.saturated += saturated
        cmd.efforts[:] = clipped
        if cmd.position is not None:  # from the drive interface: the description's limits again
            self.model.jnt_actfrcrange[grp.jnt] = self._frcrange[grp.jnt]
        cmd.position = cmd.velocity = None
        return saturated

    def set_drive_gains(self, group, stiffness, damping, max_effort, joint_names=None) -> None:
        """The drive's loop per joint: stiffness (N*m/rad), damping (N*m*s/rad) and an effort
        limit within the description's (a gripper's force cap). Raises CommandRejected."""
        grp = self._group(group)
        kp = self._vector(group, "stiffness", stiffness, joint_names)
        kd = self._vector(group, "damping", damping, joint_names)
        cap = self._vector(group, "effort limit", max_effort, joint_names)
        for what, v, hi in (("stiffness", kp, MAX_STIFFNESS), ("damping", kd, MAX_DAMPING)):
            if np.any(v < 0.0) or np.any(v > hi):
                raise self._reject(group, f"{group} drive {what} must be in [0, {hi:g}]")
        if np.any(cap <= 0.0):
            raise self._reject(group, f"{group} drive effort limits must be > 0")
        cap = np.minimum(cap, grp.limit)
        grp.gains = DriveGains(kp, kd, cap)
        self.model.jnt_actfrcrange[grp.jnt] = np.column_stack([-cap, cap])

    def set_drive_command(
        self, group, positions, velocities, efforts, joint_names=None, stamp=None
    ) -> bool:
        """The drive interface: position and velocity set-points and feed-forward efforts
        answering the state of ``stamp``, run with the group's drive gains. Raises
        CommandRejected (counted); returns True when a feed-forward effort was saturated."""
        grp = self._group(group)
        if grp.gains is None:
            raise self._reject(group, f"{group} drive command before its drive gains")
        q = self._vector(group, "positions", positions, joint_names)
        qd = self._vector(group, "velocities", velocities, joint_names)
        tau = self._vector(group, "efforts", efforts, joint_names)
        self._plausible_efforts(group, tau, grp.gains.max_effort)
        outside = (q < grp.lower - POSITION_MARGIN) | (q > grp.upper + POSITION_MARGIN)
        if np.any(outside):
            k = int(np.argmax(outside))
            raise self._reject(
                group,
                f"{group} set-point {q[k]:.3g} for {grp.joints[k]} is far "
                f"outside its range [{grp.lower[k]:g}, {grp.upper[k]:g}]",
            )
        if np.any(np.abs(qd) > VELOCITY_FACTOR * grp.velocity_limit):
            raise self._reject(
                group,
                f"{group} velocity set-points beyond {VELOCITY_FACTOR:g} x the joints' limits",
            )
        cmd = self._accept(group, stamp)
        if cmd is None:
            return False
        cap = grp.gains.max_effort
        clipped = np.clip(tau, -cap, cap)
        saturated = bool(np.any(clipped != tau))
        grp.counters.saturated += saturated
        grp.counters.drive_commands += 1
        cmd.efforts[:] = clipped
        cmd.position, cmd.velocity = q, qd
        return saturated

    # --- the physics side --------------------------------------------------------------------
    def _affine(self, grp: _Group, kp, kd, ctrl) -> None:
        """force = ctrl - kp q - kd qd on the group's actuators (kp = kd = 0: ctrl is the force)."""
        prm = self.model.actuator_biasprm
        prm[grp.ctrl, 1] = -kp
        prm[grp.ctrl, 2] = -kd
        self.data.ctrl[grp.ctrl] = ctrl

    def before_control_period(self) -> bool:
        """Fresh commands drive the actuators; a group whose stream was lost falls back.
        True when a group of the effort interface holds (its hold runs every physics step)."""
        cfg, now = self.config, self._clock()
        python_hold = False
        for group, grp in self.groups.items():
            cmd, counters = grp.command, grp.counters
            never = cmd.received == -math.inf
            drive = cmd.position is not None
            timeout = cfg.drive_command_timeout if drive else cfg.command_timeout
            if not never and now - cmd.received <= timeout:
                cmd.hold_q = None
                if drive:
                    g = grp.gains
                    age = min(max(now - cmd.stamp, 0.0), cfg.extrapolation_horizon)
                    q = np.clip(cmd.position + cmd.velocity * age, grp.lower, grp.upper)
                    self._affine(
                        grp,
                        g.stiffness,
                        g.damping,
                        g.stiffness * q + g.damping * cmd.velocity + cmd.efforts,
                    )
                else:
                    self._affine(grp, 0.0, 0.0, cmd.efforts)
                continue
            if cfg.command_loss == "zero":
                if np.any(cmd.efforts):
                    cmd.efforts[:] = 0.0
                    counters.stale_zeroed += 1
                self._affine(grp, 0.0, 0.0, cmd.efforts)
                continue
            # Before the first command the valves are closed too: the drives hold the position
            # they started in (power-on), with no effort to carry but the servo's. Only a
            # stream that was there and got lost counts as a fallback.
            if cmd.hold_q is None:
                cmd.hold_q = self.data.qpos[grp.qpos].copy()
                if not never:
                    counters.fallbacks += 1
            if never:
                counters.startup_hold_periods += 1
            else:
                counters.fallback_periods += 1
            if drive:
                kp, kd = cfg.hold_gains[group]
                self._affine(grp, kp, kd, kp * cmd.hold_q + cmd.efforts)
            else:
                python_hold = True
        return python_hold

    def before_physics_step(self) -> None:
        """The effort interface's hold at the physics rate: the last effort plus a damped
        servo on the held position, within the actuator limits."""
        for group, grp in self.groups.items():
            cmd = grp.command
            if cmd.hold_q is None or cmd.position is not None:
                continue
            kp, kd = self.config.hold_gains[group]
            q = self.data.qpos[grp.qpos]
            qd = self.data.qvel[grp.qvel]
            tau = cmd.efforts + kp * (cmd.hold_q - q) - kd * qd
            self.data.ctrl[grp.ctrl] = np.clip(tau, -grp.limit, grp.limit)

    def after_control_period(self) -> None:
        """Count the drive interface's periods with a joint at its effort limit."""
        force = self.data.actuator_force
        for grp in self.groups.values():
            if grp.command.position is not None and grp.gains is not None:
                at_limit = np.abs(force[grp.ctrl]) >= grp.gains.max_effort * (1.0 - 1e-9)
                grp.counters.saturated_periods += bool(np.any(at_limit))


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    idx = mujoco.mj_name2id(model, kind, name)
    if idx < 0:
        raise KeyError(f"'{name}' not found in the MuJoCo model")
    return idx


def joint_velocity_limits(robot_limits) -> dict[str, float]:
    """{joint: velocity limit} from a RobotModel's JointLimits."""
    return dict(zip(robot_limits.names, robot_limits.velocity, strict=True))
