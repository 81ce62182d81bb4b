"""GDC's parameters: the pipeline's (:class:`GdcConfig`) and the node's (:class:`GdcNodeConfig`:
the models, stamps, the d_min stop), each field a ROS parameter of gdc_node."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from des_lgcnn_grasp.runtime.drop_box import DropBoxFitConfig
from quadruped_grasp import names
from quadruped_grasp.approach import D_MIN_M, D_MIN_MARGIN_M, RESUME_HYSTERESIS_M, ApproachDistances
from quadruped_grasp.params import param


@dataclass(frozen=True)
class GdcConfig:
    target_type: str = field(
        default=names.DEFAULT_TARGET_TYPE,
        metadata=param("class to grasp; /gdc/target_type changes it"),
    )
    report_other_classes: bool = field(
        default=True,
        metadata=param(
            "gdc/detections gives every class the detector found, not only target_type's "
            "(the planner walks round the others: jtp_planner.obstacles)"
        ),
    )
    min_detection_score: float = field(
        default=0.25,
        metadata=param("YOLOv5 score (objectness x class) to accept a box", min=0.0, max=1.0),
    )
    # A target 2.5-3 m away is ~40 px wide: the detector's score falls to 0.1-0.3 (issue 18's
    # far scenario). When the whole frame shows none, the central 1/far_zoom of it is searched
    # again, enlarged (the gaze puts a far target there), as tiled detectors do.
    far_zoom: float = field(
        default=2.0,
        metadata=param(
            "zoom of the central crop searched when the frame shows no target (1: off)",
            min=1.0,
            max=4.0,
        ),
    )
    # With a region detector (gdc's detector_region_model), a tracked target is searched in a
    # window around its last box; the whole frame again every this many frames.
    redetect_every: int = field(
        default=10,
        metadata=param(
            "frames: the whole frame is searched at least this often (1: always)", min=1
        ),
    )
    # A bag chosen by the planner (gdc/selection, issue 33) is the detection whose seen point
    # lies nearest the selected point, horizontally, within this distance; farther ones are
    # other bags.
    selection_radius: float = field(
        default=0.3,
        metadata=param(
            "m: with a selected point, the target is the detection nearest it within this",
            min=0.0,
        ),
    )
    crop_fill: float = field(  # as in the training images
        default=0.55, metadata=param("object share of the square crop's side", min=0.05, max=1.0)
    )
    box_margin: float = field(
        default=0.05,
        metadata=param("grasps may lie this fraction of the box size outside it", min=0.0),
    )
    # Prefer grasps near the box centre (a lift holds best near the centre of mass): the
    # quality map is weighted by a Gaussian of this std (fraction of the box size); 0 = off.
    centre_prior: float = field(
        default=0.35,
        metadata=param("Gaussian weight around the box centre (std / box size); 0 = off", min=0.0),
    )
    grasp_pitch: float = field(  # theta_gp, "can be set to a fixed value"
        default=-math.pi / 2,
        metadata=param(
            "rad, the approach's elevation (-pi/2: from above)", min=-math.pi, max=math.pi
        ),
    )
    # The grasp point goes this far past the seen surface along the approach axis, so the
    # fingers close around the object rather than on its top face.
    grasp_depth_offset: float = field(
        default=0.03, metadata=param("m past the seen surface along the approach axis")
    )
    # A box this close (px) to the image border is a truncated view of the target: its centre
    # and grasp would drift towards the visible part, so the frame is rejected.
    border_margin_px: float = field(
        default=4.0,
        metadata=param("px: a box this close to the image border is truncated", min=0.0),
    )
    min_depth_m: float = field(
        default=0.1, metadata=param("m: nearer depth pixels are invalid", min=0.0)
    )
    max_depth_m: float = field(
        default=4.0, metadata=param("m: farther depth pixels are invalid", min=0.0)
    )
    # A depth image with valid depth on less than this share of the detection box is not a
    # picture of the object: a 16UC1 image with its bytes in the wrong order leaves ~5 % of
    # the box in range, with random values (a real sensor's holes are far smaller).
    min_box_depth_fraction: float = field(
        default=0.5,
        metadata=param("share of the detection box that must have valid depth", min=0.0, max=1.0),
    )
    # A grasp is published only inside the camera's frustum and depth range and within the
    # arm's reach (the sum of its link offsets) plus this margin (the squat brings the base
    # nearer a low target): a byte-swapped depth image gave a pose 2.9 m below the arm base.
    reach_margin: float = field(
        default=0.3,
        metadata=param("m beyond the arm's longest reach a grasp pose is still plausible", min=0.0),
    )
    # Grasp tracking (closed loop): given the previous grasp point, the best of the top
    # ``track_candidates`` quality peaks is kept only when no peak with at least
    # ``track_quality_ratio`` of its quality lies nearer the previous point. A bag has several
    # near-equal grasp spots along its long axis; flipping between them each frame reads as
    # several cm of target motion downstream. 1 = off (always eq. 8's best pixel).
    track_candidates: int = field(
        default=5,
        metadata=param("quality peaks considered to keep the previous grasp (1 = off)", min=1),
    )
    track_quality_ratio: float = field(
        default=0.7,
        metadata=param(
            "a peak nearer the previous grasp wins if this good vs the best", min=1e-6, max=1.0
        ),
    )

    def __post_init__(self) -> None:
        if self.redetect_every < 1:
            raise ValueError("redetect_every must be >= 1")
        if self.track_candidates < 1:
            raise ValueError("track_candidates must be >= 1")
        if not 0.0 < self.track_quality_ratio <= 1.0:
            raise ValueError("track_quality_ratio must be in (0, 1]")


@dataclass(frozen=True)
class GdcNodeConfig:
    """gdc_node's parameters: the pipeline's, the models, stamps and the d_min stop."""

    pipeline: GdcConfig = GdcConfig()
    drop_box: DropBoxFitConfig = DropBoxFitConfig()  # the box's walls fitted to the depth
    # The shipped models are int8 (grasp_eval.gdc_models makes them; grasp_eval.gdc_speed
    # measures them against the float ones: nets/yolo_supply.onnx, nets/des_lgcnn_rgbd.onnx).
    detector_model: str = field(
        default="nets/yolo_supply_int8.onnx",
        metadata=param("YOLOv5 ONNX or .pt (relative: under models/)"),
    )
    # A detector with a smaller input that searches a window around the tracked target's last
    # box (des_lgcnn_grasp.runtime.region_tracker); "" searches every whole frame.
    detector_region_model: str = field(
        default="nets/yolo_supply_160_int8.onnx",
        metadata=param("YOLOv5 ONNX for the window around the last box (under models/; '': off)"),
    )
    detector_classes: str = field(
        default="nets/yolo_classes.txt", metadata=param("class names, one per line (under models/)")
    )
    grasp_model: str = field(
        default="nets/v4/des_lgcnn_rgbd_int8.onnx",
        metadata=param(
            "grasp network: an ONNX export (ONNX Runtime, no torch) or a .pt checkpoint "
            "(its matching .onnx beside it is used, else torch)"
        ),
    )
    track_max_age: float = field(
        default=0.5, metadata=param("s: older previous grasps do not steer the next one", min=0.0)
    )
    stamp_tolerance: float = field(
        default=0.005, metadata=param("s: colour / depth / CameraInfo stamps must agree", min=0.0)
    )
    min_frame_rate_hz: float = field(
        default=5.0,
        metadata=param(
            "Hz of the camera's time: gdc handling fewer frames than this is a WARN on "
            "/diagnostics (the planner replans on poses at about this rate)",
            min=0.0,
        ),
    )
    joint_state_timeout: float = field(
        default=0.5, metadata=param("s: older joint states cannot place a grasp", min=0.0)
    )
    # shared with jtp (quadruped_grasp.approach: one definition, one source: '*:d_min:=...')
    d_min: float = field(
        default=D_MIN_M,
        metadata=param("m: Algorithm 1's d_min (shared with jtp)", min=0.0),
    )
    d_min_margin: float = field(
        default=D_MIN_MARGIN_M,
        metadata=param(
            "m: detection stops at d_min + this (poses degrade closer in; shared with jtp)", min=0.0
        ),
    )
    resume_hysteresis: float = field(
        default=RESUME_HYSTERESIS_M,
        metadata=param(
            "m: detection resumes beyond the stop distance + this (jtp holds for want of poses "
            "only beyond it; shared with jtp)",
            min=0.0,
        ),
    )
    threads: int = field(default=1, metadata=param("threads per network", min=1))
    publish_debug_image: bool = field(
        default=True, metadata=param("publish /gdc/debug_image (only when subscribed)")
    )
    image_reliability: str = field(
        default="best_effort",
        metadata=param(
            "camera subscriptions' QoS (reliable with the lockstep simulator's lockstep_perception)",
            choices=("best_effort", "reliable"),
        ),
    )

    @property
    def approach(self) -> ApproachDistances:
        return ApproachDistances(self.d_min, self.d_min_margin, self.resume_hysteresis)

    @property
    def stop_distance(self) -> float:
        """Tool-to-grasp distance (m) below which GDC stops detecting."""
        return self.approach.stop_detection

    @property
    def resume_distance(self) -> float:
        return self.approach.resume_detection
