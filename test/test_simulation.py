"""The MuJoCo simulation core (no ROS): commands, staleness, camera geometry, scenarios."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from quadruped_grasp import names
from quadruped_grasp.frames import WRIST_CAMERA_R_OPTICAL
from sim_bridge.scenarios import SCENARIOS, make_scenario
from sim_bridge.simulation import CommandRejected, SimConfig, Simulation


@pytest.fixture(scope="module")
def sim():
    s = Simulation(SimConfig(camera_width=320, camera_height=240))
    yield s
    s.close()


def test_config_rejects_slow_physics_and_fractional_control():
    with pytest.raises(ValueError, match="500 Hz"):
        SimConfig(physics_dt=0.004)
    with pytest.raises(ValueError, match="multiple"):
        SimConfig(physics_dt=0.001, control_dt=0.0025)


def test_joint_state_reports_all_actuated_joints_at_the_standing_pose(sim):
    sim.reset(make_scenario("idle").layout)
    js = sim.joint_state()
    assert js.names == names.ALL_JOINTS
    pose = dict(zip(js.names, js.position, strict=True))
    assert pose["lf_kfe"] == pytest.approx(2 * pose["lf_hfe"])
    assert sim.base_pose()[0][2] == pytest.approx(0.62)


@pytest.mark.parametrize(
    "values, match",
    [([0.0] * 11, "11 values, expected 12"), ([0.0] * 11 + [math.nan], "non-finite")],
)
def test_bad_commands_are_rejected_and_the_last_good_one_kept(sim, values, match):
    sim.reset()
    good = np.linspace(-5, 5, 12)
    sim.set_command(names.LEG_CONTROLLER_NODE, good)
    with pytest.raises(CommandRejected, match=match):
        sim.set_command(names.LEG_CONTROLLER_NODE, values)
    sim.step_control()
    ctrl = [sim.data.ctrl[sim.model.actuator(j).id] for j in names.LEG_JOINTS]
    np.testing.assert_allclose(ctrl, good)


def test_unknown_group_is_rejected(sim):
    with pytest.raises(CommandRejected, match="unknown command group"):
        sim.set_command("gripper", [0.0])


def test_stale_commands_are_zeroed_when_asked_to(sim):
    """command_loss zero, the old behaviour, only as an explicit choice."""
    zeroing = Simulation(SimConfig(command_loss="zero"))
    try:
        zeroing.reset()
        zeroing.set_command(names.ARM_CONTROLLER_NODE, [10.0] * 6)
        zeroing.step_control()
        arm_ids = [zeroing.model.actuator(j).id for j in names.ARM_CONTROLLER_JOINTS]
        assert np.all(zeroing.data.ctrl[arm_ids] == 10.0)
        steps = int(zeroing.config.command_timeout / zeroing.config.control_dt) + 2
        for _ in range(steps):
            zeroing.step_control()
        assert np.all(zeroing.data.ctrl[arm_ids] == 0.0)
        assert zeroing.stale_zeroed[names.ARM_CONTROLLER_NODE] >= 1
    finally:
        zeroing.close()


def test_a_lost_command_stream_makes_the_drives_hold_not_let_go(sim):
    """The default: after command_timeout without a command the drives keep the last effort
    and servo the position where the stream was lost, counted as one fallback."""
    sim.reset(make_scenario("idle").layout)
    legs = [sim.model.actuator(j).id for j in names.LEG_JOINTS]
    q = sim.actuation.groups[names.LEG_CONTROLLER_NODE].qpos
    drive = sim.drives[names.LEG_CONTROLLER_NODE]
    fallbacks, periods = drive.fallbacks, drive.fallback_periods
    sim.set_command(names.LEG_CONTROLLER_NODE, np.zeros(12))  # enabled, then silent
    for _ in range(int(sim.config.command_timeout / sim.config.control_dt) + 2):
        sim.step_control()
    assert sim.holding(names.LEG_CONTROLLER_NODE)
    held = sim.actuation.groups[names.LEG_CONTROLLER_NODE].command.hold_q.copy()
    for _ in range(200):  # 1 s
        sim.step_control()
    assert drive.fallbacks == fallbacks + 1 and drive.fallback_periods > periods + 200
    assert np.abs(sim.data.qpos[q] - held).max() < 0.05  # the stiff hold keeps the joints
    assert sim.base_pose()[0][2] > 0.5  # the robot is still up (zero effort: it sinks, below)
    assert np.any(sim.data.ctrl[legs] != 0.0)
    sim.set_command(names.LEG_CONTROLLER_NODE, np.zeros(12))  # the stream is back
    sim.step_control()
    assert not sim.holding(names.LEG_CONTROLLER_NODE)


def test_efforts_beyond_the_actuator_limits_are_saturated_or_refused(sim):
    sim.reset()
    drive = sim.drives[names.LEG_CONTROLLER_NODE]
    saturated, rejected = drive.saturated, drive.rejected  # (counted over the sim's life)
    limit = sim.effort_limits[names.LEG_CONTROLLER_NODE]
    over = limit * 1.5
    assert sim.set_command(names.LEG_CONTROLLER_NODE, over) is True  # saturated
    sim.step_control()
    legs = [sim.model.actuator(j).id for j in names.LEG_JOINTS]
    np.testing.assert_allclose(sim.data.ctrl[legs], limit)
    assert drive.saturated == saturated + 1
    with pytest.raises(CommandRejected, match="actuator limit"):
        sim.set_command(names.LEG_CONTROLLER_NODE, np.full(12, 1e12))
    sim.step_control()
    np.testing.assert_allclose(sim.data.ctrl[legs], limit)  # the last good one stays
    assert drive.rejected == rejected + 1
    # MuJoCo never sees the 1e12 ("Nan, Inf or huge value in CTRL")
    assert "badctrl" not in sim.mujoco_warnings()
    # the counter is MuJoCo's own (set here by hand: a real bad control would also write
    # MUJOCO_LOG.TXT into the working directory)
    sim.data.warning[int(mujoco.mjtWarning.mjWARN_BADCTRL)].number = 1
    assert sim.mujoco_warnings()["badctrl"] == 1
    sim.reset()
    assert sim.mujoco_warnings() == {}


def test_commands_by_name_are_reordered_and_wrong_names_refused(sim):
    sim.reset()
    order = list(reversed(names.LEG_JOINTS))
    efforts = np.arange(12.0)
    sim.set_command(names.LEG_CONTROLLER_NODE, efforts, order)
    sim.step_control()
    ctrl = {j: sim.data.ctrl[sim.model.actuator(j).id] for j in names.LEG_JOINTS}
    assert [ctrl[j] for j in order] == list(efforts)
    for bad in ([*order[:-1], order[0]], [*order[:-1], "arm_joint_1"]):
        with pytest.raises(CommandRejected, match="names"):
            sim.set_command(names.LEG_CONTROLLER_NODE, efforts, bad)


def test_an_answer_to_an_older_state_does_not_replace_a_newer_one(sim):
    sim.reset()
    sim.set_command(names.ARM_CONTROLLER_NODE, [5.0] * 6, stamp=2.0)
    sim.set_command(names.ARM_CONTROLLER_NODE, [9.0] * 6, stamp=1.0)
    sim.step_control()
    arm_ids = [sim.model.actuator(j).id for j in names.ARM_CONTROLLER_JOINTS]
    assert np.all(sim.data.ctrl[arm_ids] == 5.0)
    assert sim.drives[names.ARM_CONTROLLER_NODE].out_of_order >= 1


def test_physics_substeps_per_control_period(sim):
    sim.reset()
    t0 = sim.time
    sim.step_control()
    assert sim.time - t0 == pytest.approx(sim.config.control_dt)
    assert sim.config.substeps == 5


def test_camera_projects_the_target_where_depth_says_it_is(sim):
    """Pinhole model (eq. 11) with the published intrinsics matches the rendered depth."""
    sim.reset(make_scenario("static", seed=3).layout)
    frame = sim.render_camera()
    assert frame.rgb.shape == (240, 320, 3) and frame.rgb.dtype == np.uint8
    cam_pos, cam_rot = sim.camera_pose()
    target, _ = sim.target_pose()
    bag_rot = sim.data.xmat[sim.model.body("target_bag").id].reshape(3, 3)
    top = target + bag_rot @ np.array([0.0, 0.04, 0.06])  # on the top face, beside the seam
    p_optical = (cam_rot @ WRIST_CAMERA_R_OPTICAL).T @ (top - cam_pos)
    assert p_optical[2] > 0.2, "target must be in front of the camera at the home pose"
    u = frame.fx * p_optical[0] / p_optical[2] + frame.cx
    v = frame.fy * p_optical[1] / p_optical[2] + frame.cy
    assert 0 <= u < 320 and 0 <= v < 240, "target must be in view at the home pose"
    measured = frame.depth_m[int(round(v)), int(round(u))]
    assert measured == pytest.approx(p_optical[2], abs=0.01)
    assert frame.depth_mm()[int(round(v)), int(round(u))] == pytest.approx(
        1000 * p_optical[2], abs=10
    )


def test_depth_beyond_range_is_invalid():
    sim = Simulation(SimConfig(camera_width=64, camera_height=48, depth_max_m=0.5))
    frame = sim.render_camera()
    assert np.isnan(frame.depth_m).all()
    assert (frame.depth_mm() == 0).all()
    sim.close()


def _hold_pose(sim: Simulation, q0: np.ndarray) -> None:
    """Stiff joint PD so the robot stands still while the props move (no controller nodes)."""
    js = sim.joint_state()
    effort = 3000.0 * (q0 - js.position) - 100.0 * js.velocity
    sim.set_command(names.LEG_CONTROLLER_NODE, effort[: len(names.LEG_JOINTS)])
    sim.set_command(names.ARM_CONTROLLER_NODE, effort[len(names.LEG_JOINTS) :])


@pytest.mark.parametrize("name", ["dts", "dtbs"])
def test_dragged_scenarios_move_the_target_and_static_ones_do_not(sim, name):
    moving = make_scenario(name, seed=2)
    still = make_scenario("static" if name == "dts" else "dbs", seed=2)
    steps = int((moving.drag.start_s + 2.5) / sim.config.control_dt)
    for scenario, expect_motion in ((moving, True), (still, False)):
        sim.reset(scenario.layout)
        q0 = sim.joint_state().position
        start = sim.target_pose()[0]
        for _ in range(steps):
            _hold_pose(sim, q0)
            scenario.apply(sim)
            sim.step_control()
        moved = np.linalg.norm(sim.target_pose()[0][:2] - start[:2])
        assert (moved > 0.05) == expect_motion, (scenario.name, moved)


def test_unknown_scenario_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown scenario"):
        make_scenario("flying")
    assert set(SCENARIOS) >= {"static", "dts", "dbs", "dtbs"}


def test_hidden_target_is_absent_from_colour_and_depth(sim):
    sim.reset(make_scenario("static", 3).layout)
    seen, hidden = sim.render_camera(), sim.render_camera(hide_target=True)
    closer = np.nan_to_num(hidden.depth_m, nan=99.0) - np.nan_to_num(seen.depth_m, nan=99.0)
    bag = closer > 0.05  # the bag's top lies >= 5 cm above the box it rests on
    assert bag.sum() > 500
    assert np.abs(seen.rgb[bag].astype(int) - hidden.rgb[bag].astype(int)).mean() > 10
    again = sim.render_camera()  # hiding is per frame: the next plain frame shows it again
    np.testing.assert_array_equal(np.nan_to_num(again.depth_m), np.nan_to_num(seen.depth_m))


def test_before_the_first_command_the_drives_hold_their_start(sim):
    """Power-on: with no command yet the robot does not collapse (the valves are closed); the
    first command takes over, and this is not counted as a lost stream."""
    sim.reset()
    drive = sim.drives[names.LEG_CONTROLLER_NODE]
    fallbacks, start = drive.fallbacks, sim.base_pose()[0][2]
    for _ in range(200):  # 1 s without any command
        sim.step_control()
    assert sim.holding(names.LEG_CONTROLLER_NODE) and not sim.commanded(names.LEG_CONTROLLER_NODE)
    assert abs(sim.base_pose()[0][2] - start) < 0.05
    assert drive.fallbacks == fallbacks and drive.startup_hold_periods >= 200
    sim.set_command(names.LEG_CONTROLLER_NODE, np.zeros(12))
    sim.step_control()
    assert not sim.holding(names.LEG_CONTROLLER_NODE) and sim.commanded(names.LEG_CONTROLLER_NODE)


def test_the_imu_reads_gravity_at_rest_and_the_base_turn_rate():
    """sim_bridge's /imu/data: specific force +9.81 m/s^2 up when the base is still, the
    base's orientation, and angular velocity in base_link."""
    from sim_bridge.simulation import SimConfig, Simulation

    sim = Simulation(SimConfig())
    for _ in range(400):  # 2 s: settled on its legs under the default stand hold
        sim.step_control()
    imu = sim.imu()
    assert np.linalg.norm(imu.orientation) == pytest.approx(1.0)
    assert np.allclose(imu.linear_acceleration, [0.0, 0.0, 9.81], atol=0.3)
    assert np.linalg.norm(imu.angular_velocity) < 0.05
    _, quat = sim.base_pose()
    assert np.allclose(imu.orientation, quat)
