"""``python -m grasp_eval.stats results/scenarios*.json``: the scenario tables with 95 %
intervals. The intervals and tests themselves are the contract's (quadruped_grasp.stats), so
perception's evaluator uses the same ones."""

from __future__ import annotations

import numpy as np

from quadruped_grasp.stats import Z95, bootstrap_interval, mcnemar_p, wilson_interval

__all__ = ["Z95", "bootstrap_interval", "mcnemar_p", "wilson_interval", "scenario_table", "main"]


def scenario_table(bench: dict) -> str:
    """A Markdown table of a ``grasp_scenario bench`` JSON with 95 % intervals, from its
    per-episode rows (so a file that has no intervals gives them too)."""
    rows = [
        "| scenario | success [95 % CI] | mean ϑ [95 % CI] | median time to grasp [95 % CI] | retried |",
        "|---|---|---|---|---|",
    ]
    for name, s in bench["scenarios"].items():
        eps = s["per_episode"]
        ok = [e for e in eps if e["outcome"] == "lifted"]
        vis = [e["visibility"] for e in eps if e["visibility"] is not None]
        ttg = [e["time_to_grasp_s"] for e in ok if e["time_to_grasp_s"] is not None]
        lo, hi = wilson_interval(len(ok), len(eps))
        vlo, vhi = bootstrap_interval(vis)
        tlo, thi = bootstrap_interval(ttg, np.median)
        rows.append(
            f"| {name} | {len(ok)}/{len(eps)} [{100 * lo:.0f}, {100 * hi:.0f} %] | "
            f"{np.mean(vis):.3f} [{vlo:.3f}, {vhi:.3f}] | "
            f"{np.median(ttg):.2f} s [{tlo:.2f}, {thi:.2f}] | {s.get('retried', 0)} |"
        )
    return "\n".join(rows)


def main(argv=None) -> int:
    import argparse
    import json
    from pathlib import Path

    parser = argparse.ArgumentParser(
        prog="python -m grasp_eval.stats",
        description="the scenario table of a grasp_scenario bench JSON, with 95 % intervals",
    )
    parser.add_argument("json", type=Path, nargs="+")
    args = parser.parse_args(argv)
    for path in args.json:
        print(f"{path}:\n{scenario_table(json.loads(path.read_text()))}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
