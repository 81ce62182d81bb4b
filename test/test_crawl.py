"""The crawl's plan (issue 18, item 2): statically stable all along the cycle, the body goes
where the command says, every foot reachable by the leg IK, and a zero command stands still.
(The closed loop in MuJoCo through the leg PID controllers is not built yet.)"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from leg_joint_controller.crawl import CrawlGait, command_size
from quadruped_grasp import names
from quadruped_grasp.leg_kinematics import default_leg_geometry, feet_in_base, support_margin
from quadruped_grasp.standing import standing_joint_positions

DT = 0.005
MARGIN_M = 0.03  # the stated static-stability margin


def _com_xy() -> np.ndarray:
    """The whole robot's centre of mass in base_link, standing, arm at home (3.6 cm forward;
    the legs' own motion moves it by millimetres)."""
    import pinocchio as pin

    from quadruped_grasp.robot_model import RobotModel

    robot = RobotModel()
    q = robot.q_from_joints(standing_joint_positions())
    return pin.centerOfMass(robot.model, robot.model.createData(), q)[:2]


COM_XY = _com_xy()


@pytest.fixture
def gait():
    geom = default_leg_geometry()
    return CrawlGait(geom, feet_in_base(geom, standing_joint_positions()), com_xy=COM_XY)


def _walk(gait, seconds, cmd):
    gait.command(*cmd)
    worst, body = np.inf, None
    for _ in range(round(seconds / DT)):
        feet, stance, body = gait.step(DT)
        gait.joints(feet)  # every foot reachable: the IK raises otherwise
        # the COM's margin to the polygon of the feet on the ground
        pts = np.array([feet[leg][:2] for leg in names.LEGS if leg in stance])
        worst = min(worst, support_margin(pts, COM_XY))
    return worst, body


@pytest.mark.parametrize(
    "cmd",
    [(0.055, 0.0, 0.0), (-0.055, 0.0, 0.0), (0.0, 0.025, 0.0), (0.0, 0.0, 0.05), (0.04, 0.0, 0.03)],
)
def test_the_crawl_is_statically_stable_all_along_and_goes_where_told(gait, cmd):
    worst, body = _walk(gait, 2 * gait.config.period, cmd)
    assert worst >= MARGIN_M, f"COM {worst * 100:.1f} cm from the support polygon's edge"
    t = 2 * gait.config.period
    cmd = gait.cmd  # as clamped to the crawl's limits
    if cmd[2] == 0.0:
        assert body[:2] == pytest.approx(np.array(cmd[:2]) * t, abs=1e-9)
    assert body[2] == pytest.approx(cmd[2] * t, abs=1e-9)


def test_a_zero_command_stands_still(gait):
    feet0 = gait.step(DT)[0]
    _, body = _walk(gait, 3.0, (0.0, 0.0, 0.0))
    feet, stance, _ = gait.step(DT)
    assert stance == set(names.LEGS) and np.allclose(body, 0.0)
    assert all(np.allclose(feet[leg], feet0[leg]) for leg in names.LEGS)


def test_commands_are_clamped_and_checked(gait):
    c = gait.config
    gait.command(5.0, 0.0, 0.0)  # one axis: its own limit
    assert gait.cmd == pytest.approx([c.max_speed, 0.0, 0.0])
    gait.command(0.0, 0.0, -9.0)
    assert gait.cmd == pytest.approx([0.0, 0.0, -c.max_yaw_rate])
    gait.command(5.0, 1.0, 9.0)  # together: onto the accepted shape's boundary, direction kept
    scaled = gait.cmd / [c.max_speed, c.max_lateral_speed, c.max_yaw_rate]
    assert command_size(scaled) == pytest.approx(1.0)
    assert np.cross(gait.cmd, [5.0, 1.0, 9.0]) == pytest.approx(np.zeros(3), abs=1e-12)
    gait.command(0.01, 0.0, 0.01)  # inside: unchanged
    assert gait.cmd == pytest.approx([0.01, 0.0, 0.01])
    with pytest.raises(ValueError):
        gait.command(float("nan"), 0.0, 0.0)


def test_a_huge_finite_command_keeps_its_direction_at_the_limit(gait):
    """1e308 m/s is finite, but its norm overflows: scaled to the limit, not to a stop."""
    c = gait.config
    gait.command(1e308, 0.0, 1e308)
    scaled = gait.cmd / [c.max_speed, c.max_lateral_speed, c.max_yaw_rate]
    assert command_size(scaled) == pytest.approx(1.0)
    assert gait.cmd[0] > 0.0 and gait.cmd[0] == pytest.approx(gait.cmd[2]) and gait.cmd[1] == 0.0


@settings(max_examples=12, deadline=None)
@given(
    unit=st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))).filter(
        lambda u: max(map(abs, u)) > 0.05
    ),
    size=st.floats(0.3, 3.0),
)
@example(unit=(-1.0, -1.0, -1.0), size=10.0)  # 0.9 cm with the limits' ellipsoid
@example(unit=(-1.0, 1.0, 1.0), size=10.0)  # a foot out of reach with it
@example(unit=(-1.0, 0.0, -1.0), size=10.0)  # 2.6 cm with p = 2 for forward and turning
def test_any_steady_command_keeps_the_margin_and_every_foot_in_reach(unit, size):
    """Any /cmd_vel a user may send (teleop: sideways and turning at once, at the limits or
    beyond them) is scaled into a shape whose strides keep the stated margin: every foot in
    reach and the centre of mass >= 3 cm inside the feet on the ground, over three cycles."""
    geom = default_leg_geometry()
    gait = CrawlGait(geom, feet_in_base(geom, standing_joint_positions()), com_xy=COM_XY)
    limits = gait.config.limits
    u = np.array(unit) / command_size(np.array(unit))  # on the boundary, then sized
    gait.command(*(size * u * limits))
    assert command_size(gait.cmd / limits) <= 1.0 + 1e-9
    worst = np.inf
    for _ in range(round(3 * gait.config.period / STEP_DT)):
        feet, stance, _ = gait.step(STEP_DT)
        gait.joints(feet)  # raises for a foot out of reach
        pts = np.array([feet[leg][:2] for leg in names.LEGS if leg in stance])
        worst = min(worst, support_margin(pts, COM_XY))
    assert worst >= MARGIN_M, f"COM {worst * 100:.1f} cm from the support polygon's edge"


def test_stop_and_go_keeps_the_feet_and_body_continuous(gait):
    """Commands that stop and start again (a planner pausing while it looks) never make the
    plan jump: the body's sway and every foot move at most a few mm per 5 ms step."""
    prev = None
    worst = 0.0
    for k in range(round(20.0 / DT)):
        # 0.5 s of a slow turn (the body sways, the feet stay within the square-up tolerance),
        # 0.3 s off (the body centres), ...: the sway resumes from where the body is, no jump
        on = k % 160 < 100
        gait.command(0.0, 0.0, -0.01 if on else 0.0)
        feet, _, _ = gait.step(DT)
        if prev is not None:
            worst = max(worst, max(np.linalg.norm(feet[leg] - prev[leg]) for leg in names.LEGS))
        prev = feet
    assert worst < 0.006, f"a foot jumped {worst * 1000:.1f} mm in one step"


# the leg controller refuses a reference faster than a joint's velocity limit (8 rad/s)
JOINT_STEP_MAX = 0.9 * 8.0 * DT


STEP_DT = 0.01  # coarser than the controller's 5 ms: the same plan, half the IK calls


def _axis_command(axis: int, size: float) -> tuple[float, float, float]:
    unit = [0.0, 0.0, 0.0]
    unit[axis] = size
    return tuple(unit)


# one axis at a time (forward, sideways or turning, either way, half or full, or a stop), as
# the walk law and the search send them
ONE_AXIS = st.builds(_axis_command, st.integers(0, 2), st.sampled_from((-1.0, -0.5, 0.0, 0.5, 1.0)))


@settings(max_examples=15, deadline=None)
@given(legs=st.lists(st.tuples(st.floats(0.1, 5.0), ONE_AXIS), min_size=2, max_size=5))
def test_any_sequence_of_commands_keeps_every_foot_in_reach_and_the_body_stable(legs):
    """Commands that turn one way and then the other, stop for a moment, walk back: a turn
    reversed at once carried a foot placed half a stride ahead a whole stride the other way
    before its next step (clear seed 7: a hip at its limit, or a straight knee and a fall in
    MuJoCo). The gait's velocity speeds up at most at ``ramp_time``'s rate, so every foot
    stays in the leg's reach, no joint outruns its velocity limit and the centre of mass
    stays inside the feet on the ground."""
    geom = default_leg_geometry()
    gait = CrawlGait(geom, feet_in_base(geom, standing_joint_positions()), com_xy=COM_XY)
    prev, worst_margin, worst_step = None, np.inf, 0.0
    for seconds, unit in [*legs, (12.0, (0.0, 0.0, 0.0))]:
        gait.command(*(np.array(unit) * gait.config.limits))
        for _ in range(round(seconds / STEP_DT)):
            feet, stance, _ = gait.step(STEP_DT)
            q = gait.joints(feet)  # raises for a foot out of reach
            if prev is not None:
                worst_step = max(worst_step, max(abs(q[j] - prev[j]) for j in q))
            prev = q
            pts = np.array([feet[leg][:2] for leg in names.LEGS if leg in stance])
            worst_margin = min(worst_margin, support_margin(pts, COM_XY))
    assert worst_step <= JOINT_STEP_MAX * STEP_DT / DT, f"a joint moved {worst_step:.4f} rad"
    assert worst_margin >= 0.02, f"COM {worst_margin * 100:.1f} cm inside the support polygon"
    assert gait.stopped
