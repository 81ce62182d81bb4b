"""YOLOv5's training loss: anchor-ratio target assignment, CIoU box loss, BCE obj/cls.

Assignment: a ground-truth box goes to every anchor of a level whose width and height ratios
to the box are all within ``anchor_t`` (4 by default), in its own cell and in the (up to two)
neighbouring cells whose centre is closer than half a cell — the predicted centre ranges over
-0.5..1.5 of a cell, so those neighbours can reach it. Objectness is trained towards the CIoU of
the matched prediction (clamped at 0), with per-level balance weights 4, 1, 0.4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from des_lgcnn_grasp.yolo.model import YoloV5


@dataclass(frozen=True)
class LossConfig:
    """YOLOv5's default gains (hyp.scratch-low), rescaled to the input size and class count."""

    box_gain: float = 0.05
    obj_gain: float = 1.0
    cls_gain: float = 0.5
    anchor_t: float = 4.0
    level_balance: tuple[float, float, float] = (4.0, 1.0, 0.4)


def bbox_ciou(box1: torch.Tensor, box2: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Complete IoU of paired (N, 4) cx, cy, w, h boxes: IoU - centre term - aspect term."""
    (x1, y1, w1, h1), (x2, y2, w2, h2) = box1.unbind(-1), box2.unbind(-1)
    b1x1, b1x2, b1y1, b1y2 = x1 - w1 / 2, x1 + w1 / 2, y1 - h1 / 2, y1 + h1 / 2
    b2x1, b2x2, b2y1, b2y2 = x2 - w2 / 2, x2 + w2 / 2, y2 - h2 / 2, y2 + h2 / 2
    inter = (torch.min(b1x2, b2x2) - torch.max(b1x1, b2x1)).clamp(0) * (
        torch.min(b1y2, b2y2) - torch.max(b1y1, b2y1)
    ).clamp(0)
    union = w1 * h1 + w2 * h2 - inter + eps
    iou = inter / union
    cw = torch.max(b1x2, b2x2) - torch.min(b1x1, b2x1)  # enclosing box
    ch = torch.max(b1y2, b2y2) - torch.min(b1y1, b2y1)
    c2 = cw**2 + ch**2 + eps
    rho2 = (x2 - x1) ** 2 + (y2 - y1) ** 2
    v = (4 / math.pi**2) * (torch.atan(w2 / (h2 + eps)) - torch.atan(w1 / (h1 + eps))) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


class YoloLoss:
    """Callable: (raw per-level outputs, targets) -> (total loss * batch, [box, obj, cls])."""

    # Neighbour-cell offsets: self, left, up, right, down (times the 0.5 reach).
    _OFFSETS = torch.tensor([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], dtype=torch.float32) * 0.5

    def __init__(self, model: YoloV5, config: LossConfig | None = None):
        self.config = config or LossConfig()
        det = model.detect
        self.anchors = det.anchors  # (levels, na, 2) in grid units
        self.na, self.nc, self.nl = det.na, det.nc, len(det.m)
        size = model.config.input_size
        c = self.config
        self.box_gain = c.box_gain * 3 / self.nl
        self.cls_gain = c.cls_gain * self.nc / 80 * 3 / self.nl
        self.obj_gain = c.obj_gain * (size / 640) ** 2 * 3 / self.nl
        self.bce = nn.BCEWithLogitsLoss()

    def build_targets(self, raw: list[torch.Tensor], targets: torch.Tensor):
        """Per level: (image, anchor, gj, gi) indices, box targets (cell-relative), anchors, cls.

        targets: (T, 6) rows of image index, class, cx, cy, w, h (normalised to the input).
        """
        device = targets.device
        nt = targets.shape[0]
        anchor_idx = torch.arange(self.na, device=device, dtype=torch.float32)
        # (na, T, 7): each target once per anchor, anchor index appended.
        t_all = torch.cat(
            (targets.expand(self.na, nt, 6), anchor_idx.view(-1, 1, 1).expand(self.na, nt, 1)), 2
        )
        offsets_all = self._OFFSETS.to(device)
        out = []
        for level in range(self.nl):
            anchors = self.anchors[level]
            _, _, ny, nx, _ = raw[level].shape
            scale = torch.tensor([1, 1, nx, ny, nx, ny, 1], device=device, dtype=torch.float32)
            t = t_all * scale
            if nt:
                ratio = t[..., 4:6] / anchors[:, None]
                keep = torch.max(ratio, 1 / ratio).max(dim=2).values < self.config.anchor_t
                t = t[keep]
                gxy = t[:, 2:4]
                gxy_inv = torch.tensor([nx, ny], device=device) - gxy
                left, up = ((gxy % 1 < 0.5) & (gxy > 1)).T
                right, down = ((gxy_inv % 1 < 0.5) & (gxy_inv > 1)).T
                use = torch.stack((torch.ones_like(left), left, up, right, down))
                t = t.expand(5, -1, -1)[use]
                offsets = (torch.zeros_like(gxy)[None] + offsets_all[:, None])[use]
            else:
                t = t_all[0]
                offsets = torch.zeros_like(t[:, 2:4])
            img, cls = t[:, 0].long(), t[:, 1].long()
            gxy, gwh, a = t[:, 2:4], t[:, 4:6], t[:, 6].long()
            gij = (gxy - offsets).long()
            gi, gj = gij[:, 0].clamp(0, nx - 1), gij[:, 1].clamp(0, ny - 1)
            box = torch.cat((gxy - torch.stack((gi, gj), 1), gwh), 1)
            out.append(((img, a, gj, gi), box, anchors[a], cls))
        return out

    def __call__(
        self, raw: list[torch.Tensor], targets: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        device = raw[0].device
        lbox = torch.zeros(1, device=device)
        lobj = torch.zeros(1, device=device)
        lcls = torch.zeros(1, device=device)
        for level, ((img, a, gj, gi), tbox, anch, tcls) in enumerate(
            self.build_targets(raw, targets)
        ):
            pred = raw[level]
            tobj = torch.zeros(pred.shape[:4], dtype=pred.dtype, device=device)
            n = img.shape[0]
            if n:
                ps = pred[img, a, gj, gi]
                pxy = ps[:, 0:2].sigmoid() * 2 - 0.5
                pwh = (ps[:, 2:4].sigmoid() * 2) ** 2 * anch
                ciou = bbox_ciou(torch.cat((pxy, pwh), 1), tbox)
                lbox = lbox + (1.0 - ciou).mean()
                tobj[img, a, gj, gi] = ciou.detach().clamp(0).to(tobj.dtype)
                if self.nc > 1:
                    tc = torch.zeros_like(ps[:, 5:])
                    tc[torch.arange(n, device=device), tcls] = 1.0
                    lcls = lcls + self.bce(ps[:, 5:], tc)
            lobj = lobj + self.bce(pred[..., 4], tobj) * self.config.level_balance[level]
        lbox, lobj, lcls = lbox * self.box_gain, lobj * self.obj_gain, lcls * self.cls_gain
        batch = raw[0].shape[0]
        return (lbox + lobj + lcls) * batch, torch.cat((lbox, lobj, lcls)).detach()
