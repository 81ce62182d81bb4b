"""What a grasp network is, without torch: its config, its input modalities, its output maps.

The GDC node runs the networks' ONNX exports with ONNX Runtime and reads this config from the
ONNX metadata, so it never imports torch (training, export and the torch fallback do).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

METADATA_KEY = "des_lgcnn_config"  # the ModelConfig as JSON in an exported ONNX's metadata
MODALITY_CHANNELS: dict[str, int] = {"d": 1, "rgb": 3, "rgbd": 4}
MAP_NAMES = ("quality", "cos2theta", "sin2theta", "width")
CHECKPOINT_FORMAT = "des_lgcnn_grasp/1"


def input_channels(modality: str) -> int:
    """Channel count of a modality name ('d', 'rgb', 'rgbd')."""
    try:
        return MODALITY_CHANNELS[modality]
    except KeyError:
        raise ValueError(
            f"unknown modality '{modality}' (expected one of {', '.join(MODALITY_CHANNELS)})"
        ) from None


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild a network and to read its outputs.

    ``width_scale_px`` is the one constant that maps the width map to pixels (width_px =
    map * width_scale_px); the dataset targets and the post-processing both read it from here.
    """

    name: str = "des_lgcnn"
    modality: str = "rgbd"
    input_size: int = 128
    width_scale_px: float = 128.0
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def in_channels(self) -> int:
        return input_channels(self.modality)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown ModelConfig fields: {sorted(unknown)}")
        return cls(**data)
