"""sim_bridge_node over DDS: topics and their types, bad commands, lockstep, reset."""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import NodeProcess, spin_until, stamp_seconds
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, Imu, JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from quadruped_grasp import names
from quadruped_grasp.ros.image_conversion import depth_to_metres, image_to_numpy
from quadruped_grasp.ros.qos import LATCHED, MARKERS
from sim_bridge.urdf_export import DEFAULT_URDF

pytestmark = pytest.mark.ros

SMALL_CAMERA = ["-p", "camera_width:=160", "-p", "camera_height:=120"]


@pytest.fixture
def probe(rclpy_context):
    node = Node("probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()


def start_sim(child_env, tmp_path, *params: str) -> NodeProcess:
    """The bridge in lockstep with a small camera and ``params`` ("name:=value") on top."""
    extra = [arg for assignment in params for arg in ("-p", assignment)]
    return NodeProcess(
        "sim_bridge.sim_bridge_node",
        ["-p", "mode:=lockstep", *SMALL_CAMERA, *extra],
        child_env,
        tmp_path / "sim.log",
    )


def test_publishes_state_clock_camera_and_ground_truth(probe, child_env, tmp_path):
    """The probe stands in for the leg controller in lockstep and answers the states only once
    every subscription has matched, so the simulation waits for it: the frames it checks are
    the first ones, taken before the uncontrolled robot sinks (not whatever discovery left)."""
    node, executor = probe
    got: dict[str, list] = {
        k: [] for k in ("js", "clock", "color", "depth", "info", "markers", "urdf", "imu")
    }
    subs = [
        node.create_subscription(JointState, names.JOINT_STATES, got["js"].append, 10),
        node.create_subscription(Clock, names.CLOCK, got["clock"].append, 10),
        node.create_subscription(
            Image, names.COLOR_IMAGE, got["color"].append, qos_profile_sensor_data
        ),
        node.create_subscription(
            Image, names.DEPTH_IMAGE, got["depth"].append, qos_profile_sensor_data
        ),
        node.create_subscription(
            CameraInfo, names.COLOR_CAMERA_INFO, got["info"].append, qos_profile_sensor_data
        ),
        node.create_subscription(MarkerArray, names.SIM_MARKERS, got["markers"].append, MARKERS),
        node.create_subscription(String, names.ROBOT_DESCRIPTION, got["urdf"].append, LATCHED),
        node.create_subscription(Imu, names.IMU, got["imu"].append, qos_profile_sensor_data),
    ]
    answer = node.create_publisher(JointState, names.LEG_COMMANDS, 10)
    answered: set[float] = set()

    def answer_the_newest_state() -> None:
        if not got["js"] or not all(s.get_publisher_count() for s in subs):
            return
        state = got["js"][-1]
        if stamp_seconds(state.header.stamp) not in answered:
            answered.add(stamp_seconds(state.header.stamp))
            command = JointState(name=list(names.LEG_JOINTS), effort=[0.0] * 12)
            command.header.stamp = state.header.stamp
            answer.publish(command)

    def enough() -> bool:
        answer_the_newest_state()
        return all(len(v) >= (1 if k == "urdf" else 3) for k, v in got.items())

    sim = start_sim(child_env, tmp_path, "lockstep_controllers:=['leg_controller']")
    try:
        assert spin_until(node, executor, enough, 30), {k: len(v) for k, v in got.items()}
    finally:
        assert sim.stop() == 0, sim.output()
    js = got["js"][-1]
    assert tuple(js.name) == names.ALL_JOINTS
    assert len(js.position) == len(js.velocity) == len(js.effort) == len(names.ALL_JOINTS)
    assert stamp_seconds(got["clock"][-1].clock) > 0.0
    # an early frame: without controllers the robot sinks to the ground afterwards
    color, depth, info = got["color"][0], got["depth"][0], got["info"][0]
    assert stamp_seconds(color.header.stamp) <= 0.2, "the simulation ran on without the probe"
    assert color.encoding == "rgb8" and depth.encoding == "16UC1"
    assert image_to_numpy(color).shape == (120, 160, 3)
    assert np.nanmax(depth_to_metres(depth)) > 0.3
    # realsense-ros's: the aligned depth and both CameraInfos in the colour's optical frame
    assert color.header.frame_id == depth.header.frame_id == names.CAMERA_OPTICAL_FRAME
    assert info.header.frame_id == names.CAMERA_OPTICAL_FRAME
    stamps = {stamp_seconds(m.header.stamp) for m in got["info"]}
    color_stamps = [stamp_seconds(m.header.stamp) for m in got["color"]]
    # every image has its CameraInfo with the same stamp (the newest may still be in flight)
    assert sum(t in stamps for t in color_stamps) >= len(color_stamps) - 1
    assert (info.width, info.height) == (160, 120) and info.k[0] > 0 and info.k[2] == 79.5
    # RViz: the URDF (transient local, so a late RViz gets it) and the scene's markers
    assert got["urdf"][0].data == DEFAULT_URDF.read_text()
    markers = got["markers"][-1].markers
    assert {m.ns for m in markers} == {"robot", "world"}
    assert all(m.header.frame_id == names.BASE_FRAME for m in markers)
    # with every joint state, at base_link; at t = 0 the robot is placed, touching: free fall
    # for that instant (0), then the contacts push up (the specific force points up)
    assert all(m.header.frame_id == names.BASE_FRAME for m in got["imu"])
    assert got["imu"][-1].linear_acceleration.z > 5.0


def test_rejects_and_counts_bad_commands_without_crashing(probe, child_env, tmp_path):
    node, executor = probe
    pub = node.create_publisher(JointState, names.LEG_COMMANDS, 10)
    states: list = []
    node.create_subscription(JointState, names.JOINT_STATES, states.append, 10)
    rejected: dict[str, int] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            for kv in status.values:
                if kv.key.endswith("_rejected_commands"):
                    rejected[kv.key.removesuffix("_rejected_commands")] = int(kv.value)

    node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, on_diagnostics, 10)
    sim = start_sim(child_env, tmp_path, "lockstep_controllers:=['']")
    try:
        assert spin_until(node, executor, lambda: pub.get_subscription_count() > 0, 20)
        assert spin_until(node, executor, lambda: len(states) > 0, 20)
        pub.publish(JointState(effort=[0.0] * 5))
        pub.publish(JointState(effort=[float("nan")] * 12))
        assert spin_until(node, executor, lambda: rejected.get("leg_controller") == 2, 10), rejected
        n = len(states)
        assert spin_until(node, executor, lambda: len(states) > n + 10, 10), "sim stopped"
    finally:
        assert sim.stop() == 0
    assert "5 values, expected 12" in sim.output()
    assert rejected == {"leg_controller": 2, "arm_controller": 0}


def test_lockstep_advances_only_when_the_controllers_answer(probe, child_env, tmp_path):
    node, executor = probe
    pub = node.create_publisher(JointState, names.LEG_COMMANDS, 10)
    stamps: list[float] = []
    answers = {"left": 10}

    def on_state(msg: JointState) -> None:
        stamps.append(stamp_seconds(msg.header.stamp))
        if answers["left"] > 0:
            answers["left"] -= 1
            command = JointState(name=list(names.LEG_JOINTS), effort=[0.0] * 12)
            command.header.stamp = msg.header.stamp  # answers this state
            pub.publish(command)

    node.create_subscription(JointState, names.JOINT_STATES, on_state, 10)
    sim = start_sim(
        child_env,
        tmp_path,
        "lockstep_controllers:=['leg_controller']",
        "lockstep_timeout:=0.3",
        "camera_enabled:=false",
    )
    try:
        assert spin_until(node, executor, lambda: answers["left"] == 0, 20)
        spin_until(node, executor, lambda: False, 1.5)  # no more answers: time must stand still
    finally:
        assert sim.stop() == 0
    assert max(stamps) == pytest.approx(10 * 0.005)
    assert stamps.count(max(stamps)) >= 2, "the unanswered state is published again"
    assert "no answer from ['leg_controller']" in sim.output()


def test_reset_service_restarts_time_and_pose(probe, child_env, tmp_path):
    node, executor = probe
    stamps: list[float] = []
    node.create_subscription(
        JointState, names.JOINT_STATES, lambda m: stamps.append(stamp_seconds(m.header.stamp)), 10
    )
    client = node.create_client(Trigger, names.SIM_RESET)
    sim = start_sim(child_env, tmp_path, "lockstep_controllers:=['']")
    try:
        assert spin_until(node, executor, lambda: stamps and stamps[-1] > 0.5, 30)
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(Trigger.Request())
        assert spin_until(node, executor, future.done, 10)
        assert future.result().success
        n = len(stamps)
        assert spin_until(node, executor, lambda: len(stamps) > n + 2, 10)
    finally:
        assert sim.stop() == 0
    assert min(stamps[n - 1 :]) < 0.1, "time restarts after /sim/reset"


def test_the_camera_publishes_the_pre_4x_names_through_the_documented_remap(
    probe, child_env, tmp_path
):
    """realsense-ros 4.x's names by default; ``names.legacy_camera_remaps()`` (the block in
    docs/running.md, test_gdc_realsense) moves all four camera topics to the old names."""
    node, executor = probe
    legacy = [rule.split(":=")[1] for rule in names.legacy_camera_remaps()[1::2]]
    got: dict[str, list] = {topic: [] for topic in legacy}
    for topic in legacy:
        msg_type = CameraInfo if topic.endswith("camera_info") else Image
        node.create_subscription(msg_type, topic, got[topic].append, qos_profile_sensor_data)
    new_names = [
        node.create_subscription(Image, topic, lambda m: None, qos_profile_sensor_data)
        for topic in (names.COLOR_IMAGE, names.DEPTH_IMAGE)
    ]
    sim = NodeProcess(
        "sim_bridge.sim_bridge_node",
        ["-p", "mode:=lockstep", *SMALL_CAMERA, "-p", "lockstep_controllers:=['']"]
        + names.legacy_camera_remaps(),
        child_env,
        tmp_path / "sim.log",
    )
    try:
        assert spin_until(node, executor, lambda: all(got.values()), 60), sim.output()
        assert all(s.get_publisher_count() == 0 for s in new_names)
    finally:
        assert sim.stop() == 0, sim.output()
    assert {m.header.frame_id for v in got.values() for m in v} == {names.CAMERA_OPTICAL_FRAME}


def test_lockstep_perception_waits_for_each_frame_to_be_processed(probe, child_env, tmp_path):
    """With lockstep_perception the bridge does not step past a camera frame until
    /gdc/frame_done reports that frame's stamp; a silent perception node is waited for only
    perception_timeout (then counted on /diagnostics and not waited for until it answers)."""
    from std_msgs.msg import Header

    from quadruped_grasp.ros.qos import CAMERA_RELIABLE, RELIABLE

    node, executor = probe
    frames: list[Image] = []
    diags: list[DiagnosticArray] = []
    node.create_subscription(Image, names.COLOR_IMAGE, frames.append, CAMERA_RELIABLE)
    node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, diags.append, 10)
    done = node.create_publisher(Header, names.GDC_FRAME_DONE, RELIABLE)
    sim = start_sim(
        child_env,
        tmp_path,
        "lockstep_controllers:=['']",
        "lockstep_perception:=true",
        "perception_timeout:=3.0",
        "camera_rate_hz:=10.0",
    )

    def stalled() -> bool:  # no new frame for 0.7 s
        n = len(frames)
        spin_until(node, executor, lambda: False, 0.7)
        return len(frames) == n

    def timeouts() -> int:  # the latest report
        values = [
            int(kv.value)
            for d in diags
            for st in d.status
            for kv in st.values
            if kv.key == "perception_timeouts"
        ]
        return values[-1] if values else 0

    try:
        # nobody answered the first frame (this probe may even have missed it): after
        # perception_timeout the bridge runs on without waiting, and counts it
        assert spin_until(node, executor, lambda: len(frames) >= 3, 60), sim.output()
        assert spin_until(node, executor, lambda: timeouts() >= 1, 10)
        # an answer makes the bridge wait again, from its next frame on
        done.publish(Header(stamp=frames[-1].header.stamp))
        spin_until(node, executor, lambda: False, 0.7)
        assert stalled(), "the bridge must wait at the frame after the answer"
        for _ in range(3):  # each answer releases exactly one camera period (0.1 s)
            n, last = len(frames), stamp_seconds(frames[-1].header.stamp)
            done.publish(Header(stamp=frames[-1].header.stamp))
            assert spin_until(node, executor, lambda n=n: len(frames) > n, 10)
            assert stalled() and len(frames) == n + 1
            assert stamp_seconds(frames[-1].header.stamp) == pytest.approx(last + 0.1)
        # silence again: after perception_timeout the bridge runs on and counts a timeout
        before = timeouts()
        assert spin_until(node, executor, lambda: timeouts() > before, 15)
        n = len(frames)
        assert spin_until(node, executor, lambda: len(frames) >= n + 5, 30)
    finally:
        assert sim.stop() == 0, sim.output()


def test_fault_injection_drops_frames_and_hides_the_target(probe, child_env, tmp_path):
    node, executor = probe
    frames: list[Image] = []
    node.create_subscription(Image, names.DEPTH_IMAGE, frames.append, qos_profile_sensor_data)
    sim = start_sim(
        child_env,
        tmp_path,
        "lockstep_controllers:=['']",
        "camera_drop_rate:=0.5",
        "camera_rate_hz:=20.0",
        "hide_target_interval:=[0.3, 100.0]",  # parses
    )
    try:
        assert spin_until(node, executor, lambda: len(frames) >= 12, 60), sim.output()
    finally:
        assert sim.stop() == 0, sim.output()
    stamps = np.array([stamp_seconds(f.header.stamp) for f in frames])
    periods = np.round(np.diff(stamps) / 0.05).astype(int)
    assert periods.min() >= 1 and (periods > 1).sum() >= 2  # gaps where frames were dropped
    assert len(frames) < 0.8 * (stamps[-1] - stamps[0]) / 0.05


def test_a_command_from_before_a_reset_is_not_applied(probe, child_env, tmp_path):
    """Attack case 5: a command answering a pre-reset state (stamp 40 s, time now 0) was applied
    and then every newer command was ignored as older than it: the drives held for 40 s."""
    node, executor = probe
    pub = node.create_publisher(JointState, names.LEG_COMMANDS, 10)
    stamps: list[float] = []
    diag: dict[str, str] = {}

    def on_state(msg: JointState) -> None:
        stamps.append(stamp_seconds(msg.header.stamp))
        command = JointState(name=list(names.LEG_JOINTS), effort=[0.0] * 12)
        command.header.stamp = msg.header.stamp
        pub.publish(command)

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("sim_bridge"):
                diag.update({kv.key: kv.value for kv in st.values})

    node.create_subscription(JointState, names.JOINT_STATES, on_state, 10)
    node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, on_diag, 10)
    client = node.create_client(Trigger, names.SIM_RESET)
    sim = start_sim(
        child_env,
        tmp_path,
        "lockstep_controllers:=['leg_controller']",
        "camera_enabled:=false",
    )
    try:
        assert spin_until(node, executor, lambda: stamps and stamps[-1] > 0.5, 30)
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(Trigger.Request())
        assert spin_until(node, executor, future.done, 10)
        before_reset = len(stamps)
        old = JointState(name=list(names.LEG_JOINTS), effort=[1.0] * 12)
        old.header.stamp.sec = 40  # answers a state of the old timeline
        pub.publish(old)

        def new_timeline() -> list[float]:
            """The states published since the reset (the first below 0.3 s starts them)."""
            after = stamps[before_reset:]
            start = next((i for i, s in enumerate(after) if s < 0.3), len(after))
            return after[start:]

        assert spin_until(
            node, executor, lambda: int(diag.get("leg_controller_stale_timeline_commands", 0)), 10
        )
        # time goes on after the stale command: newer commands are still applied (diagnostics come
        # once a wall second, so the sim may be far along by then; the states say how it got there)
        assert spin_until(node, executor, lambda: any(s > 0.3 for s in new_timeline()), 10)
    finally:
        assert sim.stop() == 0
    steps = np.diff(new_timeline())
    assert steps.min() > 0 and steps.max() < 0.5, steps  # one timeline, no jump towards 40 s
    assert diag["leg_controller_out_of_order_commands"] == "0"
