"""The contract's single sources: the camera model, the wire enums, the world's props, the angle
helpers and the parameter declarations from config dataclasses."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np
import pytest

from quadruped_grasp import names
from quadruped_grasp.camera import (
    FovKind,
    PinholeIntrinsics,
    camera_fovy_deg,
    focal_length_px,
    fov_of_kind,
)
from quadruped_grasp.grasp_pose import (
    GraspPose,
    approach_yaw,
    wrap_jaw_angle,
    wrap_to_pi,
)
from quadruped_grasp.params import (
    build_config,
    load_parameters_file,
    param,
    parameter_fields,
    parameter_maps,
)
from quadruped_grasp.robot_model import foot_radius
from quadruped_grasp.ros.camera_info import camera_info_msg
from quadruped_grasp.wire import EpisodeOutcome, Phase
from quadruped_grasp.world_model import (
    sorting_box_rest_height,
    sorting_box_top,
    target_half_size,
)

REPO = Path(__file__).resolve().parents[1]
SOURCES = (
    "quadruped_grasp",
    "des_lgcnn_grasp",
    "jtp_planner",
    "sim_bridge",
    "grasp_eval",
    "grasp_launch",
    "joint_control",
    "leg_joint_controller",
    "manipulator_joint_controller",
)


def _project_sources():
    for package in SOURCES:
        yield from sorted((REPO / package).rglob("*.py"))


# --- the camera -------------------------------------------------------------------------------
def test_intrinsics_from_a_vertical_fov_round_trip_through_camera_info():
    k = PinholeIntrinsics.from_vertical_fov(67.0, 640, 480)
    assert k.fy == pytest.approx(240.0 / math.tan(math.radians(33.5)))
    assert (k.cx, k.cy) == (319.5, 239.5) and k.fx == k.fy
    assert k.fovy_deg == pytest.approx(67.0)
    info = camera_info_msg(k)
    assert (info.width, info.height) == (640, 480) and info.distortion_model == "plumb_bob"
    assert list(info.p[:3]) == [k.fx, 0.0, k.cx]
    assert PinholeIntrinsics.from_camera_info(info) == k


@pytest.mark.parametrize(
    ("k", "fragment"),
    [
        ((1e-9, 1e-9, 319.5, 239.5), "field of view"),  # the attack's fx = fy = 1e-9
        ((1e6, 1e6, 319.5, 239.5), "field of view"),  # 0.04 deg: no real lens
        ((500.0, 500.0, 5000.0, 239.5), "principal point"),
        ((500.0, 500.0, 319.5, -3.0), "principal point"),
    ],
)
def test_camera_info_is_checked_against_the_image_size(k, fragment):
    info = camera_info_msg(PinholeIntrinsics(*k, 640, 480))
    with pytest.raises(ValueError, match=fragment):
        PinholeIntrinsics.from_camera_info(info)


def test_backproject_inverts_project():
    k = PinholeIntrinsics(500.0, 510.0, 320.0, 240.0, 640, 480)
    p = np.array([[0.1, -0.2, 0.8], [-0.3, 0.05, 1.7]])
    uv = k.project(p)
    assert k.backproject(uv[:, 0], uv[:, 1], p[:, 2]) == pytest.approx(p)


@pytest.mark.parametrize("bad", [(0.0, 1.0), (float("nan"), 1.0), (1.0, -2.0)])
def test_invalid_intrinsics_are_refused(bad):
    with pytest.raises(ValueError, match="intrinsics"):
        PinholeIntrinsics(bad[0], bad[1], 1.0, 1.0, 10, 10)


def test_the_fov_is_the_descriptions_and_mujoco_renders_with_it():
    import mujoco

    from quadruped_grasp.robot_model import robot_mjcf_path

    model = mujoco.MjModel.from_xml_path(str(robot_mjcf_path()))
    assert camera_fovy_deg() == pytest.approx(
        float(model.cam_fovy[model.camera("wrist_camera").id])
    )
    assert fov_of_kind(camera_fovy_deg(), FovKind.VERTICAL, 4 / 3) == camera_fovy_deg()


def test_the_fov_to_focal_formula_and_the_fov_are_written_once():
    """The formula (tan of half the FOV in radians) lives in quadruped_grasp/camera.py only, and
    no source states the wrist camera's FOV (the robot description does)."""
    formula = re.compile(r"tan\(\s*(math|np)\.(radians|deg2rad)\([^)]*\)\s*/\s*2")  # tan(fov/2)
    fov = f"{camera_fovy_deg():g}"
    offenders, fov_mentions = [], []
    for path in _project_sources():
        text = path.read_text(encoding="utf-8")
        if formula.search(text) and path.name != "camera.py":
            offenders.append(str(path.relative_to(REPO)))
        if re.search(rf"(?<![\d.]){fov}(\.0)?(?![\d.])", text):
            fov_mentions.append(str(path.relative_to(REPO)))
    assert offenders == [], "the FOV-to-focal formula belongs in quadruped_grasp/camera.py"
    assert fov_mentions == [], "the FOV is the robot description's (camera_fovy_deg())"
    assert focal_length_px(90.0, 100) == pytest.approx(50.0)


# --- the world and the robot ------------------------------------------------------------------
def test_props_and_feet_are_read_from_the_descriptions():
    import mujoco

    from quadruped_grasp.robot_model import world_mjcf_path

    model = mujoco.MjModel.from_xml_path(str(world_mjcf_path()))
    assert target_half_size() == pytest.approx(tuple(model.geom("target_bag").size))
    assert foot_radius() == pytest.approx(float(model.geom("lf_foot").size[0]))
    data = mujoco.MjData(model)
    box = model.body("sorting_box").id
    adr = model.jnt_qposadr[model.body_jntadr[box]]
    data.qpos[adr : adr + 3] = (0.0, 3.0, sorting_box_rest_height())
    mujoco.mj_forward(model, data)
    geom = model.geom("sorting_box")
    lid = data.geom_xpos[geom.id][2] + geom.size[2]
    assert lid == pytest.approx(sorting_box_top(), abs=1e-9)
    for _ in range(200):  # it stands still on its wheels there
        mujoco.mj_step(model, data)
    assert data.xpos[box][2] == pytest.approx(sorting_box_rest_height(), abs=2e-3)


# --- angles -----------------------------------------------------------------------------------
def test_the_two_wraps_mean_what_their_names_say():
    a = np.array([-3.5, -1.0, 0.0, 2.0, 3.5, 7.0])
    assert np.all(np.abs(wrap_to_pi(a)) <= math.pi)
    assert np.allclose(np.cos(wrap_to_pi(a)), np.cos(a)) and np.allclose(
        np.sin(wrap_to_pi(a)), np.sin(a)
    )
    j = wrap_jaw_angle(a)
    assert np.all((j >= -math.pi / 2) & (j < math.pi / 2))
    assert np.allclose(np.cos(2 * j), np.cos(2 * a))  # the same jaw line, a half turn apart
    assert wrap_jaw_angle(math.pi / 2) == pytest.approx(-math.pi / 2)


def test_eq13_yaw_is_the_azimuth_and_top_down_grasps_use_it():
    assert approach_yaw(1.0, 1.0) == pytest.approx(math.pi / 4)
    assert approach_yaw(np.array([1.0, -1.0]), np.array([0.0, 0.0])) == pytest.approx(
        [0.0, math.pi]
    )
    g = GraspPose.top_down(0.5, -0.5, -0.3)
    assert g.yaw == pytest.approx(-math.pi / 4)


# --- wire enums -------------------------------------------------------------------------------
def test_wire_strings_are_the_enum_values():
    assert Phase("blind_approach") is Phase.BLIND_APPROACH and Phase.DONE == "done"
    assert EpisodeOutcome.LIFTED.text() == "lifted"
    assert EpisodeOutcome.FAILED.text("jtp phase failed") == "failed: jtp phase failed"
    with pytest.raises(ValueError):
        Phase("flying")


def test_no_code_decides_on_a_reason_string():
    """Events are enums: nothing splits or matches a planner's reason prose."""
    pattern = re.compile(r"reason\.(split|startswith|partition)\(|in out\.reason")
    hits = [
        str(p.relative_to(REPO))
        for p in _project_sources()
        if pattern.search(p.read_text(encoding="utf-8"))
    ]
    assert hits == []


# --- parameters -------------------------------------------------------------------------------
class _Mode(Enum):
    A = "a"
    B = "b"


@dataclass(frozen=True)
class _Inner:
    rate: float = field(default=1.5, metadata=param("Hz", min=0.0))
    internal: int = 7  # no metadata: not a ROS parameter


@dataclass(frozen=True)
class _Config:
    inner: _Inner = _Inner()
    count: int = field(default=3, metadata=param("n", name="how_many", min=1))
    mode: _Mode = field(default=_Mode.A, metadata=param("a | b"))
    fov: float | None = field(default=None, metadata=param("0 = auto", none_value=0.0))
    span: tuple[float, float] = field(default=(0.0, 1.0), metadata=param("[start, end]"))

    def __post_init__(self):
        if self.span[1] < self.span[0]:
            raise ValueError("span must not be reversed")


def test_parameter_fields_flatten_nested_configs_with_their_ros_names():
    fields = {f.name: f for f in parameter_fields(_Config)}
    assert list(fields) == ["rate", "how_many", "mode", "fov", "span"]
    assert fields["rate"].path == ("inner", "rate")
    assert fields["mode"].ros_default == "a" and fields["fov"].ros_default == 0.0
    assert fields["span"].ros_default == [0.0, 1.0]


def test_build_config_converts_and_validates():
    c = build_config(
        _Config, {"rate": 2, "how_many": 4, "mode": "b", "fov": 60.0, "span": [1.0, 2.0]}
    )
    assert c.inner.rate == 2.0 and isinstance(c.inner.rate, float)  # an int for a float
    assert (c.count, c.mode, c.fov, c.span) == (4, _Mode.B, 60.0, (1.0, 2.0))
    assert build_config(_Config, {"fov": 0.0}).fov is None
    for values, message in (
        ({"how_many": 0}, "how_many.*>= 1"),
        ({"how_many": 2.5}, "how_many"),
        ({"rate": "fast"}, "rate"),
        ({"rate": float("inf")}, "finite"),
        ({"mode": "c"}, "mode"),
        ({"span": [2.0, 1.0]}, "reversed"),
        ({"typo": 1}, "unknown parameters"),
    ):
        with pytest.raises(ValueError, match=message):
            build_config(_Config, values)


def _node_configs():
    from des_lgcnn_grasp.runtime.config import GdcNodeConfig
    from jtp_planner.planner_config import JtpNodeConfig
    from leg_joint_controller.params import LegControllerParams
    from manipulator_joint_controller.params import ArmControllerParams
    from sim_bridge.bridge_config import SimBridgeConfig
    from state_publisher.params import StatePublisherConfig

    return {
        names.JTP_NODE: JtpNodeConfig,
        names.GDC_NODE: GdcNodeConfig,
        names.SIM_BRIDGE_NODE: SimBridgeConfig,
        names.LEG_CONTROLLER_NODE: LegControllerParams,
        names.ARM_CONTROLLER_NODE: ArmControllerParams,
        names.ROBOT_STATE_PUBLISHER_NODE: StatePublisherConfig,
    }


CONFIGURED_NODES = (
    names.JTP_NODE,
    names.GDC_NODE,
    names.SIM_BRIDGE_NODE,
    names.LEG_CONTROLLER_NODE,
    names.ARM_CONTROLLER_NODE,
    names.ROBOT_STATE_PUBLISHER_NODE,
)


@pytest.mark.parametrize("node", CONFIGURED_NODES)
def test_config_files_only_override_declared_parameters(node):
    """Every key of config/<node>.yaml is one of the node's parameters, and none restates its
    default (the dataclass is the one source of defaults)."""
    cls = _node_configs()[node]
    flat = load_parameters_file(REPO / "config" / f"{node}.yaml", node)
    declared = {f.name: f for f in parameter_fields(cls)}
    families = {n for m in parameter_maps(cls) for n in m.names}  # no defaults: the gains
    unknown = sorted(set(flat) - set(declared) - families - {"use_sim_time"})
    assert unknown == [], f"{node}.yaml sets parameters the node does not have"
    restated = sorted(k for k, v in flat.items() if k in declared and v == declared[k].ros_default)
    assert restated == [], f"{node}.yaml restates defaults"
    valid = {k: v for k, v in flat.items() if k in declared or k in families}
    build_config(cls, valid)  # and they are valid


def test_the_parameter_reference_is_written_from_the_configs():
    from grasp_eval import param_docs

    assert param_docs.main(["--check"]) == 0, "run: python -m grasp_eval.param_docs"
