"""Grasp datasets: Cornell and Jacquard loaders, and the synthetic Jacquard-format generator."""

from __future__ import annotations

from pathlib import Path

from .base import AugmentConfig, GraspDataset, GraspView, Sample, Splits, make_splits
from .cornell import CornellDataset
from .jacquard import JacquardDataset

__all__ = [
    "AugmentConfig",
    "CornellDataset",
    "GraspDataset",
    "GraspView",
    "JacquardDataset",
    "Sample",
    "Splits",
    "make_splits",
    "open_dataset",
]


def open_dataset(root: str | Path, output_size: int, kind: str = "auto", **kwargs) -> GraspDataset:
    """Open ``root`` as a 'cornell' or 'jacquard' dataset; 'auto' looks at the file names."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"dataset folder {root} does not exist")
    if kind == "auto":
        if any(root.glob("*_grasps.txt")) or any(root.glob("*/*_grasps.txt")):
            kind = "jacquard"
        elif any(root.rglob("pcd*cpos.txt")):
            kind = "cornell"
        else:
            raise FileNotFoundError(f"{root} holds neither Jacquard nor Cornell files")
    if kind == "jacquard":
        return JacquardDataset(root, output_size, **kwargs)
    if kind == "cornell":
        return CornellDataset(root, output_size, **kwargs)
    raise ValueError(f"unknown dataset kind '{kind}' (expected auto, cornell or jacquard)")
