"""Batches of episodes and the scenario bench: N seeds of a scenario run one after the other,
in local worker processes (a ROS domain each) or as Ray tasks, merged in seed order and
summarised (``scenario_summary``); the bench runs a batch of each scenario, with a baseline's
parameters beside it when asked. A failed episode's record can be kept (``keep_failed``)."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from grasp_eval.distributed import episode_command, run_on_ray
from grasp_eval.episode_graph import Faults, episode_timeout
from grasp_eval.episode_record import write_episode
from grasp_eval.episode_result import EpisodeResult, failed_result, result_from_dict
from grasp_eval.episode_runner import run_episode
from grasp_eval.scenario_summary import compare_batches, episode_line, summarise

BENCH_DISTRACTORS = 2  # the bench grasps among objects of the detector's other classes
# What one real-time graph uses on the development machine (README "Real time": 1.2-1.9 cores)
REALTIME_CORES_PER_EPISODE = 2


def realtime_workers_crowd(workers: int, cpus: int | None = None) -> bool:
    """Would ``workers`` real-time episodes at once share cores (and so slow each other)?"""
    cpus = os.cpu_count() if cpus is None else cpus
    return workers * REALTIME_CORES_PER_EPISODE > (cpus or 1)


def _run_args(scenario: str, seed: int, args: argparse.Namespace) -> list[str]:
    """``grasp_scenario run`` arguments of one episode of a batch (domain and output aside)."""
    cmd = ["--scenario", scenario, "--seed", str(seed), "--mode", args.mode]
    cmd += ["--timeout", str(episode_timeout(scenario, args.timeout))]
    cmd += ["--distractors", str(args.distractors)]
    if args.gdc_restart is not None:
        cmd += ["--gdc-restart", str(args.gdc_restart)]
    if getattr(args, "kill", None):
        cmd += ["--kill", args.kill]
    if getattr(args, "squeeze", False):
        cmd += ["--squeeze"]
    if args.drop_frames:
        cmd += ["--drop-frames", str(args.drop_frames)]
    if args.hide_target:
        cmd += ["--hide-target", *(str(v) for v in args.hide_target)]
    for p in args.param:
        cmd += ["--param", p]
    return cmd


def _worker_command(
    scenario: str, seed: int, args: argparse.Namespace, domain: int, out: Path
) -> list[str]:
    """A local worker's process: the episode's ``grasp_scenario run`` on ``domain``."""
    return episode_command(_run_args(scenario, seed, args), domain, out)


def keep_failed(results: list[EpisodeResult], out_dir: Path) -> list[Path]:
    """Each failed episode's record under ``out_dir/<scenario>_<seed>/``: ``episode.json`` (its
    trace, phases and every node's last diagnostics) and ``trajectory.png``. A real-time
    failure cannot be replayed (the same seed runs differently), so a bench keeps its evidence."""
    written: list[Path] = []
    for r in results:
        if not r.success:
            written += write_episode(r, Path(out_dir) / f"{r.scenario}_{r.seed}")
    return written


def run_parallel(
    episodes: list[tuple[str, int]], args: argparse.Namespace, workers: int
) -> list[EpisodeResult]:
    """Episodes in ``workers`` local processes, each graph on a ROS domain of its own (Fast DDS
    gives every domain its own port range); results in the order of ``episodes``. A worker that
    dies or writes no result is reported as that episode's failure, never dropped."""
    import subprocess
    import tempfile

    base = args.domain if args.domain is not None else 100
    results: dict[int, EpisodeResult] = {}
    with tempfile.TemporaryDirectory(prefix="grasp_scenario_") as tmp:
        pending = list(enumerate(episodes))
        running: dict[int, tuple[subprocess.Popen, int, Path]] = {}  # slot -> (proc, index, out)
        while pending or running:
            for slot in range(workers):
                if slot not in running and pending:
                    index, (scenario, seed) = pending.pop(0)
                    out = Path(tmp) / f"{index}.json"
                    cmd = _worker_command(scenario, seed, args, (base + slot) % 233, out)
                    running[slot] = (subprocess.Popen(cmd, stdout=subprocess.DEVNULL), index, out)
            time.sleep(0.2)
            for slot, (proc, index, out) in list(running.items()):
                if proc.poll() is None:
                    continue
                del running[slot]
                scenario, seed = episodes[index]
                try:
                    results[index] = result_from_dict(json.loads(out.read_text()))
                except (OSError, ValueError, TypeError) as exc:
                    why = f"worker exited with code {proc.returncode} without a result ({exc})"
                    results[index] = failed_result(scenario, seed, why)
                print(episode_line(results[index]))
    return [results[i] for i in range(len(episodes))]


def run_ray(episodes: list[tuple[str, int]], args: argparse.Namespace) -> list[EpisodeResult]:
    """Episodes as Ray tasks (``--ray ADDRESS``), results in the order of ``episodes``; an
    episode whose task fails or whose worker is lost is reported as its failure."""

    def result(k: int, data: dict | None, why: str | None) -> EpisodeResult:
        scenario, seed = episodes[k]
        try:
            return (
                result_from_dict(data)
                if data is not None
                else failed_result(scenario, seed, why or "no result")
            )
        except (TypeError, KeyError) as exc:
            return failed_result(scenario, seed, f"unreadable result ({exc})")

    outcomes = run_on_ray(
        [_run_args(scenario, seed, args) for scenario, seed in episodes],
        args.ray,
        cpus_per_episode=args.ray_cpus,
        base_domain=args.domain if args.domain is not None else 100,
        on_result=lambda k, data, why: print(episode_line(result(k, data, why))),
    )
    return [result(k, data, why) for k, (data, why) in enumerate(outcomes)]


def run_seeds(
    scenario: str,
    args: argparse.Namespace,
    faults: Faults,
    params: tuple[str, ...],
    extra: tuple[str, ...] = (),
    label: str = "",
) -> dict:
    """``args.episodes`` seeds of ``scenario`` from ``args.seed`` (here, in ``args.workers``
    local processes or on Ray), ``extra`` parameters on top of ``params``, summarised; with
    ``args.keep_failed`` the failures' records under it (and ``label``)."""
    batch_args = argparse.Namespace(**{**vars(args), "param": [*args.param, *extra]})
    seeds = [(scenario, args.seed + i) for i in range(args.episodes)]
    if args.ray:
        results = run_ray(seeds, batch_args)
    elif args.workers > 1:
        results = run_parallel(seeds, batch_args, args.workers)
    else:
        results = []
        for name, seed in seeds:
            r = run_episode(
                name,
                seed,
                episode_timeout(name, args.timeout),
                mode=args.mode,
                faults=faults,
                extra_params=params + tuple(extra),
                domain=args.domain,
                squeeze=args.squeeze,
            )
            print(episode_line(r))
            results.append(r)
    if args.keep_failed is not None:
        for path in keep_failed(results, args.keep_failed / label if label else args.keep_failed):
            print(f"kept: {path}")
    return summarise(results)


UNLABELLED = "baseline"  # the label of --baseline-param items that name none


def split_baseline_label(item: str) -> tuple[str, str]:
    """``LABEL=NODE:NAME:=VALUE`` -> (label, override); without a label (no ``=`` before the
    first ``:``) the label is :data:`UNLABELLED`."""
    eq, colon = item.find("="), item.find(":")
    if 0 < eq and (colon < 0 or eq < colon):
        return item[:eq], item[eq + 1 :]
    return UNLABELLED, item


def baseline_sets(items) -> dict[str, tuple[str, ...]]:
    """``--baseline-param`` items grouped by label, in the order given: each label one baseline
    (its overrides together) run beside the batch."""
    sets: dict[str, list[str]] = {}
    for item in items:
        label, override = split_baseline_label(item)
        sets.setdefault(label, []).append(override)
    return {k: tuple(v) for k, v in sets.items()}


def run_batch(
    scenario: str,
    args: argparse.Namespace,
    faults: Faults,
    params: tuple[str, ...],
    baseline: tuple[str, ...] = (),
) -> dict:
    """The batch, and the same seeds under each baseline of ``baseline`` (``--baseline-param``
    items, grouped by :func:`baseline_sets`) beside it: the unlabelled one as ``baseline`` and
    ``versus_baseline`` (the differences with their CIs), labelled ones under ``baselines`` and
    ``versus_baselines`` by label."""
    out = run_seeds(scenario, args, faults, params)
    for label, overrides in baseline_sets(baseline).items():
        base = run_seeds(scenario, args, faults, params, overrides, label=label)
        row, versus = {"params": list(overrides), **base}, compare_batches(out, base)
        if label == UNLABELLED:
            out["baseline"], out["versus_baseline"] = row, versus
        else:
            out.setdefault("baselines", {})[label] = row
            out.setdefault("versus_baselines", {})[label] = versus
    return out


def bench_command(args: argparse.Namespace, scenarios: list[str]) -> str:
    """The ``grasp_scenario bench`` command line that gives this bench."""
    return (
        f"grasp_scenario bench --episodes {args.episodes} --seed {args.seed} "
        f"--mode {args.mode} --scenarios {','.join(scenarios)}"
        + (f" --workers {args.workers}" if args.workers > 1 else "")
        + (f" --ray {args.ray}" if args.ray else "")
        + (" --squeeze" if args.squeeze else "")
        + f" --distractors {args.distractors}"
        + (f" --timeout {args.timeout:g}" if args.timeout is not None else "")
        + "".join(f" --param {p}" for p in args.param)
        + "".join(f" --baseline-param {p}" for p in args.baseline_param)
    )


def run_bench(
    scenarios: list[str], args: argparse.Namespace, faults: Faults, params: tuple[str, ...]
) -> dict:
    """A batch of each of ``scenarios`` (each with its baseline beside it when
    ``args.baseline_param`` gives one), with the command line and the wall time."""
    wall0 = time.monotonic()
    out = {
        "command": bench_command(args, scenarios),
        "distractors": args.distractors,
        "episodes_per_scenario": args.episodes,
        "seeds": [args.seed, args.seed + args.episodes - 1],
        "scenarios": {
            name: run_batch(name, args, faults, params, tuple(args.baseline_param))
            for name in scenarios
        },
    }
    out["wall_time_s"] = time.monotonic() - wall0
    return out
