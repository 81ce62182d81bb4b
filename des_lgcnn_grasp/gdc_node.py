"""gdc_node: the Grasp Detection Controller on ROS topics (paper section 3.2, Fig. 3b).

Wiring only; `des_lgcnn_grasp.gdc_pipeline.GdcPipeline` does the work. Colour, aligned depth and
CameraInfo are matched by stamp (within ``stamp_tolerance``); each matched frame gives at most one
/gdc/detection (RegionOfInterest), /gdc/grasp_pose (G_r in arm_base_link, stamp = the image's),
/gdc/grasp_rect (corners in arm_base_link) and /gdc/debug_image. Once the EE is within ``d_min``
of the last grasp point the node stops detecting, as the paper does (the JTP follows its last
plan). Rejected frames (no target, no depth, bad encoding or size, no joint states) are logged
(throttled) and counted per reason on /diagnostics; nothing crashes the node.
"""

from __future__ import annotations

import math
from collections import deque

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonStamped, PoseStamped
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState, RegionOfInterest
from std_msgs.msg import Header, String

from des_lgcnn_grasp.gdc_pipeline import (
    GdcConfig,
    GdcPipeline,
    GdcRejected,
    GdcResult,
    PinholeIntrinsics,
)
from des_lgcnn_grasp.inference import GraspPredictor
from des_lgcnn_grasp.yolo.infer import Detector, DetectorConfig
from quadruped_grasp import names
from quadruped_grasp.diagnostics import diagnostic_array
from quadruped_grasp.image_conversion import (
    ImageConversionError,
    color_to_rgb,
    depth_to_metres,
    numpy_to_image,
)
from quadruped_grasp.joint_history import JointHistory
from quadruped_grasp.qos import CAMERA_RELIABLE, RELIABLE
from quadruped_grasp.robot_model import RobotModel, resolve_model_path
from quadruped_grasp.ros_entry import spin_node
from quadruped_grasp.ros_time import stamp_seconds


class GdcNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(names.GDC_NODE, **kwargs)
        p = self.declare_parameter
        self.config = GdcConfig(
            target_type=p("target_type", "supply_bag").value,
            min_detection_score=p("min_detection_score", 0.25).value,
            crop_fill=p("crop_fill", 0.55).value,
            box_margin=p("box_margin", 0.05).value,
            centre_prior=p("centre_prior", 0.35).value,
            grasp_depth_offset=p("grasp_depth_offset", 0.03).value,
            border_margin_px=p("border_margin_px", 4.0).value,
            grasp_pitch=p("grasp_pitch", -math.pi / 2).value,
            track_candidates=p("track_candidates", 5).value,
            track_quality_ratio=p("track_quality_ratio", 0.7).value,
        )
        # The previous grasp steers the next one (GdcConfig's tracking) while it is this recent
        # (s between the frames' stamps).
        self.track_max_age = p("track_max_age", 0.5).value
        self.stamp_tolerance = p("stamp_tolerance", 0.005).value
        self.joint_state_timeout = p("joint_state_timeout", 0.5).value  # s of node-clock time
        self.d_min = p("d_min", 0.25).value
        self.publish_debug = p("publish_debug_image", True).value
        threads = p("threads", 1).value
        detector = Detector.from_files(
            resolve_model_path(p("detector_model", "nets/yolo_supply.onnx").value),
            resolve_model_path(p("detector_classes", "nets/yolo_classes.txt").value),
            DetectorConfig(conf_threshold=self.config.min_detection_score, num_threads=threads),
        )
        predictor = GraspPredictor(
            resolve_model_path(p("grasp_model", "nets/des_lgcnn_rgbd.pt").value), threads=threads
        )
        self.robot = RobotModel()
        self.pipeline = GdcPipeline(detector, predictor, self.robot, self.config)
        self.target_type = self.config.target_type

        self.counters: dict[str, int] = {"frames": 0, "grasps": 0, "skipped_within_d_min": 0}
        self.last_stage_ms: dict[str, float] = {}
        self._color: deque = deque(maxlen=5)
        self._depth: deque = deque(maxlen=5)
        self._info: deque = deque(maxlen=5)
        # Each frame is mapped with the arm pose at its own stamp, not the newest one: a frame
        # handled late would otherwise get a camera pose from after the picture was taken. The
        # newest sample says where the EE is now (the d_min test).
        self._history = JointHistory(horizon_s=2.0)
        self._last_grasp_point: np.ndarray | None = None
        self._last_grasp_stamp = -math.inf
        self._stopped = False

        self.det_pub = self.create_publisher(RegionOfInterest, names.GDC_DETECTION, RELIABLE)
        self.pose_pub = self.create_publisher(PoseStamped, names.GDC_GRASP_POSE, RELIABLE)
        self.rect_pub = self.create_publisher(PolygonStamped, names.GDC_GRASP_RECT, RELIABLE)
        self.debug_pub = self.create_publisher(
            Image, names.GDC_DEBUG_IMAGE, qos_profile_sensor_data
        )
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, RELIABLE)
        # One Header per colour frame handled (grasp, rejection or skip): lets a lockstep
        # simulator wait for perception (sim_bridge's lockstep_perception).
        self.frame_done_pub = self.create_publisher(Header, names.GDC_FRAME_DONE, RELIABLE)
        # best_effort (a camera driver's sensor-data QoS) or reliable (the lockstep simulator
        # with perception in the loop, where a lost frame would stall the simulation).
        reliability = p("image_reliability", "best_effort").value
        if reliability not in ("best_effort", "reliable"):
            raise ValueError(
                f"image_reliability must be best_effort or reliable, got '{reliability}'"
            )
        sensor = CAMERA_RELIABLE if reliability == "reliable" else qos_profile_sensor_data
        self.create_subscription(
            Image, names.COLOR_IMAGE, lambda m: self._on_frame(self._color, m), sensor
        )
        self.create_subscription(
            Image, names.DEPTH_IMAGE, lambda m: self._on_frame(self._depth, m), sensor
        )
        self.create_subscription(
            CameraInfo, names.COLOR_CAMERA_INFO, lambda m: self._on_frame(self._info, m), sensor
        )
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_state, RELIABLE)
        self.create_subscription(String, names.GDC_TARGET_TYPE, self._on_target_type, RELIABLE)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"gdc up: target '{self.target_type}', detector {detector.backend} "
            f"({len(detector.names)} classes), grasp net {predictor.backend} "
            f"{predictor.modality} {predictor.input_size}px, d_min {self.d_min:.2f} m"
        )

    @property
    def has_joint_state(self) -> bool:
        return self._history.latest is not None

    # --- inputs ---------------------------------------------------------------------------
    def _count(self, reason: str) -> None:
        self.counters[reason] = self.counters.get(reason, 0) + 1

    def _on_target_type(self, msg: String) -> None:
        if msg.data != self.target_type:
            self.get_logger().info(f"target type: '{msg.data}'")
            self.target_type = msg.data
            self._last_grasp_point, self._stopped = None, False
            self._last_grasp_stamp = -math.inf

    def _on_joint_state(self, msg: JointState) -> None:
        if len(msg.position) != len(msg.name):
            self._count("bad_joint_state")
            return
        self._history.add(stamp_seconds(msg.header.stamp), msg.name, msg.position)

    def _on_frame(self, queue: deque, msg) -> None:
        queue.append(msg)
        self._try_match()

    def _try_match(self) -> None:
        """Process the newest colour frame that has depth and CameraInfo of the same stamp."""
        for color in reversed(self._color):
            t = stamp_seconds(color.header.stamp)
            depth = next(
                (
                    d
                    for d in self._depth
                    if abs(stamp_seconds(d.header.stamp) - t) <= self.stamp_tolerance
                ),
                None,
            )
            info = next(
                (
                    i
                    for i in self._info
                    if abs(stamp_seconds(i.header.stamp) - t) <= self.stamp_tolerance
                ),
                None,
            )
            if depth is not None and info is not None:
                self._color.clear()
                self._depth.clear()
                self._info.clear()
                try:
                    self._process(color, depth, info)
                finally:
                    self.frame_done_pub.publish(
                        Header(stamp=color.header.stamp, frame_id=color.header.frame_id)
                    )
                return

    # --- processing -----------------------------------------------------------------------
    def _within_d_min(self) -> bool:
        latest = self._history.latest
        if self._last_grasp_point is None or latest is None:
            return False
        q = self.robot.q_from_joints(latest[1])
        ee = self.robot.relative_pose(q, names.ARM_BASE_FRAME, names.EE_FRAME).translation
        distance = float(np.linalg.norm(ee - self._last_grasp_point))
        if not self._stopped and distance < self.d_min:
            self._stopped = True
            self.get_logger().info(f"EE within d_min ({distance:.3f} m): detection stopped")
        elif self._stopped and distance > self.d_min + 0.05:
            self._stopped = False
            self.get_logger().info(f"EE left d_min ({distance:.3f} m): detecting again")
        return self._stopped

    def _process(self, color: Image, depth: Image, info: CameraInfo) -> None:
        self.counters["frames"] += 1
        stamp = stamp_seconds(color.header.stamp)
        try:
            at_frame = self._history.at(stamp)
            if at_frame is None or at_frame[1] > self.joint_state_timeout:
                raise GdcRejected(
                    "no_joint_state",
                    f"no /joint_states within {self.joint_state_timeout:.2f} s of the frame: "
                    "cannot place the grasp",
                )
            joints_at_frame = at_frame[0]
            if self._within_d_min():
                self.counters["skipped_within_d_min"] += 1
                return
            if (info.width, info.height) != (color.width, color.height) or (
                depth.width,
                depth.height,
            ) != (color.width, color.height):
                raise GdcRejected(
                    "size_mismatch",
                    f"colour {color.width}x{color.height}, depth {depth.width}x{depth.height}, "
                    f"CameraInfo {info.width}x{info.height} disagree",
                )
            try:
                rgb, depth_m = color_to_rgb(color), depth_to_metres(depth)
                intrinsics = PinholeIntrinsics.from_k(info.k, info.width, info.height)
            except (ImageConversionError, ValueError) as exc:
                raise GdcRejected("bad_image", str(exc)) from None
            recent = 0.0 <= stamp - self._last_grasp_stamp <= self.track_max_age
            result = self.pipeline.process(
                rgb, depth_m, intrinsics, joints_at_frame, self.target_type,
                previous_point=self._last_grasp_point if recent else None,
            )  # fmt: skip
        except GdcRejected as exc:
            self._count(exc.reason)
            self.get_logger().warning(
                f"frame rejected ({exc.reason}): {exc}", throttle_duration_sec=2.0
            )
            return
        self._publish(result, color.header)
        self.counters["grasps"] += 1
        self._last_grasp_point = result.point_arm_base
        self._last_grasp_stamp = stamp
        self.last_stage_ms = result.stage_ms
        self.get_logger().debug(
            "latency " + ", ".join(f"{k} {v:.1f} ms" for k, v in result.stage_ms.items())
        )
        if self.publish_debug and self.debug_pub.get_subscription_count() > 0:
            self.debug_pub.publish(
                numpy_to_image(
                    debug_overlay(rgb, result),
                    "rgb8",
                    frame_id=color.header.frame_id,
                    stamp=color.header.stamp,
                )
            )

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
        values.update({f"{k}_ms": f"{v:.2f}" for k, v in self.last_stage_ms.items()})
        values["target_type"] = self.target_type
        values["detection_stopped"] = str(self._stopped)
        self.diagnostics_pub.publish(
            diagnostic_array(
                f"{names.GDC_NODE}: grasp detection",
                f"{self.counters['grasps']} grasps from {self.counters['frames']} frames",
                values,
                self.get_clock().now().to_msg(),
            )
        )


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


def main(args: list[str] | None = None) -> None:
    spin_node(GdcNode, args)


if __name__ == "__main__":
    main()
