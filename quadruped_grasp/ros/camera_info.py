"""sensor_msgs/CameraInfo of the wrist camera's pinhole model (``quadruped_grasp.camera``; its
``PinholeIntrinsics.from_camera_info`` reads one back)."""

from __future__ import annotations

from sensor_msgs.msg import CameraInfo

from quadruped_grasp.camera import PinholeIntrinsics


def camera_info_msg(intrinsics: PinholeIntrinsics) -> CameraInfo:
    """CameraInfo of an undistorted pinhole camera (header left to the caller)."""
    k = intrinsics
    info = CameraInfo()
    info.width, info.height = int(k.width), int(k.height)
    info.distortion_model = "plumb_bob"
    info.d = [0.0] * 5
    info.k = k.k
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    info.p = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return info
