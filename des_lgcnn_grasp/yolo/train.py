"""Train the YOLOv5-architecture detector on a folder written by :mod:`.data`.

Images are letterboxed to the input size once and kept in memory; each step augments them
(random scale/translate, horizontal flip, HSV jitter as YOLOv5 does), so validation — on a
folder rendered with another seed — never sees augmented data. AdamW (or SGD) with linear
warm-up then a cosine decay, weight decay off for BatchNorm and biases, and an exponential
moving average of the weights (what is validated and saved). Everything is seeded.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from copy import deepcopy
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from des_lgcnn_grasp.runtime.detector import Detector, DetectorConfig, letterbox, read_names
from des_lgcnn_grasp.yolo.data import list_dataset, read_yolo_labels
from des_lgcnn_grasp.yolo.loss import YoloLoss
from des_lgcnn_grasp.yolo.model import YoloConfig, YoloV5, save_checkpoint


@dataclass(frozen=True)
class TrainConfig:
    data_dir: str
    out_dir: str
    val_dir: str | None = None
    variant: str = "n"
    input_size: int = 320
    epochs: int = 30
    batch_size: int = 16
    optimizer: str = "adamw"  # or "sgd" (YOLOv5's default: lr 0.01, momentum 0.937)
    lr: float = 2e-3
    final_lr_fraction: float = 0.05
    weight_decay: float = 5e-4
    warmup_steps: int = 60
    ema_decay: float = 0.999
    ema_tau: float = 200.0  # EMA ramps up over ~tau updates (YOLOv5: 2000 for long runs)
    scale_jitter: float = 0.35
    translate: float = 0.1
    flip_prob: float = 0.5
    hsv_gains: tuple[float, float, float] = (0.015, 0.7, 0.4)
    val_every: int = 5  # epochs
    val_limit: int | None = None  # images
    seed: int = 0
    threads: int = 1
    max_minutes: float | None = None  # stop (and save) after this wall time

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError("epochs and batch_size must be >= 1")
        if self.optimizer not in ("adamw", "sgd"):
            raise ValueError("optimizer must be 'adamw' or 'sgd'")


class ModelEMA:
    """Exponential moving average of weights (and BN buffers) with a warm-up ramp."""

    def __init__(self, model: nn.Module, decay: float, tau: float):
        self.ema = deepcopy(model).eval()
        for p in self.ema.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, 0

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        live = model.state_dict()
        for k, v in self.ema.state_dict().items():
            if v.dtype.is_floating_point:
                v.mul_(d).add_(live[k].detach(), alpha=1 - d)
            else:
                v.copy_(live[k])


class LetterboxedSet:
    """All images of a folder, letterboxed to ``size``, boxes in input pixels (xyxy)."""

    def __init__(self, root: str | Path, size: int):
        self.images: list[np.ndarray] = []
        self.boxes: list[np.ndarray] = []
        self.classes: list[np.ndarray] = []
        for image_path, label_path in list_dataset(root):
            bgr = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
            if bgr is None:
                raise OSError(f"cannot read {image_path}")
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            cls, boxes = read_yolo_labels(label_path, rgb.shape[1], rgb.shape[0])
            boxed, lb = letterbox(rgb, size)
            self.images.append(boxed)
            self.boxes.append(lb.to_input(boxes.reshape(-1, 4)))
            self.classes.append(cls)
        self.size = size

    def __len__(self) -> int:
        return len(self.images)


def augment_hsv(img: np.ndarray, gains: tuple[float, float, float], rng) -> np.ndarray:
    """Random hue/saturation/value gains through lookup tables (RGB uint8 in and out)."""
    r = rng.uniform(-1, 1, 3) * np.asarray(gains) + 1
    hue, sat, val = cv2.split(cv2.cvtColor(img, cv2.COLOR_RGB2HSV))
    x = np.arange(256, dtype=np.float32)
    lut_h = ((x * r[0]) % 180).astype(np.uint8)
    lut_s = np.clip(x * r[1], 0, 255).astype(np.uint8)
    lut_v = np.clip(x * r[2], 0, 255).astype(np.uint8)
    hsv = cv2.merge((cv2.LUT(hue, lut_h), cv2.LUT(sat, lut_s), cv2.LUT(val, lut_v)))
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def augment(
    img: np.ndarray, boxes: np.ndarray, classes: np.ndarray, cfg: TrainConfig, rng
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scale/translate (grey fill), flip and HSV; boxes cut by the border are clipped/dropped."""
    size = img.shape[0]
    s = rng.uniform(1 - cfg.scale_jitter, 1 + cfg.scale_jitter)
    tx, ty = rng.uniform(-cfg.translate, cfg.translate, 2) * size
    ox, oy = (1 - s) * size / 2 + tx, (1 - s) * size / 2 + ty
    warp = np.array([[s, 0, ox], [0, s, oy]], dtype=np.float32)
    out = cv2.warpAffine(img, warp, (size, size), borderValue=(114, 114, 114))
    b = boxes * s + [ox, oy, ox, oy]
    if rng.random() < cfg.flip_prob:
        out = out[:, ::-1]
        b = np.stack((size - b[:, 2], b[:, 1], size - b[:, 0], b[:, 3]), 1)
    area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    b = b.clip(0, size)
    w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
    keep = (w > 2) & (h > 2) & (w * h > 0.25 * area)
    return augment_hsv(np.ascontiguousarray(out), cfg.hsv_gains, rng), b[keep], classes[keep]


def make_batch(
    items: list[tuple[np.ndarray, np.ndarray, np.ndarray]], size: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Images (B, 3, S, S) in [0, 1] and targets (T, 6): image, class, cx, cy, w, h (0-1)."""
    images = torch.from_numpy(np.stack([i for i, _, _ in items]).transpose(0, 3, 1, 2).copy())
    rows = []
    for k, (_, b, c) in enumerate(items):
        if len(b):
            cxcy, wh = (b[:, :2] + b[:, 2:]) / 2 / size, (b[:, 2:] - b[:, :2]) / size
            rows.append(np.column_stack((np.full(len(b), k), c, cxcy, wh)))
    targets = np.concatenate(rows) if rows else np.zeros((0, 6))
    return images.float() / 255.0, torch.from_numpy(targets).float()


def _param_groups(model: nn.Module, weight_decay: float) -> list[dict]:
    decay, no_decay = [], []
    for module in model.modules():
        for name, p in module.named_parameters(recurse=False):
            is_bn = isinstance(module, nn.BatchNorm2d)
            (no_decay if is_bn or name == "bias" else decay).append(p)
    return [
        {"params": decay, "weight_decay": weight_decay},
        {"params": no_decay, "weight_decay": 0},
    ]


def lr_at(step: int, total: int, cfg: TrainConfig) -> float:
    """Linear warm-up, then cosine from lr down to lr * final_lr_fraction."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    progress = (step - cfg.warmup_steps) / max(1, total - cfg.warmup_steps)
    f = cfg.final_lr_fraction
    return cfg.lr * (f + (1 - f) * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0))))


def validate(model: YoloV5, val_dir: str, limit: int | None) -> dict:
    from des_lgcnn_grasp.yolo.evaluate import evaluate_folder

    was_training = model.training
    det = Detector.from_model(model.eval(), DetectorConfig(num_threads=1))
    result = evaluate_folder(det, val_dir, limit=limit)
    model.train(was_training)
    return result.to_dict()


def train(cfg: TrainConfig, progress: bool = True) -> dict:
    """Run the training; writes ``last.pt`` (and ``best.pt`` by val mAP) to ``out_dir``."""
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = read_names(Path(cfg.data_dir) / "classes.txt")
    t_load = time.perf_counter()
    data = LetterboxedSet(cfg.data_dir, cfg.input_size)
    load_s = time.perf_counter() - t_load
    model = YoloV5(YoloConfig(len(names), cfg.variant, cfg.input_size, names=tuple(names)))
    model.train()
    loss_fn = YoloLoss(model)
    groups = _param_groups(model, cfg.weight_decay)
    if cfg.optimizer == "adamw":
        opt = torch.optim.AdamW(groups, lr=cfg.lr, betas=(0.937, 0.999))
    else:
        opt = torch.optim.SGD(groups, lr=cfg.lr, momentum=0.937, nesterov=True)
    ema = ModelEMA(model, cfg.ema_decay, cfg.ema_tau)
    steps_per_epoch = math.ceil(len(data) / cfg.batch_size)
    total = steps_per_epoch * cfg.epochs
    history: list[dict] = []
    best_map, step, t0 = -1.0, 0, time.perf_counter()
    step_times: list[float] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="train", unit="step")
    stopped_early = False
    for epoch in range(cfg.epochs):
        order = rng.permutation(len(data))
        sums = np.zeros(3)
        for b in range(steps_per_epoch):
            ts = time.perf_counter()
            idx = order[b * cfg.batch_size : (b + 1) * cfg.batch_size]
            items = [augment(data.images[i], data.boxes[i], data.classes[i], cfg, rng) for i in idx]
            images, targets = make_batch(items, cfg.input_size)
            for g in opt.param_groups:
                g["lr"] = lr_at(step, total, cfg)
            loss, parts = loss_fn(model(images), targets)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            ema.update(model)
            step += 1
            sums += parts.numpy()
            step_times.append(time.perf_counter() - ts)
            if bar is not None:
                bar.set_postfix(
                    epoch=epoch, box=f"{parts[0]:.3f}", obj=f"{parts[1]:.3f}", cls=f"{parts[2]:.3f}"
                )
                bar.update(1)
        record = {"epoch": epoch, "loss_box_obj_cls": (sums / steps_per_epoch).tolist()}
        over_time = cfg.max_minutes is not None and time.perf_counter() - t0 > cfg.max_minutes * 60
        last_epoch = epoch == cfg.epochs - 1 or over_time
        if cfg.val_dir and ((epoch + 1) % cfg.val_every == 0 or last_epoch):
            val = validate(ema.ema, cfg.val_dir, cfg.val_limit)
            record["val_mAP50"] = val["mAP"]
            record["val_AP50"] = val["AP_per_class"]
            if val["mAP"] > best_map:
                best_map = val["mAP"]
                save_checkpoint(out / "best.pt", ema.ema, _extra(cfg, record, step_times, load_s))
        history.append(record)
        save_checkpoint(out / "last.pt", ema.ema, _extra(cfg, record, step_times, load_s))
        if bar is not None:
            bar.write(json.dumps(record))
        if over_time:
            stopped_early = epoch < cfg.epochs - 1
            break
    if bar is not None:
        bar.close()
    summary = {
        "config": _plain(cfg),
        "images": len(data),
        "steps": step,
        "seconds": time.perf_counter() - t0,
        "seconds_per_step_median": float(np.median(step_times)),
        "load_seconds": load_s,
        "best_val_mAP50": best_map if cfg.val_dir else None,
        "stopped_early": stopped_early,
        "history": history,
    }
    (out / "train_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _plain(cfg: TrainConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def _extra(cfg: TrainConfig, record: dict, step_times: list[float], load_s: float) -> dict:
    """Plain-data training facts stored in the checkpoint (``weights_only``-safe)."""
    return {
        "train_config": _plain(cfg),
        "epoch": record["epoch"],
        "val_mAP50": record.get("val_mAP50"),
        "seconds_per_step_median": float(np.median(step_times)) if step_times else None,
        "load_seconds": load_s,
    }
