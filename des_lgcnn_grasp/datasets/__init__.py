"""Grasp datasets: Cornell and Jacquard loaders, and the synthetic Jacquard-format generator.

The loaders need torch; they are imported on first use (PEP 562), so code that only needs the
gripper model or the label maker (``labels``), such as the GDC node, does not import torch.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .base import GraspDataset

_LAZY = {
    "AugmentConfig": ".base",
    "GraspDataset": ".base",
    "GraspView": ".base",
    "Sample": ".base",
    "Splits": ".base",
    "make_splits": ".base",
    "CornellDataset": ".cornell",
    "JacquardDataset": ".jacquard",
}

__all__ = [*_LAZY, "open_dataset"]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def open_dataset(
    root: str | Path, output_size: int, kind: str = "auto", depth: str = "auto", **kwargs
) -> GraspDataset:
    """Open ``root`` as a 'cornell' or 'jacquard' dataset; 'auto' looks at the file names.

    ``depth`` (auto, stereo, perfect) picks a Jacquard set's depth images; Cornell has one
    depth per image: ``auto`` and ``perfect`` read it, ``stereo`` is refused.
    """
    from .cornell import CornellDataset
    from .jacquard import JacquardDataset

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
        return JacquardDataset(root, output_size, depth=depth, **kwargs)
    if kind == "cornell":
        if depth not in ("auto", "perfect"):
            raise ValueError(
                f"depth '{depth}' is not available for the Cornell dataset (it has one depth "
                "image per view; use auto)"
            )
        return CornellDataset(root, output_size, **kwargs)
    raise ValueError(f"unknown dataset kind '{kind}' (expected auto, cornell or jacquard)")
