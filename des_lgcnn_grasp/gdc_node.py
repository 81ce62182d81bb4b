"""gdc_node: the Grasp Detection Controller on ROS topics (paper section 3.2, Fig. 3b).

Wiring only: `frame_sync.FrameMatcher` matches colour, aligned depth and CameraInfo by stamp
(within ``stamp_tolerance``), `gdc_pipeline.GdcPipeline` does the work and
`detection_gate.DetectionGate` says when to stop (d_min). Each matched frame gives at most one
/gdc/detection (RegionOfInterest), /gdc/grasp_pose (G_r in arm_base_link, stamp = the image's),
/gdc/grasp_rect (corners in arm_base_link) and /gdc/debug_image. Once the EE is within
``d_min + d_min_margin`` of the last grasp point the node stops detecting, as the paper does (the
JTP follows its last plan). Rejected frames (no target, no depth, bad encoding or size, no joint
states, implausible intrinsics or grasp point) are logged (throttled) and counted per reason on
/diagnostics; nothing crashes the node. Joint states naming a joint twice or none, or with a NaN,
are rejected whole before the history; one stamped in the past is ignored, while time going back
for good (``/sim/reset``) clears the history, the frame queues, the d_min gate and the track. A
/gdc/target_type must be one of the detector's classes.
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Point32, PointStamped, PolygonStamped, PoseStamped
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState, RegionOfInterest
from std_msgs.msg import Header, String

from des_lgcnn_grasp.debug_overlay import debug_overlay
from des_lgcnn_grasp.detection_gate import DetectionGate
from des_lgcnn_grasp.frame_sync import FrameMatcher, Stream
from des_lgcnn_grasp.gdc_pipeline import GdcNodeConfig, GdcPipeline, GdcRejected, GdcResult
from des_lgcnn_grasp.inference import GraspPredictor
from des_lgcnn_grasp.yolo.infer import Detector, DetectorConfig
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.joint_history import JointHistory
from quadruped_grasp.joint_states import JointStateSelector
from quadruped_grasp.robot_model import RobotModel, resolve_model_path
from quadruped_grasp.ros.entry import spin_node
from quadruped_grasp.ros.guarded_node import GuardedNode
from quadruped_grasp.ros.image_conversion import (
    ImageConversionError,
    color_to_rgb,
    depth_to_metres,
    numpy_to_image,
)
from quadruped_grasp.ros.params import declare_config
from quadruped_grasp.ros.qos import CAMERA_NEWEST, CAMERA_NEWEST_BEST_EFFORT, LATCHED, RELIABLE
from quadruped_grasp.ros.stamps import stamp_seconds
from quadruped_grasp.timeline import Stamp
from quadruped_grasp.wire import FrameRejection, Phase


class GdcNode(GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__(names.GDC_NODE, **kwargs)
        self.params = declare_config(self, GdcNodeConfig)
        self.config = self.params.pipeline
        threads = self.params.threads
        detector = Detector.from_files(
            resolve_model_path(self.params.detector_model),
            resolve_model_path(self.params.detector_classes),
            DetectorConfig(conf_threshold=self.config.min_detection_score, num_threads=threads),
        )
        predictor = GraspPredictor(resolve_model_path(self.params.grasp_model), threads=threads)
        self.robot = RobotModel()
        self.pipeline = GdcPipeline(detector, predictor, self.robot, self.config)
        self.classes = tuple(detector.names)
        if self.config.target_type not in self.classes:
            raise ValueError(
                f"target_type '{self.config.target_type}' is not a detector class {self.classes}"
            )
        self.target_type = self.config.target_type
        self._select = JointStateSelector(names.ARM_JOINTS, names.ALL_JOINTS)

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
        }
        self.last_stage_ms: dict[str, float] = {}
        self._diag_counters: dict[str, int] = dict(self.counters)  # at the last report
        self._frames = FrameMatcher(self.params.stamp_tolerance)
        # Each frame is mapped with the arm pose at its own stamp, not the newest one: a frame
        # handled late would otherwise get a camera pose from after the picture was taken. The
        # newest sample says where the EE is now (the d_min gate).
        self._history = JointHistory(horizon_s=2.0)
        self._gate = DetectionGate(
            self.robot, self.params.stop_distance, self.params.resume_distance
        )
        self._last_grasp_point: np.ndarray | None = None
        self._last_grasp_feet: dict[str, np.ndarray] | None = None
        self._last_grasp_stamp = -math.inf
        self._waiting = None  # a matched frame waiting for the joint state of its stamp
        self._planner_phase: str | None = None  # jtp's, as last heard
        self._newest_frame: float | None = None  # the newest handled frame's stamp
        self._diag_frame: float | None = None  # ... at the last report

        self.det_pub = self.create_publisher(RegionOfInterest, names.GDC_DETECTION, RELIABLE)
        self.pose_pub = self.create_publisher(PoseStamped, names.GDC_GRASP_POSE, RELIABLE)
        self.target_pub = self.create_publisher(PointStamped, names.GDC_TARGET_POINT, RELIABLE)
        self.rect_pub = self.create_publisher(PolygonStamped, names.GDC_GRASP_RECT, RELIABLE)
        self.debug_pub = self.create_publisher(
            Image, names.GDC_DEBUG_IMAGE, qos_profile_sensor_data
        )
        # One Header per colour frame handled (grasp, rejection or skip): lets a lockstep
        # simulator wait for perception (sim_bridge's lockstep_perception).
        self.frame_done_pub = self.create_publisher(Header, names.GDC_FRAME_DONE, RELIABLE)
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
            self.create_subscription(
                msg_type, topic, lambda m, s=stream: self._on_frame(s, m), sensor
            )
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_state, RELIABLE)
        self.create_subscription(String, names.GDC_TARGET_TYPE, self._on_target_type, RELIABLE)
        # the planner idle again (a reset, an e-stop released, a respawned jtp) needs poses: the
        # d_min gate of the grasp it left opens
        self.create_subscription(String, names.JTP_PHASE, self._on_planner_phase, LATCHED)
        self.create_timer(
            1.0, self._publish_diagnostics, clock=RosClock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f"gdc up: target '{self.target_type}', detector {detector.backend} "
            f"({len(detector.names)} classes), grasp net {predictor.backend} "
            f"{predictor.modality} {predictor.input_size}px, stops within "
            f"{self.params.stop_distance:.2f} m (d_min {self.params.d_min:.2f} + "
            f"{self.params.d_min_margin:.2f})"
        )

    def enter_safe_state(self, where: str) -> None:
        """After an unexpected error: the frame is dropped (its frame_done went out), nothing
        else is published for it."""
        self._waiting = None

    @property
    def has_joint_state(self) -> bool:
        return self._history.latest is not None

    @property
    def detection_stopped(self) -> bool:
        return self._gate.stopped

    # --- inputs ---------------------------------------------------------------------------
    def _count(self, reason: str) -> None:
        self.counters[reason] = self.counters.get(reason, 0) + 1

    def _on_target_type(self, msg: String) -> None:
        if msg.data == self.target_type:
            return
        if msg.data not in self.classes:
            self._count("rejected_target_types")
            shown = (
                msg.data if len(msg.data) <= 64 else f"{msg.data[:64]}... ({len(msg.data)} chars)"
            )
            self.get_logger().warning(
                f"target type {shown!r} rejected: not one of the detector's classes "
                f"{list(self.classes)}; still '{self.target_type}'",
                throttle_duration_sec=2.0,
            )
            return
        self.get_logger().info(f"target type: '{msg.data}'")
        self.target_type = msg.data
        self._forget_target()

    def _on_planner_phase(self, msg: String) -> None:
        """A planner that went back to idle from a grasp (not its first idle) needs poses."""
        before, self._planner_phase = self._planner_phase, msg.data
        if (
            msg.data == Phase.IDLE.value
            and before not in (None, Phase.IDLE.value)
            and self._last_grasp_point is not None
        ):
            self._count("planner_idle_resets")
            self._forget_target()
            self.get_logger().info("the planner is idle: the d_min gate opens, detecting again")

    def _forget_target(self) -> None:
        self._last_grasp_point = None
        self._gate.reset()
        self._last_grasp_stamp = -math.inf

    def _on_joint_state(self, msg: JointState) -> None:
        state = self._select(msg.name, msg.position, msg.velocity)
        if isinstance(state, str):
            self._count("rejected_joint_states")
            self.get_logger().warning(
                f"joint state rejected ({self.counters['rejected_joint_states']} so far): {state}",
                throttle_duration_sec=2.0,
            )
            return
        stamp = stamp_seconds(msg.header.stamp)
        verdict = self._history.add(
            stamp, list(state.all_positions), list(state.all_positions.values())
        )
        if verdict.ignored:
            self._count("old_joint_states")
            return
        if verdict is Stamp.RESET:
            self._count("time_resets")
            self._frames.clear()
            self._waiting = None
            self._forget_target()
            self.get_logger().warning(
                f"time went back to {stamp:.3f} s (a reset): joint history, frame queues and "
                "the d_min gate cleared"
            )
        self._handle_if_placed()

    def _on_frame(self, stream: Stream, msg) -> None:
        frame = self._frames.add(stream, stamp_seconds(msg.header.stamp), msg)
        if frame is None:
            return
        if self._waiting is not None:  # a newer frame: the one waiting goes with what there is
            self._handle(self._waiting)
        self._waiting = frame
        self._handle_if_placed()

    def _handle_if_placed(self) -> None:
        """A frame is handled once a joint state at or after its stamp is in: the arm pose at
        the frame is then interpolated, never extrapolated from an older state, whatever the
        order the state and the images arrived in."""
        frame, latest = self._waiting, self._history.latest
        if frame is None:
            return
        if (
            latest is None  # no state at all: rejected now, as before
            or latest[0] >= frame.stamp - 1e-9
            or frame.stamp - latest[0] > self.params.joint_state_timeout  # states stopped
        ):
            self._handle(frame)

    def _handle(self, frame) -> None:
        self._waiting = None
        grasps, targets = self.counters["grasps"], self.counters["target_points"]
        try:
            self._process(frame.color, frame.depth, frame.info)
        finally:
            # frame_id says whether a grasp pose or a target point went out for it (one or the
            # other, never both; a lockstep bridge then also waits for the planner to have
            # handled it)
            sent = ""
            if self.counters["grasps"] > grasps:
                sent = names.FRAME_DONE_WITH_POSE
            elif self.counters["target_points"] > targets:
                sent = names.FRAME_DONE_WITH_TARGET
            self.frame_done_pub.publish(Header(stamp=frame.color.header.stamp, frame_id=sent))

    # --- processing -----------------------------------------------------------------------
    def _within_d_min(self, joints_at_frame) -> bool:
        """The d_min gate with the arm pose at the frame's stamp (not the newest state's: the
        same frame gives the same decision however late it is handled)."""
        skip, change = self._gate.update(
            joints_at_frame, self._last_grasp_point, self._last_grasp_feet
        )
        if change is not None and change.stopped:
            self.get_logger().info(
                f"tool within d_min + margin ({change.distance:.3f} m): detection stopped"
            )
        elif change is not None:
            self.get_logger().info(f"tool left d_min ({change.distance:.3f} m): detecting again")
        return skip

    def _process(self, color: Image, depth: Image, info: CameraInfo) -> None:
        self.counters["frames"] += 1
        stamp = stamp_seconds(color.header.stamp)
        if math.isfinite(stamp) and (self._newest_frame is None or stamp > self._newest_frame):
            self._newest_frame = stamp
        try:
            at_frame = self._history.at(stamp)
            if at_frame is None or at_frame[1] > self.params.joint_state_timeout:
                raise GdcRejected(
                    FrameRejection.NO_JOINT_STATE,
                    f"no /joint_states within {self.params.joint_state_timeout:.2f} s of the "
                    "frame: cannot place the grasp",
                )
            joints_at_frame = at_frame[0]
            if self._within_d_min(joints_at_frame):
                self.counters["skipped_within_d_min"] += 1
                return
            if (info.width, info.height) != (color.width, color.height) or (
                depth.width,
                depth.height,
            ) != (color.width, color.height):
                raise GdcRejected(
                    FrameRejection.SIZE_MISMATCH,
                    f"colour {color.width}x{color.height}, depth {depth.width}x{depth.height}, "
                    f"CameraInfo {info.width}x{info.height} disagree",
                )
            try:
                rgb, depth_m = color_to_rgb(color), depth_to_metres(depth)
                intrinsics = PinholeIntrinsics.from_camera_info(info)
            except (ImageConversionError, ValueError) as exc:
                raise GdcRejected(FrameRejection.BAD_IMAGE, str(exc)) from None
            recent = 0.0 <= stamp - self._last_grasp_stamp <= self.params.track_max_age
            result = self.pipeline.process(
                rgb, depth_m, intrinsics, joints_at_frame, self.target_type,
                previous_point=self._last_grasp_point if recent else None,
            )  # fmt: skip
        except GdcRejected as exc:
            self._publish_target_point(exc.target_point, color.header)
            self._count(exc.reason)
            self.get_logger().warning(
                f"frame rejected ({exc.reason}): {exc}", throttle_duration_sec=2.0
            )
            return
        self._publish(result, color.header)  # a grasp pose says where the target is too
        self.counters["grasps"] += 1
        self._last_grasp_point = result.point_arm_base
        self._last_grasp_feet = self._gate.feet(joints_at_frame)  # the torso then
        self._last_grasp_stamp = stamp
        self.last_stage_ms = result.stage_ms
        self.get_logger().debug(
            "latency " + ", ".join(f"{k} {v:.1f} ms" for k, v in result.stage_ms.items())
        )
        if self.params.publish_debug_image and self.debug_pub.get_subscription_count() > 0:
            self.debug_pub.publish(
                numpy_to_image(
                    debug_overlay(rgb, result),
                    "rgb8",
                    frame_id=color.header.frame_id,
                    stamp=color.header.stamp,
                )
            )

    def _publish_target_point(self, point, header) -> None:
        if point is None or not np.all(np.isfinite(point)):
            return
        msg = PointStamped()
        msg.header.stamp = header.stamp
        msg.header.frame_id = names.ARM_BASE_FRAME
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
        self.target_pub.publish(msg)
        self.counters["target_points"] += 1

    def _publish(self, r: GdcResult, header) -> None:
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
        values = {k: str(v) for k, v in self.counters.items()}
        values["unmatched_frame_messages"] = str(self._frames.dropped)
        values.update({f"{k}_ms": f"{v:.2f}" for k, v in self.last_stage_ms.items()})
        values["target_type"] = self.target_type
        values["detection_stopped"] = str(self._gate.stopped)
        rate = None
        if self._newest_frame is not None and self._diag_frame is not None:
            span = self._newest_frame - self._diag_frame
            if span > 0.0:
                rate = (self.counters["frames"] - self._diag_counters["frames"]) / span
        values["frame_rate_hz"] = "nan" if rate is None else f"{rate:.1f}"
        level, message = gdc_health(
            self._diag_counters, self.counters, self._gate.stopped, rate,
            self.params.min_frame_rate_hz,
        )  # fmt: skip
        self._diag_counters = dict(self.counters)
        self._diag_frame = self._newest_frame
        self.report(
            f"{names.GDC_NODE}: grasp detection",
            message or f"{self.counters['grasps']} grasps from {self.counters['frames']} frames",
            values,
            self.get_clock().now().to_msg(),
            level=level,
            hardware_id=f"{names.ROBOT_HARDWARE_ID} wrist camera",
        )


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
    {FrameRejection.BAD_IMAGE.value, FrameRejection.SIZE_MISMATCH.value, "rejected_joint_states"}
)


def main(args: list[str] | None = None) -> None:
    spin_node(GdcNode, args)


if __name__ == "__main__":
    main()
