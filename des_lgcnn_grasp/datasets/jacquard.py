"""The Jacquard dataset layout (also written by the synthetic generator).

Per image: ``<i>_<object>_grasps.txt`` (one grasp a line, ``x;y;theta;w;h``: centre in pixels,
angle in degrees in image coordinates, opening and jaw size in pixels),
``<i>_<object>_perfect_depth.tiff`` (float32 metres) and ``<i>_<object>_RGB.png``, usually in one
folder per object. The object id is the ``<object>`` part of the name. Optional extras written by
the synthetic generator: ``<i>_<object>_camera.json`` (intrinsics) and, at the root,
``dataset.json`` with the held-out objects of the object-wise split, and (hard preset)
``<i>_<object>_stereo_depth.tiff`` (uint16 millimetres, 0 = invalid: a D435-like depth camera).

``depth`` picks the depth image: ``perfect`` (``_perfect_depth.tiff``), ``stereo``
(``_stereo_depth.tiff``, read as float32 metres with NaN where invalid) or ``auto`` (stereo
when the set has stereo files, else perfect). :attr:`JacquardDataset.depth_source` says which.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from ..grasp import parse_jacquard_grasps
from .base import GraspDataset, read_depth_tiff, read_rgb_png

_NAME = re.compile(r"^(\d+)_(.+)_grasps\.txt$")
DEPTH_SOURCES = ("auto", "stereo", "perfect")
_DEPTH_SUFFIX = {"perfect": "perfect_depth.tiff", "stereo": "stereo_depth.tiff"}


class JacquardDataset(GraspDataset):
    """Jacquard-format images under ``root`` (``root/*_grasps.txt`` or ``root/*/*_grasps.txt``)."""

    def __init__(self, root: str | Path, output_size: int, depth: str = "auto") -> None:
        super().__init__(output_size)
        if depth not in DEPTH_SOURCES:
            raise ValueError(f"depth must be one of {', '.join(DEPTH_SOURCES)}, got '{depth}'")
        self.root = Path(root)
        files = sorted(set(self.root.glob("*_grasps.txt")) | set(self.root.glob("*/*_grasps.txt")))
        if not files:
            raise FileNotFoundError(f"no Jacquard files (*_grasps.txt) under {self.root}")
        self.grasp_files = files
        if depth == "auto":
            has_stereo = any(
                Path(str(f)[: -len("grasps.txt")] + _DEPTH_SUFFIX["stereo"]).is_file()
                for f in files
            )
            depth = "stereo" if has_stereo else "perfect"
        self.depth_source = depth
        self._object_ids = []
        for f in files:
            m = _NAME.match(f.name)
            if m is None:
                raise ValueError(
                    f"unexpected Jacquard file name {f.name} (want <i>_<object>_grasps.txt)"
                )
            self._object_ids.append(m.group(2))
            for suffix in (_DEPTH_SUFFIX[self.depth_source], "RGB.png"):
                if not Path(self._prefix(len(self._object_ids) - 1) + suffix).is_file():
                    hint = (
                        " (depth='stereo'; this set may have only perfect depth)"
                        if (suffix == _DEPTH_SUFFIX["stereo"])
                        else ""
                    )
                    raise FileNotFoundError(
                        f"{f}: missing {f.name.replace('grasps.txt', suffix)}{hint}"
                    )
        self.meta: dict = {}
        meta_path = self.root / "dataset.json"
        if meta_path.is_file():
            self.meta = json.loads(meta_path.read_text())

    def _prefix(self, idx: int) -> str:
        f = self.grasp_files[idx]
        return str(f)[: -len("grasps.txt")]

    def __len__(self) -> int:
        return len(self.grasp_files)

    def name(self, idx: int) -> str:
        return Path(self._prefix(idx)).name.rstrip("_")

    def load_rgb(self, idx: int) -> np.ndarray:
        return read_rgb_png(Path(self._prefix(idx) + "RGB.png"))

    def load_depth(self, idx: int) -> np.ndarray:
        return read_depth_tiff(Path(self._prefix(idx) + _DEPTH_SUFFIX[self.depth_source]))

    def load_grasps(self, idx: int) -> np.ndarray:
        f = self.grasp_files[idx]
        return parse_jacquard_grasps(f.read_text(), str(f))

    def intrinsics(self, idx: int) -> tuple[float, float] | None:
        path = Path(self._prefix(idx) + "camera.json")
        if not path.is_file():
            return None
        cam = json.loads(path.read_text())
        return float(cam["fx"]), float(cam["fy"])

    def object_ids(self) -> list[str] | None:
        return list(self._object_ids)

    def heldout_objects(self) -> set[str] | None:
        held = self.meta.get("heldout_objects")
        return set(held) if held is not None else None
