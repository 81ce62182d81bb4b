"""Top-1 rectangle-metric accuracy of a trained network on a dataset split (section 4.2).

For each validation image (never augmented): network maps -> filtered maps -> the eq. 8 grasp;
correct when its exact IoU with a ground-truth rectangle is > 25 % and their angles differ by
< 30 degrees (modulo pi). The predicted rectangle's jaw size is the gripper's 70 mm converted at
the depth under the grasp when the dataset knows the camera intrinsics (the synthetic sets do),
otherwise half the opening (GG-CNN's convention for Cornell and Jacquard).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from quadruped_grasp.stats import wilson_interval

from .datasets.base import GraspDataset
from .encoding import network_input
from .grasp import Grasp, is_correct
from .networks import GraspNet
from .runtime.gripper import GripperSpec
from .runtime.postprocess import (
    PostprocessConfig,
    best_grasp,
    depth_at,
    metres_to_pixels,
    process_maps,
)

PROTOCOLS = ("project", "ggcnn")
STRICT_IOU, STRICT_ANGLE_RAD = 0.5, np.deg2rad(15.0)


@dataclass(frozen=True)
class EvalResult:
    model: str
    modality: str
    split: str
    n: int
    correct: int
    protocol: str = "project"
    outcomes: tuple[bool, ...] = ()  # per image, in index order: the standard criterion
    outcomes_strict: tuple[bool, ...] = ()  # IoU > 0.5 and < 15 deg
    indices: tuple[int, ...] = ()

    @classmethod
    def scored(cls, model, modality, split, protocol, indices, outcomes, strict) -> EvalResult:
        """The result of per-image ``outcomes`` (and ``strict`` ones) over ``indices``."""
        return cls(
            model=model,
            modality=modality,
            split=split,
            n=len(indices),
            correct=sum(outcomes),
            protocol=protocol,
            outcomes=tuple(outcomes),
            outcomes_strict=tuple(strict),
            indices=tuple(indices),
        )

    @property
    def accuracy(self) -> float:
        return self.correct / self.n if self.n else 0.0

    def to_dict(self) -> dict:
        strict = sum(self.outcomes_strict)
        lo, hi = wilson_interval(self.correct, self.n)
        slo, shi = wilson_interval(strict, self.n)
        return {
            "model": self.model,
            "modality": self.modality,
            "split": self.split,
            "protocol": self.protocol,
            "n": self.n,
            "correct": self.correct,
            "accuracy": self.accuracy,
            "accuracy_ci95": [lo, hi],
            "correct_strict": strict,
            "accuracy_strict": strict / self.n if self.n else 0.0,
            "accuracy_strict_ci95": [slo, shi],
            "iou": "exact polygon intersection (not rasterised)",
            "criterion": "IoU > 0.25 and |angle difference mod pi| < 30 deg, top-1 (eq. 8)",
            "criterion_strict": "IoU > 0.5 and < 15 deg",
            "jaw": (
                "the gripper's 70 mm at the grasp's depth"
                if self.protocol == "project"
                else "half the opening (GG-CNN's convention)"
            ),
            "indices": list(self.indices),
            "per_sample": [int(v) for v in self.outcomes],
            "per_sample_strict": [int(v) for v in self.outcomes_strict],
        }


def predicted_grasp(
    maps,
    depth: np.ndarray | None,
    fx: float | None,
    fy: float | None,
    post: PostprocessConfig,
    gripper: GripperSpec,
) -> Grasp:
    """The eq. 8 grasp, with the jaw size from the gripper when intrinsics and depth exist."""
    return with_gripper_jaw(best_grasp(maps, post), depth, fx, fy, gripper)


def with_gripper_jaw(g: Grasp, depth, fx, fy, gripper: GripperSpec) -> Grasp:
    """``g`` with the jaw size of the gripper at the grasp's depth (the project's protocol);
    unchanged (half the opening) without intrinsics or depth."""
    if depth is not None and fx and fy:
        z = depth_at(depth, g.u, g.v)
        if np.isfinite(z) and z > 0:
            h = metres_to_pixels(gripper.jaw_size_m, g.theta + np.pi / 2, z, fx, fy)
            return Grasp(g.u, g.v, g.theta, g.w, h, g.quality)
    return g


def _score(g: Grasp | None, s, dataset, protocol: str, gripper) -> tuple[bool, bool]:
    """(standard, strict) outcome of a predicted grasp under ``protocol``."""
    if g is None:
        return False, False
    if protocol == "project":
        depth = s.depth if s.depth is not None else _depth_or_none(dataset, s)
        g = with_gripper_jaw(g, depth, s.fx, s.fy, gripper)
    else:
        g = Grasp(g.u, g.v, g.theta, g.w, g.w / 2.0, g.quality)  # GG-CNN: jaw = opening / 2
    rect = g.as_array()
    return bool(is_correct(rect, s.grasps)), bool(
        is_correct(rect, s.grasps, STRICT_IOU, STRICT_ANGLE_RAD)
    )


def evaluate_depth_rule(
    dataset: GraspDataset,
    indices: list[int],
    split: str = "",
    protocol: str = "project",
    gripper: GripperSpec | None = None,
) -> EvalResult:
    """The non-learned baseline (des_lgcnn_grasp.runtime.depth_rule) by the same evaluator."""
    from .runtime.depth_rule import depth_rule_grasp

    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {PROTOCOLS}")
    gripper = gripper or GripperSpec()
    outcomes, strict = [], []
    for i in indices:
        s = dataset.sample(i, "d")
        ok, ok_strict = _score(depth_rule_grasp(s.depth), s, dataset, protocol, gripper)
        outcomes.append(ok)
        strict.append(ok_strict)
    return EvalResult.scored("depth_rule", "d", split, protocol, indices, outcomes, strict)


@torch.no_grad()
def evaluate(
    model: GraspNet,
    dataset: GraspDataset,
    indices: list[int],
    split: str = "",
    post: PostprocessConfig | None = None,
    gripper: GripperSpec | None = None,
    batch_size: int = 16,
    progress: bool = False,
    protocol: str = "project",
) -> EvalResult:
    """Top-1 accuracy of ``model`` over ``indices`` of ``dataset`` under ``protocol``
    (``project``: the gripper's jaw at the grasp's depth; ``ggcnn``: half the opening), with
    the strict criterion and the per-image outcomes (for paired tests between rows)."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {PROTOCOLS}")
    post = post or PostprocessConfig()
    gripper = gripper or GripperSpec()
    cfg = model.config
    if dataset.output_size != cfg.input_size:
        raise ValueError(
            f"dataset output size {dataset.output_size} != model input size {cfg.input_size}"
        )
    if not indices:
        raise ValueError(f"split '{split}' has no images")
    was_training = model.training
    model.eval()
    outcomes, strict = [], []
    from tqdm import tqdm

    bar = tqdm(total=len(indices), desc=f"eval {split}", unit="img", disable=not progress)
    for start in range(0, len(indices), batch_size):
        samples = [dataset.sample(i, cfg.modality) for i in indices[start : start + batch_size]]
        x = torch.from_numpy(
            np.stack([network_input(s.rgb, s.depth, cfg.modality) for s in samples])
        )
        outputs = [o.float().numpy() for o in model(x)]
        for j, s in enumerate(samples):
            maps = process_maps(
                *(o[j, 0] for o in outputs), width_scale_px=cfg.width_scale_px, config=post
            )
            ok, ok_strict = _score(best_grasp(maps, post), s, dataset, protocol, gripper)
            outcomes.append(ok)
            strict.append(ok_strict)
        bar.update(len(samples))
    bar.close()
    model.train(was_training)
    return EvalResult.scored(cfg.name, cfg.modality, split, protocol, indices, outcomes, strict)


class ExportedGraspNet:
    """An exported grasp network (an ONNX file, e.g. gdc's int8 one) where :func:`evaluate`
    takes a trained ``GraspNet``: the same outputs from ONNX Runtime, so an export's accuracy
    cost is measured by the same evaluator."""

    training = False

    def __init__(self, path, threads: int = 1) -> None:
        from .runtime.inference import GraspPredictor

        self.predictor = GraspPredictor(path, backend="onnx", threads=threads)
        self.config = self.predictor.config

    def eval(self) -> ExportedGraspNet:
        return self

    def train(self, mode: bool = True) -> ExportedGraspNet:
        return self

    def __call__(self, x: torch.Tensor) -> list[torch.Tensor]:
        return [torch.from_numpy(o) for o in self.predictor.batch_maps(x.numpy())]


def _depth_or_none(dataset: GraspDataset, sample) -> np.ndarray | None:
    """Depth at network size for RGB-only models (used only to size the jaw, never as input)."""
    if sample.fx is None:
        return None
    try:
        return dataset.sample(sample.index, "d").depth
    except (FileNotFoundError, NotImplementedError):
        return None
