"""mAP@0.5 of a detector on a labelled image folder.

Matching follows PASCAL VOC / COCO: per class, detections sorted by score over the whole set,
each one a true positive if its IoU with a not-yet-matched ground-truth box of the same class
and image is >= the threshold (the highest-IoU box). AP is the area under the precision-recall
curve with precision made monotone; ``interpolation='all'`` integrates at every recall step
(VOC 2010+ "all-point"), ``'101'`` samples 101 recall points (COCO). mAP is the mean over
classes that have ground truth.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from des_lgcnn_grasp.runtime.detector import Detector, box_iou


@dataclass(frozen=True)
class ApResult:
    per_class: dict[str, float]  # AP per class with ground truth (NaN-free)
    mean_ap: float
    n_ground_truth: dict[str, int]
    n_images: int
    iou_threshold: float
    interpolation: str
    # What the GDC does: per class, the share of images showing it whose best box of that
    # class (score >= operating_conf) overlaps one of them by >= iou_threshold.
    top1_hit_rate: dict[str, float]
    operating_conf: float

    def to_dict(self) -> dict:
        return {
            "mAP": self.mean_ap,
            "AP_per_class": self.per_class,
            "ground_truth_per_class": self.n_ground_truth,
            "n_images": self.n_images,
            "iou_threshold": self.iou_threshold,
            "interpolation": self.interpolation,
            "top1_hit_rate": self.top1_hit_rate,
            "operating_conf": self.operating_conf,
        }


def average_precision(recall: np.ndarray, precision: np.ndarray, interpolation: str) -> float:
    """Area under the monotone precision envelope of a PR curve (recall ascending)."""
    recall, precision = np.asarray(recall, float), np.asarray(precision, float)
    if interpolation == "all":
        r = np.concatenate(([0.0], recall, [1.0]))
        p = np.concatenate(([1.0], precision, [0.0]))
        p = np.flip(np.maximum.accumulate(np.flip(p)))  # max precision at recall >= r
        step = np.nonzero(r[1:] != r[:-1])[0]
        return float(np.sum((r[step + 1] - r[step]) * p[step + 1]))
    if interpolation == "101":
        envelope = np.flip(np.maximum.accumulate(np.flip(precision))) if len(precision) else []
        idx = np.searchsorted(recall, np.linspace(0, 1, 101), side="left")
        padded = np.concatenate((envelope, [0.0]))  # recall levels never reached score 0
        return float(np.mean(padded[np.minimum(idx, len(recall))]))
    raise ValueError("interpolation must be 'all' or '101'")


def match_detections(
    det: np.ndarray, gt_boxes: np.ndarray, gt_classes: np.ndarray, iou_threshold: float
) -> np.ndarray:
    """True-positive flag for each detection row (x1, y1, x2, y2, score, class) of one image.

    Greedy in score order; a ground-truth box is matched at most once.
    """
    tp = np.zeros(len(det), dtype=bool)
    if len(det) == 0 or len(gt_boxes) == 0:
        return tp
    iou = box_iou(det[:, :4], gt_boxes)
    iou[det[:, 5:6].astype(int) != gt_classes[None, :].astype(int)] = 0.0
    taken = np.zeros(len(gt_boxes), dtype=bool)
    for i in np.argsort(-det[:, 4], kind="stable"):
        cand = np.where(taken, -1.0, iou[i])
        j = int(np.argmax(cand))
        if cand[j] >= iou_threshold:
            tp[i] = True
            taken[j] = True
    return tp


def mean_average_precision(
    detections: Sequence[np.ndarray],
    ground_truth: Sequence[tuple[np.ndarray, np.ndarray]],
    class_names: Sequence[str],
    iou_threshold: float = 0.5,
    interpolation: str = "all",
    operating_conf: float = 0.25,
) -> ApResult:
    """detections[i]: (K, 6) rows of image i; ground_truth[i]: (class ids (G,), boxes (G, 4))."""
    if len(detections) != len(ground_truth):
        raise ValueError("one detection array per ground-truth image is needed")
    scores, classes, tps = [], [], []
    n_gt = np.zeros(len(class_names), dtype=int)
    images_with = np.zeros(len(class_names), dtype=int)
    top1_hits = np.zeros(len(class_names), dtype=int)
    for det, (gt_cls, gt_boxes) in zip(detections, ground_truth, strict=True):
        det = np.asarray(det, dtype=np.float64).reshape(-1, 6)
        gt_cls = np.asarray(gt_cls, dtype=int)
        gt_boxes = np.asarray(gt_boxes, dtype=np.float64).reshape(-1, 4)
        n_gt += np.bincount(gt_cls, minlength=len(class_names))[: len(class_names)]
        tps.append(match_detections(det, gt_boxes, gt_cls, iou_threshold))
        for c in np.unique(gt_cls):
            images_with[c] += 1
            mine = det[(det[:, 5] == c) & (det[:, 4] >= operating_conf)]
            if len(mine):
                best = mine[np.argmax(mine[:, 4]), :4][None]
                top1_hits[c] += box_iou(best, gt_boxes[gt_cls == c]).max() >= iou_threshold
        scores.append(det[:, 4])
        classes.append(det[:, 5].astype(int))
    score, cls, tp = np.concatenate(scores), np.concatenate(classes), np.concatenate(tps)
    per_class: dict[str, float] = {}
    for c, name in enumerate(class_names):
        if n_gt[c] == 0:
            continue
        order = np.argsort(-score[cls == c], kind="stable")
        hits = tp[cls == c][order]
        ctp, cfp = np.cumsum(hits), np.cumsum(~hits)
        recall = ctp / n_gt[c]
        precision = ctp / np.maximum(ctp + cfp, 1)
        per_class[name] = average_precision(recall, precision, interpolation)
    mean = float(np.mean(list(per_class.values()))) if per_class else float("nan")
    return ApResult(
        per_class=per_class,
        mean_ap=mean,
        n_ground_truth={n: int(k) for n, k in zip(class_names, n_gt, strict=True) if k},
        n_images=len(ground_truth),
        iou_threshold=iou_threshold,
        interpolation=interpolation,
        top1_hit_rate={
            n: float(top1_hits[c] / images_with[c])
            for c, n in enumerate(class_names)
            if images_with[c]
        },
        operating_conf=operating_conf,
    )


def evaluate_folder(
    detector: Detector,
    dataset_dir: str | Path,
    conf_threshold: float = 0.001,
    iou_threshold: float = 0.5,
    interpolation: str = "all",
    limit: int | None = None,
) -> ApResult:
    """Run ``detector`` on ``dataset_dir/images`` and score it against ``labels/``.

    The low confidence threshold (YOLOv5 val's 0.001) lets the PR curve reach high recall.
    """
    from des_lgcnn_grasp.yolo.data import list_dataset, read_yolo_labels

    detections, ground_truth = [], []
    for image_path, label_path in list_dataset(dataset_dir)[:limit]:
        bgr = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise OSError(f"cannot read {image_path}")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        detections.append(detector.detect_array(rgb, conf_threshold, multi_label=True))
        ground_truth.append(read_yolo_labels(label_path, rgb.shape[1], rgb.shape[0]))
    return mean_average_precision(
        detections, ground_truth, detector.names, iou_threshold, interpolation
    )


def write_json(result: ApResult, path: str | Path, extra: dict | None = None) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps({**result.to_dict(), **(extra or {})}, indent=2) + "\n")
