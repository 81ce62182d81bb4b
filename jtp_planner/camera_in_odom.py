"""gdc's detections placed in the odometry frame, and back (issue 33): what the bag memory
(:mod:`jtp_planner.targets`) needs from the robot's state. ROS-free.

A detection comes in the image's optical frame at the frame's stamp. Its place in odom is
odom_T_base (the legs' odometry nearest that stamp) x base_T_optical (eq. 12's FK of the arm
joints at that stamp, interpolated from the recent joint states, then the URDF's fixed joints
down to the optical frame, as gdc places its grasps). The same camera pose says which
remembered bags the frame should have shown (:meth:`CameraInOdom.in_view`: in the image with a
margin and inside the depth range). The chosen bag goes to gdc in arm_base_link as the robot
stands now (:meth:`CameraInOdom.to_arm_base`).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pinocchio as pin

from jtp_planner.targets import RobotPose
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics, camera_fovy_deg
from quadruped_grasp.camera_frames import ImageFrames, UnknownFrame
from quadruped_grasp.grasp_pose import heading
from quadruped_grasp.joint_history import JointHistory
from quadruped_grasp.robot_model import NOMINAL_TORSO_HEIGHT, RobotModel

HISTORY_S = 2.0  # s of joint states and odometry kept to place a frame at its own stamp
MAX_GAP_S = 0.2  # s: a frame farther than this from every sample is not placed
# m of depth: beyond it a bag in view may go undetected (a 0.25 m bag spans about 25 px of the
# detector's 320 px input at 2.2 m); MuJoCo clear seed 7 lost bags seen 2.2 m away this way
DETECT_RANGE_M = 1.8


class CameraInOdom:
    def __init__(
        self,
        robot: RobotModel | None = None,
        intrinsics: PinholeIntrinsics | None = None,
        depth_range: tuple[float, float] = (0.4, 3.0),
        border_px: float = 20.0,
        detect_range: float = DETECT_RANGE_M,
    ):
        """``intrinsics``: the image the detections come from (default: the description's
        wrist camera at 640 x 480); ``depth_range`` and ``border_px``: where a bag counts as
        in view (a bag at the image's edge or beyond the depth range may go undetected), and
        the depths a detection is remembered from (nearer than 0.4 m: the bag in the jaw, 0.2
        to 0.3 m from the camera, which would read as one more bag on the floor).
        ``detect_range``: the farthest depth at which a bag in view counts as one the frame
        should show (a miss when it does not): farther, a bag is remembered when it is found
        but the detector may not find it (25 px or less in its 320 px input)."""
        self.robot = robot or RobotModel()
        self.frames = ImageFrames.for_robot(self.robot)
        self.intrinsics = intrinsics or PinholeIntrinsics.from_vertical_fov(
            camera_fovy_deg(), 640, 480
        )
        self.depth_range, self.border_px = depth_range, border_px
        self.detect_range = detect_range
        self.joints = JointHistory(horizon_s=HISTORY_S)
        self._odom_stamps: list[float] = []
        self._odom: list[pin.SE3] = []
        q0 = self.robot.neutral()
        self.base_T_arm_base = self.robot.relative_pose(q0, names.BASE_FRAME, names.ARM_BASE_FRAME)

    # --- inputs ---------------------------------------------------------------------------
    def add_joints(self, stamp: float, joint_names: Sequence[str], positions) -> None:
        self.joints.add(stamp, joint_names, positions)

    def add_odom(self, stamp: float, position: Sequence[float], quat_xyzw: Sequence[float]):
        """The base's pose in odom (nav_msgs/Odometry's pose); a non-finite one is ignored,
        an older stamp than the newest clears the history (time went back: a reset)."""
        q = np.asarray(quat_xyzw, dtype=float)
        p = np.asarray(position, dtype=float)
        norm = float(np.linalg.norm(q))
        if not (np.all(np.isfinite(p)) and math.isfinite(norm) and norm > 1e-9):
            return
        if self._odom_stamps and stamp < self._odom_stamps[-1]:
            self._odom_stamps, self._odom = [], []
        x, y, z, w = q / norm
        self._odom_stamps.append(stamp)
        self._odom.append(pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), p))
        cut = bisect.bisect_left(self._odom_stamps, stamp - HISTORY_S)
        if cut:
            del self._odom_stamps[:cut], self._odom[:cut]

    @property
    def newest_odom_stamp(self) -> float | None:
        return self._odom_stamps[-1] if self._odom_stamps else None

    # --- poses ----------------------------------------------------------------------------
    def odom_T_base(self, stamp: float | None = None) -> pin.SE3 | None:
        """The odometry sample nearest ``stamp`` (None: the newest), or None beyond MAX_GAP_S."""
        if not self._odom:
            return None
        if stamp is None:
            return self._odom[-1]
        i = bisect.bisect_left(self._odom_stamps, stamp)
        near = [j for j in (i - 1, i) if 0 <= j < len(self._odom)]
        j = min(near, key=lambda k: abs(self._odom_stamps[k] - stamp))
        return self._odom[j] if abs(self._odom_stamps[j] - stamp) <= MAX_GAP_S else None

    def robot_pose(self) -> RobotPose | None:
        """The base's newest pose in odom, horizontal."""
        pose = self.odom_T_base()
        if pose is None:
            return None
        return RobotPose(
            float(pose.translation[0]), float(pose.translation[1]), heading(pose.rotation)
        )

    def odom_T_optical(self, stamp: float, frame_id: str) -> pin.SE3 | None:
        """The image's optical frame in odom at ``stamp``, or None (no odometry or joint
        state near it, an unknown frame)."""
        odom = self.odom_T_base(stamp)
        at = self.joints.at(stamp)
        if odom is None or at is None or at[1] > MAX_GAP_S:
            return None
        joints: Mapping[str, float] = at[0]
        if any(j not in joints for j in names.ARM_JOINTS):
            return None
        try:
            mount = self.frames.mount(frame_id)
        except UnknownFrame:
            return None
        q = self.robot.q_from_joints(joints)
        return (
            odom
            * self.robot.relative_pose(q, names.BASE_FRAME, mount.parent)
            * (mount.parent_T_frame)
        )

    def place(self, odom_T_opt: pin.SE3, points_optical) -> list[np.ndarray]:
        """The points of the optical frame within ``depth_range``, in odom."""
        near, far = self.depth_range
        points = [np.asarray(p, dtype=float) for p in points_optical]
        return [np.asarray(odom_T_opt.act(p)) for p in points if near <= p[2] <= far]

    def in_view(self, odom_T_opt: pin.SE3) -> Callable[[np.ndarray], bool]:
        """Whether a point of odom lies where the frame taken from ``odom_T_opt`` shows it,
        near enough (``detect_range``) for the detector to find a bag there."""
        inverse, k = odom_T_opt.inverse(), self.intrinsics
        near, far = self.depth_range[0], min(self.depth_range[1], self.detect_range)

        def visible(point_odom: np.ndarray) -> bool:
            p = inverse.act(np.asarray(point_odom, dtype=float))
            if not near <= p[2] <= far:
                return False
            u, v = k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy
            b = self.border_px
            return bool(b <= u <= k.width - 1 - b and b <= v <= k.height - 1 - b)

        return visible

    def to_arm_base(self, point_odom, above_floor: float | None = None) -> np.ndarray | None:
        """A point of odom in arm_base_link as the robot stands now (None: no odometry yet).
        ``above_floor``: the point's height is that much above the floor under the standing
        robot instead of its odom z: the legs' odometry drifts in height (0.4 m over a
        10-minute MuJoCo clear episode), and a bag on the floor stays on the floor."""
        odom = self.odom_T_base()
        if odom is None:
            return None
        base = np.asarray(odom.inverse().act(np.asarray(point_odom, dtype=float)))
        if above_floor is not None:
            base[2] = -NOMINAL_TORSO_HEIGHT + above_floor
        return np.asarray(self.base_T_arm_base.inverse().act(base))
