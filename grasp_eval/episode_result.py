"""What one episode gave: the ``EpisodeResult`` and how it is scored from the recorder.

Success is the bag lifted >= 10 cm and held for 2 s (the runner judges it); the time to grasp
runs from the first detection to the last closing of the jaw; the visibility ratio is
theta = t_in / t (eq. 26) over the recorded samples, with the real camera pose from FK of the
measured joints and the true base pose (the recorder's ``in_view``); the final grasp error is
the TCP to the bag's true grasp point at the closing. No ROS here: the runner hands the
recorder over once the episode has ended.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from grasp_eval.clearing_record import clearing_figures
from quadruped_grasp.robot_model import FALL_HEIGHT_M, FALL_TILT_RAD
from quadruped_grasp.wire import EpisodeOutcome, Phase

if TYPE_CHECKING:
    from grasp_eval.episode_recorder import EpisodeRecorder


@dataclass
class EpisodeResult:
    scenario: str
    seed: int
    success: bool
    outcome: str  # lifted | failed: <phase/reason> | timeout
    time_to_grasp_s: float  # first detection -> jaw closing (the last one, after retries)
    visibility: float  # eq. 26 over [first detection, closing]
    visibility_tracking: float  # eq. 26 over [first detection, d_min] (before the blind part)
    replans: int
    attempts: int  # jaw closings (a grasp found empty is retried)
    grasp_poses: int
    final_grasp_error_m: float  # TCP to the bag's true grasp point when the jaw closed
    # the same in the bag's frame, absolute: along its long axis, across it (the jaw), height
    final_grasp_offset_m: tuple[float, float, float]
    detection_error_median_m: float  # GDC's G_r to the true grasp point, over the episode
    lift_m: float
    sim_time_s: float
    wall_time_s: float
    # wall s from the first joint state the recorder saw (at sim time first_state_s) to the end:
    # real_time_factor (lockstep: how fast the graph runs; real time: 1 when it keeps up)
    wall_running_s: float = math.nan
    first_state_s: float = 0.0
    # eq. 26 while walking (the first walk -> the approach after it), with the gaze and, the
    # simple baseline, with the arm held at home as the base moved (no aiming of the camera)
    visibility_walking: float = math.nan
    visibility_walking_home_arm: float = math.nan
    # walking (issue 18): the base's horizontal path (ground truth), whether the torso fell
    # (below FALL_HEIGHT_M or tilted past FALL_TILT_RAD), the leg odometry's end error,
    # horizontal and in height
    base_path_m: float = math.nan
    fell: bool = False
    odometry_error_m: float = math.nan
    odometry_height_error_m: float = math.nan
    respawns: dict[str, int] = field(default_factory=dict)  # node -> its launcher's restarts
    machine: dict = field(default_factory=dict)  # quadruped_grasp.machine: where it ran
    squeeze: dict | None = None  # the graph on one core beside a busy process (grasp_eval.squeeze)
    phases: list[str] = field(default_factory=list)
    faults: list[str] = field(default_factory=list)  # what was injected, when (sim s)
    diagnostics: dict = field(default_factory=dict)  # each node's last /diagnostics values
    trace: dict = field(default_factory=dict)  # t, ee actual, ee reference, hip heights
    # a clear episode (issue 33): grasp_eval.clearing_record's figures (None: another scenario)
    clearing: dict | None = None

    @property
    def real_time_factor(self) -> float:
        """Sim time over wall time from the first state to the end, measured the way the
        bridge measures its own (sim_bridge's real_time_factor_total)."""
        running = self.sim_time_s - self.first_state_s
        return running / self.wall_running_s if self.wall_running_s > 0 else math.nan


def in_view_ratio(t: np.ndarray, in_view: list[bool], start, end) -> float:
    """Eq. 26 over [start, end]: the share of recorded samples with the target in view."""
    if start is None or end is None or not t.size or end <= start:
        return math.nan
    window = (t >= start) & (t <= end)
    return float(np.mean(np.asarray(in_view)[window])) if window.any() else math.nan


def base_fell(base: np.ndarray) -> bool:
    """Any of the base samples (rows x, y, z, roll, pitch, yaw) below FALL_HEIGHT_M or tilted
    beyond FALL_TILT_RAD."""
    base = np.asarray(base, dtype=float).reshape(-1, 6)
    return bool((base[:, 2] < FALL_HEIGHT_M).any() or (np.abs(base[:, 3:5]) > FALL_TILT_RAD).any())


def base_path_length(xy: np.ndarray, rate_hz: float, window_s: float = 6.0) -> float:
    """The base's horizontal path (m) with the crawl's sway averaged out: positions smoothed
    over one gait cycle (``window_s``), then summed (the sway alone adds ~0.15 m a cycle)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) < 2:
        return 0.0 if len(xy) else math.nan
    n = max(1, min(len(xy), int(round(window_s * rate_hz))))
    kernel = np.ones(n) / n
    pad = np.pad(xy, ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
    smooth = np.stack([np.convolve(pad[:, i], kernel, mode="valid") for i in range(2)], axis=1)
    return float(np.linalg.norm(np.diff(smooth, axis=0), axis=1).sum())


def result_from_dict(data: dict) -> EpisodeResult:
    """An EpisodeResult read back from its JSON (a worker's, a Ray task's)."""
    data = dict(data, final_grasp_offset_m=tuple(data["final_grasp_offset_m"]))
    return EpisodeResult(**data)


def failed_result(scenario: str, seed: int, why: str) -> EpisodeResult:
    """The result of an episode that gave none (its worker died, its task was lost)."""
    nan = math.nan
    return EpisodeResult(
        scenario=scenario,
        seed=seed,
        success=False,
        outcome=EpisodeOutcome.FAILED.text(why),
        time_to_grasp_s=nan,
        visibility=nan,
        visibility_tracking=nan,
        replans=0,
        attempts=0,
        grasp_poses=0,
        final_grasp_error_m=nan,
        final_grasp_offset_m=(nan, nan, nan),
        detection_error_median_m=nan,
        lift_m=nan,
        sim_time_s=nan,
        wall_time_s=nan,
    )


def score_episode(
    rec: EpisodeRecorder,
    scenario: str,
    seed: int,
    outcome: str,
    *,
    lift_from: float | None,
    wall_time_s: float,
    end_wall: float,
    respawns: dict[str, int],
    faults: list[str],
) -> EpisodeResult:
    """The EpisodeResult of what ``rec`` recorded in an episode that ended with ``outcome``:
    ``lift_from`` is the bag's first height (None: never seen), ``end_wall`` the monotonic
    time at the end (the real-time factor's), ``respawns`` and ``faults`` as the runner saw
    them."""
    t = np.asarray(rec.t)
    # A grasp the jtp found empty is retried: the episode's grasp is the last closing.
    closings = [ts for ts, p in rec.phases if p is Phase.CLOSING]
    closing_t = closings[-1] if closings else None
    start = rec.first_detection
    end = closing_t if closing_t is not None else (t[-1] if t.size else 0.0)
    visibility = in_view_ratio(t, rec.in_view, start, end)
    blind_t = rec.entered(Phase.BLIND_APPROACH)
    visibility_tracking = in_view_ratio(t, rec.in_view, start, blind_t)
    grasp_err, grasp_offset = math.nan, (math.nan,) * 3
    if closing_t is not None and t.size:
        k = int(np.argmin(abs(t - closing_t)))
        grasp_err = float(np.linalg.norm(rec.grasp_offset[k]))  # a rotation keeps the norm
        grasp_offset = tuple(float(v) for v in np.abs(rec.grasp_offset[k]))
    lift = math.nan
    if lift_from is not None and rec.target_z:
        lift = float(max(rec.target_z) - lift_from)
    replans = max(0, rec.arm_trajectories - 1)  # the first plan is not a replan
    base = np.asarray(rec.base) if rec.base else np.zeros((0, 6))
    walk_start = rec.entered(Phase.WALK)  # walking: from the first walk to the approach after it
    walk_end = next(
        (
            ts
            for ts, p in rec.phases
            if p is Phase.APPROACH and walk_start is not None and ts > walk_start
        ),
        None,
    )
    clearing = (
        None if rec.clearing is None else clearing_figures(rec.clearing, rec.now, base_fell(base))
    )
    return EpisodeResult(
        scenario=scenario,
        seed=seed,
        success=outcome == EpisodeOutcome.LIFTED.text()
        or (clearing is not None and clearing["clearance_rate"] == 1.0),
        outcome=outcome,
        time_to_grasp_s=(closing_t - start)
        if closing_t is not None and start is not None
        else math.nan,
        visibility=visibility,
        visibility_tracking=visibility_tracking,
        replans=replans,
        attempts=len(closings),
        grasp_poses=rec.grasp_poses,
        final_grasp_error_m=grasp_err,
        final_grasp_offset_m=grasp_offset,
        detection_error_median_m=(
            float(np.median([e for _, e in rec.pose_errors])) if rec.pose_errors else math.nan
        ),
        lift_m=lift,
        sim_time_s=rec.now,
        wall_time_s=wall_time_s,
        wall_running_s=(
            end_wall - rec.first_state_wall if rec.first_state_wall is not None else math.nan
        ),
        first_state_s=rec.first_state_sim,
        visibility_walking=in_view_ratio(t, rec.in_view, walk_start, walk_end),
        visibility_walking_home_arm=in_view_ratio(t, rec.in_view_home, walk_start, walk_end),
        base_path_m=base_path_length(base[:, :2], rec.sample_rate_hz),
        fell=base_fell(base),
        odometry_error_m=rec.odometry_error(),
        odometry_height_error_m=rec.odometry_height_error(),
        respawns=respawns,
        clearing=clearing,
        phases=[p for _, p in rec.phases],
        faults=faults,
        diagnostics=rec.diagnostics,
        trace={
            "t": t.tolist(),
            "ee": np.asarray(rec.ee).tolist(),
            "hip_z": np.asarray(rec.hips).tolist(),
            "target": np.asarray(rec.target_arm).tolist(),
            "in_view": [bool(v) for v in rec.in_view],
            "grasp_error": [float(np.linalg.norm(o)) for o in rec.grasp_offset],
            "phase_times": [[p, ts] for ts, p in rec.phases],
            "plans": rec.plans,
            "ref_t": rec.ref_t,
            "ref_ee": np.asarray(rec.ref_ee).tolist(),
            "detection_errors": rec.pose_errors,
            "grasp_poses": rec.pose_log,
            "base": base[:, [0, 1, 5]].round(4).tolist(),
            "target_world": np.round(rec.target_world, 4).tolist(),
        },
    )
