"""gdc_node over DDS: sim frames in, grasp poses out (JTP's type); bad input is counted."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PolygonStamped, PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import active, lockstep_graph_on_own_domain, spin_until, stamp_seconds
from sensor_msgs.msg import CameraInfo, Image, JointState, RegionOfInterest
from std_msgs.msg import String

from des_lgcnn_grasp.gdc_node import GdcNode
from des_lgcnn_grasp.runtime.pipeline import GdcRejected
from grasp_eval.graph import stop_graph
from quadruped_grasp import names
from quadruped_grasp.camera import PinholeIntrinsics
from quadruped_grasp.ros.camera_info import camera_info_msg
from quadruped_grasp.ros.image_conversion import numpy_to_image
from quadruped_grasp.standing import standing_joint_positions

pytestmark = pytest.mark.ros


def test_sim_frames_give_grasp_poses_that_a_jtp_subscriber_receives(tmp_path):
    graph, context = lockstep_graph_on_own_domain(
        ["sim_bridge:scenario:=static", "sim_bridge:seed:=2"],
        tmp_path,
        nodes=("sim_bridge", "leg_controller", "arm_controller", "gdc"),
    )
    node = Node("jtp_stand_in", context=context)
    got: dict[str, list] = {"pose": [], "rect": [], "roi": [], "image_stamps": []}
    node.create_subscription(PoseStamped, names.GDC_GRASP_POSE, got["pose"].append, 10)
    node.create_subscription(PolygonStamped, names.GDC_GRASP_RECT, got["rect"].append, 10)
    node.create_subscription(RegionOfInterest, names.GDC_DETECTION, got["roi"].append, 10)
    for msg_type, topic in ((Image, names.COLOR_IMAGE), (CameraInfo, names.COLOR_CAMERA_INFO)):
        # best effort: under load a 1 MB image may be dropped here, its small CameraInfo rarely
        node.create_subscription(
            msg_type,
            topic,
            lambda m: got["image_stamps"].append(stamp_seconds(m.header.stamp)),
            qos_profile_sensor_data,
        )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:

        def enough() -> bool:
            # 3 poses, the newest from a frame this probe saw: the first poses can come before
            # the probe's (best-effort) image subscriptions are matched, and under load a
            # best-effort message can be lost, so wait for one whose frame is here
            return len(got["pose"]) >= 3 and any(
                abs(stamp_seconds(got["pose"][-1].header.stamp) - t) < 1e-9
                for t in got["image_stamps"]
            )

        ok = spin_until(node, executor, enough, 120)
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        assert stop_graph(graph) == 0
    assert ok, (tmp_path / "gdc.log").read_text()[-3000:]
    pose = got["pose"][-1]
    assert pose.header.frame_id == names.ARM_BASE_FRAME
    assert stamp_seconds(pose.header.stamp) in got["image_stamps"], "stamp = the source image's"
    p = pose.pose.position
    assert 0.4 < p.x < 1.2 and abs(p.y) < 0.5 and -0.6 < p.z < 0.0, "in front of and below the arm"
    assert len(got["rect"][-1].polygon.points) == 4 and got["roi"][-1].width > 0


@pytest.fixture
def gdc(rclpy_context):
    node = active(GdcNode(context=rclpy_context))
    probe = Node("probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    executor.add_node(probe)
    pubs = {
        "color": probe.create_publisher(Image, names.COLOR_IMAGE, qos_profile_sensor_data),
        "depth": probe.create_publisher(Image, names.DEPTH_IMAGE, qos_profile_sensor_data),
        "info": probe.create_publisher(
            CameraInfo, names.COLOR_CAMERA_INFO, qos_profile_sensor_data
        ),
        "js": probe.create_publisher(JointState, names.JOINT_STATES, 10),
    }
    poses: list = []
    probe.create_subscription(PoseStamped, names.GDC_GRASP_POSE, poses.append, 10)
    assert spin_until(probe, executor, lambda: pubs["color"].get_subscription_count() > 0, 10)
    yield node, probe, executor, pubs, poses
    executor.shutdown()
    node.destroy_node()
    probe.destroy_node()


def _frame(
    gdc,
    rgb,
    depth,
    info_size=(64, 48),
    color_encoding="rgb8",
    joints=True,
    t=1.0,
    frame_ids=(names.CAMERA_OPTICAL_FRAME,) * 3,
):
    node, probe, executor, pubs, _ = gdc
    stamp = rclpy.time.Time(seconds=t).to_msg()
    if joints:
        js = JointState()
        js.header.stamp = stamp
        pose = standing_joint_positions()
        js.name, js.position = list(pose), list(pose.values())
        pubs["js"].publish(js)
        assert spin_until(probe, executor, lambda: node.controller.has_joint_state, 10)
    color_frame, depth_frame, info_frame = frame_ids
    color = numpy_to_image(rgb, color_encoding, frame_id=color_frame, stamp=stamp)
    enc = "32FC1" if depth.dtype == np.float32 else "16UC1"
    pubs["depth"].publish(numpy_to_image(depth, enc, frame_id=depth_frame, stamp=stamp))
    info = camera_info_msg(PinholeIntrinsics(50.0, 50.0, 31.5, 23.5, *info_size))
    info.header.stamp = stamp
    info.header.frame_id = info_frame
    pubs["info"].publish(info)
    pubs["color"].publish(color)


@pytest.mark.parametrize(
    "case, reason",
    [
        ("no_joint_state", "no_joint_state"),
        ("size_mismatch", "size_mismatch"),
        ("bad_encoding", "bad_image"),
        ("no_depth", "no_depth"),
        ("no_target", "no_target"),
        ("unknown_frame", "unknown_frame"),
        ("frame_mismatch", "frame_mismatch"),
    ],
)
def test_bad_frames_are_counted_by_reason_and_nothing_is_published(gdc, case, reason):
    node, probe, executor, pubs, poses = gdc
    rgb = np.full((48, 64, 3), 90, np.uint8)
    depth = np.full((48, 64), 0.8, np.float32)
    kwargs = {}
    if case == "no_joint_state":
        kwargs["joints"] = False
    elif case == "size_mismatch":
        kwargs["info_size"] = (80, 60)
    elif case == "bad_encoding":
        rgb = rgb[:, :, 0].astype(np.uint16)
        kwargs["color_encoding"] = "mono16"
    elif case == "no_depth":
        depth = np.full((48, 64), np.nan, np.float32)
    elif case == "unknown_frame":
        kwargs["frame_ids"] = ("camera_link",) * 3  # a body frame, not an optical one
    elif case == "frame_mismatch":  # unaligned depth (depth/image_rect_raw) given as aligned
        colour = names.CAMERA_OPTICAL_FRAME
        kwargs["frame_ids"] = (colour, names.DEPTH_OPTICAL_FRAME, colour)
    _frame(gdc, rgb, depth, **kwargs)
    assert spin_until(probe, executor, lambda: node.controller.counters.get(reason, 0) == 1, 10), (
        node.controller.counters
    )
    assert poses == []
    assert node.controller.counters["frames"] == 1


def test_a_late_frame_is_placed_with_the_arm_pose_of_its_own_stamp(gdc):
    """The arm moved after the picture was taken (a late frame): the pipeline gets the joints
    at the frame's stamp, not the newest ones; a frame far from any joint state is rejected."""
    node, probe, executor, pubs, _ = gdc
    seen: list[dict] = []

    def capture(rgb, depth, intrinsics, joints, target_type, frame_id, selection=None):
        seen.append(dict(joints))
        raise GdcRejected("no_target", "captured")

    node.controller.pipeline.find = capture
    pose = standing_joint_positions()
    for t, j1 in ((1.0, 0.0), (1.2, 0.4)):  # joint1 moves 0.4 rad between 1.0 and 1.2 s
        js = JointState()
        js.header.stamp = rclpy.time.Time(seconds=t).to_msg()
        js.name = list(pose)
        js.position = [j1 if n == names.ARM_JOINTS[0] else v for n, v in pose.items()]
        pubs["js"].publish(js)
    assert spin_until(probe, executor, lambda: len(node.controller.history) == 2, 10)
    rgb = np.full((48, 64, 3), 90, np.uint8)
    depth = np.full((48, 64), 0.8, np.float32)
    _frame(gdc, rgb, depth, joints=False, t=1.05)
    assert spin_until(probe, executor, lambda: len(seen) == 1, 10), node.controller.counters
    assert seen[0][names.ARM_JOINTS[0]] == pytest.approx(0.1)  # at 1.05 s, not 0.4 (newest)
    _frame(gdc, rgb, depth, joints=False, t=3.0)  # 1.8 s after the newest joint state
    assert spin_until(
        probe, executor, lambda: node.controller.counters.get("no_joint_state", 0) == 1, 10
    )
    assert len(seen) == 1


def _state(node_pubs, t, names_, positions):
    js = JointState()
    js.header.stamp = rclpy.time.Time(seconds=t).to_msg()
    js.name, js.position = list(names_), list(positions)
    node_pubs["js"].publish(js)


def test_bad_joint_states_are_rejected_before_the_history_and_a_reset_clears_it(gdc):
    """Attack cases 1, 5 and 8: a duplicated name, an empty state or a NaN never reaches the
    joint history; an old stamp is ignored; time going back for good clears it."""
    node, probe, executor, pubs, _ = gdc
    pose = standing_joint_positions()
    jn, jp = list(pose), list(pose.values())
    _state(pubs, 5.0, jn, jp)
    assert spin_until(probe, executor, lambda: len(node.controller.history) == 1, 10)
    nan = list(jp)
    nan[jn.index("arm_joint_2")] = float("nan")
    _state(pubs, 5.1, [*jn, "arm_joint_2"], [*jp, 1.5])
    _state(pubs, 5.1, [], [])
    _state(pubs, 5.1, jn, nan)
    assert spin_until(
        probe, executor, lambda: node.controller.counters["rejected_joint_states"] == 3, 10
    )
    assert len(node.controller.history) == 1 and node.controller.history.latest[1][
        "arm_joint_2"
    ] == pytest.approx(pose["arm_joint_2"])
    _state(pubs, 1.0, jn, jp)  # one old stamp: ignored
    assert spin_until(
        probe, executor, lambda: node.controller.counters["old_joint_states"] == 1, 10
    )
    assert node.controller.history.latest[0] == pytest.approx(5.0)
    node.controller.last_grasp_point = np.zeros(3)
    for t in (1.01, 1.02):  # the second and third old stamps in a row: a reset
        _state(pubs, t, jn, jp)
    assert spin_until(probe, executor, lambda: node.controller.counters["time_resets"] == 1, 10)
    assert (
        node.controller.history.latest[0] == pytest.approx(1.02)
        and node.controller.last_grasp_point is None
    )


def test_target_types_are_bounded_to_the_detector_classes(gdc):
    node, probe, executor, _, _ = gdc
    pub = probe.create_publisher(String, names.GDC_TARGET_TYPE, 10)
    assert spin_until(probe, executor, lambda: pub.get_subscription_count() > 0, 10)
    pub.publish(String(data="x" * 1_000_000))  # the attack's 1 MB string
    pub.publish(String(data="banana"))
    assert spin_until(
        probe, executor, lambda: node.controller.counters["rejected_target_types"] == 2, 10
    )
    assert node.controller.target_type == "supply_bag"
    other = next(c for c in node.controller.classes if c != "supply_bag")
    pub.publish(String(data=other))
    assert spin_until(probe, executor, lambda: node.controller.target_type == other, 10)


def test_the_lifecycle_loads_the_models_on_configure_and_reads_the_camera_only_while_active(
    rclpy_context,
):
    """Unconfigured: no models, no outputs, no inputs; configure: the ONNX sessions and the
    outputs (frame_done is offered), still no camera input, so a lockstep simulator waiting for
    perception does not start; activate: the camera read; deactivate: no input again; cleanup:
    the models released. A model that cannot be read fails configure with the reason, and the
    node stays unconfigured."""
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    gdc = GdcNode(context=rclpy_context)
    probe = Node("probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (gdc, probe):
        executor.add_node(n)
    color = probe.create_publisher(Image, names.COLOR_IMAGE, qos_profile_sensor_data)

    def wiring(subs: int, done: int) -> bool:
        return spin_until(
            probe,
            executor,
            lambda: (
                color.get_subscription_count() == subs
                and probe.count_publishers(names.GDC_FRAME_DONE) == done
            ),
            15,  # discovery under load: two test workers share two cores
        )

    broken = GdcNode(
        context=rclpy_context,
        parameter_overrides=[Parameter("grasp_model", value="/nonexistent/grasp.onnx")],
    )
    try:
        assert gdc.lifecycle_state == "unconfigured" and gdc.controller is None
        assert wiring(0, 0)
        assert gdc.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert gdc.controller is not None and gdc.models
        assert wiring(0, 1), "configured, not reading the camera"
        assert gdc.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert wiring(1, 1)
        assert gdc.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert wiring(0, 1)
        assert gdc.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert gdc.controller is None and wiring(0, 0)
        assert gdc.faults.total == 0

        assert broken.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert broken.lifecycle_state == "unconfigured" and broken.controller is None
        assert broken.faults.total == 0  # a refusal with its reason, not a fault
    finally:
        executor.shutdown()
        broken.destroy_node()
        gdc.destroy_node()
        probe.destroy_node()
