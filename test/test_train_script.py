"""scripts/train_nets.sh with its defaults trains what is shipped (issue 28, item 5).

The script's defaults are read from the script itself, its train command line is built as
the script builds it and parsed by the real ``des_lgcnn train`` parser, and the TrainConfig
that gives is compared, field by field, with the one each shipped checkpoint recorded when it
was trained. A default changed in the script (or in the CLI) without retraining fails here.
"""

from __future__ import annotations

import dataclasses
import re
import shlex
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "train_nets.sh"


def script_defaults() -> dict[str, str]:
    """``VAR=${VAR:-value}`` lines of the script."""
    out = {}
    for m in re.finditer(r"^(\w+)=\$\{\1:-([^}]*)\}", SCRIPT.read_text(), re.M):
        out[m.group(1)] = m.group(2).strip('"')
    return out


def train_argv(defaults: dict[str, str], name: str, modality: str) -> list[str]:
    """The script's ``des_lgcnn train`` arguments for one model, its defaults substituted."""
    text = SCRIPT.read_text()
    line = re.search(r'"\$\{DL\[@\]\}" train (.*?)--json', text, re.S).group(1)
    line = line.replace("\\\n", " ")
    recipe = []
    if f" {name} " in f" {defaults['ADAM_NETS']} ":
        recipe = re.search(r"recipe=\(--optimizer (\w+) --lr ([\d.]+)\)", text).groups()
        recipe = ["--optimizer", recipe[0], "--lr", recipe[1]]
    values = {**defaults, "name": name, "modality": modality, "DATA": "/data", "run": "/run"}
    words = []
    for word in shlex.split(line):
        if word in ('"${recipe[@]}"', "${recipe[@]}"):
            words += recipe
        elif word in ('"${resume[@]}"', "${resume[@]}"):
            continue
        else:
            words.append(re.sub(r"\$\{?(\w+)\}?", lambda m: values[m.group(1)], word))
    return words


def shipped(name: str, modality: str) -> dict:
    import torch

    path = REPO / "models" / "nets" / f"{name}_{modality}.pt"
    return torch.load(path, weights_only=True, map_location="cpu")["train_config"]


@pytest.mark.parametrize("spec", script_defaults()["MODELS"].split())
def test_the_scripts_defaults_train_the_shipped_checkpoint(spec):
    from des_lgcnn_grasp.cli import build_parser
    from des_lgcnn_grasp.train import TrainConfig

    name, modality = spec.split(":")
    args = build_parser().parse_args(["train", *train_argv(script_defaults(), name, modality)])
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    built = {k: getattr(args, k) for k in fields if hasattr(args, k)}
    recorded = shipped(name, modality)
    differ = {
        k: (built[k], recorded[k])
        for k in built.keys() & recorded.keys()
        if built[k] != recorded[k]
    }
    assert not differ, f"{spec}: script default vs checkpoint: {differ}"
    assert {
        "schedule_scale",
        "threads",
        "seed",
        "lr",
        "optimizer",
    } <= built.keys() & recorded.keys()


def test_the_defaults_are_read_from_the_script():
    d = script_defaults()
    assert d["SCALE"] == "0.05" and d["THREADS"] == "1" and d["PRESET"] == "v2"
    argv = train_argv(d, "grconvnet", "rgbd")
    assert argv[argv.index("--optimizer") + 1] == "adam" and "--schedule-scale" in argv
