"""What a batch of episodes gave: its statistics (``summarise``), a method against its
baseline over the same seeds (``compare_batches``) and one episode in one line
(``episode_line``). JSON has no NaN: a missing figure is null."""

from __future__ import annotations

import math

import numpy as np

from grasp_eval.episode_result import EpisodeResult
from grasp_eval.stats import bootstrap_interval, wilson_interval
from quadruped_grasp import names
from quadruped_grasp.machine import machine_line


def _walking_visibility(results: list[EpisodeResult]) -> dict:
    """Mean eq. 26 while walking with the gaze and with the arm at home (the baseline), over
    the episodes that walked, with bootstrap intervals."""
    pairs = [
        (r.visibility_walking, r.visibility_walking_home_arm)
        for r in results
        if math.isfinite(r.visibility_walking) and math.isfinite(r.visibility_walking_home_arm)
    ]
    if not pairs:
        return {}
    gaze, home = (list(v) for v in zip(*pairs, strict=True))
    return {
        "walked": len(pairs),
        "visibility_walking_mean": float(np.mean(gaze)),
        "visibility_walking_mean_ci95": rounded_interval(bootstrap_interval(gaze)),
        "visibility_walking_home_arm_mean": float(np.mean(home)),
        "visibility_walking_home_arm_mean_ci95": rounded_interval(bootstrap_interval(home)),
    }


def _leans(r: EpisodeResult) -> int:
    """jtp's count of approaches that leaned the torso, from its last diagnostics."""
    for values in r.diagnostics.values():
        if "leans" in values:
            try:
                return int(values["leans"])
            except ValueError:
                return 0
    return 0


def summarise(results: list[EpisodeResult]) -> dict:
    """The batch's statistics (success with its Wilson interval, visibility and time to grasp
    with bootstrap intervals, the walk, the real-time factor) and one row per episode."""
    ok = [r for r in results if r.success]
    vis = [r.visibility for r in results if math.isfinite(r.visibility)]
    vis_tr = [r.visibility_tracking for r in results if math.isfinite(r.visibility_tracking)]
    ttg = [r.time_to_grasp_s for r in ok if math.isfinite(r.time_to_grasp_s)]
    rtfs = [r.real_time_factor for r in results if math.isfinite(r.real_time_factor)]
    offsets = [
        r.final_grasp_offset_m for r in results if all(map(math.isfinite, r.final_grasp_offset_m))
    ]
    indices = [
        r.squeeze["calibration"]["speed_index"]
        for r in results
        if r.squeeze and r.squeeze.get("calibration")
    ]
    return {
        "scenario": results[0].scenario if results else None,
        "episodes": len(results),
        "success_rate": len(ok) / max(len(results), 1),
        "success_rate_ci95": rounded_interval(wilson_interval(len(ok), len(results))),
        "visibility_mean": float(np.mean(vis)) if vis else math.nan,
        "visibility_mean_ci95": rounded_interval(bootstrap_interval(vis)),
        "visibility_tracking_mean": float(np.mean(vis_tr)) if vis_tr else math.nan,
        "time_to_grasp_median_s": float(np.median(ttg)) if ttg else math.nan,
        "time_to_grasp_median_ci95_s": rounded_interval(bootstrap_interval(ttg, np.median)),
        "retried": sum(r.attempts > 1 for r in results),  # episodes with a second grasp
        # median |TCP - grasp point| at the closing: along the bag, across it (the jaw), height
        "final_grasp_offset_median_m": np.median(offsets, axis=0).round(4).tolist()
        if offsets
        else None,
        **_walking_visibility(results),
        "leaned": sum(_leans(r) > 0 for r in results),  # episodes whose grasp leaned the torso
        "falls": sum(r.fell for r in results),
        "real_time_factor_median": json_number(float(np.median(rtfs))) if rtfs else None,
        "real_time_factor_min": json_number(float(np.min(rtfs))) if rtfs else None,
        "base_path_median_m": json_number(float(np.median([r.base_path_m for r in results])))
        if results
        else None,
        "odometry_error_median_m": json_number(
            float(np.nanmedian([r.odometry_error_m for r in results]))
        )
        if any(math.isfinite(r.odometry_error_m) for r in results)
        else None,
        **(
            {"clearing": clearing_summary([r.clearing for r in results if r.clearing])}
            if any(r.clearing for r in results)
            else {}
        ),
        "squeezed": any(r.squeeze for r in results),
        "squeeze_speed_index_median": json_number(float(np.median(indices))) if indices else None,
        "outcomes": [r.outcome for r in results],
        # one row per episode, to tell a drop from a miss (grasp error) or a slow detector
        "per_episode": [
            {
                "seed": r.seed,
                "outcome": r.outcome,
                "time_to_grasp_s": json_number(r.time_to_grasp_s),
                "visibility": json_number(r.visibility),
                "attempts": r.attempts,
                "final_grasp_error_m": json_number(r.final_grasp_error_m),
                "final_grasp_offset_m": [json_number(v) for v in r.final_grasp_offset_m],
                "detection_error_median_m": json_number(r.detection_error_median_m),
                "lift_m": json_number(r.lift_m),
                "visibility_walking": json_number(r.visibility_walking),
                "visibility_walking_home_arm": json_number(r.visibility_walking_home_arm),
                "base_path_m": json_number(r.base_path_m),
                "fell": r.fell,
                "odometry_error_m": json_number(r.odometry_error_m),
                "odometry_height_error_m": json_number(r.odometry_height_error_m),
                "leans": _leans(r),
                "real_time_factor": json_number(r.real_time_factor),
                "gdc_grasp_model": gdc_grasp_model(r),
                **({"clearing": _clearing_row(r.clearing)} if r.clearing else {}),
            }
            for r in results
        ],
    }


def clearing_summary(figures: list[dict]) -> dict:
    """A batch of clear episodes' figures (``grasp_eval.clearing_record.clearing_figures``
    each): the bags of all the layouts pooled for the clearance (Wilson interval), the counts
    summed, picks per hour and time per pick as medians over the episodes (bootstrap
    intervals)."""
    bags = sum(f["bags"] for f in figures)
    in_box = sum(f["bags_in_box"] for f in figures)

    def median(key: str) -> tuple[float | None, list]:
        vals = [f[key] for f in figures if f[key] is not None and math.isfinite(f[key])]
        if not vals:
            return None, [None, None]
        return json_number(float(np.median(vals))), rounded_interval(
            bootstrap_interval(vals, np.median)
        )

    pph, pph_ci = median("picks_per_hour")
    tpp, tpp_ci = median("time_per_pick_s")
    vis, vis_ci = median("visibility_approaching")
    return {
        "episodes": len(figures),
        "bags": bags,
        "bags_in_box": in_box,
        "clearance_rate": in_box / bags if bags else None,
        "clearance_rate_ci95": rounded_interval(wilson_interval(in_box, bags)),
        "episodes_cleared": sum(f["bags_in_box"] == f["bags"] for f in figures),
        "picks_per_hour_median": pph,
        "picks_per_hour_median_ci95": pph_ci,
        "time_per_pick_median_s": tpp,
        "time_per_pick_median_ci95_s": tpp_ci,
        "visibility_approaching_median": vis,
        "visibility_approaching_median_ci95": vis_ci,
        **{
            key: sum(int(f.get(key, 0)) for f in figures)
            for key in (
                "wrong_picks",
                "distractors_pushed",
                "drops",
                "place_failures",
                "falls",
                "placed",
            )
        },
    }


def _clearing_row(figures: dict) -> dict:
    """A clear episode's figures for its row (the status aside; NaN as null)."""
    return {
        k: (json_number(v) if isinstance(v, float) else v)
        for k, v in figures.items()
        if k != "status"
    }


def gdc_grasp_model(r: EpisodeResult) -> str | None:
    """The grasp network gdc reported loading in ``/diagnostics`` (path and SHA-256 prefix)."""
    values = r.diagnostics.get(f"{names.GDC_NODE}: grasp detection", {})
    return values.get("grasp_model") if isinstance(values, dict) else None


def compare_batches(method: dict, baseline: dict) -> dict:
    """Paired differences over the seeds both batches ran: success (method - baseline, a
    bootstrap CI over the seeds) and time to grasp (over the seeds both lifted)."""
    a = {e["seed"]: e for e in method["per_episode"]}
    b = {e["seed"]: e for e in baseline["per_episode"]}
    seeds = sorted(set(a) & set(b))
    lifted = [s for s in seeds if a[s]["outcome"] == "lifted" and b[s]["outcome"] == "lifted"]
    ok = [float(a[s]["outcome"] == "lifted") - float(b[s]["outcome"] == "lifted") for s in seeds]

    def paired(key: str) -> list[float]:
        """method - baseline of ``key`` over the seeds both lifted (where both have it)."""
        return [
            a[s][key] - b[s][key]
            for s in lifted
            if a[s].get(key) is not None and b[s].get(key) is not None
        ]

    dt = paired("time_to_grasp_s")
    out = {
        "seeds": len(seeds),
        "success_diff": float(np.mean(ok)) if ok else math.nan,
        "success_diff_ci95": rounded_interval(bootstrap_interval(ok)),
        "both_lifted": len(dt),
        "time_to_grasp_diff_median_s": float(np.median(dt)) if dt else math.nan,
        "time_to_grasp_diff_median_ci95_s": rounded_interval(bootstrap_interval(dt, np.median)),
    }
    for key, name in (("visibility", "visibility"), ("final_grasp_error_m", "grasp_error_m")):
        d = paired(key)
        out[f"{name}_diff_median"] = float(np.median(d)) if d else math.nan
        out[f"{name}_diff_median_ci95"] = rounded_interval(bootstrap_interval(d, np.median))
    return out


def rounded_interval(interval: tuple[float, float]) -> list[float | None]:
    """An interval for JSON: 4 decimals, null where an end is not finite."""
    return [None if not math.isfinite(v) else round(v, 4) for v in interval]


def json_number(x: float) -> float | None:
    """JSON has no NaN: a missing figure is null."""
    return round(float(x), 4) if math.isfinite(x) else None


def episode_line(r: EpisodeResult) -> str:
    """The episode in one line: its outcome and figures, the walk, its faults, its machine."""
    return (
        f"{r.scenario} seed {r.seed}: {'SUCCESS' if r.success else 'FAILURE'} ({r.outcome}); "
        f"time to grasp {r.time_to_grasp_s:.2f} s, visibility {r.visibility:.3f} "
        f"({r.visibility_tracking:.3f} before d_min), "
        f"replans {r.replans}, attempts {r.attempts}, grasp poses {r.grasp_poses} (median error "
        f"{100 * r.detection_error_median_m:.1f} cm), grasp error "
        f"{100 * r.final_grasp_error_m:.1f} cm ({100 * r.final_grasp_offset_m[1]:.1f} across the "
        f"bag), lift {100 * r.lift_m:.1f} cm, "
        f"sim {r.sim_time_s:.1f} s in {r.wall_time_s:.0f} s wall "
        f"(real-time factor {r.real_time_factor:.2f}: sim time over wall time from the first "
        "state, as the bridge's real_time_factor_total)"
        + (
            f"; walked {r.base_path_m:.2f} m, odometry off by {100 * r.odometry_error_m:.1f} cm "
            f"(height {100 * r.odometry_height_error_m:.1f} cm), "
            f"visibility while walking {r.visibility_walking:.3f} (arm held at home: "
            f"{r.visibility_walking_home_arm:.3f})"
            if r.base_path_m > 0.05
            else ""
        )
        + ("; FELL" if r.fell else "")
        + (f"; faults: {', '.join(r.faults)}" if r.faults else "")
        + (f"; {machine_line(r.machine, short=True)}" if r.machine else "")
        + (
            f"; squeezed: the graph on core {r.squeeze['core']} beside "
            f"{r.squeeze['busy_processes']} busy process, speed index there "
            f"{r.squeeze['calibration']['speed_index']:.2f}"
            if r.squeeze and r.squeeze.get("calibration")
            else ""
        )
    )
