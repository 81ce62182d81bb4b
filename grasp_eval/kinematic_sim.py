"""Kinematic simulation for Table 4: the visibility ratio (eq. 26) of a grasp approach.

The arm follows the published joint trajectories exactly (kinematic, no dynamics) at 100 Hz,
the rate of the paper's logs. A simulated GDC reports the true grasp pose at 10 Hz whenever
the target is inside the camera's visibility cone (the cone's full angle is the FOV under
test), as a detector can only see what is in view. The episode starts at the first detection
(the start pose sees the target by construction) and ends when the jaw starts closing at the
end of the approach; theta = t_in / t (eq. 26), t_in being the time with the target in the cone.

Ours runs the full JointTrajectoryPlanner (replanning, eq. 22 optimisation with the FOV under
test, blind approach within d_min). A baseline plans one joint path to the same IK goal (the
target does not move in Table 4), which is executed with the same time law (joint speed limit,
slow-down near the target); its visibility is measured on the same 100 Hz samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from grasp_eval.baselines import ArmValidity, densify
from jtp_planner.interpolation import TimingConfig, sample_trajectory, segment_times
from jtp_planner.kinematics import ArmKinematics, GraspPose
from jtp_planner.planner import JointTrajectoryPlanner
from jtp_planner.planner_config import PlannerConfig
from jtp_planner.visibility import view_angle
from quadruped_grasp import names
from quadruped_grasp.approach import D_MIN_M
from quadruped_grasp.standing import standing_joint_positions
from quadruped_grasp.wire import Phase


@dataclass(frozen=True)
class EpisodeConfig:
    dt: float = 0.01  # s, 100 Hz
    detection_period: float = 0.1  # s, the simulated GDC's rate
    max_duration: float = 60.0  # s, an episode that has not closed the jaw by then fails
    densify_step: float = 0.02  # rad, baseline paths are resampled this finely
    # m: out-of-view time with the tool closer is counted apart (the planner's d_min)
    near_distance: float = D_MIN_M


@dataclass(frozen=True)
class EpisodeResult:
    planner: str
    fov_deg: float
    duration: float  # t of eq. 26
    time_in_view: float  # t_in of eq. 26
    reached: bool
    final_error: float  # m, tool point to target at the end
    invalid_time: float  # s spent in states the ArmValidity model rejects
    fallbacks: int = 0  # eq. 22 solves that fell back to the unoptimised waypoint
    # Out-of-view time with the tool within ``EpisodeConfig.near_distance`` (d_min) of the
    # target: the final approach, which Algorithm 1 does not optimise (steps 14-19).
    out_of_view_near: float = 0.0

    @property
    def ratio(self) -> float:
        return self.time_in_view / self.duration if self.duration > 0 else 0.0

    @property
    def out_of_view_far(self) -> float:
        """Out-of-view time with the tool beyond d_min (where eq. 22 acts)."""
        return max(self.duration - self.time_in_view - self.out_of_view_near, 0.0)


def in_view(kin: ArmKinematics, thetas: np.ndarray, target: np.ndarray, fov_deg: float):
    """Target inside the visibility cone (eq. 16 angle <= FOV / 2) for each row of ``thetas``."""
    return view_angle(kin, thetas, target) <= math.radians(fov_deg) / 2.0 + 1e-12


def run_ours(
    kin: ArmKinematics,
    start: np.ndarray,
    grasp: GraspPose,
    fov_deg: float,
    validity: ArmValidity,
    planner_config: PlannerConfig | None = None,
    config: EpisodeConfig = EpisodeConfig(),
) -> EpisodeResult:
    """One closed-loop episode of our planner with a camera of ``fov_deg``."""
    base = planner_config or PlannerConfig()
    visibility = replace(base.plan.visibility, fov_deg=fov_deg)
    pcfg = replace(base, plan=replace(base.plan, visibility=visibility))
    planner = JointTrajectoryPlanner(pcfg, kinematics=kin)
    legs = {j: v for j, v in standing_joint_positions().items() if j in names.LEG_JOINTS}
    theta = np.asarray(start, dtype=float).copy()
    traj = None
    target = grasp.position
    t, t_in, t_bad, t_out_near = 0.0, 0.0, 0.0, 0.0
    next_detection = 0.0
    steps = int(config.max_duration / config.dt)
    closed = False
    for _ in range(steps):
        planner.on_joint_state((*names.ARM_JOINTS, *legs), (*theta.tolist(), *legs.values()), t)
        visible = bool(in_view(kin, theta, target, fov_deg))
        if t + 1e-9 >= next_detection:
            next_detection += config.detection_period
            if visible:
                out = planner.on_grasp(grasp, t)
                traj = out.arm_trajectory or traj
        out = planner.update(t)
        traj = out.arm_trajectory or traj
        if planner.phase in (Phase.CLOSING, Phase.DONE):
            closed = True
            break
        if planner.phase is Phase.FAILED:
            break
        # account this step, then move
        t_in += config.dt if visible else 0.0
        if not visible and np.linalg.norm(kin.tool_point(theta) - target) < config.near_distance:
            t_out_near += config.dt
        t_bad += 0.0 if validity.valid(kin, theta)[0] else config.dt
        t += config.dt
        if traj is not None:
            theta = sample_trajectory(
                traj.times_from_start,
                _traj_start(planner, traj),
                traj.positions,
                t - traj.start_time,
            )
    err = float(np.linalg.norm(kin.tool_point(theta) - target))
    return EpisodeResult(
        "ours", fov_deg, t, t_in, closed, err, t_bad, planner.stats.visibility.fallbacks, t_out_near
    )


def _traj_start(planner: JointTrajectoryPlanner, traj) -> np.ndarray:
    plan = planner.plan
    if plan is not None and plan.start_time == traj.start_time:
        return plan.start
    return traj.positions[0]


def evaluate_path(
    kin: ArmKinematics,
    name: str,
    path: np.ndarray,
    grasp: GraspPose,
    fovs_deg,
    validity: ArmValidity,
    timing: TimingConfig | None = None,
    config: EpisodeConfig = EpisodeConfig(),
) -> list[EpisodeResult]:
    """Execute a baseline's joint path with the shared time law; one result per FOV."""
    timing = timing or TimingConfig()
    target = grasp.position
    dense = densify(np.asarray(path, dtype=float), config.densify_step)
    start, wps = dense[0], dense[1:]
    dist = np.linalg.norm(kin.tool_point(wps) - target, axis=1)
    times = segment_times(start, wps, dist, timing)
    t_end = float(times[-1])
    ts = np.arange(0.0, t_end, config.dt)
    thetas = np.array([sample_trajectory(times, start, wps, t) for t in ts])
    bad = float((~validity.valid(kin, thetas)).sum() * config.dt)
    err = float(np.linalg.norm(kin.tool_point(wps[-1]) - target))
    near = np.linalg.norm(kin.tool_point(thetas) - target, axis=1) < config.near_distance
    out = []
    for fov in fovs_deg:
        seen = in_view(kin, thetas, target, fov)
        t_in = float(seen.sum() * config.dt)
        t_near = float((~seen & near).sum() * config.dt)
        out.append(
            EpisodeResult(name, float(fov), len(ts) * config.dt, t_in, True, err, bad, 0, t_near)
        )
    return out
