"""gdc on a real D435's topics: the messages realsense-ros 4.x publishes with its defaults
(camera_namespace and camera_name ``camera``, ``align_depth.enable:=true``), spelled out here
field by field as the driver fills them, give the grasp pose the simulator's messages give;
the pre-4.x names work through the remap docs/running.md documents."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from ros_helpers import active, spin_until
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header

from des_lgcnn_grasp.gdc_node import GdcNode
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.ros.camera_info import camera_info_msg
from quadruped_grasp.ros.image_conversion import numpy_to_image
from quadruped_grasp.ros.qos import CAMERA_RELIABLE, RELIABLE

pytestmark = pytest.mark.ros

RUNNING_MD = Path(__file__).resolve().parents[1] / "docs" / "running.md"
# What `ros2 topic list` shows for a D435 started with realsense-ros 4.x's defaults and
# align_depth.enable:=true (the topics gdc needs), and the frame all four messages carry.
D435_COLOR = "/camera/camera/color/image_raw"
D435_COLOR_INFO = "/camera/camera/color/camera_info"
D435_DEPTH = "/camera/camera/aligned_depth_to_color/image_raw"
D435_DEPTH_INFO = "/camera/camera/aligned_depth_to_color/camera_info"
D435_FRAME = "camera_color_optical_frame"
# A D435's colour camera at 640 x 480 (f ~ 616 px: 42 deg vertical FOV), its principal point
# 2 px right of and 2 px above the centre; square pixels, as MuJoCo renders.
D435_F_PX, D435_CX, D435_CY = 615.96, 321.5, 237.5
RENDER_W, RENDER_H = 660, 500  # rendered larger, cut to 640 x 480 around that principal point
CROP_X, CROP_Y = int((RENDER_W - 1) / 2 - D435_CX), int((RENDER_H - 1) / 2 - D435_CY)


@pytest.fixture(scope="module")
def d435_view():
    """The static scene (seed 7: the bag in view) through a D435's colour camera: rgb (480,
    640, 3), aligned depth in mm (0 = none), K, and the joint state of that instant."""
    from sim_bridge.scenarios import make_scenario
    from sim_bridge.simulation import SimConfig, Simulation

    fovy = math.degrees(2.0 * math.atan(0.5 * RENDER_H / D435_F_PX))
    sim = Simulation(SimConfig(camera_width=RENDER_W, camera_height=RENDER_H, camera_fov_deg=fovy))
    sim.reset(make_scenario("static", 7).layout)
    frame, state = sim.render_camera(), sim.joint_state()
    sim.close()
    window = np.s_[CROP_Y : CROP_Y + 480, CROP_X : CROP_X + 640]
    k = PinholeIntrinsics(frame.fx, frame.fy, frame.cx - CROP_X, frame.cy - CROP_Y, 640, 480)
    assert (k.cx, k.cy) == (D435_CX, D435_CY)
    rgb = np.ascontiguousarray(frame.rgb[window])
    depth_mm = np.ascontiguousarray(frame.depth_mm()[window])
    return rgb, depth_mm, k, dict(zip(state.names, state.position, strict=True))


def d435_image(array: np.ndarray, encoding: str, stamp) -> Image:
    """sensor_msgs/Image as realsense2_camera fills it: little-endian rows, no padding."""
    msg = Image()
    msg.header.stamp, msg.header.frame_id = stamp, D435_FRAME
    msg.height, msg.width = array.shape[:2]
    msg.encoding, msg.is_bigendian = encoding, 0
    msg.step = array.shape[1] * array.itemsize * (array.shape[2] if array.ndim == 3 else 1)
    msg.data = array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes()
    return msg


def d435_info(k: PinholeIntrinsics, stamp) -> CameraInfo:
    """sensor_msgs/CameraInfo as realsense2_camera fills it for the colour and the aligned
    depth: plumb_bob with zero distortion (the D435's colour stream is rectified), K, R = I, P."""
    msg = CameraInfo()
    msg.header.stamp, msg.header.frame_id = stamp, D435_FRAME
    msg.width, msg.height = k.width, k.height
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0, 0.0, 0.0, 0.0, 0.0]
    msg.k = [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def d435_messages(view, stamp) -> dict[str, object]:
    rgb, depth_mm, k, _ = view
    return {
        D435_COLOR: d435_image(rgb, "rgb8", stamp),
        D435_DEPTH: d435_image(depth_mm, "16UC1", stamp),
        D435_COLOR_INFO: d435_info(k, stamp),
        D435_DEPTH_INFO: d435_info(k, stamp),
    }


def sim_messages(view, stamp, topics=names.CAMERA_TOPICS) -> dict[str, object]:
    """What sim_bridge publishes for the frame (its helpers, its frame), on ``topics``."""
    rgb, depth_mm, k, _ = view
    info = camera_info_msg(k)
    info.header.stamp, info.header.frame_id = stamp, names.CAMERA_OPTICAL_FRAME
    color, color_info, depth, depth_info = topics
    frame = names.CAMERA_OPTICAL_FRAME
    return {
        color: numpy_to_image(rgb, "rgb8", frame_id=frame, stamp=stamp),
        depth: numpy_to_image(depth_mm, "16UC1", frame_id=frame, stamp=stamp),
        color_info: info,
        depth_info: info,
    }


def documented_remaps() -> list[str]:
    """The ``-r FROM:=TO`` rules of docs/running.md's pre-4.x names block, as ROS arguments."""
    block = RUNNING_MD.read_text().split("OLD_CAMERA_NAMES=", 1)[1].split('"')[1]
    rules = re.findall(r"-r (\S+:=\S+)", block)
    return [arg for rule in rules for arg in ("-r", rule)]


def grasp_pose(context, view, messages, ros_args=()) -> PoseStamped:
    """The pose gdc (started with ``ros_args``) publishes for one frame of ``messages``."""
    node = active(
        GdcNode(
            context=context,
            cli_args=["--ros-args", "-p", "image_reliability:=reliable", *ros_args],
        )
    )
    probe = Node("camera_driver", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    poses: list[PoseStamped] = []
    probe.create_subscription(PoseStamped, names.GDC_GRASP_POSE, poses.append, RELIABLE)
    state = probe.create_publisher(JointState, names.JOINT_STATES, RELIABLE)
    camera = {
        topic: probe.create_publisher(type(msg), topic, CAMERA_RELIABLE)
        for topic, msg in messages.items()
    }
    try:
        gdc_inputs = (names.COLOR_IMAGE, names.DEPTH_IMAGE, names.COLOR_CAMERA_INFO)
        assert spin_until(
            probe,
            executor,
            lambda: sum(p.get_subscription_count() for p in camera.values()) == len(gdc_inputs),
            10,
        ), "gdc does not read these topics"
        joints = view[3]
        stamp = next(iter(messages.values())).header.stamp
        state.publish(
            JointState(
                header=Header(stamp=stamp), name=list(joints), position=list(joints.values())
            )
        )
        assert spin_until(probe, executor, lambda: node.controller.has_joint_state, 10)
        for topic, msg in messages.items():
            camera[topic].publish(msg)
        assert spin_until(probe, executor, lambda: len(poses) == 1, 30), node.controller.counters
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
    return poses[0]


def _pose_tuple(msg: PoseStamped) -> tuple[float, ...]:
    p, o = msg.pose.position, msg.pose.orientation
    return (p.x, p.y, p.z, o.x, o.y, o.z, o.w)


def test_a_d435_drivers_frame_gives_the_grasp_pose_of_the_sims_frame(rclpy_context, d435_view):
    stamp = rclpy.time.Time(seconds=1.0).to_msg()
    sim = grasp_pose(rclpy_context, d435_view, sim_messages(d435_view, stamp))
    real = grasp_pose(rclpy_context, d435_view, d435_messages(d435_view, stamp))
    assert real.header.frame_id == names.ARM_BASE_FRAME and real.header.stamp == stamp
    assert _pose_tuple(real) == _pose_tuple(sim)
    x, y, z = _pose_tuple(real)[:3]
    assert 0.4 < x < 1.2 and abs(y) < 0.5 and -0.6 < z < 0.0, "in front of and below the arm"


def test_the_pre_4x_names_work_through_the_documented_remap(rclpy_context, d435_view):
    remaps = documented_remaps()
    assert remaps == names.legacy_camera_remaps()
    legacy = tuple(rule.split(":=")[1] for rule in remaps[1::2])
    assert legacy == (
        "camera/color/image_raw",
        "camera/color/camera_info",
        "camera/aligned_depth_to_color/image_raw",
        "camera/aligned_depth_to_color/camera_info",
    )
    stamp = rclpy.time.Time(seconds=1.0).to_msg()
    old = grasp_pose(rclpy_context, d435_view, sim_messages(d435_view, stamp, legacy), remaps)
    new = grasp_pose(rclpy_context, d435_view, sim_messages(d435_view, stamp))
    assert _pose_tuple(old) == _pose_tuple(new)
