"""gdc's pipeline built from its model parameters, and which files it loaded (for
/diagnostics and benches): path and SHA-256 of each."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from des_lgcnn_grasp.runtime.config import GdcNodeConfig
from des_lgcnn_grasp.runtime.detector import Detector, DetectorConfig
from des_lgcnn_grasp.runtime.inference import GraspPredictor
from des_lgcnn_grasp.runtime.pipeline import GdcPipeline
from quadruped_grasp.robot_model import RobotModel, resolve_model_path


@dataclass(frozen=True)
class LoadedModel:
    role: str  # the parameter that named it
    path: str  # as the parameter gave it
    sha256: str

    def line(self) -> str:
        return f"{self.path} sha256:{self.sha256[:16]}"


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def build_pipeline(
    params: GdcNodeConfig, robot: RobotModel | None = None
) -> tuple[GdcPipeline, list[LoadedModel]]:
    """The detector(s) and grasp network ``params`` name (relative paths under models/), with
    ``params.threads`` intra-op threads each, in one pipeline; the files loaded."""
    config, threads = params.pipeline, params.threads
    det_config = DetectorConfig(conf_threshold=config.min_detection_score, num_threads=threads)
    classes = resolve_model_path(params.detector_classes)
    detector = Detector.from_files(resolve_model_path(params.detector_model), classes, det_config)
    region = None
    if params.detector_region_model:
        region = Detector.from_files(
            resolve_model_path(params.detector_region_model), classes, det_config
        )
    predictor = GraspPredictor(resolve_model_path(params.grasp_model), threads=threads)
    pipeline = GdcPipeline(detector, predictor, robot or RobotModel(), config, region)
    loaded = [
        LoadedModel(role, path, file_sha256(resolve_model_path(path)))
        for role, path in (
            ("detector_model", params.detector_model),
            ("detector_region_model", params.detector_region_model),
            ("grasp_model", params.grasp_model),
        )
        if path
    ]
    return pipeline, loaded
