"""The Grasp Detection Controller (paper section 3.2, Fig. 3b) without ROS: what gdc does with
each input, and the state it keeps between them.

Colour, depth and CameraInfo are matched by stamp (:class:`FrameMatcher`); a matched frame
waits until a joint state at or after its stamp is in, so the arm pose at the frame is
interpolated (:class:`JointHistory`), never extrapolated. :meth:`process` then runs the d_min
gate (:class:`DetectionGate`: the tool near the last grasp stops detection, paper sec. 3.3),
the frame checks and the pipeline (YOLOv5 crop + DES-LGCNN, eq. 8-13) and returns a
:class:`FrameResult`: a grasp, only the target point (the target seen, no grasp), a rejection
with its reason, or gated; a frame searched whole also gives every bag it showed
(``FrameResult.seen``). A selected point (``on_selection``: the bag the planner chose, issue 33)
makes the detection nearest it the target; a drop box hint (``on_drop_box_hint``: where the
planner expects the box while it places a bag) has each frame fit the box's walls to the depth
(``FrameResult.drop_box``, ``drop_box.py``). The controller keeps the last grasp (it steers the next one:
tracking), the counters /diagnostics reports, and forgets the target on a new target type, a
planner back to idle or time going back for good (``/sim/reset``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any

import numpy as np

from des_lgcnn_grasp.runtime.config import GdcNodeConfig
from des_lgcnn_grasp.runtime.detection_gate import DetectionGate, GateChange
from des_lgcnn_grasp.runtime.drop_box import DropBoxFit, depth_points, fit_drop_box
from des_lgcnn_grasp.runtime.frame_sync import FrameMatcher, MatchedFrame, Stream
from des_lgcnn_grasp.runtime.pipeline import GdcPipeline, GdcRejected, GdcResult, SeenObject
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.joint_history import JointHistory
from quadruped_grasp.joint_states import JointStateSelector
from quadruped_grasp.ros.image_conversion import ImageConversionError
from quadruped_grasp.timeline import Stamp
from quadruped_grasp.wire import FrameRejection, Phase

# Each frame is placed with the arm pose at its own stamp, from the last 2 s of joint states.
JOINT_HISTORY_S = 2.0


class Outcome(Enum):
    GRASP = "grasp"  # a grasp pose (it says where the target is too)
    TARGET_POINT = "target_point"  # the target seen but no grasp (e.g. beyond reach): where
    REJECTED = "rejected"  # nothing to publish
    GATED = "gated"  # the tool within d_min of the last grasp: not detected


@dataclass(frozen=True)
class FrameResult:
    outcome: Outcome
    reason: str = ""  # why no grasp (REJECTED, TARGET_POINT): a FrameRejection value
    message: str = ""
    grasp: GdcResult | None = None  # GRASP
    target_point: np.ndarray | None = None  # TARGET_POINT, arm_base_link
    rgb: np.ndarray | None = None  # GRASP: the colour image (for the debug overlay)
    gate_change: GateChange | None = None  # the d_min gate stopped or resumed at this frame
    # every object of the target type a whole-frame search showed, in the optical frame (None:
    # the frame was gated, rejected before detection, or only the window around the target
    # was searched)
    seen: tuple[SeenObject, ...] | None = None
    # the drop box fitted to the frame's depth near the planner's hint (arm_base_link), and the
    # optical frame's pose then (to report it in the image's frame)
    drop_box: DropBoxFit | None = None
    arm_T_optical: Any = None
    drop_box_miss: str = ""  # with a hint and no fit: why


@dataclass(frozen=True)
class CameraFrame:
    """A matched frame as :meth:`GraspDetectionController.process` needs it: the three images'
    sizes, (width, height), how to read them (called only once the frame passed the d_min
    gate and the size and frame checks; raises ImageConversionError or ValueError on a bad
    image) and the frame_ids of colour, depth and CameraInfo (one optical frame: aligned)."""

    stamp: float  # the colour image's
    color_size: tuple[int, int]
    depth_size: tuple[int, int]
    info_size: tuple[int, int]
    read: Callable[[], tuple[np.ndarray, np.ndarray, PinholeIntrinsics]]  # rgb, depth (m), K
    frame_ids: tuple[str, str, str] = (names.CAMERA_OPTICAL_FRAME,) * 3


class JointStateVerdict(Enum):
    ACCEPTED = "accepted"
    REJECTED = "rejected"  # malformed: never reaches the history
    OLD = "old"  # stamped in the past (or of another clock): ignored
    RESET = "reset"  # time went back for good: history, frame queues and target cleared


@dataclass(frozen=True)
class JointStateUpdate:
    verdict: JointStateVerdict
    detail: str = ""  # why it was rejected
    due: list[MatchedFrame] = field(default_factory=list)  # frames to process now


class TargetTypeChange(Enum):
    SAME = "same"
    CHANGED = "changed"
    REJECTED = "rejected"  # not one of the detector's classes


@dataclass(frozen=True)
class Report:
    """The counters now and at the previous report, and the frames handled per second of the
    camera's time in between (None before two reports with frames)."""

    counters: dict[str, int]
    before: dict[str, int]
    frame_rate_hz: float | None


class GraspDetectionController:
    """GDC's state and decisions; ``gdc_node`` wires its inputs and outputs to ROS."""

    def __init__(self, pipeline: GdcPipeline, params: GdcNodeConfig, classes: Sequence[str]):
        self.pipeline = pipeline
        self.params = params
        self.classes = tuple(classes)
        if params.pipeline.target_type not in self.classes:
            raise ValueError(
                f"target_type '{params.pipeline.target_type}' is not a detector class "
                f"{self.classes}"
            )
        self.target_type = params.pipeline.target_type
        self.counters: dict[str, int] = {
            "frames": 0,
            "grasps": 0,
            "target_points": 0,
            "skipped_within_d_min": 0,
            "rejected_joint_states": 0,
            "old_joint_states": 0,
            "time_resets": 0,
            "rejected_target_types": 0,
            "planner_idle_resets": 0,
            "selections": 0,
            "drop_box_fits": 0,
            "drop_box_misses": 0,
        }
        self.last_stage_ms: dict[str, float] = {}
        self.frames = FrameMatcher(params.stamp_tolerance)
        # Each frame is mapped with the arm pose at its own stamp, not the newest one: a frame
        # handled late would otherwise get a camera pose from after the picture was taken. The
        # newest sample says where the EE is now (the d_min gate).
        self.history = JointHistory(horizon_s=JOINT_HISTORY_S)
        self.gate = DetectionGate(pipeline.robot, params.stop_distance, params.resume_distance)
        self._select = JointStateSelector(names.ARM_JOINTS, names.ALL_JOINTS)
        self.last_grasp_point: np.ndarray | None = None
        self._last_grasp_feet: dict[str, np.ndarray] | None = None
        self._last_grasp_stamp = -math.inf
        self._waiting: MatchedFrame | None = None  # waits for the joint state of its stamp
        self._planner_phase: str | None = None  # jtp's, as last heard
        self._newest_frame: float | None = None  # the newest processed frame's stamp
        self._reported: tuple[dict[str, int], float | None] = (dict(self.counters), None)
        self.selection: np.ndarray | None = None  # arm_base_link: the bag the planner chose
        # arm_base_link: where the planner expects the drop box (its centre on the floor, yaw)
        self.drop_box_hint: tuple[np.ndarray, float] | None = None
        self.drop_box_why = ""  # why the last frame with a hint fitted no box

    @property
    def has_joint_state(self) -> bool:
        return self.history.latest is not None

    @property
    def detection_stopped(self) -> bool:
        return self.gate.stopped

    def _count(self, reason: str) -> None:
        self.counters[reason] = self.counters.get(reason, 0) + 1

    # --- inputs ---------------------------------------------------------------------------
    def on_target_type(self, name: str) -> TargetTypeChange:
        """A new target type (one of the detector's classes) forgets the last grasp."""
        if name == self.target_type:
            return TargetTypeChange.SAME
        if name not in self.classes:
            self._count("rejected_target_types")
            return TargetTypeChange.REJECTED
        self.target_type = name
        self.forget_target()
        return TargetTypeChange.CHANGED

    def on_planner_phase(self, phase: str) -> bool:
        """True when a planner that went back to idle from a grasp (not its first idle) opened
        the d_min gate: it needs poses."""
        before, self._planner_phase = self._planner_phase, phase
        if (
            phase == Phase.IDLE.value
            and before not in (None, Phase.IDLE.value)
            and self.last_grasp_point is not None
        ):
            self._count("planner_idle_resets")
            self.forget_target()
            return True
        return False

    def on_selection(self, point: Sequence[float] | None) -> bool:
        """The planner's chosen bag (arm_base_link, as the robot stands now), or None (a
        non-finite point) for the best-scoring detection again. True when the target changed:
        a point farther than ``selection_radius`` from the previous one is another bag, and the
        last grasp is forgotten (it would steer the grasp back to the old bag)."""
        new = None if point is None else np.asarray(point, dtype=float)
        if new is not None and not np.all(np.isfinite(new)):
            new = None
        old, self.selection = self.selection, new
        if new is None or old is None:
            changed = (new is None) != (old is None)
        else:
            changed = bool(
                np.linalg.norm(new[:2] - old[:2]) > self.params.pipeline.selection_radius
            )
        if changed:
            self._count("selections")
            self.forget_target()
        return changed

    def on_drop_box_hint(self, centre: Sequence[float] | None, yaw: float = 0.0) -> None:
        """The planner's expected drop box (arm_base_link: its centre on the floor, its x
        axis's yaw), or None (a non-finite one too): no box is fitted."""
        c = None if centre is None else np.asarray(centre, dtype=float)
        ok = c is not None and c.shape == (3,) and np.all(np.isfinite(c)) and math.isfinite(yaw)
        self.drop_box_hint = (c, float(yaw)) if ok else None

    def _fit_drop_box(
        self, depth_m: np.ndarray, intrinsics: PinholeIntrinsics, joints, optical: str
    ) -> tuple[DropBoxFit | None, Any]:
        """The drop box in this frame's depth, with a hint; (None, None) without one."""
        if self.drop_box_hint is None:
            return None, None
        try:
            arm_T_opt = self.pipeline.arm_T_optical(joints, optical)
        except GdcRejected as exc:
            self.drop_box_why = str(exc)
            return None, None
        config = self.params.drop_box
        points = depth_points(depth_m, intrinsics, arm_T_opt, config.stride)
        fit = fit_drop_box(points, *self.drop_box_hint, config, tool=self.gate.tool_point(joints))
        if isinstance(fit, str):
            self.drop_box_why = fit
            self._count("drop_box_misses")
            return None, None
        self._count("drop_box_fits")
        return fit, arm_T_opt

    def forget_target(self) -> None:
        self.pipeline.forget_target()
        self.last_grasp_point = None
        self.gate.reset()
        self._last_grasp_stamp = -math.inf

    def on_joint_state(
        self,
        stamp: float,
        joint_names: Sequence[str],
        positions: Sequence[float],
        velocities: Sequence[float],
    ) -> JointStateUpdate:
        """A joint state refused whole (a repeated or missing name, a NaN), ignored (an old
        stamp) or added to the history; the waiting frame is due once it is placed."""
        state = self._select(joint_names, positions, velocities)
        if isinstance(state, str):
            self._count("rejected_joint_states")
            return JointStateUpdate(JointStateVerdict.REJECTED, state)
        verdict = self.history.add(
            stamp, list(state.all_positions), list(state.all_positions.values())
        )
        if verdict.ignored:
            self._count("old_joint_states")
            return JointStateUpdate(JointStateVerdict.OLD)
        result = JointStateVerdict.ACCEPTED
        if verdict is Stamp.RESET:
            self._count("time_resets")
            self.frames.clear()
            self._waiting = None
            self.forget_target()
            result = JointStateVerdict.RESET
        return JointStateUpdate(result, due=self._take_if_placed())

    def on_image(self, stream: Stream, stamp: float, msg: Any) -> list[MatchedFrame]:
        """Queue one image or CameraInfo; the frames due now, oldest first: a newer matched
        frame sends the waiting one on with the joint states there are."""
        frame = self.frames.add(stream, stamp, msg)
        if frame is None:
            return []
        due = [] if self._waiting is None else [self._waiting]
        self._waiting = frame
        return due + self._take_if_placed()

    def drop_waiting(self) -> None:
        """Forget the frame waiting for its joint state (after an unexpected error)."""
        self._waiting = None

    def _take_if_placed(self) -> list[MatchedFrame]:
        """The waiting frame once a joint state at or after its stamp is in (the arm pose at
        the frame is then interpolated, whatever the order the state and the images arrived
        in), when there is no state at all, or when the states stopped."""
        frame, latest = self._waiting, self.history.latest
        if frame is None:
            return []
        if (
            latest is None
            or latest[0] >= frame.stamp - 1e-9
            or frame.stamp - latest[0] > self.params.joint_state_timeout
        ):
            self._waiting = None
            return [frame]
        return []

    # --- one frame ------------------------------------------------------------------------
    def process(self, frame: CameraFrame) -> FrameResult:
        """One matched frame: gated, rejected, the target point only, or a grasp."""
        self.counters["frames"] += 1
        stamp = frame.stamp
        if math.isfinite(stamp) and (self._newest_frame is None or stamp > self._newest_frame):
            self._newest_frame = stamp
        at_frame = self.history.at(stamp)
        if at_frame is None or at_frame[1] > self.params.joint_state_timeout:
            return self._rejected(
                FrameRejection.NO_JOINT_STATE,
                f"no /joint_states within {self.params.joint_state_timeout:.2f} s of the "
                "frame: cannot place the grasp",
            )
        joints = at_frame[0]
        # the gate with the arm pose at the frame's stamp (not the newest state's: the same
        # frame gives the same decision however late it is handled)
        skip, change = self.gate.update(joints, self.last_grasp_point, self._last_grasp_feet)
        if skip:
            self.counters["skipped_within_d_min"] += 1
            return FrameResult(Outcome.GATED, gate_change=change)
        if frame.info_size != frame.color_size or frame.depth_size != frame.color_size:
            (cw, ch), (dw, dh), (iw, ih) = frame.color_size, frame.depth_size, frame.info_size
            return self._rejected(
                FrameRejection.SIZE_MISMATCH,
                f"colour {cw}x{ch}, depth {dw}x{dh}, CameraInfo {iw}x{ih} disagree",
                change,
            )
        optical = frame.frame_ids[0]
        if any(f != optical for f in frame.frame_ids[1:]):
            c, d, i = (f[:64] for f in frame.frame_ids)
            return self._rejected(
                FrameRejection.FRAME_MISMATCH,
                f"colour, depth and CameraInfo in frames {c!r}, {d!r}, {i!r}: the depth is "
                "not aligned to the colour image",
                change,
            )
        try:
            rgb, depth_m, intrinsics = frame.read()
        except (ImageConversionError, ValueError) as exc:
            return self._rejected(FrameRejection.BAD_IMAGE, str(exc), change)
        box, arm_T_opt = self._fit_drop_box(depth_m, intrinsics, joints, optical)
        result = self._find(rgb, depth_m, intrinsics, joints, optical, stamp, change)
        if box is not None:
            return replace(result, drop_box=box, arm_T_optical=arm_T_opt)
        if self.drop_box_hint is not None:
            return replace(result, drop_box_miss=self.drop_box_why)
        return result

    def _find(self, rgb, depth_m, intrinsics, joints, optical, stamp, change) -> FrameResult:
        """The pipeline on a frame that passed the checks: the target, its grasp or point."""
        recent = 0.0 <= stamp - self._last_grasp_stamp <= self.params.track_max_age
        try:
            seen = self.pipeline.find(
                rgb,
                depth_m,
                intrinsics,
                joints,
                self.target_type,
                optical,
                selection=self.selection,
            )
        except GdcRejected as exc:
            return self._rejected(exc.reason, str(exc), change, self.pipeline.last_seen)
        every = self.pipeline.last_seen
        try:
            result = self.pipeline.grasp(
                seen, previous_point=self.last_grasp_point if recent else None
            )
        except GdcRejected as exc:
            point = seen.target_point
            if point is None or not np.all(np.isfinite(point)):
                return self._rejected(exc.reason, str(exc), change, every)
            self._count(exc.reason)
            self.counters["target_points"] += 1
            return FrameResult(
                Outcome.TARGET_POINT,
                exc.reason,
                str(exc),
                target_point=point,
                gate_change=change,
                seen=every,
            )
        self.counters["grasps"] += 1
        self.last_grasp_point = result.point_arm_base
        self._last_grasp_feet = self.gate.feet(joints)  # the torso then
        self._last_grasp_stamp = stamp
        self.last_stage_ms = result.stage_ms
        return FrameResult(Outcome.GRASP, grasp=result, rgb=rgb, gate_change=change, seen=every)

    def _rejected(
        self,
        reason: str,
        message: str,
        change: GateChange | None = None,
        seen: tuple[SeenObject, ...] | None = None,
    ) -> FrameResult:
        self._count(reason)
        return FrameResult(Outcome.REJECTED, reason, message, gate_change=change, seen=seen)

    # --- diagnostics ----------------------------------------------------------------------
    @property
    def unmatched_frame_messages(self) -> int:
        return self.frames.dropped

    def report(self) -> Report:
        """The counters since the previous report (this one becomes the previous)."""
        before, before_frame = self._reported
        rate = None
        if self._newest_frame is not None and before_frame is not None:
            span = self._newest_frame - before_frame
            if span > 0.0:
                rate = (self.counters["frames"] - before["frames"]) / span
        now = dict(self.counters)
        self._reported = (now, self._newest_frame)
        return Report(now, before, rate)
