"""GDC's debug image (/gdc/debug_image): what the pipeline saw and chose, drawn on the frame."""

from __future__ import annotations

import cv2
import numpy as np

from des_lgcnn_grasp.runtime.pipeline import GdcResult


def debug_overlay(rgb: np.ndarray, r: GdcResult) -> np.ndarray:
    """The image with the detection box, the quality map over the crop and the grasp rectangle."""
    out = rgb.copy()
    inv = cv2.invertAffineTransform(r.crop.affine)
    h, w = out.shape[:2]
    q = np.clip(r.quality_map / max(float(r.quality_map.max()), 1e-6), 0, 1)
    heat = cv2.applyColorMap((255 * q).astype(np.uint8), cv2.COLORMAP_JET)[:, :, ::-1]
    warped = cv2.warpAffine(heat, inv, (w, h), flags=cv2.INTER_LINEAR)
    mask = cv2.warpAffine(np.ones(q.shape, np.uint8), inv, (w, h), flags=cv2.INTER_NEAREST) > 0
    out[mask] = (0.6 * out[mask] + 0.4 * warped[mask]).astype(np.uint8)
    x0, y0, x1, y1 = (int(round(v)) for v in r.detection.box_xyxy)
    cv2.rectangle(out, (x0, y0), (x1, y1), (255, 255, 0), 2)
    corners = np.round(r.grasp_image.corners()).astype(np.int32)
    cv2.polylines(out, [corners], True, (255, 0, 0), 2)
    return out
