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

from .datasets.base import GraspDataset
from .datasets.labels import GripperSpec
from .encoding import network_input
from .grasp import Grasp, is_correct
from .networks import GraspNet
from .postprocess import PostprocessConfig, best_grasp, depth_at, metres_to_pixels, process_maps


@dataclass(frozen=True)
class EvalResult:
    model: str
    modality: str
    split: str
    n: int
    correct: int

    @property
    def accuracy(self) -> float:
        return self.correct / self.n if self.n else 0.0

    def to_dict(self) -> dict:
        return {
            "model": self.model,
            "modality": self.modality,
            "split": self.split,
            "n": self.n,
            "correct": self.correct,
            "accuracy": self.accuracy,
            "iou": "exact polygon intersection (not rasterised)",
            "criterion": "IoU > 0.25 and |angle difference mod pi| < 30 deg, top-1 (eq. 8)",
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
    g = best_grasp(maps, post)
    if depth is not None and fx and fy:
        z = depth_at(depth, g.u, g.v)
        if np.isfinite(z) and z > 0:
            h = metres_to_pixels(gripper.jaw_size_m, g.theta + np.pi / 2, z, fx, fy)
            return Grasp(g.u, g.v, g.theta, g.w, h, g.quality)
    return g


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
) -> EvalResult:
    """Top-1 accuracy of ``model`` over ``indices`` of ``dataset``."""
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
    correct = 0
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
            depth = s.depth if s.depth is not None else _depth_or_none(dataset, s)
            g = predicted_grasp(maps, depth, s.fx, s.fy, post, gripper)
            correct += bool(is_correct(g.as_array(), s.grasps))
        bar.update(len(samples))
    bar.close()
    model.train(was_training)
    return EvalResult(cfg.name, cfg.modality, split, len(indices), correct)


def _depth_or_none(dataset: GraspDataset, sample) -> np.ndarray | None:
    """Depth at network size for RGB-only models (used only to size the jaw, never as input)."""
    if sample.fx is None:
        return None
    try:
        return dataset.sample(sample.index, "d").depth
    except (FileNotFoundError, NotImplementedError):
        return None
