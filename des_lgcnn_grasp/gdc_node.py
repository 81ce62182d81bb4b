"""gdc_node: the Grasp Detection Controller on ROS topics (paper section 3.2, Fig. 3b).

Wiring only: parameters (`GdcNodeConfig`), topics, diagnostics and a timer around
`runtime.controller.GraspDetectionController`, which keeps the state and decides (stamp
matching, the arm pose at the frame's stamp, the d_min gate, the pipeline). Each matched frame
gives at most one /gdc/detection (RegionOfInterest), /gdc/grasp_pose (G_r in arm_base_link,
stamp = the image's), /gdc/grasp_rect (corners in arm_base_link) and /gdc/debug_image, or a
/gdc/target_point when the target is seen but gives no grasp, and always a /gdc/frame_done; a
frame searched whole gives /gdc/detections too (every object in it, bags first, with its class:
vision_msgs/Detection3DArray).
/gdc/selection (the planner's chosen bag) picks which detection is the target.
Rejected frames are logged (throttled) and counted per reason on /diagnostics; nothing crashes
the node. A managed node: it detects only while active (``ManagedNode``; grasp_launch or the
launch file configures and activates it).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Point32, PointStamped, PolygonStamped, PoseStamped
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState, RegionOfInterest
from std_msgs.msg import Header, String
from vision_msgs.msg import Detection3D, Detection3DArray, ObjectHypothesisWithPose

from des_lgcnn_grasp.runtime.config import GdcNodeConfig
from des_lgcnn_grasp.runtime.controller import (
    CameraFrame,
    FrameResult,
    GraspDetectionController,
    JointStateVerdict,
    Outcome,
    TargetTypeChange,
)
from des_lgcnn_grasp.runtime.debug_overlay import debug_overlay
from des_lgcnn_grasp.runtime.frame_sync import MatchedFrame, Stream
from des_lgcnn_grasp.runtime.models import build_pipeline
from des_lgcnn_grasp.runtime.pipeline import GdcResult, SeenObject
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.ros.entry import spin_node
from quadruped_grasp.ros.image_conversion import color_to_rgb, depth_to_metres, numpy_to_image
from quadruped_grasp.ros.managed_node import ManagedNode
from quadruped_grasp.ros.params import declare_config
from quadruped_grasp.ros.qos import CAMERA_NEWEST, CAMERA_NEWEST_BEST_EFFORT, LATCHED, RELIABLE
from quadruped_grasp.ros.stamps import stamp_seconds
from quadruped_grasp.wire import FrameRejection
from quadruped_grasp.world_model import DROP_BOX_HALF_SIZE


def camera_frame(frame: MatchedFrame) -> CameraFrame:
    """The controller's view of a matched colour / depth / CameraInfo triple of messages."""
    color, depth, info = frame.color, frame.depth, frame.info
    return CameraFrame(
        frame.stamp,
        (color.width, color.height),
        (depth.width, depth.height),
        (info.width, info.height),
        lambda: (
            color_to_rgb(color),
            depth_to_metres(depth),
            PinholeIntrinsics.from_camera_info(info),
        ),
        (color.header.frame_id, depth.header.frame_id, info.header.frame_id),
    )


class GdcNode(ManagedNode):
    """A managed node (``quadruped_grasp.ros.managed_node``): configure loads the ONNX
    sessions and creates the outputs, activate subscribes to the camera and the joint states,
    deactivate drops the frames waiting for partners (nothing more is published)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(names.GDC_NODE, **kwargs)
        self.params = declare_config(self, GdcNodeConfig)
        self.controller: GraspDetectionController | None = None  # configured
        self.models: list = []
        self.create_timer(
            1.0, self._publish_diagnostics, clock=RosClock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info("gdc unconfigured: waiting for configure (lifecycle)")

    # --- lifecycle -------------------------------------------------------------------------
    def load(self) -> str | None:
        try:
            pipeline, self.models = build_pipeline(self.params)
        except (OSError, ValueError) as exc:  # a model file missing or unreadable
            return f"cannot load the models: {exc}"
        detector, predictor = pipeline.detector, pipeline.predictor
        self.controller = GraspDetectionController(pipeline, self.params, detector.names)
        pub = self.create_lifecycle_publisher
        self.det_pub = pub(RegionOfInterest, names.GDC_DETECTION, RELIABLE)
        self.pose_pub = pub(PoseStamped, names.GDC_GRASP_POSE, RELIABLE)
        self.target_pub = pub(PointStamped, names.GDC_TARGET_POINT, RELIABLE)
        self.detections_pub = pub(Detection3DArray, names.GDC_DETECTIONS, RELIABLE)
        self.rect_pub = pub(PolygonStamped, names.GDC_GRASP_RECT, RELIABLE)
        self.debug_pub = pub(Image, names.GDC_DEBUG_IMAGE, qos_profile_sensor_data)
        # One Header per colour frame handled (grasp, rejection or skip): lets a lockstep
        # simulator wait for perception (sim_bridge's lockstep_perception).
        self.frame_done_pub = pub(Header, names.GDC_FRAME_DONE, RELIABLE)
        self.get_logger().info(
            f"gdc configured: target '{self.controller.target_type}', detector "
            f"{detector.backend} ({len(detector.names)} classes), grasp net {predictor.backend} "
            f"{predictor.modality} {predictor.input_size}px, stops within "
            f"{self.params.stop_distance:.2f} m (d_min {self.params.d_min:.2f} + "
            f"{self.params.d_min_margin:.2f}); models: " + ", ".join(m.line() for m in self.models)
        )
        return None

    def start(self) -> None:
        # best_effort (a camera driver's sensor-data QoS) or reliable (the lockstep simulator
        # with perception in the loop, where a lost frame would stall the simulation).
        # the newest frame only (depth 1): a gdc that fell behind works on the present picture
        reliable = self.params.image_reliability == "reliable"
        sensor = CAMERA_NEWEST if reliable else CAMERA_NEWEST_BEST_EFFORT
        for stream, msg_type, topic in (
            (Stream.COLOR, Image, names.COLOR_IMAGE),
            (Stream.DEPTH, Image, names.DEPTH_IMAGE),
            (Stream.INFO, CameraInfo, names.COLOR_CAMERA_INFO),
        ):
            self.subscribe(msg_type, topic, lambda m, s=stream: self._on_frame(s, m), sensor)
        self.subscribe(JointState, names.JOINT_STATES, self._on_joint_state, RELIABLE)
        self.subscribe(String, names.GDC_TARGET_TYPE, self._on_target_type, RELIABLE)
        self.subscribe(PointStamped, names.GDC_SELECTION, self._on_selection, RELIABLE)
        self.subscribe(PoseStamped, names.GDC_DROP_BOX_HINT, self._on_drop_box_hint, RELIABLE)
        # the planner idle again (a reset, an e-stop released, a respawned jtp) needs poses: the
        # d_min gate of the grasp it left opens
        self.subscribe(String, names.JTP_PHASE, self._on_planner_phase, LATCHED)
        self.get_logger().info("gdc active: detecting")

    def stop(self) -> None:
        self.controller.drop_waiting()
        self.get_logger().info("gdc inactive: not detecting")

    def release(self) -> None:
        self.controller, self.models = None, []

    def enter_safe_state(self, where: str) -> None:
        """After an unexpected error: the frame is dropped (its frame_done went out), nothing
        else is published for it."""
        if self.controller is not None:
            self.controller.drop_waiting()

    # --- inputs ---------------------------------------------------------------------------
    def _on_target_type(self, msg: String) -> None:
        change = self.controller.on_target_type(msg.data)
        if change is TargetTypeChange.REJECTED:
            shown = (
                msg.data if len(msg.data) <= 64 else f"{msg.data[:64]}... ({len(msg.data)} chars)"
            )
            self.get_logger().warning(
                f"target type {shown!r} rejected: not one of the detector's classes "
                f"{list(self.controller.classes)}; still '{self.controller.target_type}'",
                throttle_duration_sec=2.0,
            )
        elif change is TargetTypeChange.CHANGED:
            self.get_logger().info(f"target type: '{msg.data}'")

    def _on_selection(self, msg: PointStamped) -> None:
        """A point in arm_base_link selects the bag nearest it; an empty frame_id clears the
        selection (the best-scoring detection again)."""
        p, frame = msg.point, msg.header.frame_id
        if frame not in ("", names.ARM_BASE_FRAME):
            self.get_logger().warning(
                f"selection in frame {frame[:64]!r} ignored: expected {names.ARM_BASE_FRAME} "
                "(or '' to clear it)",
                throttle_duration_sec=2.0,
            )
            return
        if self.controller.on_selection(None if frame == "" else (p.x, p.y, p.z)):
            chosen = self.controller.selection
            self.get_logger().info(
                "target: the best-scoring detection"
                if chosen is None
                else f"target: the detection nearest ({chosen[0]:.2f}, {chosen[1]:.2f}) m"
            )

    def _on_drop_box_hint(self, msg: PoseStamped) -> None:
        """Where the planner expects the drop box (arm_base_link, on the floor); an empty
        frame_id clears it (no box is fitted)."""
        frame = msg.header.frame_id
        if frame not in ("", names.ARM_BASE_FRAME):
            self.get_logger().warning(
                f"drop box hint in frame {frame[:64]!r} ignored: expected "
                f"{names.ARM_BASE_FRAME} (or '' to clear it)",
                throttle_duration_sec=2.0,
            )
            return
        had = self.controller.drop_box_hint is not None
        if frame == "":
            self.controller.on_drop_box_hint(None)
        else:
            p, o = msg.pose.position, msg.pose.orientation
            yaw = math.atan2(2.0 * (o.w * o.z + o.x * o.y), 1.0 - 2.0 * (o.y * o.y + o.z * o.z))
            self.controller.on_drop_box_hint((p.x, p.y, p.z), yaw)
        if had != (self.controller.drop_box_hint is not None):
            self.get_logger().info(
                "drop box hint: fitting the box's walls to the depth"
                if not had
                else "drop box hint cleared"
            )

    def _log_drop_box(self, r: FrameResult) -> None:
        if r.drop_box is not None:
            fit = r.drop_box
            self.get_logger().info(
                f"drop box fitted {fit.moved_m:.3f} m from the hint ({fit.inliers} depth points "
                f"on its walls, rms {100 * fit.rms_m:.1f} cm)",
                throttle_duration_sec=2.0,
            )
        elif r.drop_box_miss:
            self.get_logger().warning(
                f"no drop box near the hint: {r.drop_box_miss}", throttle_duration_sec=2.0
            )

    def _on_planner_phase(self, msg: String) -> None:
        if self.controller.on_planner_phase(msg.data):
            self.get_logger().info("the planner is idle: the d_min gate opens, detecting again")

    def _on_joint_state(self, msg: JointState) -> None:
        stamp = stamp_seconds(msg.header.stamp)
        update = self.controller.on_joint_state(stamp, msg.name, msg.position, msg.velocity)
        if update.verdict is JointStateVerdict.REJECTED:
            self.get_logger().warning(
                f"joint state rejected ({self.controller.counters['rejected_joint_states']} so "
                f"far): {update.detail}",
                throttle_duration_sec=2.0,
            )
        elif update.verdict is JointStateVerdict.RESET:
            self.get_logger().warning(
                f"time went back to {stamp:.3f} s (a reset): joint history, frame queues and "
                "the d_min gate cleared"
            )
        for frame in update.due:
            self._handle(frame)

    def _on_frame(self, stream: Stream, msg) -> None:
        for frame in self.controller.on_image(stream, stamp_seconds(msg.header.stamp), msg):
            self._handle(frame)

    def _handle(self, frame: MatchedFrame) -> None:
        sent = detections = ""
        try:
            result = self.controller.process(camera_frame(frame))
            if result.seen is not None or result.drop_box is not None:
                msg = detections_msg(result.seen or (), frame.color.header)
                if result.drop_box is not None:
                    msg.detections.append(drop_box_detection(result, msg.header))
                self.detections_pub.publish(msg)
                detections = names.FRAME_DONE_DETECTIONS
            self._log_drop_box(result)
            sent = self._publish(result, frame.color.header)
            if result.outcome is Outcome.GRASP:
                self._publish_debug_image(result, frame.color.header)
        finally:
            # frame_id says whether a grasp pose or a target point went out for it (one or the
            # other, never both) and whether the detections did (a lockstep bridge then also
            # waits for the planner to have handled them)
            self.frame_done_pub.publish(
                Header(stamp=frame.color.header.stamp, frame_id=sent + detections)
            )

    # --- outputs --------------------------------------------------------------------------
    def _publish(self, r: FrameResult, header) -> str:
        """Publish what the frame gave; the frame_done's frame_id for it."""
        if r.gate_change is not None and r.gate_change.stopped:
            self.get_logger().info(
                f"tool within d_min + margin ({r.gate_change.distance:.3f} m): detection stopped"
            )
        elif r.gate_change is not None:
            self.get_logger().info(
                f"tool left d_min ({r.gate_change.distance:.3f} m): detecting again"
            )
        if r.outcome in (Outcome.REJECTED, Outcome.TARGET_POINT):
            sent = ""
            if r.outcome is Outcome.TARGET_POINT:
                self._publish_target_point(r.target_point, header)
                sent = names.FRAME_DONE_WITH_TARGET
            self.get_logger().warning(
                f"frame rejected ({r.reason}): {r.message}", throttle_duration_sec=2.0
            )
            return sent
        if r.outcome is Outcome.GATED:
            return ""
        self._publish_grasp(r.grasp, header)  # a grasp pose says where the target is too
        return names.FRAME_DONE_WITH_POSE

    def _publish_debug_image(self, r: FrameResult, header) -> None:
        self.get_logger().debug(
            "latency " + ", ".join(f"{k} {v:.1f} ms" for k, v in r.grasp.stage_ms.items())
        )
        if self.params.publish_debug_image and self.debug_pub.get_subscription_count() > 0:
            self.debug_pub.publish(
                numpy_to_image(
                    debug_overlay(r.rgb, r.grasp),
                    "rgb8",
                    frame_id=header.frame_id,
                    stamp=header.stamp,
                )
            )

    def _publish_target_point(self, point, header) -> None:
        msg = PointStamped()
        msg.header.stamp = header.stamp
        msg.header.frame_id = names.ARM_BASE_FRAME
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
        self.target_pub.publish(msg)

    def _publish_grasp(self, r: GdcResult, header) -> None:
        x0, y0, x1, y1 = r.detection.box_xyxy
        roi = RegionOfInterest()
        roi.x_offset, roi.y_offset = max(0, int(x0)), max(0, int(y0))
        roi.width, roi.height = max(0, int(round(x1 - x0))), max(0, int(round(y1 - y0)))
        self.det_pub.publish(roi)
        pose = PoseStamped()
        pose.header.stamp = header.stamp
        pose.header.frame_id = names.ARM_BASE_FRAME
        g = r.grasp_pose
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (
            float(v) for v in g.position
        )
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in g.quaternion_xyzw())
        self.pose_pub.publish(pose)
        rect = PolygonStamped()
        rect.header = pose.header
        rect.polygon.points = [
            Point32(x=float(c[0]), y=float(c[1]), z=float(c[2])) for c in r.rect_arm_base
        ]
        self.rect_pub.publish(rect)

    def _publish_diagnostics(self) -> None:
        level, message, values = self._health()
        self.report(
            f"{names.GDC_NODE}: grasp detection",
            message,
            {**values, "lifecycle_state": self.lifecycle_state},
            self.get_clock().now().to_msg(),
            level=level,
            hardware_id=f"{names.ROBOT_HARDWARE_ID} wrist camera",
        )

    def _health(self) -> tuple[bytes, str, dict[str, str]]:
        c = self.controller
        if c is None:
            return DiagnosticStatus.WARN, "unconfigured (lifecycle): no models loaded", {}
        report = c.report()
        values = {k: str(v) for k, v in report.counters.items()}
        values["unmatched_frame_messages"] = str(c.unmatched_frame_messages)
        values.update({f"{k}_ms": f"{v:.2f}" for k, v in c.last_stage_ms.items()})
        values["target_type"] = c.target_type
        values.update({m.role: m.line() for m in self.models})
        values["detection_stopped"] = str(c.detection_stopped)
        rate = report.frame_rate_hz
        values["frame_rate_hz"] = "nan" if rate is None else f"{rate:.1f}"
        if not self.is_active:
            return DiagnosticStatus.WARN, "inactive (lifecycle): not detecting", values
        level, message = gdc_health(
            report.before,
            report.counters,
            c.detection_stopped,
            rate,
            self.params.min_frame_rate_hz,
        )
        frames, grasps = report.counters["frames"], report.counters["grasps"]
        return level, message or f"{grasps} grasps from {frames} frames", values


def detections_msg(seen: tuple[SeenObject, ...], header) -> Detection3DArray:
    """vision_msgs/Detection3DArray in the image's frame and stamp: per object its class name
    (class_id) and score, its seen point as the hypothesis's pose and the box's centre, and
    the box's width and height at that depth as the box's size (x, y; z, the depth extent,
    unknown: 0). No id: gdc does not track objects across frames (the planner's bag memory
    does)."""
    msg = Detection3DArray()
    msg.header.stamp, msg.header.frame_id = header.stamp, header.frame_id
    for obj in seen:
        det = Detection3D()
        det.header = msg.header
        hypothesis = ObjectHypothesisWithPose()
        hypothesis.hypothesis.class_id = obj.detection.class_name
        hypothesis.hypothesis.score = float(obj.detection.score)
        position = hypothesis.pose.pose.position
        position.x, position.y, position.z = (float(v) for v in obj.point_optical)
        hypothesis.pose.pose.orientation.w = 1.0
        det.results.append(hypothesis)
        det.bbox.center = hypothesis.pose.pose
        det.bbox.size.x, det.bbox.size.y = obj.size_m
        msg.detections.append(det)
    return msg


def drop_box_detection(result, header) -> Detection3D:
    """The fitted drop box as a detection (class ``drop_box``) in the image's frame: its pose
    the box's centre on the floor and its axes, its size the box's outer extents."""
    fit, arm_T_opt = result.drop_box, result.arm_T_optical
    det = Detection3D()
    det.header = header
    hypothesis = ObjectHypothesisWithPose()
    hypothesis.hypothesis.class_id = names.DROP_BOX_CLASS
    hypothesis.hypothesis.score = 1.0
    centre = arm_T_opt.actInv(np.asarray(fit.centre, dtype=float))
    c, s = math.cos(fit.yaw), math.sin(fit.yaw)
    box_in_arm = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    x, y, z, w = pin.Quaternion(np.asarray(arm_T_opt.rotation).T @ box_in_arm).coeffs()
    pose = hypothesis.pose.pose
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in centre)
    pose.orientation.x, pose.orientation.y = float(x), float(y)
    pose.orientation.z, pose.orientation.w = float(z), float(w)
    det.results.append(hypothesis)
    det.bbox.center = pose
    hx, hy, hz = DROP_BOX_HALF_SIZE
    det.bbox.size.x, det.bbox.size.y, det.bbox.size.z = 2 * hx, 2 * hy, 2 * hz
    return det


def gdc_health(
    before: dict[str, int],
    now: dict[str, int],
    stopped: bool,
    frame_rate_hz: float | None = None,
    min_frame_rate_hz: float = 0.0,
) -> tuple[bytes, str]:
    """diagnostic_updater's level for gdc since the last report: WARN when no frame came (the
    camera is silent), frames were malformed or mismatched, or gdc handled fewer frames per
    second of the camera's time than ``min_frame_rate_hz`` (the planner's need; not while the
    d_min gate stops it), else OK (a frame without the target is normal). The message says why
    (empty: OK)."""
    delta = {k: now.get(k, 0) - before.get(k, 0) for k in now}
    broken = {k: v for k, v in delta.items() if v > 0 and k in MALFORMED_FRAMES}
    if broken:
        return DiagnosticStatus.WARN, "malformed frames: " + ", ".join(
            f"{k} +{v}" for k, v in sorted(broken.items())
        )
    if delta.get("frames", 0) == 0 and not stopped:
        return DiagnosticStatus.WARN, "no camera frames since the last report"
    if not stopped and frame_rate_hz is not None and frame_rate_hz < min_frame_rate_hz:
        return DiagnosticStatus.WARN, (
            f"{frame_rate_hz:.1f} frames/s of camera time handled, below the planner's "
            f"{min_frame_rate_hz:g} (a slow machine: the grasp replans on fewer poses)"
        )
    return DiagnosticStatus.OK, ""


MALFORMED_FRAMES = frozenset(
    {
        FrameRejection.BAD_IMAGE.value,
        FrameRejection.SIZE_MISMATCH.value,
        FrameRejection.UNKNOWN_FRAME.value,
        FrameRejection.FRAME_MISMATCH.value,
        "rejected_joint_states",
    }
)


def main(args: list[str] | None = None) -> None:
    spin_node(GdcNode, args)


if __name__ == "__main__":
    main()
