"""Lockstep records of a fixed set of episodes, and a field-by-field comparison of two sets: how
a refactor shows that it changed no episode (issue 30).

    python scripts/dev/lockstep_records.py record DIR [--domain 95] [--cases far_2,dts_101]
    python scripts/dev/lockstep_records.py compare DIR_A DIR_B        # exit 1 when one differs

Run ``record`` from each checkout to compare (with PYTHONPATH set to it, so the nodes run its
code), one after the other, on a ROS domain no test uses (91-99). Every sim-time field is compared
exactly, the trace included; wall-clock fields, the diagnostics and the machine are not."""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict
from pathlib import Path

CASES = [(s, seed) for s in ("static", "dts", "dbs", "dtbs") for seed in (100, 101, 102, 103)]
CASES.append(("far", 2))
WALL_FIELDS = {"wall_time_s", "wall_running_s", "diagnostics", "machine", "squeeze"}


def same(a, b) -> bool:
    """Exact equality, NaN equal to NaN, through lists and dicts."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return a == b


def differing_fields(a: dict, b: dict) -> list[str]:
    return [
        k for k in sorted(set(a) | set(b)) if k not in WALL_FIELDS and not same(a.get(k), b.get(k))
    ]


def compare(dir_a: Path, dir_b: Path) -> list[str]:
    """One line per episode of ``dir_a``: identical, DIFFER [fields] or missing."""
    lines = []
    for f in sorted(dir_a.glob("*.json")):
        g = dir_b / f.name
        if not g.exists():
            lines.append(f"{f.stem}: missing in {dir_b}")
            continue
        diff = differing_fields(json.loads(f.read_text()), json.loads(g.read_text()))
        lines.append(f"{f.stem}: " + ("identical" if not diff else f"DIFFER {diff}"))
    return lines


def record(out: Path, domain: int, cases: list[tuple[str, int]] = CASES) -> None:
    from grasp_eval.episode_runner import run_episode

    out.mkdir(parents=True, exist_ok=True)
    for scenario, seed in cases:
        f = out / f"{scenario}_{seed}.json"
        if not f.exists():
            r = run_episode(scenario, seed, 180.0 if scenario == "far" else 45.0, domain=domain)
            f.write_text(json.dumps(asdict(r)))
            print(f"{scenario} seed {seed}: {r.outcome}", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("dir", type=Path)
    rec.add_argument("--domain", type=int, default=95)
    rec.add_argument(
        "--cases", default="", help="SCENARIO_SEED,... of the set (default: all of them)"
    )
    cmp_ = sub.add_parser("compare")
    cmp_.add_argument("dir_a", type=Path)
    cmp_.add_argument("dir_b", type=Path)
    args = parser.parse_args(argv)
    if args.command == "record":
        chosen = {c for c in args.cases.split(",") if c}
        known = {f"{s}_{n}" for s, n in CASES}
        if chosen - known:
            parser.error(f"--cases: not in the set: {sorted(chosen - known)}")
        cases = [c for c in CASES if f"{c[0]}_{c[1]}" in chosen] if chosen else CASES
        record(args.dir, args.domain, cases)
        return 0
    lines = compare(args.dir_a, args.dir_b)
    print("\n".join(lines))
    same_count = sum(line.endswith("identical") for line in lines)
    print(f"{same_count}/{len(lines)} identical")
    return 0 if lines and same_count == len(lines) else 1


if __name__ == "__main__":
    sys.exit(main())
