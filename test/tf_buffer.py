"""A small tf2 listener in Python (tf2_ros is not built here): the newest transform of each
child frame from tf and tf_static, and a lookup over them (quadruped_grasp.urdf_tree.lookup)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from tf2_msgs.msg import TFMessage

from quadruped_grasp import names
from quadruped_grasp.frames import matrix_from_quaternion_xyzw
from quadruped_grasp.ros.qos import TF_QOS, TF_STATIC_QOS
from quadruped_grasp.ros.stamps import stamp_seconds
from quadruped_grasp.urdf_tree import Transform, lookup


class TfBuffer:
    def __init__(self, node):
        self.edges: dict[str, Transform] = {}
        self.stamps: dict[str, float] = {}  # child frame -> stamp of its newest transform
        self.static: set[str] = set()
        node.create_subscription(TFMessage, names.TF, self._on_tf, TF_QOS)
        node.create_subscription(TFMessage, names.TF_STATIC, self._on_static, TF_STATIC_QOS)

    def _store(self, msg: TFMessage) -> list[str]:
        children = []
        for tf in msg.transforms:
            t, r = tf.transform.translation, tf.transform.rotation
            rotation = matrix_from_quaternion_xyzw((r.x, r.y, r.z, r.w))
            pose = pin.SE3(rotation, np.array([t.x, t.y, t.z]))
            self.edges[tf.child_frame_id] = Transform(tf.header.frame_id, tf.child_frame_id, pose)
            self.stamps[tf.child_frame_id] = stamp_seconds(tf.header.stamp)
            children.append(tf.child_frame_id)
        return children

    def _on_tf(self, msg: TFMessage) -> None:
        self._store(msg)

    def _on_static(self, msg: TFMessage) -> None:
        self.static.update(self._store(msg))

    def can_transform(self, target: str, source: str) -> bool:
        try:
            self.lookup(target, source)
        except KeyError:
            return False
        return True

    def lookup(self, target: str, source: str) -> pin.SE3:
        """``source``'s pose in ``target`` from the newest transforms."""
        return lookup(self.edges, target, source)
