"""Confidence intervals for the benchmarks (no SciPy needed): every rate and mean a benchmark
reports comes with its 95 % interval, so two figures can be told apart or not.

- ``wilson_interval(k, n)``: a success rate k / n (Wilson score interval; sound at 0 and n,
  where the normal approximation collapses to a point);
- ``bootstrap_interval(values, statistic)``: a mean or median (percentile bootstrap, a fixed
  seed, so the same values always give the same interval).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

Z95 = 1.959963984540054


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    if n <= 0:
        return (math.nan, math.nan)
    if not 0 <= k <= n:
        raise ValueError(f"k = {k} successes out of n = {n}")
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def bootstrap_interval(
    values: Sequence[float],
    statistic: Callable[[np.ndarray], float] = np.mean,
    level: float = 0.95,
    resamples: int = 4000,
    seed: int = 0,
) -> tuple[float, float]:
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return (math.nan, math.nan)
    if x.size == 1:
        return (float(x[0]), float(x[0]))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(resamples, x.size))
    stats = np.apply_along_axis(statistic, 1, x[idx])
    a = (1.0 - level) / 2.0
    return (float(np.quantile(stats, a)), float(np.quantile(stats, 1.0 - a)))


def scenario_table(bench: dict) -> str:
    """A Markdown table of a ``grasp_scenario bench`` JSON with 95 % intervals, from its
    per-episode rows (so files written before the intervals were added read the same)."""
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
