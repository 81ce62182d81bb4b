"""A YOLOv5-architecture detector (v6.x layout), written from the published architecture.

Backbone: a 6x6/2 stem Conv, then Conv(3x3/2) + C3 blocks down to stride 32, and SPPF.
Neck: the PANet top-down (upsample + concat + C3) and bottom-up (Conv/2 + concat + C3) paths.
Head: one 1x1 conv per level (strides 8, 16, 32), three anchors each.

Every Conv is Conv-BN-SiLU. The width and depth multipliers give the n/s/m sizes. In eval mode
the head decodes exactly as a YOLOv5 ONNX export does: one ``[B, N, 5 + C]`` tensor with
``cx, cy, w, h`` in input pixels, then objectness and per-class scores, all after a sigmoid.
In training mode it returns the raw per-level maps ``[B, A, H, W, 5 + C]`` for the loss.

Checkpoints store a ``state_dict`` plus :class:`YoloConfig` as plain data (``weights_only``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

CHECKPOINT_FORMAT = "des_lgcnn_grasp.yolo/1"
STRIDES = (8, 16, 32)
# YOLOv5's default COCO anchors (pixels, w h), three per level P3/8, P4/16, P5/32.
DEFAULT_ANCHORS = (
    ((10, 13), (16, 30), (33, 23)),
    ((30, 61), (62, 45), (59, 119)),
    ((116, 90), (156, 198), (373, 326)),
)
# (depth_multiple, width_multiple) of the published model sizes.
VARIANTS: dict[str, tuple[float, float]] = {
    "n": (0.33, 0.25),
    "s": (0.33, 0.50),
    "m": (0.67, 0.75),
}


@dataclass(frozen=True)
class YoloConfig:
    """Everything needed to rebuild the network and read its output."""

    num_classes: int
    variant: str = "n"
    input_size: int = 320  # square letterboxed input, multiple of 32
    anchors: tuple[tuple[tuple[float, float], ...], ...] = DEFAULT_ANCHORS
    names: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.num_classes < 1:
            raise ValueError("num_classes must be >= 1")
        if self.variant not in VARIANTS:
            raise ValueError(f"unknown variant '{self.variant}' (expected {', '.join(VARIANTS)})")
        if self.input_size < 32 or self.input_size % 32:
            raise ValueError("input_size must be a positive multiple of 32")
        if len(self.anchors) != len(STRIDES) or len({len(a) for a in self.anchors}) != 1:
            raise ValueError("anchors: one equal-length list of (w, h) per stride 8/16/32")
        if self.names and len(self.names) != self.num_classes:
            raise ValueError(f"{len(self.names)} names for {self.num_classes} classes")

    @property
    def outputs_per_anchor(self) -> int:
        return 5 + self.num_classes

    @property
    def num_predictions(self) -> int:
        """N of the decoded output: anchors x cells summed over the three levels."""
        na = len(self.anchors[0])
        return sum(na * (self.input_size // s) ** 2 for s in STRIDES)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["anchors"] = [[list(a) for a in level] for level in self.anchors]
        d["names"] = list(self.names)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> YoloConfig:
        d = dict(d)
        d["anchors"] = tuple(tuple(tuple(float(v) for v in a) for a in lv) for lv in d["anchors"])
        d["names"] = tuple(d.get("names", ()))
        return cls(**d)


def _make_divisible(x: float, divisor: int = 8) -> int:
    return int(math.ceil(x / divisor) * divisor)


class Conv(nn.Module):
    """Conv2d (no bias, 'same' padding for odd k) + BatchNorm + SiLU: YOLOv5's basic unit."""

    def __init__(self, c_in: int, c_out: int, k: int = 1, s: int = 1, p: int | None = None):
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, k, s, k // 2 if p is None else p, bias=False)
        self.bn = nn.BatchNorm2d(c_out, eps=1e-3, momentum=0.03)
        self.act = nn.SiLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    """1x1 then 3x3 Conv, with a residual add in the backbone (not in the neck)."""

    def __init__(self, c_in: int, c_out: int, shortcut: bool = True):
        super().__init__()
        self.cv1 = Conv(c_in, c_out, 1)
        self.cv2 = Conv(c_out, c_out, 3)
        self.add = shortcut and c_in == c_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C3(nn.Module):
    """CSP block with three convs: half the channels go through n bottlenecks, half bypass."""

    def __init__(self, c_in: int, c_out: int, n: int = 1, shortcut: bool = True):
        super().__init__()
        hidden = c_out // 2
        self.cv1 = Conv(c_in, hidden, 1)
        self.cv2 = Conv(c_in, hidden, 1)
        self.cv3 = Conv(2 * hidden, c_out, 1)
        self.m = nn.Sequential(*(Bottleneck(hidden, hidden, shortcut) for _ in range(n)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.cv3(torch.cat((self.m(self.cv1(x)), self.cv2(x)), dim=1))


class SPPF(nn.Module):
    """Spatial pyramid pooling (fast): three chained 5x5 max-pools equal 5/9/13 pooling."""

    def __init__(self, c_in: int, c_out: int, k: int = 5):
        super().__init__()
        hidden = c_in // 2
        self.cv1 = Conv(c_in, hidden, 1)
        self.cv2 = Conv(hidden * 4, c_out, 1)
        self.pool = nn.MaxPool2d(k, stride=1, padding=k // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.cv1(x)
        y1 = self.pool(x)
        y2 = self.pool(y1)
        return self.cv2(torch.cat((x, y1, y2, self.pool(y2)), dim=1))


class Detect(nn.Module):
    """Anchor-based head on three levels; decodes to YOLOv5's export layout in eval mode."""

    def __init__(self, config: YoloConfig, channels: tuple[int, int, int]):
        super().__init__()
        self.nc = config.num_classes
        self.no = config.outputs_per_anchor
        self.na = len(config.anchors[0])
        anchors = torch.tensor(config.anchors, dtype=torch.float32)  # (levels, na, 2) pixels
        self.register_buffer("stride", torch.tensor(STRIDES, dtype=torch.float32))
        # Anchors in grid units, as the loss needs them; pixels = anchors * stride.
        self.register_buffer("anchors", anchors / self.stride.view(-1, 1, 1))
        self.m = nn.ModuleList(nn.Conv2d(c, self.no * self.na, 1) for c in channels)
        self._grids: dict[tuple[int, int, int], tuple[torch.Tensor, torch.Tensor]] = {}
        self._init_biases(config.input_size)

    def _init_biases(self, input_size: int) -> None:
        """Prior: ~8 objects per image and ~0.6 / (nc - 0.99) per class (YOLOv5's recipe)."""
        with torch.no_grad():
            for conv, s in zip(self.m, STRIDES, strict=True):
                b = conv.bias.view(self.na, self.no)
                b[:, 4] += math.log(8 / (input_size / s) ** 2)
                b[:, 5:] += math.log(0.6 / (self.nc - 0.99)) if self.nc > 1 else 0.0

    def _grid(self, level: int, ny: int, nx: int, device: torch.device):
        """Cell offsets (minus 0.5, the xy range is -0.5..1.5) and anchors in pixels."""
        key = (level, ny, nx)
        if key not in self._grids or self._grids[key][0].device != device:
            y, x = torch.meshgrid(
                torch.arange(ny, device=device, dtype=torch.float32),
                torch.arange(nx, device=device, dtype=torch.float32),
                indexing="ij",
            )
            grid = torch.stack((x, y), dim=2).expand(1, self.na, ny, nx, 2) - 0.5
            anchor_px = (self.anchors[level] * self.stride[level]).view(1, self.na, 1, 1, 2)
            self._grids[key] = (grid, anchor_px.expand(1, self.na, ny, nx, 2))
        return self._grids[key]

    def forward(self, features: list[torch.Tensor]) -> list[torch.Tensor] | torch.Tensor:
        raw = []
        for conv, x in zip(self.m, features, strict=True):
            b, _, ny, nx = x.shape
            raw.append(conv(x).view(b, self.na, self.no, ny, nx).permute(0, 1, 3, 4, 2))
        if self.training:
            return [r.contiguous() for r in raw]
        decoded = []
        for level, r in enumerate(raw):
            b, _, ny, nx, _ = r.shape
            grid, anchor_px = self._grid(level, ny, nx, r.device)
            y = r.sigmoid()
            xy = (y[..., 0:2] * 2 + grid) * self.stride[level]
            wh = (y[..., 2:4] * 2) ** 2 * anchor_px
            decoded.append(torch.cat((xy, wh, y[..., 4:]), dim=4).reshape(b, -1, self.no))
        return torch.cat(decoded, dim=1)


class YoloV5(nn.Module):
    """Backbone (CSP-Darknet with C3 + SPPF), PANet neck and the Detect head."""

    def __init__(self, config: YoloConfig):
        super().__init__()
        self.config = config
        gd, gw = VARIANTS[config.variant]

        def ch(c: int) -> int:
            return _make_divisible(c * gw, 8)

        def depth(n: int) -> int:
            return max(round(n * gd), 1)

        c1, c2, c3, c4, c5 = ch(64), ch(128), ch(256), ch(512), ch(1024)
        # Backbone: P1/2 .. P5/32.
        self.stem = Conv(3, c1, 6, 2, 2)
        self.down2, self.c3_2 = Conv(c1, c2, 3, 2), C3(c2, c2, depth(3))
        self.down3, self.c3_3 = Conv(c2, c3, 3, 2), C3(c3, c3, depth(6))
        self.down4, self.c3_4 = Conv(c3, c4, 3, 2), C3(c4, c4, depth(9))
        self.down5, self.c3_5 = Conv(c4, c5, 3, 2), C3(c5, c5, depth(3))
        self.sppf = SPPF(c5, c5, 5)
        # PANet: top-down path ...
        self.lat5 = Conv(c5, c4, 1)
        self.td4 = C3(2 * c4, c4, depth(3), shortcut=False)
        self.lat4 = Conv(c4, c3, 1)
        self.out3 = C3(2 * c3, c3, depth(3), shortcut=False)
        # ... and bottom-up path.
        self.bu3 = Conv(c3, c3, 3, 2)
        self.out4 = C3(2 * c3, c4, depth(3), shortcut=False)
        self.bu4 = Conv(c4, c4, 3, 2)
        self.out5 = C3(2 * c4, c5, depth(3), shortcut=False)
        self.upsample = nn.Upsample(scale_factor=2, mode="nearest")
        self.detect = Detect(config, (c3, c4, c5))

    def forward(self, images: torch.Tensor) -> list[torch.Tensor] | torch.Tensor:
        """images: (B, 3, S, S) RGB in [0, 1], S = config.input_size (any multiple of 32)."""
        p2 = self.c3_2(self.down2(self.stem(images)))
        p3 = self.c3_3(self.down3(p2))
        p4 = self.c3_4(self.down4(p3))
        p5 = self.sppf(self.c3_5(self.down5(p4)))
        l5 = self.lat5(p5)
        l4 = self.lat4(self.td4(torch.cat((self.upsample(l5), p4), dim=1)))
        n3 = self.out3(torch.cat((self.upsample(l4), p3), dim=1))
        n4 = self.out4(torch.cat((self.bu3(n3), l4), dim=1))
        n5 = self.out5(torch.cat((self.bu4(n4), l5), dim=1))
        return self.detect([n3, n4, n5])


def save_checkpoint(
    path: str | Path,
    model: YoloV5,
    extra: dict[str, Any] | None = None,
) -> None:
    """state_dict + config (+ plain-data training info), loadable with ``weights_only=True``."""
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "extra": extra or {},
    }
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    torch.save(payload, str(path))


def load_checkpoint(path: str | Path) -> tuple[YoloV5, dict[str, Any]]:
    """The model (eval mode) and the checkpoint's ``extra`` dict; never unpickles code."""
    payload = torch.load(str(path), map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint")
    model = YoloV5(YoloConfig.from_dict(payload["config"]))
    model.load_state_dict(payload["state_dict"])
    model.eval()
    return model, payload.get("extra", {})
