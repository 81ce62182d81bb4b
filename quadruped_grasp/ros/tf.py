"""tf2_msgs/TFMessage from the frames of ``quadruped_grasp.urdf_tree`` (no tf2_ros here: the
publishers write the message tf2's broadcasters would)."""

from __future__ import annotations

from collections.abc import Iterable

import pinocchio as pin
from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage

from quadruped_grasp.frames import quaternion_xyzw_from_matrix
from quadruped_grasp.urdf_tree import Transform


def transform_stamped(parent: str, child: str, pose: pin.SE3, stamp) -> TransformStamped:
    """``child``'s pose in ``parent`` at ``stamp`` (builtin_interfaces/Time)."""
    msg = TransformStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = parent
    msg.child_frame_id = child
    t = msg.transform.translation
    t.x, t.y, t.z = (float(v) for v in pose.translation)
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = (float(v) for v in quaternion_xyzw_from_matrix(pose.rotation))
    return msg


def tf_message(transforms: Iterable[Transform], stamp) -> TFMessage:
    """One TFMessage with every transform, all at ``stamp``."""
    return TFMessage(
        transforms=[transform_stamped(t.parent, t.child, t.pose, stamp) for t in transforms]
    )
