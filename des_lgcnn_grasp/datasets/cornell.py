"""The Cornell grasping dataset in its native layout.

Per image ``pcdXXXX``: ``pcdXXXXr.png`` (RGB, 640x480), ``pcdXXXXcpos.txt`` (positive rectangles,
four "x y" corner lines each; the first edge is the opening, as GG-CNN reads it), and either
``pcdXXXXd.tiff`` (float depth) or the point cloud ``pcdXXXX.txt`` (PCD v0.7 ASCII, columns
``x y z rgb index``, index = row * 640 + col). When the TIFF is missing, depth is built from the
point cloud as the Euclidean norm of (x, y, z) in millimetres / 1000 (what GG-CNN's conversion
script does), pixels without a point become NaN and are inpainted, and the TIFF is written next
to it for the next run.

The network sees a ``crop_px`` square centred on the mean rectangle centre (kept inside the
image), resized to the network input size, as in GG-CNN. Cornell has no object ids in its file
names; pass ``object_map`` (lines "<image number> <object id>") for an object-wise split.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

from ..grasp import parse_cornell_grasps
from .base import GraspDataset, read_depth_tiff, read_rgb_png

CORNELL_SHAPE = (480, 640)
_NAME = re.compile(r"pcd(\d+)cpos\.txt$")


def depth_from_pcd(path: Path, shape: tuple[int, int] = CORNELL_SHAPE) -> np.ndarray:
    """Depth image (metres, NaN where no point) from a Cornell ``pcdXXXX.txt`` point cloud."""
    rows = []
    in_data = False
    with open(path) as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if not in_data:
                if parts[0].upper() == "DATA":
                    if len(parts) < 2 or parts[1].lower() != "ascii":
                        raise ValueError(f"{path}: only ASCII PCD files are supported")
                    in_data = True
                continue
            if len(parts) != 5:
                raise ValueError(f"{path}: point line {line.strip()!r} does not have 5 columns")
            rows.append(parts)
    if not in_data:
        raise ValueError(f"{path}: no 'DATA ascii' line; not a PCD file")
    depth = np.full(shape, np.nan, np.float32)
    if not rows:
        return depth
    arr = np.array(rows, dtype=np.float64)
    index = arr[:, 4].astype(np.int64)
    if index.min() < 0 or index.max() >= shape[0] * shape[1]:
        raise ValueError(f"{path}: pixel index out of range for a {shape[1]}x{shape[0]} image")
    depth.flat[index] = (np.linalg.norm(arr[:, :3], axis=1) / 1000.0).astype(np.float32)
    return depth


class CornellDataset(GraspDataset):
    """Cornell images found recursively under ``root``."""

    def __init__(
        self,
        root: str | Path,
        output_size: int,
        crop_px: int = 300,
        object_map: str | Path | None = None,
    ) -> None:
        super().__init__(output_size)
        self.root = Path(root)
        files = sorted(self.root.rglob("pcd*cpos.txt"))
        if not files:
            raise FileNotFoundError(f"no Cornell files (pcdXXXXcpos.txt) under {self.root}")
        self.crop_px = int(crop_px)
        self.grasp_files = files
        self.numbers = []
        for f in files:
            m = _NAME.search(f.name)
            if m is None:
                raise ValueError(f"unexpected Cornell file name {f.name}")
            self.numbers.append(int(m.group(1)))
            stem = f.parent / f.name[: -len("cpos.txt")]
            if not (Path(f"{stem}d.tiff").is_file() or Path(f"{stem}.txt").is_file()):
                raise FileNotFoundError(
                    f"{f}: neither {stem.name}d.tiff nor {stem.name}.txt exists"
                )
        self._object_ids = self._read_object_map(Path(object_map)) if object_map else None

    def _stem(self, idx: int) -> Path:
        f = self.grasp_files[idx]
        return f.parent / f.name[: -len("cpos.txt")]

    def _read_object_map(self, path: Path) -> list[str]:
        mapping: dict[int, str] = {}
        for lineno, line in enumerate(path.read_text().splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.split()
            if len(parts) < 2 or not parts[0].isdigit():
                raise ValueError(f"{path}:{lineno}: expected '<image number> <object id>'")
            mapping[int(parts[0])] = parts[1]
        missing = [n for n in self.numbers if n not in mapping]
        if missing:
            raise ValueError(f"{path}: no object id for images {missing[:5]}...")
        return [mapping[n] for n in self.numbers]

    def __len__(self) -> int:
        return len(self.grasp_files)

    def name(self, idx: int) -> str:
        return self._stem(idx).name

    def load_rgb(self, idx: int) -> np.ndarray:
        return read_rgb_png(Path(f"{self._stem(idx)}r.png"))

    def load_depth(self, idx: int) -> np.ndarray:
        stem = self._stem(idx)
        tiff = Path(f"{stem}d.tiff")
        if tiff.is_file():
            return read_depth_tiff(tiff)
        rgb_path = Path(f"{stem}r.png")
        shape = CORNELL_SHAPE
        if rgb_path.is_file():
            img = cv2.imread(str(rgb_path), cv2.IMREAD_UNCHANGED)
            if img is not None:
                shape = img.shape[:2]
        depth = depth_from_pcd(Path(f"{stem}.txt"), shape)
        try:
            cv2.imwrite(str(tiff), depth)
        except cv2.error:
            pass  # read-only dataset folder: convert again next time
        return depth

    def load_grasps(self, idx: int) -> np.ndarray:
        f = self.grasp_files[idx]
        return parse_cornell_grasps(f.read_text(), str(f))

    def crop_window(self, idx, grasps, image_shape):
        h, w = image_shape
        side = float(min(self.crop_px, h, w))
        centre = grasps[:, :2].mean(axis=0) if len(grasps) else np.array([(w - 1) / 2, (h - 1) / 2])
        half = (side - 1) / 2
        u = float(np.clip(centre[0], half, w - 1 - half))
        v = float(np.clip(centre[1], half, h - 1 - half))
        return (u, v), side

    def object_ids(self) -> list[str] | None:
        return self._object_ids
