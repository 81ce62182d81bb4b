"""The grasp networks compared in gdc, in the loop (issue 31, item 2): the same lockstep seeds of
each scenario run once per network (``gdc:grasp_model:=...``), everything else equal, and the
network that lifts most bags is the one gdc should ship.

    python -m grasp_eval.gdc_nets_bench --episodes 20 --workers 2 --json results/gdc_nets_in_loop.json

Per scenario and pooled over the scenarios, for every network: success with its Wilson interval,
mean ϑ (eq. 26) and median grasp error with bootstrap intervals; for every network against the
shipped one, over the same seeds: McNemar's exact test on success and the paired differences
(``scenario_summary.compare_batches``). The choice: most episodes lifted over all scenarios,
ties broken by the lower median grasp error over the episodes every network lifted. Each row
gives the model file and its SHA-256 as gdc reported it in ``/diagnostics``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from grasp_eval.episode_graph import Faults
from grasp_eval.scenario_batch import run_seeds
from grasp_eval.scenario_runner import _episode_params, build_parser
from grasp_eval.scenario_summary import compare_batches, json_number, rounded_interval
from quadruped_grasp.results import write_results
from quadruped_grasp.stats import bootstrap_interval, mcnemar_p, wilson_interval

# label=path under models/: gdc's shipped net first (the reference of every comparison)
DEFAULT_NETS = (
    "v2-int8=nets/des_lgcnn_rgbd_int8.onnx,"
    "v3-int8=nets/v3/des_lgcnn_rgbd_int8.onnx,"
    "v4-int8=nets/v4/des_lgcnn_rgbd_int8.onnx"
)


def parse_nets(text: str) -> dict[str, str]:
    """``label=path,...`` in order; the first is the reference (gdc's shipped network)."""
    nets: dict[str, str] = {}
    for item in (t.strip() for t in text.split(",") if t.strip()):
        label, sep, path = item.partition("=")
        if not sep or not label or not path or label in nets:
            raise ValueError(f"--nets {text!r}: LABEL=PATH,... with distinct labels")
        nets[label] = path
    if len(nets) < 2:
        raise ValueError("--nets: at least two networks to compare")
    return nets


def _lifted(batch: dict) -> dict[int, bool]:
    return {e["seed"]: e["outcome"] == "lifted" for e in batch["per_episode"]}


def pooled(batches: dict[str, dict]) -> dict:
    """One network's episodes over all scenarios: success, ϑ, grasp error."""
    rows = [e for b in batches.values() for e in b["per_episode"]]
    ok = sum(e["outcome"] == "lifted" for e in rows)
    vis = [e["visibility"] for e in rows if e["visibility"] is not None]
    err = [
        e["final_grasp_error_m"]
        for e in rows
        if e["outcome"] == "lifted" and e["final_grasp_error_m"] is not None
    ]
    return {
        "episodes": len(rows),
        "lifted": ok,
        "success_rate": ok / max(len(rows), 1),
        "success_rate_ci95": rounded_interval(wilson_interval(ok, len(rows))),
        "visibility_mean": json_number(np.mean(vis)) if vis else None,
        "visibility_mean_ci95": rounded_interval(bootstrap_interval(vis)),
        "grasp_error_median_m": json_number(np.median(err)) if err else None,
        "grasp_error_median_ci95_m": rounded_interval(bootstrap_interval(err, np.median)),
        "falls": sum(bool(e["fell"]) for e in rows),
    }


def versus(arm: dict[str, dict], ref: dict[str, dict]) -> dict:
    """``arm`` against ``ref`` over the (scenario, seed) pairs both ran: McNemar on success,
    per scenario and pooled, and each scenario's paired differences."""
    out: dict = {"scenarios": {}}
    a_all, r_all = [], []
    for name in arm:
        a, r = _lifted(arm[name]), _lifted(ref[name])
        seeds = sorted(set(a) & set(r))
        a_all += [a[s] for s in seeds]
        r_all += [r[s] for s in seeds]
        out["scenarios"][name] = {
            **compare_batches(arm[name], ref[name]),
            "mcnemar_p": mcnemar_p([a[s] for s in seeds], [r[s] for s in seeds]),
        }
    out["pooled"] = {
        "pairs": len(a_all),
        "only_this_lifted": sum(x and not y for x, y in zip(a_all, r_all, strict=True)),
        "only_reference_lifted": sum(y and not x for x, y in zip(a_all, r_all, strict=True)),
        "mcnemar_p": mcnemar_p(a_all, r_all),
    }
    return out


def choose(arms: dict[str, dict[str, dict]]) -> dict:
    """The network to ship: most episodes lifted pooled; ties: the lower median grasp error
    over the (scenario, seed) pairs every network lifted."""
    lifted = {k: sum(sum(_lifted(b).values()) for b in v.values()) for k, v in arms.items()}
    common: list[tuple[str, int]] = []
    first = next(iter(arms.values()))
    for name in first:
        seeds = set.intersection(
            *({s for s, ok in _lifted(v[name]).items() if ok} for v in arms.values())
        )
        common += [(name, s) for s in sorted(seeds)]

    def error(label: str) -> float:
        rows = {
            (n, e["seed"]): e["final_grasp_error_m"]
            for n, b in arms[label].items()
            for e in b["per_episode"]
        }
        vals = [rows[p] for p in common if rows.get(p) is not None]
        return float(np.median(vals)) if vals else math.inf

    errors = {k: error(k) for k in arms}
    best = sorted(arms, key=lambda k: (-lifted[k], errors[k]))[0]
    return {
        "winner": best,
        "rule": "most episodes lifted over all scenarios; ties: lower median grasp error over "
        "the episodes every network lifted",
        "lifted": lifted,
        "grasp_error_median_common_m": {k: json_number(v) for k, v in errors.items()},
        "common_episodes": len(common),
    }


def _models_seen(batches: dict[str, dict]) -> list[str]:
    """The grasp model lines gdc reported (path and SHA-256) over an arm's episodes."""
    return sorted(
        {e["gdc_grasp_model"] for b in batches.values() for e in b["per_episode"]} - {None}
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nets", default=DEFAULT_NETS, help="LABEL=PATH,... (first: shipped)")
    parser.add_argument("--scenarios", default="static,dts,dbs,dtbs")
    parser.add_argument("--episodes", type=int, default=20, help="seeds per scenario")
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--distractors", type=int, default=2)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--domain", type=int, default=95)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    try:
        nets = parse_nets(args.nets)
    except ValueError as exc:
        parser.error(str(exc))
    scenarios = [s for s in args.scenarios.split(",") if s]
    bench_parser = build_parser()
    bench_args = bench_parser.parse_args(
        [
            "bench",
            "--mode",
            "lockstep",
            "--episodes",
            str(args.episodes),
            "--seed",
            str(args.seed),
            "--distractors",
            str(args.distractors),
            "--workers",
            str(args.workers),
            "--domain",
            str(args.domain),
        ]
    )
    params = _episode_params(bench_args, bench_parser)
    wall0 = time.monotonic()
    arms: dict[str, dict[str, dict]] = {label: {} for label in nets}
    for name in scenarios:
        for label, path in nets.items():
            print(f"== {name}: {label} ({path})", flush=True)
            arms[label][name] = run_seeds(
                name, bench_args, Faults(), params, (f"gdc:grasp_model:={path}",), label
            )
    ref = next(iter(nets))
    out = {
        "command": "python -m grasp_eval.gdc_nets_bench "
        + " ".join(f"--{k} {v}" for k, v in vars(args).items() if v is not None and k != "json"),
        "mode": "lockstep",
        "reference": ref,
        "nets": {
            label: {
                "path": path,
                "models_reported": _models_seen(arms[label]),
                "pooled": pooled(arms[label]),
                "scenarios": arms[label],
                **({"versus_reference": versus(arms[label], arms[ref])} if label != ref else {}),
            }
            for label, path in nets.items()
        },
        "choice": choose(arms),
        "wall_time_s": time.monotonic() - wall0,
    }
    for label, arm in out["nets"].items():
        p = arm["pooled"]
        print(
            f"{label}: lifted {p['lifted']}/{p['episodes']}, mean visibility "
            f"{p['visibility_mean']}, median grasp error {p['grasp_error_median_m']} m"
        )
    print(f"choice: {out['choice']['winner']}")
    write_results(out, args.json, show=None, summary_line=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
