"""The results table (the analogue of the paper's Tables 2 and 3) from eval and bench JSON.

Reads every ``eval_<name>_<modality>_<split>.json`` in a folder (written by ``des_lgcnn eval
--json``) and a bench JSON (``des_lgcnn bench --json``), and renders one Markdown row per
(network, modality) with IW and OW accuracy, parameters, GFLOPs and ONNX / torch latency.
"""

from __future__ import annotations

import json
from pathlib import Path

_LABELS = {"des_lgcnn": "DES-LGCNN", "ggcnn2": "GG-CNN2", "grconvnet": "GR-ConvNet"}


def collect(evals_dir: str | Path, bench_json: str | Path | None) -> list[dict]:
    """One dict per (network, modality) that has at least one eval file."""
    rows: dict[tuple[str, str], dict] = {}
    files = sorted(Path(evals_dir).glob("eval_*.json"))
    if not files:
        raise FileNotFoundError(f"no eval_*.json files in {evals_dir}")
    for f in files:
        e = json.loads(f.read_text())
        for key in ("model", "modality", "split", "n", "accuracy"):
            if key not in e:
                raise ValueError(f"{f}: missing '{key}' (not a des_lgcnn eval result)")
        row = rows.setdefault(
            (e["model"], e["modality"]), {"name": e["model"], "modality": e["modality"]}
        )
        row[e["split"]] = e["accuracy"]
        row[f"{e['split']}_n"] = e["n"]
    if bench_json is not None:
        bench = json.loads(Path(bench_json).read_text())
        for b in bench["networks"]:
            row = rows.get((b["name"], b["modality"]))
            if row is not None:
                row.update(
                    params=b["params"],
                    gflops=b["gflops"],
                    onnx_ms=b["onnx_ms_median"],
                    torch_ms=b["torch_ms_median"],
                    input_size=b["input_size"],
                )
    return sorted(rows.values(), key=lambda r: (r["name"] != "des_lgcnn", r["name"], r["modality"]))


def markdown(rows: list[dict]) -> str:
    def pct(r, k):
        return f"{100 * r[k]:.2f} (n={r[k + '_n']})" if k in r else "-"

    def num(r, k, fmt):
        return format(r[k], fmt) if k in r else "-"

    lines = [
        "| network | input | IW (%) | OW (%) | params | GFLOPs | ONNX ms | torch ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        name = f"{_LABELS.get(r['name'], r['name'])} {r['modality'].upper()}"
        lines.append(
            f"| {name} | {num(r, 'input_size', 'd')} | {pct(r, 'iw')} | {pct(r, 'ow')} | "
            f"{num(r, 'params', ',d')} | {num(r, 'gflops', '.3f')} | {num(r, 'onnx_ms', '.2f')} | "
            f"{num(r, 'torch_ms', '.2f')} |"
        )
    return "\n".join(lines) + "\n"
