"""An episode's scoring (grasp_eval.episode_result): eq. 26's windows, the base's path, a
result read back from JSON, and the EpisodeResult built from what a recorder holds."""

from __future__ import annotations

import json
import math
from dataclasses import asdict

import numpy as np
import pytest

from grasp_eval.episode_result import (
    base_fell,
    base_path_length,
    failed_result,
    in_view_ratio,
    result_from_dict,
    score_episode,
)
from quadruped_grasp.robot_model import FALL_HEIGHT_M, FALL_TILT_RAD
from quadruped_grasp.wire import Phase


def test_eq26_window():
    t = np.arange(10) * 0.1
    seen = [True] * 6 + [False] * 4
    assert in_view_ratio(t, seen, 0.0, 0.9) == pytest.approx(0.6)
    assert in_view_ratio(t, seen, 0.0, 0.5) == 1.0
    assert math.isnan(in_view_ratio(t, seen, None, 0.5))
    assert math.isnan(in_view_ratio(t, seen, 0.5, 0.5))


def test_the_base_path_averages_the_crawls_sway_out():
    """1.5 m straight with the body swaying +-11 cm every 6 s (the crawl): the path counts the
    1.5 m, not the 2.75 m of the raw path; standing still is no path."""
    t = np.arange(0.0, 30.0, 0.02)
    xy = np.c_[0.05 * t, 0.11 * np.sin(2 * math.pi * t / 6.0)]
    raw = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    assert raw > 2.5
    assert abs(base_path_length(xy, 50.0) - 1.5) < 0.1
    assert base_path_length(np.zeros((100, 2)), 50.0) == 0.0
    assert math.isnan(base_path_length(np.zeros((0, 2)), 50.0))


def test_a_fall_is_too_low_or_too_tilted():
    standing = [0.0, 0.0, FALL_HEIGHT_M + 0.1, 0.0, 0.0, 3.0]  # any yaw
    assert not base_fell(np.array([standing]))
    assert base_fell(np.array([standing, [0.0, 0.0, FALL_HEIGHT_M - 0.01, 0, 0, 0]]))
    assert base_fell(np.array([[*standing[:3], 0.0, -FALL_TILT_RAD - 0.01, 0.0]]))
    assert not base_fell(np.zeros((0, 6)))


def test_a_result_survives_its_json():
    r = failed_result("dts", 4, "worker exited")
    assert r.outcome == "failed: worker exited" and not r.success and r.replans == 0
    r.final_grasp_offset_m = (0.01, 0.02, 0.03)
    back = result_from_dict(json.loads(json.dumps(asdict(r))))
    assert back.final_grasp_offset_m == (0.01, 0.02, 0.03)  # a tuple again, not a list
    assert back.seed == 4 and back.outcome == r.outcome and math.isnan(back.visibility)


@pytest.mark.ros
def test_the_result_is_scored_from_what_the_recorder_holds(rclpy_context):
    """Two closings (an empty grasp retried): the last one is the grasp; the visibility runs
    from the first detection to it, the tracking one to the blind approach; the grasp error
    is the sample nearest the closing; the lift from the bag's first height."""
    from grasp_eval.episode_recorder import EpisodeRecorder
    from quadruped_grasp.camera import camera_fovy_deg

    rec = EpisodeRecorder(camera_fovy_deg(), context=rclpy_context)
    try:
        n = 50
        rec.t = [0.02 * k for k in range(n)]  # 1 s at 50 Hz
        rec.in_view = [k < 30 for k in range(n)]
        rec.in_view_home = [False] * n
        rec.grasp_offset = [np.array([0.0, 0.03, 0.04]) * (1 if k != 40 else 0.5) for k in range(n)]
        rec.base = [np.array([0.001 * k, 0.0, 0.4, 0.0, 0.0, 0.0]) for k in range(n)]
        rec.ee = [np.zeros(3)] * n
        rec.hips = [np.zeros(4)] * n
        rec.target_arm = [np.zeros(3)] * n
        rec.target_world = [np.zeros(3)] * n
        rec.target_z = [0.06, 0.06, 0.20, 0.25]
        rec.phases = [
            (0.0, Phase.IDLE),
            (0.1, Phase.APPROACH),
            (0.5, Phase.BLIND_APPROACH),
            (0.6, Phase.CLOSING),
            (0.7, Phase.APPROACH),
            (0.8, Phase.CLOSING),
        ]
        rec.first_detection = 0.2
        rec.arm_trajectories = 4
        rec.grasp_poses = 7
        rec.pose_errors = [(0.2, 0.01), (0.3, 0.03), (0.4, 0.02)]
        rec.now = 0.98
        rec.first_state_wall, rec.first_state_sim = 100.0, 0.0
        r = score_episode(
            rec,
            "dts",
            3,
            "lifted",
            lift_from=0.06,
            wall_time_s=12.0,
            end_wall=102.0,
            respawns={"gdc": 1},
            faults=["gdc killed at 0.50 s"],
        )
    finally:
        rec.destroy_node()
    assert r.success and r.attempts == 2 and r.replans == 3 and r.grasp_poses == 7
    assert r.time_to_grasp_s == pytest.approx(0.6)
    assert r.visibility == pytest.approx(20 / 31)  # samples 10..40: 0.2 s .. 0.8 s
    assert r.visibility_tracking == 1.0  # 0.2 s .. 0.5 s: all in view
    assert r.final_grasp_error_m == pytest.approx(0.025)  # sample 40, at 0.8 s
    assert r.final_grasp_offset_m == pytest.approx((0.0, 0.015, 0.02))
    assert r.detection_error_median_m == pytest.approx(0.02)
    assert r.lift_m == pytest.approx(0.19)
    assert r.real_time_factor == pytest.approx(0.98 / 2.0)
    assert math.isnan(r.visibility_walking)  # no walk
    xy = np.array([[0.001 * k, 0.0] for k in range(n)])
    assert not r.fell and r.base_path_m == base_path_length(xy, 50.0)  # the recorder's 50 Hz
    assert r.respawns == {"gdc": 1} and r.faults == ["gdc killed at 0.50 s"]
    assert r.phases == ["idle", "approach", "blind_approach", "closing", "approach", "closing"]
    assert r.trace["phase_times"][-1] == ["closing", 0.8] and len(r.trace["t"]) == n
    assert r.trace["base"][-1] == [0.049, 0.0, 0.0]
