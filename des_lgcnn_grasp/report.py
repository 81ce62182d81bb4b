"""The results table (the analogue of the paper's Tables 2 and 3) from eval and bench JSON.

Reads every ``eval_<name>_<modality>_<split>.json`` in a folder (written by ``des_lgcnn eval
--json``) and a bench JSON (``des_lgcnn bench --json``), and renders one Markdown row per
(network, modality) with IW and OW accuracy, parameters, GFLOPs and ONNX / torch latency.
"""

from __future__ import annotations

import json
from pathlib import Path

_LABELS = {
    "des_lgcnn": "DES-LGCNN",
    "ggcnn2": "GG-CNN2",
    "grconvnet": "GR-ConvNet",
    "depth_rule": "non-learned depth rule",
}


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
        protocol = e.get("protocol", "project")
        tag = e.get("label") or ""  # e.g. which set a net was trained on
        row = rows.setdefault(
            (e["model"], e["modality"], protocol, tag),
            {"name": e["model"], "modality": e["modality"], "protocol": protocol, "label": tag},
        )
        split = e["split"]
        row[split] = e["accuracy"]
        row[f"{split}_n"] = e["n"]
        if "accuracy_ci95" in e:
            row[f"{split}_ci"] = e["accuracy_ci95"]
            row[f"{split}_strict"] = e["accuracy_strict"]
            row[f"{split}_outcomes"] = dict(zip(e["indices"], e["per_sample"], strict=True))
    if bench_json is not None:
        bench = json.loads(Path(bench_json).read_text())
        for b in bench["networks"]:
            for row in [r for k, r in rows.items() if k[:2] == (b["name"], b["modality"])]:
                row.update(
                    params=b["params"],
                    gflops=b["gflops"],
                    onnx_ms=b["onnx_ms_median"],
                    torch_ms=b["torch_ms_median"],
                    input_size=b["input_size"],
                )
    return sorted(
        rows.values(),
        key=lambda r: (
            r["protocol"],
            r["name"] != "des_lgcnn",
            r["name"],
            r["modality"] != "rgbd",
            r["modality"],
            r["label"],
        ),
    )


def paired_tests(rows: list[dict], reference_label: str = "") -> list[dict]:
    """McNemar p-values of every row against DES-LGCNN RGB-D labelled ``reference_label``
    (else the first DES-LGCNN RGB-D, else the first DES-LGCNN row) of its protocol, per split,
    over the images both were scored on."""
    from quadruped_grasp.stats import mcnemar_p

    out = []
    for protocol in sorted({r["protocol"] for r in rows}):
        group = [r for r in rows if r["protocol"] == protocol]
        rgbd = [r for r in group if (r["name"], r["modality"]) == ("des_lgcnn", "rgbd")]
        ref = next(
            (r for r in rgbd if r.get("label", "") == reference_label),
            next(iter(rgbd), next((r for r in group if r["name"] == "des_lgcnn"), None)),
        )
        for r in group:
            if r is ref or ref is None:
                continue
            for split in ("iw", "ow"):
                a, b = ref.get(f"{split}_outcomes"), r.get(f"{split}_outcomes")
                if not a or not b:
                    continue
                shared = sorted(set(a) & set(b))
                if shared:
                    p = mcnemar_p([bool(a[i]) for i in shared], [bool(b[i]) for i in shared])
                    out.append(
                        {
                            "protocol": protocol,
                            "split": split,
                            "n": len(shared),
                            "p": p,
                            "a": _label(ref),
                            "b": _label(r),
                        }
                    )
    return out


def _label(r: dict) -> str:
    text = f"{_LABELS.get(r['name'], r['name'])} {r['modality'].upper()}"
    return f"{text} ({r['label']})" if r.get("label") else text


def markdown(rows: list[dict], reference_label: str = "") -> str:
    def pct(r, k):
        if k not in r:
            return "-"
        ci = r.get(f"{k}_ci")
        text = f"{100 * r[k]:.1f}"
        if ci is not None:
            text += f" [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"
        if f"{k}_strict" in r:
            text += f"; strict {100 * r[k + '_strict']:.1f}"
        return f"{text} (n={r[k + '_n']})"

    def num(r, k, fmt):
        return format(r[k], fmt) if k in r else "-"

    lines = [
        "| network | protocol | input | IW % [95 % CI]; strict | OW % [95 % CI]; strict | params "
        "| GFLOPs | ONNX ms | torch ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {_label(r)} | {r['protocol']} | {num(r, 'input_size', 'd')} | {pct(r, 'iw')} | "
            f"{pct(r, 'ow')} | {num(r, 'params', ',d')} | {num(r, 'gflops', '.3f')} | "
            f"{num(r, 'onnx_ms', '.2f')} | {num(r, 'torch_ms', '.2f')} |"
        )
    tests = paired_tests(rows, reference_label)
    if tests:
        lines += [
            "",
            "Paired McNemar tests against DES-LGCNN (same images):",
            "",
            "| protocol | split | rows | images | p |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| {t['protocol']} | {t['split'].upper()} | {t['a']} vs {t['b']} | {t['n']} | "
            f"{t['p']:.3g} |"
            for t in tests
        ]
    lines.append("")
    lines.append(
        "Strict: IoU > 0.5 and < 15 deg. project: the gripper's 70 mm jaw at the grasp's "
        "depth; ggcnn: jaw = opening / 2."
    )
    return "\n".join(lines) + "\n"
