"""The Grasp Detection Controller pipeline (paper section 3.2, Fig. 3b), without ROS.

image in -> YOLOv5 box of the requested target type -> square crop of RGB and depth ->
DES-LGCNN maps (depth inpainted, quality zeroed where depth was missing) -> best grasp (eq. 8-10)
-> pixel back in the full image -> pinhole back-projection (eq. 11) -> camera to arm_base_link
from FK of the measured joints (eq. 12) -> G_r = [X, Y, Z, roll, yaw = atan2(Y, X) (eq. 13),
pitch = a parameter] and the grasp rectangle's corners in arm_base_link.

Two stages: :meth:`GdcPipeline.find` checks the frame and finds the target (a
:class:`Sighting`, with where the target is), :meth:`GdcPipeline.grasp` computes the grasp on
it; :meth:`GdcPipeline.process` runs both. A frame searched whole also leaves every object it
showed, located from the depth (:attr:`GdcPipeline.last_seen`, issue 33: the target type's,
then with ``report_other_classes`` the others, which the planner walks round),
and a selected point (a bag the planner chose) makes the detection nearest it the target. Every way a stage can fail raises
:class:`GdcRejected` with a ``reason`` code (counted on /diagnostics) and a message; nothing
here returns a silently wrong grasp.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from des_lgcnn_grasp.grasp import Grasp
from des_lgcnn_grasp.runtime.config import GdcConfig
from des_lgcnn_grasp.runtime.detector import Detection, Detector
from des_lgcnn_grasp.runtime.inference import Crop, GraspPredictor, crop_for_network
from des_lgcnn_grasp.runtime.region_tracker import RegionTracker, shift_box
from des_lgcnn_grasp.runtime.wrist_roll import roll_from_image_angle
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.camera_frames import ImageFrames, UnknownFrame
from quadruped_grasp.grasp_pose import GraspPose, approach_yaw
from quadruped_grasp.robot_model import RobotModel
from quadruped_grasp.wire import FrameRejection

STAGES = ("detect", "crop", "cnn", "decode", "transform")


class GdcRejected(RuntimeError):
    """A frame that gives no grasp; ``reason`` is a short code for counters."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


@dataclass
class GdcResult:
    detection: Detection
    crop: Crop
    grasp_crop: Grasp  # in crop pixels
    grasp_image: Grasp  # in full-image pixels
    depth_m: float
    quality_map: np.ndarray  # (S, S) filtered quality in the crop
    point_optical: np.ndarray  # eq. 11
    point_arm_base: np.ndarray  # eq. 12, then grasp_depth_offset along the approach
    grasp_pose: GraspPose  # eq. 13 (G_r without W)
    width_m: float  # measured opening of the grasp (the gripper opens fully: W = 0.30 m)
    rect_arm_base: np.ndarray  # (4, 3) grasp rectangle corners in arm_base_link
    stage_ms: dict[str, float] = field(default_factory=dict)
    target_point_arm: np.ndarray | None = None  # GdcPipeline.target_point


@dataclass(frozen=True)
class SeenObject:
    """One detection of a whole-frame search and where it is: the box centre's ray at the
    median depth of the box's central half (:meth:`GdcPipeline.seen_point`), in the image's
    optical frame, with the box's width and height at that depth (m)."""

    detection: Detection
    point_optical: np.ndarray
    size_m: tuple[float, float]


Chooser = Callable[[Sequence[Detection], str], Detection | None]


@dataclass(frozen=True)
class Sighting:
    """The target found in a checked frame (:meth:`GdcPipeline.find`): the input of
    :meth:`GdcPipeline.grasp`."""

    rgb: np.ndarray
    depth: np.ndarray  # float32 metres, NaN where invalid
    valid: np.ndarray  # the depth pixels in [min_depth_m, max_depth_m]
    intrinsics: PinholeIntrinsics
    arm_T_optical: pin.SE3  # eq. 12 at the frame's joints
    detection: Detection
    target_type: str
    target_point: np.ndarray | None  # GdcPipeline.target_point; None without depth in the box
    started: float  # time.perf_counter() when find began (the detect stage's start)


SPAN_INSIDE = 0.5  # share of a box's area inside another that counts it as held by it


def spans_several(det: Detection, better: Sequence[Detection]) -> bool:
    """Whether ``det``'s box holds two or more of the ``better`` boxes (each at least
    SPAN_INSIDE of its area inside it)."""
    x0, y0, x1, y1 = det.box_xyxy
    held = 0
    for other in better:
        a0, b0, a1, b1 = other.box_xyxy
        area = max(a1 - a0, 0.0) * max(b1 - b0, 0.0)
        w = max(min(x1, a1) - max(x0, a0), 0.0)
        h = max(min(y1, b1) - max(y0, b0), 0.0)
        held += area > 0.0 and w * h >= SPAN_INSIDE * area
    return held >= 2


class GdcPipeline:
    """Detector + grasp network + camera geometry; one call per RGB-D frame."""

    def __init__(
        self,
        detector: Detector,
        predictor: GraspPredictor,
        robot: RobotModel | None = None,
        config: GdcConfig | None = None,
        region_detector: Detector | None = None,
        image_frames: ImageFrames | None = None,
    ):
        """``region_detector`` (a smaller input than ``detector``'s) turns on the search around
        the last box (:class:`RegionTracker`, re-detecting the whole frame every
        ``config.redetect_every`` frames). ``image_frames`` places the images' frame_ids
        (default: the shipped URDF over ``robot``)."""
        self.detector = detector
        self.predictor = predictor
        self.robot = robot or RobotModel()
        self.image_frames = image_frames or ImageFrames.for_robot(self.robot)
        self.config = config or GdcConfig()
        self.region = (
            None
            if region_detector is None
            else RegionTracker(region_detector, detector.input_shape, self.config.redetect_every)
        )
        self.max_grasp_distance = (
            self.robot.reach_bound(names.ARM_BASE_FRAME, names.EE_FRAME) + self.config.reach_margin
        )
        # The last find's whole-frame detections (None: it searched only the window around the
        # last box, or stopped before detecting) and the objects among them located
        self._whole_frame: tuple[Detection, ...] | None = None
        self.last_seen: tuple[SeenObject, ...] | None = None

    def forget_target(self) -> None:
        """The next frame is searched whole (a new target, a reset)."""
        if self.region is not None:
            self.region.lost()

    def check_plausible(
        self, point_optical: np.ndarray, grasp_point: np.ndarray, intrinsics: PinholeIntrinsics
    ) -> None:
        """Raise GdcRejected(implausible_pose) unless the seen point lies in the camera's frustum
        and depth range and the grasp point within the arm's reach (plus ``reach_margin``)."""
        cfg = self.config
        x, y, z = (float(v) for v in point_optical)
        if not (np.all(np.isfinite(point_optical)) and np.all(np.isfinite(grasp_point))):
            raise GdcRejected(FrameRejection.IMPLAUSIBLE_POSE, "the grasp point is not finite")
        if not cfg.min_depth_m <= z <= cfg.max_depth_m:
            raise GdcRejected(
                FrameRejection.IMPLAUSIBLE_POSE,
                f"grasp point at depth {z:.3f} m, outside [{cfg.min_depth_m}, {cfg.max_depth_m}] m",
            )
        u, v = intrinsics.fx * x / z + intrinsics.cx, intrinsics.fy * y / z + intrinsics.cy
        if not (-0.5 <= u <= intrinsics.width - 0.5 and -0.5 <= v <= intrinsics.height - 0.5):
            raise GdcRejected(
                FrameRejection.IMPLAUSIBLE_POSE,
                f"grasp point projects to pixel ({u:.1f}, {v:.1f}), outside the "
                f"{intrinsics.width}x{intrinsics.height} image",
            )
        distance = float(np.linalg.norm(grasp_point))
        if distance > self.max_grasp_distance:
            raise GdcRejected(
                FrameRejection.IMPLAUSIBLE_POSE,
                f"grasp point {np.round(grasp_point, 3).tolist()} is {distance:.3f} m from the "
                f"arm base, beyond its reach ({self.max_grasp_distance:.2f} m)",
            )

    def arm_T_optical(
        self, joint_positions: Mapping[str, float], frame_id: str = names.CAMERA_OPTICAL_FRAME
    ):
        """Eq. 12's 0T5 * 5Tc for the image's optical frame ``frame_id``: FK of the measured
        joints to the frame it hangs from, then the URDF's fixed joints down to it."""
        missing = [j for j in names.ARM_JOINTS if j not in joint_positions]
        if missing:
            raise GdcRejected(
                FrameRejection.NO_JOINT_STATE, f"joint states lack {', '.join(missing)}"
            )
        try:
            mount = self.image_frames.mount(frame_id)
        except UnknownFrame as exc:
            raise GdcRejected(FrameRejection.UNKNOWN_FRAME, str(exc)) from None
        q = self.robot.q_from_joints(joint_positions)
        pose = self.robot.relative_pose(q, names.ARM_BASE_FRAME, mount.parent)
        return pose * mount.parent_T_frame

    def candidates(self, detections: Sequence[Detection], target_type: str) -> list[Detection]:
        """The boxes of ``target_type`` above the score threshold."""
        return [
            d
            for d in detections
            if d.class_name == target_type and d.score >= self.config.min_detection_score
        ]

    def best(self, detections: Sequence[Detection], target_type: str) -> Detection | None:
        """The highest-scoring box of ``target_type`` above the score threshold, or None."""
        boxes = self.candidates(detections, target_type)
        return max(boxes, key=lambda d: d.score) if boxes else None

    def nearest_to(self, selection: np.ndarray, depth, intrinsics, arm_T_opt) -> Chooser:
        """A chooser: the box of the target type whose seen point (arm_base_link) lies
        horizontally nearest ``selection``, within ``selection_radius``; None when no box does
        (the selected bag is not in view: another bag is not taken for it)."""
        radius, target = self.config.selection_radius, np.asarray(selection, dtype=float)[:2]

        def choose(detections: Sequence[Detection], target_type: str) -> Detection | None:
            chosen, nearest = None, radius
            for det in self.candidates(detections, target_type):
                try:
                    point = arm_T_opt.act(self.seen_point(depth, det, intrinsics))
                except GdcRejected:  # no depth in the box: cannot say which bag it is
                    continue
                distance = float(np.linalg.norm(np.asarray(point)[:2] - target))
                if distance <= nearest:
                    chosen, nearest = det, distance
            return chosen

        return choose

    def select(
        self, detections: Sequence[Detection], target_type: str, choose: Chooser | None = None
    ) -> Detection:
        """``choose`` (default :meth:`best`), raising GdcRejected(no_target) when it finds
        none."""
        det = (choose or self.best)(detections, target_type)
        if det is None:
            which = "the selected" if choose not in (None, self.best) else "no"
            raise GdcRejected(FrameRejection.NO_TARGET, f"{which} '{target_type}' not in view")
        return det

    def find_target(
        self, rgb: np.ndarray, target_type: str, choose: Chooser | None = None
    ) -> Detection:
        """The target's box in full-image pixels: from the window around the last box when the
        region tracker has one (:mod:`.region_tracker`), else :meth:`search_frame`."""
        choose = choose or self.best
        if self.region is None:
            return self.search_frame(rgb, target_type, choose)
        det = self.region.detect(rgb, target_type, choose)
        if det is not None:
            return det
        try:
            det = self.search_frame(rgb, target_type, choose)
        except GdcRejected:
            self.region.lost()
            raise
        self.region.found(det, target_type)
        return det

    def search_frame(
        self, rgb: np.ndarray, target_type: str, choose: Chooser | None = None
    ) -> Detection:
        """``select`` on the whole frame (its detections kept for :attr:`last_seen`), then
        (``far_zoom`` > 1) on its enlarged centre; boxes in full-image pixels."""
        whole = tuple(self.detector.detect(rgb))
        self._whole_frame = whole
        try:
            return self.select(whole, target_type, choose)
        except GdcRejected:
            zoom = self.config.far_zoom
            if zoom <= 1.0:
                raise
        h, w = rgb.shape[:2]
        cw, ch = int(round(w / zoom)), int(round(h / zoom))
        x0, y0 = (w - cw) // 2, (h - ch) // 2
        centre = np.ascontiguousarray(rgb[y0 : y0 + ch, x0 : x0 + cw])
        shifted = [shift_box(d, x0, y0) for d in self.detector.detect(centre)]
        return self.select(shifted, target_type, choose)

    @staticmethod
    def seen_point(depth: np.ndarray, det: Detection, intrinsics) -> np.ndarray:
        """Where the detected object is in the optical frame: the box centre's ray at the
        median valid depth of the box's central half (the seen surface; for walking to it and
        telling bags apart, not for grasping)."""
        x0, y0, x1, y1 = det.box_xyxy
        cx, cy, hw, hh = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 4, (y1 - y0) / 4
        patch = depth[
            max(int(cy - hh), 0) : int(math.ceil(cy + hh)) + 1,
            max(int(cx - hw), 0) : int(math.ceil(cx + hw)) + 1,
        ]
        z = float(np.nanmedian(patch)) if np.isfinite(patch).any() else math.nan
        if not math.isfinite(z):
            raise GdcRejected(FrameRejection.NO_DEPTH, "no valid depth inside the detection")
        return np.asarray(intrinsics.backproject(cx, cy, z), dtype=float)

    @classmethod
    def target_point(cls, depth: np.ndarray, det: Detection, intrinsics, arm_T_opt) -> np.ndarray:
        """:meth:`seen_point` in arm_base_link (eq. 12)."""
        return np.asarray(arm_T_opt.act(cls.seen_point(depth, det, intrinsics)), dtype=float)

    def every_target(
        self, depth: np.ndarray, intrinsics: PinholeIntrinsics, target_type: str
    ) -> tuple[SeenObject, ...] | None:
        """Every box of ``target_type`` of the last whole-frame search, located (those without
        depth left out, and a box spanning several better-scored ones of its class: the
        detector's NMS keeps such a box round two bags side by side, and its centre is
        neither), then with ``report_other_classes`` every box of the other classes so; None
        when the frame was not searched whole."""
        if self._whole_frame is None:
            return None
        classes = [target_type]
        if self.config.report_other_classes:
            others = {d.class_name for d in self._whole_frame} - {target_type}
            classes += sorted(others)
        seen: list[SeenObject] = []
        for name in classes:
            boxes = sorted(self.candidates(self._whole_frame, name), key=lambda d: -d.score)
            for i, det in enumerate(boxes):
                if spans_several(det, boxes[:i]):
                    continue
                try:
                    point = self.seen_point(depth, det, intrinsics)
                except GdcRejected:
                    continue
                x0, y0, x1, y1 = det.box_xyxy
                size = ((x1 - x0) * point[2] / intrinsics.fx, (y1 - y0) * point[2] / intrinsics.fy)
                seen.append(SeenObject(det, point, (float(size[0]), float(size[1]))))
        return tuple(seen)

    def _inside_box(self, crop: Crop, det: Detection) -> np.ndarray:
        """The crop's depth with NaN outside the detection box grown by ``box_margin``."""
        x0, y0, x1, y1 = det.box_xyxy
        m = self.config.box_margin * max(x1 - x0, y1 - y0)
        a = crop.affine
        size = crop.depth.shape[0]
        u0, u1 = a[0, 0] * (x0 - m) + a[0, 2], a[0, 0] * (x1 + m) + a[0, 2]
        v0, v1 = a[1, 1] * (y0 - m) + a[1, 2], a[1, 1] * (y1 + m) + a[1, 2]
        uu, vv = np.meshgrid(np.arange(size), np.arange(size))
        inside = (uu >= u0) & (uu <= u1) & (vv >= v0) & (vv <= v1)
        return np.where(inside, crop.depth, np.nan).astype(np.float32)

    def _centre_weight(self, crop: Crop, det: Detection) -> np.ndarray | None:
        if self.config.centre_prior <= 0.0:
            return None
        x0, y0, x1, y1 = det.box_xyxy
        a = crop.affine
        cu, cv_ = a[0, 0] * (x0 + x1) / 2 + a[0, 2], a[1, 1] * (y0 + y1) / 2 + a[1, 2]
        sigma = self.config.centre_prior * a[0, 0] * max(x1 - x0, y1 - y0)
        size = crop.depth.shape[0]
        uu, vv = np.meshgrid(np.arange(size), np.arange(size))
        return np.exp(-((uu - cu) ** 2 + (vv - cv_) ** 2) / (2.0 * sigma**2))

    @staticmethod
    def _locate(cand, crop: Crop, intrinsics) -> tuple:
        """A crop grasp in full-image pixels and its point in the optical frame (eq. 11)."""
        g_img = crop.to_image(cand.grasp)
        return g_img, intrinsics.backproject(g_img.u, g_img.v, cand.depth_m)

    def _track(self, grasps, crop: Crop, intrinsics, arm_T_opt, previous_point) -> tuple:
        """(grasp, image grasp, optical point) of the candidate nearest ``previous_point`` among
        the peaks with at least ``track_quality_ratio`` of the best's quality (the best first, so
        it wins ties). Distances are horizontal: the grasp point lies ``grasp_depth_offset``
        below the seen surface along a vertical approach, the same for every candidate."""
        floor = self.config.track_quality_ratio * grasps[0].grasp.quality
        prev = np.asarray(previous_point, dtype=float)[:2]
        chosen, nearest = None, math.inf
        for cand in grasps:
            if cand.depth_m is None or cand.width_m is None or cand.grasp.quality < floor:
                continue
            g_img, p_opt = self._locate(cand, crop, intrinsics)
            dist = float(np.linalg.norm(arm_T_opt.act(p_opt)[:2] - prev))
            if dist < nearest:
                chosen, nearest = (cand, g_img, p_opt), dist
        return chosen

    def process(
        self,
        rgb: np.ndarray,
        depth_m: np.ndarray,
        intrinsics: PinholeIntrinsics,
        joint_positions: Mapping[str, float],
        target_type: str | None = None,
        previous_point: np.ndarray | None = None,
    ) -> GdcResult:
        """One frame -> one grasp (eq. 8-13): :meth:`find`, then :meth:`grasp`."""
        return self.grasp(
            self.find(rgb, depth_m, intrinsics, joint_positions, target_type), previous_point
        )

    def find(
        self,
        rgb: np.ndarray,
        depth_m: np.ndarray,
        intrinsics: PinholeIntrinsics,
        joint_positions: Mapping[str, float],
        target_type: str | None = None,
        frame_id: str = names.CAMERA_OPTICAL_FRAME,
        selection: np.ndarray | None = None,
    ) -> Sighting:
        """The frame checked, the camera placed (eq. 12, the images in ``frame_id``), the
        target detected and located: the best-scoring box, or with ``selection`` (a point in
        arm_base_link) the one nearest it (:meth:`nearest_to`). A whole-frame search leaves
        every object of the type in :attr:`last_seen`, whether the target was found or not."""
        self._whole_frame, self.last_seen = None, None
        cfg = self.config
        target_type = target_type or cfg.target_type
        h, w = intrinsics.height, intrinsics.width
        if rgb.shape != (h, w, 3) or rgb.dtype != np.uint8:
            raise GdcRejected(
                FrameRejection.BAD_IMAGE,
                f"colour image {rgb.shape} {rgb.dtype}, expected ({h}, {w}, 3) uint8",
            )
        if depth_m.shape != (h, w):
            raise GdcRejected(
                FrameRejection.BAD_IMAGE, f"depth image {depth_m.shape}, expected ({h}, {w})"
            )
        # NaN and +-inf fail both comparisons: no isfinite pass needed
        with np.errstate(invalid="ignore"):
            valid = (depth_m > cfg.min_depth_m) & (depth_m < cfg.max_depth_m)
        if not valid.any():
            raise GdcRejected(FrameRejection.NO_DEPTH, "no valid depth pixel in the frame")
        depth = np.where(valid, depth_m, np.float32(np.nan)).astype(np.float32, copy=False)
        arm_T_opt = self.arm_T_optical(joint_positions, frame_id)  # fail early: no inference

        t0 = time.perf_counter()
        choose = None
        if selection is not None:
            choose = self.nearest_to(selection, depth, intrinsics, arm_T_opt)
        try:
            det = self.find_target(rgb, target_type, choose)
        finally:
            self.last_seen = self.every_target(depth, intrinsics, target_type)
        try:
            target_point = self.target_point(depth, det, intrinsics, arm_T_opt)
        except GdcRejected:
            target_point = None
        return Sighting(
            rgb, depth, valid, intrinsics, arm_T_opt, det, target_type, target_point, t0
        )

    def grasp(self, seen: Sighting, previous_point: np.ndarray | None = None) -> GdcResult:
        """Eq. 8-13 for a detected target. ``previous_point`` (arm_base_link, m), the grasp
        point of the previous frame, turns on grasp tracking (see :class:`GdcConfig`)."""
        cfg = self.config
        rgb, depth, valid, intrinsics = seen.rgb, seen.depth, seen.valid, seen.intrinsics
        arm_T_opt, det, target_type = seen.arm_T_optical, seen.detection, seen.target_type
        ms: dict[str, float] = {}
        h, w = intrinsics.height, intrinsics.width
        x0, y0, x1, y1 = det.box_xyxy
        m = cfg.border_margin_px
        if x0 < m or y0 < m or x1 > w - m or y1 > h - m:
            raise GdcRejected(FrameRejection.TRUNCATED, f"'{target_type}' touches the image border")
        box = valid[max(int(y0), 0) : int(math.ceil(y1)), max(int(x0), 0) : int(math.ceil(x1))]
        share = float(box.mean()) if box.size else 0.0
        if share < cfg.min_box_depth_fraction:
            raise GdcRejected(
                FrameRejection.NO_DEPTH,
                f"valid depth on {100 * share:.0f} % of the '{target_type}' box "
                f"(min_box_depth_fraction {cfg.min_box_depth_fraction:g})",
            )
        t1 = time.perf_counter()
        ms["detect"] = 1e3 * (t1 - seen.started)

        crop = crop_for_network(
            rgb,
            depth,
            det.box_xyxy,
            intrinsics.fx,
            intrinsics.fy,
            self.predictor.input_size,
            fill=cfg.crop_fill,
        )
        if not np.isfinite(crop.depth).any():
            raise GdcRejected(FrameRejection.NO_DEPTH, "no valid depth inside the detection")
        t2 = time.perf_counter()
        ms["crop"] = 1e3 * (t2 - t1)

        raw = self.predictor.raw_maps(crop.rgb, crop.depth)
        t3 = time.perf_counter()
        ms["cnn"] = 1e3 * (t3 - t2)

        # Grasps only on the detected object: quality outside its box (plus a margin) is
        # zeroed the way missing depth zeroes it.
        pred = self.predictor.decode(
            raw,
            self._inside_box(crop, det),
            crop.fx,
            crop.fy,
            k=cfg.track_candidates if previous_point is not None else 1,
            weight=self._centre_weight(crop, det),
        )
        best = pred.grasps[0]
        if best.depth_m is None or best.width_m is None:
            raise GdcRejected(FrameRejection.NO_DEPTH, "no valid depth at the best grasp pixel")
        if best.grasp.quality <= 0.0:
            raise GdcRejected(FrameRejection.NO_GRASP, "the grasp quality map is empty")
        if previous_point is None:
            g_img, p_opt = self._locate(best, crop, intrinsics)  # eq. 11
        else:
            best, g_img, p_opt = self._track(
                pred.grasps, crop, intrinsics, arm_T_opt, previous_point
            )
        t4 = time.perf_counter()
        ms["decode"] = 1e3 * (t4 - t3)

        z = best.depth_m
        p_arm = arm_T_opt.act(p_opt)  # eq. 12
        yaw = float(approach_yaw(p_arm[0], p_arm[1]))  # eq. 13
        roll = roll_from_image_angle(
            g_img.u, g_img.v, g_img.theta, z, intrinsics, arm_T_opt, yaw, cfg.grasp_pitch
        )
        approach = GraspPose(0.0, 0.0, 0.0, roll, yaw, cfg.grasp_pitch).rotation()[:, 0]
        p_grasp = np.asarray(p_arm) + cfg.grasp_depth_offset * approach
        self.check_plausible(p_opt, p_grasp, intrinsics)
        pose = GraspPose(*(float(v) for v in p_grasp), roll, yaw, cfg.grasp_pitch)
        corners = g_img.corners()
        corners_opt = intrinsics.backproject(corners[:, 0], corners[:, 1], np.full(4, z))
        rect = corners_opt @ arm_T_opt.rotation.T + arm_T_opt.translation
        t5 = time.perf_counter()
        ms["transform"] = 1e3 * (t5 - t4)
        return GdcResult(
            detection=det,
            crop=crop,
            grasp_crop=best.grasp,
            grasp_image=g_img,
            depth_m=z,
            quality_map=pred.maps.quality,
            point_optical=p_opt,
            point_arm_base=p_grasp,
            grasp_pose=pose,
            width_m=float(best.width_m),
            rect_arm_base=rect,
            stage_ms=ms,
            target_point_arm=seen.target_point,
        )
