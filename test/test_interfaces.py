"""The interface packages not on PyPI (issue 32): tf2_msgs, the controllers' part of
control_msgs and gdc's part of vision_msgs (issue 33: Detection3DArray), built from upstream's Jazzy definitions (interfaces/, scripts/build_interfaces.sh)
or taken from a real ROS install. Checked: the sources are upstream's files byte for byte, every
field name and type, the type hashes (RIHS01) against Jazzy's, regenerated from the sources, as
the DDS graph advertises them; a TFMessage over DDS and both actions round trip in-process."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import pytest
from control_msgs.action import FollowJointTrajectory, GripperCommand
from control_msgs.msg import JointTrajectoryControllerState
from tf2_msgs.msg import TFMessage

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
SOURCES = REPO / "interfaces"
INTERFACE_PACKAGES = ("tf2_msgs", "control_msgs", "vision_msgs")

# Upstream's files: git blob ids at ros2/geometry2 tag 0.36.4 (tf2_msgs) and
# ros-controls/control_msgs tag 5.8.0 (control_msgs), ros-perception/vision_msgs tag 4.1.1
# (vision_msgs, Jazzy's), i.e. `git rev-parse TAG:PATH`.
UPSTREAM_BLOBS = {
    "tf2_msgs/msg/TFMessage.msg": "fda1e4d0985406667d26b7b36cbbedc9bb497074",
    "tf2_msgs/msg/TF2Error.msg": "e737b64698facba33e32f9cb934d336c207b20bc",
    "tf2_msgs/srv/FrameGraph.srv": "568d1965fbcb5c24aeba1006958fb7499f1e37fc",
    "tf2_msgs/action/LookupTransform.action": "27d35d4bbb602ab614a87c6be3e90bcd035363c4",
    "control_msgs/action/FollowJointTrajectory.action": "dd0f809f6d9cf6d35fda4250787ef8f059f831c6",
    "control_msgs/action/GripperCommand.action": "171f7d09c5ef75a6df69895324372e387ca463f2",
    "control_msgs/msg/JointTrajectoryControllerState.msg": "afb5c1e11477159f041dbc15aade5a41d6f6da56",
    "control_msgs/msg/JointTolerance.msg": "43767db5478710016304148f50e27f54be965cba",
    "control_msgs/msg/JointComponentTolerance.msg": "9c4541ab51f8589cd3808a0cc5a392eb0db1f5e0",
    "control_msgs/msg/GripperCommand.msg": "bf137a3071fd67c2f52e65a90613f4fed2c148bf",
    "vision_msgs/msg/Detection3DArray.msg": "b3d3011a82e1a2fe7567fc3d21239f86fc92fa0c",
    "vision_msgs/msg/Detection3D.msg": "bed3f72691d260216581c917e5abb8b4c8c0b15c",
    "vision_msgs/msg/ObjectHypothesisWithPose.msg": "bc6c6e8b0ce7c81fb46ca5b990d9bd2d3423859f",
    "vision_msgs/msg/ObjectHypothesis.msg": "e6716e83bfee213144f3fb5846e63e9ea08963d2",
    "vision_msgs/msg/BoundingBox3D.msg": "cb8f49da3c8f2c108a7a11818f57d8c6226c9874",
}

# Slot types as rosidl_generator_py names them, transcribed from the upstream definitions.
JTP, MDOF = "trajectory_msgs/JointTrajectoryPoint", "trajectory_msgs/MultiDOFJointTrajectoryPoint"
GRIPPER_STATE = {
    "position": "double",
    "effort": "double",
    "stalled": "boolean",
    "reached_goal": "boolean",
}
FIELDS = {
    "tf2_msgs/msg/TFMessage": {"transforms": "sequence<geometry_msgs/TransformStamped>"},
    "tf2_msgs/msg/TF2Error": {"error": "uint8", "error_string": "string"},
    "control_msgs/action/FollowJointTrajectory_Goal": {
        "trajectory": "trajectory_msgs/JointTrajectory",
        "multi_dof_trajectory": "trajectory_msgs/MultiDOFJointTrajectory",
        "path_tolerance": "sequence<control_msgs/JointTolerance>",
        "component_path_tolerance": "sequence<control_msgs/JointComponentTolerance>",
        "goal_tolerance": "sequence<control_msgs/JointTolerance>",
        "component_goal_tolerance": "sequence<control_msgs/JointComponentTolerance>",
        "goal_time_tolerance": "builtin_interfaces/Duration",
    },
    "control_msgs/action/FollowJointTrajectory_Result": {
        "error_code": "int32",
        "error_string": "string",
    },
    "control_msgs/action/FollowJointTrajectory_Feedback": {
        "header": "std_msgs/Header",
        "joint_names": "sequence<string>",
        "desired": JTP,
        "actual": JTP,
        "error": JTP,
        "multi_dof_joint_names": "sequence<string>",
        "multi_dof_desired": MDOF,
        "multi_dof_actual": MDOF,
        "multi_dof_error": MDOF,
    },
    "control_msgs/action/GripperCommand_Goal": {"command": "control_msgs/GripperCommand"},
    "control_msgs/action/GripperCommand_Result": GRIPPER_STATE,
    "control_msgs/action/GripperCommand_Feedback": GRIPPER_STATE,
    "control_msgs/msg/GripperCommand": {"position": "double", "max_effort": "double"},
    "control_msgs/msg/JointTolerance": {
        "name": "string",
        "position": "double",
        "velocity": "double",
        "acceleration": "double",
    },
    "control_msgs/msg/JointComponentTolerance": {
        "joint_name": "string",
        "component": "uint16",
        "position": "double",
        "velocity": "double",
        "acceleration": "double",
    },
    "control_msgs/msg/JointTrajectoryControllerState": {
        "header": "std_msgs/Header",
        "joint_names": "sequence<string>",
        "reference": JTP,
        "feedback": JTP,
        "error": JTP,
        "output": JTP,
        "multi_dof_joint_names": "sequence<string>",
        "multi_dof_reference": MDOF,
        "multi_dof_feedback": MDOF,
        "multi_dof_error": MDOF,
        "multi_dof_output": MDOF,
        "speed_scaling_factor": "double",
    },
    "vision_msgs/msg/Detection3DArray": {
        "header": "std_msgs/Header",
        "detections": "sequence<vision_msgs/Detection3D>",
    },
    "vision_msgs/msg/Detection3D": {
        "header": "std_msgs/Header",
        "results": "sequence<vision_msgs/ObjectHypothesisWithPose>",
        "bbox": "vision_msgs/BoundingBox3D",
        "id": "string",
    },
    "vision_msgs/msg/ObjectHypothesisWithPose": {
        "hypothesis": "vision_msgs/ObjectHypothesis",
        "pose": "geometry_msgs/PoseWithCovariance",
    },
    "vision_msgs/msg/ObjectHypothesis": {"class_id": "string", "score": "double"},
    "vision_msgs/msg/BoundingBox3D": {
        "center": "geometry_msgs/Pose",
        "size": "geometry_msgs/Vector3",
    },
}
CONSTANTS = {
    "tf2_msgs/msg/TF2Error": {"NO_ERROR": 0, "LOOKUP_ERROR": 1, "CONNECTIVITY_ERROR": 2,
                              "EXTRAPOLATION_ERROR": 3, "INVALID_ARGUMENT_ERROR": 4,
                              "TIMEOUT_ERROR": 5, "TRANSFORM_ERROR": 6},
    "control_msgs/action/FollowJointTrajectory_Result": {
        "SUCCESSFUL": 0, "INVALID_GOAL": -1, "INVALID_JOINTS": -2, "OLD_HEADER_TIMESTAMP": -3,
        "PATH_TOLERANCE_VIOLATED": -4, "GOAL_TOLERANCE_VIOLATED": -5},
    "control_msgs/msg/JointComponentTolerance": {"X_AXIS": 1, "Y_AXIS": 2, "Z_AXIS": 3,
                                                 "TRANSLATION": 4, "ROTATION": 5},
}  # fmt: skip

# The type hashes (RIHS01). Seen on real Jazzy systems (their `ros2 topic info --verbose`, or
# other ROS 2 clients' golden values): TFMessage, TF2Error, control_msgs/msg/GripperCommand,
# JointTrajectoryControllerState (control_msgs >= 5.3.0, with speed_scaling_factor) and
# vision_msgs/msg/Detection3DArray. The others:
# as rosidl generates them from upstream's unchanged files against Jazzy's wheels (so equal to a
# real install's wherever the definitions and dependencies are the same; regenerated below).
HASHES = {
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "tf2_msgs/msg/TF2Error": "RIHS01_db2485e7d6a0ec75bf087e058ee45df682acc3a621ca7780503d10aac141809a",
    "tf2_msgs/srv/FrameGraph": "RIHS01_0d1fbc6222c018ba5f33822904a2fdd4063705289956d3fdde07cd8c50fe8067",
    "tf2_msgs/action/LookupTransform": "RIHS01_0b8adf6bc0b5958879e3265b41a457e03558fe523890a81252c70eba97a82c5d",
    "control_msgs/msg/GripperCommand": "RIHS01_57eb8f326c9889ca8bb34ead82cc94cc09bf6bc5c3b6c09546dca3a00b589890",
    "control_msgs/msg/JointTrajectoryControllerState": "RIHS01_51d8dd89cc624cbe9daaeeb4d80d6de9b86168ffdc3be41fefc0953e3c26e480",
    "control_msgs/msg/JointTolerance": "RIHS01_c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648",
    "control_msgs/msg/JointComponentTolerance": "RIHS01_739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4",
    "control_msgs/action/FollowJointTrajectory": "RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6",
    "control_msgs/action/FollowJointTrajectory_Goal": "RIHS01_8a9060704b269608f5a340934cc26e66869dd14bdac29e2e7fd9ec8b9882d205",
    "control_msgs/action/FollowJointTrajectory_Result": "RIHS01_8002e99ed2c14c6faa522f2a93c26d744c5982f254f9e98ff9c6f19789bdb220",
    "control_msgs/action/FollowJointTrajectory_Feedback": "RIHS01_3fd0aaecf71725121ae1ff7f01098a5e0da581e672be18a6b2c286cb43d96b49",
    "control_msgs/action/FollowJointTrajectory_FeedbackMessage": "RIHS01_80398fcb9674a79081a9906e2ccf0c804dd7cb15e22e362e606ee87186beab71",
    "control_msgs/action/FollowJointTrajectory_SendGoal": "RIHS01_b13789dddc325a7a962825c45e28c77d37237ec129dd0c34dc5994562938c57f",
    "control_msgs/action/FollowJointTrajectory_GetResult": "RIHS01_e3ceb38e3e1867c8dc0f46014df26e90eb93422f27e9e97f936e07f94be4bc8b",
    "control_msgs/action/GripperCommand": "RIHS01_e17c0e644eccf14bea84a0a93e0977182872c2eb7873ca6694900059b46dbc84",
    "control_msgs/action/GripperCommand_Goal": "RIHS01_607d9f41eb241e1922e90f02125e87ae6bfb78f7f64a71dc92630263d01f8b6d",
    "control_msgs/action/GripperCommand_Result": "RIHS01_bf512d5aa6a0e4fe4d8be22b2ec4a1973c3d250fa1f65e47450322c25c45c0a0",
    "control_msgs/action/GripperCommand_Feedback": "RIHS01_8f7c520077bab528bb9161ee3b83c81eee1f8aecadb8922ce82c79d667a819c4",
    "control_msgs/action/GripperCommand_FeedbackMessage": "RIHS01_392ff03fcd872f9dc2405cbeb2897fcf011ad9998458b6aa85c603b8a49e431d",
    "control_msgs/action/GripperCommand_SendGoal": "RIHS01_6bf8cc4ce80cd499e7dd3258c03c50c3fa6672b469ff8355339ef1df77fcd212",
    "control_msgs/action/GripperCommand_GetResult": "RIHS01_7e60a7606063d4a2728d21badac099e68b734a196ac3ab42d1d4c668eb0bb3cd",
    "vision_msgs/msg/Detection3DArray": "RIHS01_793f5eab9595ac1c0da07873cc859db42eae51f0ee76056db8562515d830e018",
    "vision_msgs/msg/Detection3D": "RIHS01_ddd703be132ab0b69d33121f1bb034132bfbb3b0ac5f9fb1516005ba1c8a265b",
    "vision_msgs/msg/ObjectHypothesisWithPose": "RIHS01_41c12344c0396c48b81df12467c192d99b2a0eb1463c5c37194e4223251c80bc",
    "vision_msgs/msg/ObjectHypothesis": "RIHS01_51da43cec11c01957a64d1e05a24acd18aae7745ec30b74348ad5f6d634f7f90",
    "vision_msgs/msg/BoundingBox3D": "RIHS01_bbb73a65c163d7f9bb29009c7bde9f7faa576bd2d23299c4511d19230dab4698",
}  # fmt: skip


def _class(type_name: str):
    """The Python class of 'pkg/kind/Name' (an action's parts are 'Action_Goal' and so on)."""
    import importlib

    pkg, kind, name = type_name.split("/")
    action, _, part = name.partition("_")
    module = importlib.import_module(f"{pkg}.{kind}")
    return getattr(getattr(module, action), part) if part else getattr(module, name)


def _share(package: str) -> Path:
    """The package's share/ folder: beside the lib/pythonX.Y/site-packages it imports from."""
    module = sys.modules.get(package) or __import__(package)
    return Path(module.__file__).resolve().parents[4] / "share" / package


def _installed_hashes() -> dict[str, str]:
    found: dict[str, str] = {}
    for package in INTERFACE_PACKAGES:
        for path in sorted(_share(package).glob("*/*.json")):
            for entry in json.loads(path.read_text())["type_hashes"]:
                found[entry["type_name"]] = entry["hash_string"]
    return found


def test_the_sources_are_upstreams_files_unchanged():
    shipped = {
        str(p.relative_to(SOURCES)): p
        for p in SOURCES.glob("*/*/*")
        if p.suffix in (".msg", ".srv", ".action")
    }
    assert set(shipped) == set(UPSTREAM_BLOBS)
    for rel, path in shipped.items():
        data = path.read_bytes()
        blob = hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()
        assert blob == UPSTREAM_BLOBS[rel], f"{rel} differs from upstream's"


def test_the_imported_packages_are_these_or_a_real_install():
    for package in INTERFACE_PACKAGES:
        assert (_share(package) / "package.xml").is_file()


@pytest.mark.parametrize("type_name", sorted(FIELDS))
def test_every_field_name_and_type_is_upstreams(type_name):
    cls = _class(type_name)
    assert cls.get_fields_and_field_types() == FIELDS[type_name]
    assert list(cls.__slots__) == ["_" + f for f in FIELDS[type_name]] + ["_check_fields"]
    for name, value in CONSTANTS.get(type_name, {}).items():
        assert getattr(cls, name) == value


def test_the_installed_type_hashes_are_jazzys():
    installed = _installed_hashes()
    assert {k: installed.get(k) for k in HASHES} == HASHES


def test_regenerating_the_hashes_from_the_upstream_sources_gives_the_installed_ones(tmp_path):
    """rosidl's own steps (.msg/.action -> .idl -> type description -> RIHS01) on interfaces/,
    against the dependencies' installed descriptions: the installed hashes are those of these
    files (whichever install provides the packages)."""
    from rosidl_adapter.action import convert_action_to_idl
    from rosidl_adapter.msg import convert_msg_to_idl
    from rosidl_adapter.srv import convert_srv_to_idl
    from rosidl_generator_type_description import generate_type_hash

    convert = {
        ".msg": convert_msg_to_idl,
        ".srv": convert_srv_to_idl,
        ".action": convert_action_to_idl,
    }
    regenerated: dict[str, str] = {}
    for package in INTERFACE_PACKAGES:
        idl_root, out = tmp_path / "idl", tmp_path / "out" / package
        tuples = []
        for rel in sorted(r for r in UPSTREAM_BLOBS if r.startswith(package + "/")):
            source = Path(rel).relative_to(package)
            target = idl_root / package / source.parent
            target.mkdir(parents=True, exist_ok=True)
            convert[source.suffix](SOURCES / package, package, source, target)
            tuples.append(f"{idl_root / package}:{source.with_suffix('.idl')}")
        deps = [
            "action_msgs",
            "builtin_interfaces",
            "geometry_msgs",
            "service_msgs",
            "std_msgs",
            "trajectory_msgs",
            "unique_identifier_msgs",
        ]
        args = tmp_path / f"{package}.json"
        args.write_text(
            json.dumps(
                {
                    "package_name": package,
                    "output_dir": str(out),
                    "idl_tuples": tuples,
                    "include_paths": [f"{d}:{_share(d)}" for d in deps],
                }
            )
        )
        for path in generate_type_hash(str(args)):
            for entry in json.loads(Path(path).read_text())["type_hashes"]:
                regenerated[entry["type_name"]] = entry["hash_string"]
    ours = {k: v for k, v in _installed_hashes().items() if k.split("/")[0] in INTERFACE_PACKAGES}
    assert {k: regenerated.get(k) for k in HASHES} == HASHES
    assert {k: regenerated.get(k) for k in ours} == ours


def _spin_until(executor, done, timeout: float = 10.0) -> None:
    import time

    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert done(), "timed out"


def _advertised_hash(node, topic: str, publishers: bool = True) -> str:
    infos = (
        node.get_publishers_info_by_topic if publishers else node.get_subscriptions_info_by_topic
    )(topic)
    assert infos, f"nothing on {topic}"
    return str(infos[0].topic_type_hash)


def test_tf_message_over_dds_with_jazzys_type_hash(rclpy_context):
    from geometry_msgs.msg import TransformStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from quadruped_grasp.ros.qos import RELIABLE

    node = Node("tf_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    got: list[TFMessage] = []
    pub = node.create_publisher(TFMessage, "/tf", RELIABLE)
    node.create_subscription(TFMessage, "/tf", got.append, RELIABLE)
    sent = TFMessage(transforms=[TransformStamped(), TransformStamped()])
    sent.transforms[0].header.frame_id, sent.transforms[0].child_frame_id = "odom", "base_link"
    sent.transforms[0].transform.translation.x = 1.25
    sent.transforms[0].transform.rotation.w = 1.0
    sent.transforms[1].child_frame_id = "gripper"
    try:
        _spin_until(executor, lambda: pub.get_subscription_count() > 0)
        pub.publish(sent)
        _spin_until(executor, lambda: bool(got))
        assert got[0] == sent
        assert _advertised_hash(node, "/tf") == HASHES["tf2_msgs/msg/TFMessage"]
        assert _advertised_hash(node, "/tf", False) == HASHES["tf2_msgs/msg/TFMessage"]
    finally:
        executor.shutdown()
        node.destroy_node()


def _round_trip(context, action_type, name, goal, execute):
    """Serve ``action_type`` at ``name`` with ``execute``, send ``goal``: (feedback, result)."""
    from rclpy.action import ActionClient, ActionServer
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    server_node = Node("action_server_probe", context=context)
    client_node = Node("action_client_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (server_node, client_node):
        executor.add_node(n)
    server = ActionServer(server_node, action_type, name, execute)
    client = ActionClient(client_node, action_type, name)
    feedback = []
    try:
        _spin_until(executor, client.server_is_ready)
        sent = client.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback))
        _spin_until(executor, sent.done)
        handle = sent.result()
        assert handle.accepted
        result = handle.get_result_async()
        _spin_until(executor, result.done)
        topic = f"/{name}/_action/feedback"
        advertised = _advertised_hash(server_node, topic)
        return feedback, result.result(), advertised
    finally:
        client.destroy()
        server.destroy()
        executor.shutdown()
        for n in (server_node, client_node):
            n.destroy_node()


def test_follow_joint_trajectory_goal_feedback_result(rclpy_context):
    from builtin_interfaces.msg import Duration
    from control_msgs.msg import JointTolerance
    from trajectory_msgs.msg import JointTrajectoryPoint

    received = []

    def execute(handle):
        received.append(handle.request)
        trajectory = handle.request.trajectory
        for point in trajectory.points:
            fb = FollowJointTrajectory.Feedback(joint_names=trajectory.joint_names)
            fb.desired = point
            fb.actual.positions = [p - 0.01 for p in point.positions]
            fb.error.positions = [0.01] * len(point.positions)
            handle.publish_feedback(fb)
        handle.succeed()
        return FollowJointTrajectory.Result(
            error_code=FollowJointTrajectory.Result.SUCCESSFUL, error_string="reached"
        )

    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = ["arm_j1", "arm_j2"]
    goal.trajectory.points = [
        JointTrajectoryPoint(positions=[0.1, 0.2], time_from_start=Duration(sec=1)),
        JointTrajectoryPoint(positions=[0.3, 0.4], time_from_start=Duration(sec=2)),
    ]
    goal.goal_tolerance = [JointTolerance(name="arm_j1", position=0.02)]
    goal.goal_time_tolerance = Duration(nanosec=500_000_000)
    feedback, result, advertised = _round_trip(
        rclpy_context,
        FollowJointTrajectory,
        "arm_controller/follow_joint_trajectory",
        goal,
        execute,
    )
    assert received == [goal]
    assert [list(f.desired.positions) for f in feedback] == [[0.1, 0.2], [0.3, 0.4]]
    assert feedback[1].actual.positions.tolist() == pytest.approx([0.29, 0.39])
    assert list(feedback[0].joint_names) == ["arm_j1", "arm_j2"]
    assert result.status == 4  # action_msgs/GoalStatus.STATUS_SUCCEEDED
    assert (result.result.error_code, result.result.error_string) == (0, "reached")
    expected = HASHES["control_msgs/action/FollowJointTrajectory_FeedbackMessage"]
    assert advertised == expected


def test_gripper_command_goal_feedback_result(rclpy_context):
    from control_msgs.msg import GripperCommand as Command

    def execute(handle):
        command = handle.request.command
        for position in (0.08, 0.05, command.position):
            handle.publish_feedback(GripperCommand.Feedback(position=position, effort=1.5))
        handle.succeed()
        return GripperCommand.Result(
            position=command.position, effort=command.max_effort, stalled=True, reached_goal=False
        )

    goal = GripperCommand.Goal(command=Command(position=0.02, max_effort=20.0))
    feedback, result, advertised = _round_trip(
        rclpy_context, GripperCommand, "arm_controller/gripper_cmd", goal, execute
    )
    assert [f.position for f in feedback] == [0.08, 0.05, 0.02]
    assert result.status == 4
    r = result.result
    assert (r.position, r.effort, r.stalled, r.reached_goal) == (0.02, 20.0, True, False)
    assert advertised == HASHES["control_msgs/action/GripperCommand_FeedbackMessage"]


def test_joint_trajectory_controller_state_round_trips_through_serialization():
    from rclpy.serialization import deserialize_message, serialize_message

    state = JointTrajectoryControllerState(joint_names=["arm_j1"], speed_scaling_factor=0.5)
    state.reference.positions = [0.3]
    state.feedback.positions = [0.25]
    state.error.positions = [0.05]
    state.multi_dof_joint_names = ["base"]
    data = serialize_message(state)
    assert deserialize_message(data, JointTrajectoryControllerState) == state


def test_the_build_is_skipped_when_up_to_date():
    """A second run of the build script (as `make install` does it) builds nothing, quickly."""
    import subprocess
    import time

    start = time.monotonic()
    out = subprocess.run(
        ["bash", str(REPO / "scripts" / "build_interfaces.sh"), sys.prefix],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "building" not in out.stdout
    assert time.monotonic() - start < 30
