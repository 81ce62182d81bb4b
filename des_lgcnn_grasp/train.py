"""Training with the paper's recipe (section 4.2), optionally scaled down for CPU budgets.

Loss: sum of the MSEs of the four maps (eq. 7). Schedule: lr 0.01, divided by 10 every 100
epochs, 400 epochs (SGD with momentum 0.9; the paper says "gradient descent with step decay").
``schedule_scale`` multiplies both the epoch count and the step length, which keeps the shape of
the schedule (four equal plateaus, 0.01 -> 1e-5). Seeds fix initialisation, shuffling and
augmentation. Every epoch writes ``last.pt`` (model, optimiser, scheduler, history: resumable)
and ``model.pt`` (state dict + config only, what ships).

Longer runs (issue 31): ``epochs`` overrides the paper's count, ``schedule="cosine"`` anneals
the lr from ``lr`` to ``lr * 1e-3`` over them instead of the steps, and every epoch scores the
image-wise validation split (never augmented: ``evaluate`` reads the dataset itself). The best
epoch so far is kept in ``best.pt``; ``keep="best"`` makes ``model.pt`` that epoch rather than
the last, and ``patience`` stops a run after that many epochs without a better one. All of this
is derived from the history, so a resumed run selects and stops as the uninterrupted one does.

On CPUs with native bf16 (AVX512-BF16 / AMX) the forward pass runs under bf16 autocast with
channels-last tensors, about 2-4x faster here; parameters, gradients and the loss stay float32.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from .datasets import AugmentConfig, GraspView, open_dataset
from .evaluate import evaluate
from .networks import ModelConfig, build_model, save_checkpoint

PAPER_EPOCHS = 400
PAPER_LR_STEP = 100


@dataclass(frozen=True)
class TrainConfig:
    model: str = "des_lgcnn"
    modality: str = "rgbd"
    input_size: int = 128
    schedule_scale: float = 1.0
    lr: float = 0.01
    lr_gamma: float = 0.1
    optimizer: str = "sgd"
    momentum: float = 0.9
    weight_decay: float = 0.0
    batch_size: int = 16
    seed: int = 0
    split_seed: int = 0
    val_fraction: float = 0.2
    val_images: int = 200
    threads: int = 1
    workers: int = 0
    bf16: str = "auto"
    max_train_images: int = 0
    max_steps: int = 0
    augment: bool = True
    depth: str = "auto"  # Jacquard depth images: auto, stereo or perfect
    max_epochs: int = 0  # 0: the paper's 400 x schedule_scale
    schedule: str = "step"  # step (the paper's) or cosine
    keep: str = "last"  # model.pt: the last epoch, or the best on the validation split
    patience: int = 0  # stop after this many epochs without a better validation score (0: never)

    def __post_init__(self) -> None:
        if self.schedule not in ("step", "cosine"):
            raise ValueError(f"schedule must be step or cosine, not {self.schedule!r}")
        if self.keep not in ("last", "best"):
            raise ValueError(f"keep must be last or best, not {self.keep!r}")
        if self.keep == "best" and self.val_images <= 0:
            raise ValueError("keep=best needs validation images (val_images > 0)")
        if self.max_epochs < 0 or self.patience < 0:
            raise ValueError("max_epochs and patience must be >= 0")

    @property
    def epochs(self) -> int:
        if self.max_epochs:
            return self.max_epochs
        return max(1, int(round(PAPER_EPOCHS * self.schedule_scale)))

    @property
    def lr_step_epochs(self) -> int:
        return max(1, int(round(PAPER_LR_STEP * self.schedule_scale)))


def bf16_available() -> bool:
    cpu = getattr(torch, "cpu", None)
    try:
        return bool(cpu._is_avx512_bf16_supported() or cpu._is_amx_tile_supported())
    except AttributeError:
        return False


def _use_bf16(mode: str) -> bool:
    if mode not in ("auto", "on", "off"):
        raise ValueError("bf16 must be auto, on or off")
    return mode == "on" or (mode == "auto" and bf16_available())


def _optimizer(cfg: TrainConfig, params) -> torch.optim.Optimizer:
    if cfg.optimizer == "sgd":
        return torch.optim.SGD(
            params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay
        )
    if cfg.optimizer == "adam":
        return torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    raise ValueError(f"unknown optimizer '{cfg.optimizer}' (sgd or adam)")


def _scheduler(cfg: TrainConfig, opt: torch.optim.Optimizer):
    if cfg.schedule == "cosine":
        return torch.optim.lr_scheduler.CosineAnnealingLR(
            opt, T_max=cfg.epochs, eta_min=cfg.lr * 1e-3
        )
    return torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.lr_step_epochs, gamma=cfg.lr_gamma)


def _identity(cfg: dict) -> dict:
    """The settings that define a run; stop conditions and threading may change on resume."""
    # Checkpoints from before an option was added read its default.
    cfg = {**dataclasses.asdict(TrainConfig()), **cfg}
    return {k: v for k, v in cfg.items() if k not in ("max_steps", "threads", "workers")}


def best_epoch(history: list[dict]) -> dict | None:
    """The history entry with the highest validation accuracy (the earliest of equals)."""
    scored = [h for h in history if "iw_val_accuracy" in h]
    return max(scored, key=lambda h: (h["iw_val_accuracy"], -h["epoch"])) if scored else None


def _patience_spent(cfg: TrainConfig, history: list[dict]) -> bool:
    best = best_epoch(history)
    return bool(cfg.patience and best and history[-1]["epoch"] - best["epoch"] >= cfg.patience)


def train(
    cfg: TrainConfig, data: str | Path, out: str | Path, resume: bool = False, progress: bool = True
) -> dict:
    """Train on the training split of ``data``; returns the summary written to ``out``."""
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(max(1, cfg.threads))
    torch.manual_seed(cfg.seed)

    dataset = open_dataset(data, cfg.input_size, depth=cfg.depth)
    splits = dataset.splits(cfg.split_seed, cfg.val_fraction)
    train_idx = splits.train[: cfg.max_train_images] if cfg.max_train_images else splits.train
    if not train_idx:
        raise ValueError(f"{data}: the training split is empty")
    val_idx = splits.iw_val[: cfg.val_images]
    model_cfg = ModelConfig(cfg.model, cfg.modality, cfg.input_size, float(cfg.input_size))
    model = build_model(model_cfg)
    opt = _optimizer(cfg, model.parameters())
    sched = _scheduler(cfg, opt)
    history: list[dict] = []
    start_epoch = 0
    last = out / "last.pt"
    if resume:
        if not last.is_file():
            raise FileNotFoundError(f"nothing to resume: {last} does not exist")
        state = torch.load(last, map_location="cpu", weights_only=True)
        if _identity(state["train_config"]) != _identity(dataclasses.asdict(cfg)):
            raise ValueError(f"{last} was written with a different training configuration")
        model.load_state_dict(state["state_dict"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        history = json.loads(state["history"])
        start_epoch = int(state["epoch"]) + 1
        torch.set_rng_state(state["torch_rng"])

    use_bf16 = _use_bf16(cfg.bf16)
    model = model.to(memory_format=torch.channels_last)
    augment = AugmentConfig() if cfg.augment else None
    view = GraspView(dataset, train_idx, cfg.modality, model_cfg.width_scale_px, augment, cfg.seed)
    steps_done = sum(h["steps"] for h in history)
    t_start = time.perf_counter()
    for epoch in range(start_epoch, cfg.epochs):
        if cfg.max_steps and steps_done >= cfg.max_steps:
            break
        if history and _patience_spent(cfg, history):
            break
        view.set_epoch(epoch)
        gen = torch.Generator().manual_seed(cfg.seed * 100_003 + epoch)
        loader = DataLoader(
            view,
            batch_size=cfg.batch_size,
            shuffle=True,
            generator=gen,
            num_workers=cfg.workers,
            drop_last=False,
        )
        model.train()
        t0 = time.perf_counter()
        losses, steps = [], 0
        bar = tqdm(
            loader,
            desc=f"epoch {epoch + 1}/{cfg.epochs}",
            unit="batch",
            disable=not progress,
            leave=False,
        )
        for x, targets in bar:
            x = x.contiguous(memory_format=torch.channels_last)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
                preds = model(x)
            loss, parts = model.loss_from_outputs(tuple(p.float() for p in preds), targets)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
            steps += 1
            bar.set_postfix(loss=f"{losses[-1]:.4f}")
            if cfg.max_steps and steps_done + steps >= cfg.max_steps:
                break
        bar.close()
        train_s = time.perf_counter() - t0
        lr = opt.param_groups[0]["lr"]
        sched.step()
        steps_done += steps
        entry = {
            "epoch": epoch + 1,
            "lr": lr,
            "loss": float(np.mean(losses)),
            "steps": steps,
            "train_seconds": train_s,
            "seconds_per_step": train_s / max(1, steps),
        }
        if val_idx:
            entry["iw_val_accuracy"] = evaluate(model, dataset, val_idx, "iw").accuracy
        history.append(entry)
        if progress:
            tqdm.write(json.dumps(entry))
        extra = {
            "train_config": dataclasses.asdict(cfg),
            "history": json.dumps(history),
            "epoch": epoch,
        }
        shipped = {"train_config": dataclasses.asdict(cfg), "history": json.dumps(history)}
        is_best = best_epoch(history) is entry
        if is_best:
            save_checkpoint(out / "best.pt", model, dict(shipped, epoch=epoch))
        if cfg.keep == "last" or is_best:
            save_checkpoint(out / "model.pt", model, dict(shipped, epoch=epoch))
        save_checkpoint(
            last,
            model,
            dict(
                extra,
                optimizer=opt.state_dict(),
                scheduler=sched.state_dict(),
                torch_rng=torch.get_rng_state(),
            ),
        )
    summary = {
        "model": cfg.model,
        "modality": cfg.modality,
        "data": str(data),
        "depth": getattr(dataset, "depth_source", "native"),
        "train_images": len(train_idx),
        "iw_val_images": len(splits.iw_val),
        "ow_val_images": len(splits.ow_val),
        "epochs": cfg.epochs,
        "lr_step_epochs": cfg.lr_step_epochs,
        "bf16": use_bf16,
        "config": dataclasses.asdict(cfg),
        "history": history,
        "final_loss": history[-1]["loss"] if history else None,
        "schedule": cfg.schedule,
        "best_epoch": (best_epoch(history) or {}).get("epoch"),
        "best_iw_val_accuracy": (best_epoch(history) or {}).get("iw_val_accuracy"),
        "kept": cfg.keep,
        "stopped_early": bool(
            history and len(history) < cfg.epochs and _patience_spent(cfg, history)
        ),
        "wall_seconds": time.perf_counter() - t_start,
        "weights": str(out / "model.pt"),
    }
    (out / "train.json").write_text(json.dumps(summary, indent=1))
    return summary
