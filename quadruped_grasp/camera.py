"""The wrist camera's pinhole model, written once: intrinsics (eq. 11's K) from CameraInfo's
fields and from a vertical field of view, and the FOV itself, read from the robot description
(no ROS: the CameraInfo message itself is ``quadruped_grasp.ros.camera_info``).

The simulator renders with it, the dataset renderers and the detector's scenes use it, GDC reads
it back from CameraInfo and the JTP's visibility cone converts it (``fov_of_kind``). The FOV is a
property of the camera, so its one value is the ``fovy`` of ``wrist_camera`` in
``models/robot/sdu150_arm.xml``; everything else defaults to ``camera_fovy_deg()``.

Conventions: square pixels, an undistorted image, principal point at the image centre
((W - 1) / 2, (H - 1) / 2, pixel centres at integers), as MuJoCo renders.
"""

from __future__ import annotations

import enum
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from quadruped_grasp import names
from quadruped_grasp.robot_model import robot_mjcf_path

WRIST_CAMERA_NAME = names.WRIST_CAMERA_FRAME  # the MJCF's camera (its site has the name too)


def camera_fovy_deg(mjcf_path=None, camera: str = WRIST_CAMERA_NAME) -> float:
    """The wrist camera's vertical FOV (deg) from the robot description (MuJoCo ``fovy``)."""
    return _fovy(str(mjcf_path or robot_mjcf_path()), camera)


@lru_cache(maxsize=4)
def _fovy(path: str, camera: str) -> float:
    root = ET.parse(path).getroot()
    for cam in root.iter("camera"):
        if cam.get("name") == camera:
            return float(cam.get("fovy", "45"))
    raise ValueError(f"camera '{camera}' is not in the robot description")


def focal_length_px(fovy_deg: float, height: int | float) -> float:
    """Focal length in pixels of a pinhole camera with vertical FOV ``fovy_deg`` over ``height``
    rows: f = (H / 2) / tan(fovy / 2)."""
    return 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)


class FovKind(enum.Enum):
    """Which of an image's fields of view a visibility cone uses."""

    VERTICAL = "vertical"
    HORIZONTAL = "horizontal"
    DIAGONAL = "diagonal"


def fov_of_kind(fovy_deg: float, kind: FovKind, aspect: float) -> float:
    """Full FOV (deg) of ``kind`` for a pinhole camera with vertical FOV ``fovy_deg`` and
    width / height ``aspect``."""
    t = math.tan(math.radians(fovy_deg) / 2.0)
    if kind is FovKind.VERTICAL:
        return fovy_deg
    if kind is FovKind.HORIZONTAL:
        return math.degrees(2.0 * math.atan(aspect * t))
    return math.degrees(2.0 * math.atan(math.sqrt(1.0 + aspect * aspect) * t))


# What a real camera's CameraInfo can say: a telephoto lens to a fisheye's undistorted centre.
MIN_PLAUSIBLE_FOV_DEG = 1.0
MAX_PLAUSIBLE_FOV_DEG = 170.0


@dataclass(frozen=True)
class PinholeIntrinsics:
    """fx, fy, cx, cy of the (undistorted, aligned) colour/depth image (eq. 11)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(v) for v in values) or self.fx <= 0 or self.fy <= 0:
            raise ValueError(
                f"invalid intrinsics fx={self.fx} fy={self.fy} cx={self.cx} cy={self.cy}"
            )
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"invalid image size {self.width}x{self.height}")

    @classmethod
    def from_vertical_fov(cls, fovy_deg: float, width: int, height: int) -> PinholeIntrinsics:
        """The camera that renders ``width`` x ``height`` with vertical FOV ``fovy_deg``."""
        f = focal_length_px(fovy_deg, height)
        return cls(f, f, (width - 1) / 2.0, (height - 1) / 2.0, int(width), int(height))

    @classmethod
    def from_k(cls, k: Sequence[float], width: int, height: int) -> PinholeIntrinsics:
        """From CameraInfo.k (row-major 3x3)."""
        if len(k) != 9:
            raise ValueError(f"K must have 9 elements, got {len(k)}")
        return cls(float(k[0]), float(k[4]), float(k[2]), float(k[5]), int(width), int(height))

    @classmethod
    def from_camera_info(cls, info) -> PinholeIntrinsics:
        """From a sensor_msgs/CameraInfo (its K and size), checked against the image size
        (:meth:`check_plausible`): raises ValueError with the reason."""
        intrinsics = cls.from_k(info.k, info.width, info.height)
        intrinsics.check_plausible()
        return intrinsics

    def check_plausible(
        self, min_fov_deg: float = MIN_PLAUSIBLE_FOV_DEG, max_fov_deg: float = MAX_PLAUSIBLE_FOV_DEG
    ) -> None:
        """Raise ValueError unless the principal point lies in the image and each field of view
        is between ``min_fov_deg`` and ``max_fov_deg`` (fx = fy = 1e-9 would put every pixel
        at a right angle to the axis and a grasp 1e10 m away)."""
        if not (0.0 <= self.cx <= self.width and 0.0 <= self.cy <= self.height):
            raise ValueError(
                f"principal point ({self.cx:.4g}, {self.cy:.4g}) outside the "
                f"{self.width}x{self.height} image"
            )
        for axis, f, size in (
            ("horizontal", self.fx, self.width),
            ("vertical", self.fy, self.height),
        ):
            fov = math.degrees(2.0 * math.atan(0.5 * size / f))
            if not min_fov_deg <= fov <= max_fov_deg:
                raise ValueError(
                    f"{axis} field of view {fov:.4g} deg (f = {f:.4g} px for {size} px) is "
                    f"outside [{min_fov_deg:g}, {max_fov_deg:g}] deg"
                )

    @property
    def k(self) -> list[float]:
        """K, row-major (CameraInfo.k)."""
        return [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]

    @property
    def fovy_deg(self) -> float:
        """The vertical FOV these intrinsics give."""
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.fy))

    def backproject(self, u, v, z) -> np.ndarray:
        """Eq. 11: p_gz [u, v, 1]^T = K p_g  ->  p_g in the optical frame (metres)."""
        u, v, z = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (u, v, z)))
        return np.stack([(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z], axis=-1)

    def project(self, p) -> np.ndarray:
        """Points (..., 3) in the optical frame -> pixels (..., 2): eq. 11 forwards."""
        p = np.asarray(p, dtype=float)
        z = p[..., 2]
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], -1)
