"""The logic the nodes wire, without ROS: GDC's frame matcher and d_min gate, the lockstep
barrier and the real-time pacer, the harness's shared d_min."""

from __future__ import annotations

import numpy as np
import pytest

from des_lgcnn_grasp.runtime.config import GdcNodeConfig
from des_lgcnn_grasp.runtime.detection_gate import DetectionGate
from des_lgcnn_grasp.runtime.frame_sync import FrameMatcher, Stream
from grasp_eval.episode_graph import with_shared_parameters
from jtp_planner.planner_config import JtpNodeConfig
from quadruped_grasp import names
from quadruped_grasp.robot_model import RobotModel
from quadruped_grasp.standing import standing_joint_positions
from sim_bridge.lockstep import LockstepBarrier, RealtimePacer


# --- FrameMatcher -----------------------------------------------------------------------------
def test_frames_match_by_stamp_in_any_arrival_order():
    m = FrameMatcher(stamp_tolerance=0.005)
    assert m.add(Stream.DEPTH, 1.0, "d1") is None
    assert m.add(Stream.COLOR, 1.002, "c1") is None  # no CameraInfo yet
    frame = m.add(Stream.INFO, 0.999, "i1")
    assert (frame.stamp, frame.color, frame.depth, frame.info) == (1.002, "c1", "d1", "i1")
    assert len(m) == 0  # a match empties the queues


def test_the_newest_complete_frame_wins_and_far_stamps_do_not_match():
    m = FrameMatcher(stamp_tolerance=0.005)
    for t in (1.0, 2.0):
        m.add(Stream.COLOR, t, f"c{t}")
        m.add(Stream.DEPTH, t, f"d{t}")
    assert m.add(Stream.INFO, 1.5, "i-between") is None  # 0.5 s from either frame
    frame = m.add(Stream.INFO, 2.0, "i2")
    assert frame.color == "c2.0" and frame.depth == "d2.0"


def test_queues_are_bounded_in_length_and_age():
    m = FrameMatcher(stamp_tolerance=0.0, depth=3, max_age=100.0)
    for k in range(10):
        m.add(Stream.COLOR, float(k), k)
    assert len(m) == 3
    aged = FrameMatcher(stamp_tolerance=0.0, depth=5, max_age=1.0)
    aged.add(Stream.DEPTH, 0.0, "d0")
    for k in range(4):
        aged.add(Stream.COLOR, 0.5 * k, k)
    assert len(aged) == 3  # 0.5, 1.0, 1.5: d0 and c0 are over 1 s older than the newest
    assert aged.add(Stream.INFO, float("nan"), "bad") is None and len(aged) == 3
    with pytest.raises(ValueError):
        FrameMatcher(stamp_tolerance=-1.0)


def test_a_frame_waiting_for_its_depth_survives_another_frames_match():
    """Attack case 8: a match emptied every queue, dropping a real frame still waiting for its
    depth (an injected frame then cost a 3 s lockstep perception timeout)."""
    m = FrameMatcher(stamp_tolerance=0.005)
    m.add(Stream.COLOR, 2.0, "c2")  # the real frame: its depth is on the way
    m.add(Stream.INFO, 2.0, "i2")
    m.add(Stream.COLOR, 1.0, "injected")
    m.add(Stream.INFO, 1.0, "i-injected")
    frame = m.add(Stream.DEPTH, 1.0, "d-injected")
    assert frame is not None and frame.color == "injected"
    frame = m.add(Stream.DEPTH, 2.0, "d2")
    assert frame is not None and (frame.color, frame.info, frame.depth) == ("c2", "i2", "d2")
    # and the match took older leftovers with it
    m.add(Stream.COLOR, 2.5, "c2.5")
    m.add(Stream.DEPTH, 2.5, "d2.5")
    m.add(Stream.COLOR, 3.0, "c3")
    assert m.add(Stream.INFO, 3.0, "i3") is None  # c3 lacks its depth
    m.add(Stream.DEPTH, 3.0, "d3")
    assert len(m) == 0  # c2.5 / d2.5 (older, never completed) went with the match
    assert m.dropped == 2


# --- DetectionGate ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


def _ee(robot, joints):
    q = robot.q_from_joints(joints)
    return robot.relative_pose(q, names.ARM_BASE_FRAME, names.EE_FRAME).translation


def test_the_gate_stops_within_the_stop_distance_and_resumes_beyond_the_hysteresis(robot):
    cfg = GdcNodeConfig()
    assert cfg.stop_distance == pytest.approx(cfg.d_min + cfg.d_min_margin)
    assert cfg.d_min == JtpNodeConfig().planner.plan.d_min  # one d_min
    gate = DetectionGate(robot, cfg.stop_distance, cfg.resume_distance)
    joints = standing_joint_positions()
    ee = _ee(robot, joints)
    down = np.array([0.0, 0.0, -1.0])
    assert gate.update(joints, None) == (False, None)  # no grasp yet
    assert gate.update(None, ee) == (False, None)  # no joint state yet
    skip, change = gate.update(joints, ee + down * (cfg.stop_distance + 0.01))
    assert not skip and change is None
    skip, change = gate.update(joints, ee + down * (cfg.stop_distance - 0.01))
    assert skip and change.stopped and change.distance == pytest.approx(cfg.stop_distance - 0.01)
    # between the two distances: still stopped (hysteresis)
    skip, change = gate.update(joints, ee + down * (cfg.stop_distance + 0.02))
    assert skip and change is None
    skip, change = gate.update(joints, ee + down * (cfg.resume_distance + 0.01))
    assert not skip and change is not None and not change.stopped
    with pytest.raises(ValueError):
        DetectionGate(robot, 0.3, 0.2)


# --- LockstepBarrier --------------------------------------------------------------------------
class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_lockstep_waits_for_every_controller_of_the_last_state():
    clock = FakeClock()
    b = LockstepBarrier(
        ("leg", "arm"), perception=False, perception_timeout=3.0, resend_after=2.0, clock=clock
    )
    b.state_published()
    assert b.ready() == (False, None) and b.missing == ["arm", "leg"]
    b.answered("leg")
    assert not b.ready()[0] and b.missing == ["arm"]
    assert not b.due_for_resend()
    clock.t += 2.5
    assert b.due_for_resend()
    b.answered("arm")
    assert b.ready() == (True, None)
    b.state_published()  # the next state: owed again
    assert not b.ready()[0]


def test_lockstep_with_perception_waits_for_the_frame_then_gives_up_and_resumes():
    clock = FakeClock()
    b = LockstepBarrier(
        ("leg",), perception=True, perception_timeout=3.0, resend_after=2.0, clock=clock
    )
    b.state_published()
    b.answered("leg")
    b.frame_published(0.4)
    assert b.ready() == (False, None)
    assert b.frame_done(0.3) is False and not b.ready()[0]  # another frame's stamp
    assert b.frame_done(0.4) is False and b.ready() == (True, None)
    b.frame_published(0.5)
    clock.t += 3.5  # perception silent too long
    ready, lost = b.ready()
    assert ready and lost is not None and lost.timeout == 3.0 and b.perception_timeouts == 1
    b.frame_published(0.6)  # not waited for while absent
    assert b.ready() == (True, None)
    assert b.frame_done(0.55) is True  # it answers again
    b.frame_published(0.7)
    assert b.ready() == (False, None)


def test_a_frame_with_detections_waits_for_the_planner_s_detections_ack_too():
    """gdc's frame_done names what went out; with the detections (``+detections``) the
    barrier waits for jtp's ``jtp:detections`` ack of that stamp as well as its pose ack."""
    from quadruped_grasp import names
    from sim_bridge.lockstep import acks_owed

    jtp = names.JTP_NODE
    assert acks_owed(names.FRAME_DONE_WITH_POSE, jtp) == [jtp]
    assert acks_owed(names.FRAME_DONE_WITH_TARGET + names.FRAME_DONE_DETECTIONS, jtp) == [
        jtp + names.TARGET_ACK_SUFFIX,
        jtp + names.DETECTIONS_ACK_SUFFIX,
    ]
    assert acks_owed(names.FRAME_DONE_DETECTIONS, jtp) == [jtp + names.DETECTIONS_ACK_SUFFIX]
    assert acks_owed("", jtp) == [] and acks_owed(names.FRAME_DONE_DETECTIONS, None) == []
    clock = FakeClock()
    b = LockstepBarrier(
        ("leg",), perception=True, perception_timeout=3.0, resend_after=2.0, clock=clock
    )
    b.state_published()
    b.answered("leg")
    b.frame_published(0.1)
    b.frame_done(0.1, acks_owed(names.FRAME_DONE_WITH_POSE + names.FRAME_DONE_DETECTIONS, jtp))
    b.pose_acked(jtp, 0.1)
    assert not b.ready()[0]  # the detections are still owed
    b.pose_acked(jtp + names.DETECTIONS_ACK_SUFFIX, 0.1)
    assert b.ready() == (True, None)


def test_the_realtime_pacer_steps_every_dt_and_does_not_burst_when_far_behind():
    p = RealtimePacer(0.005, start=10.0)
    assert p.wait_time(10.0) == pytest.approx(0.005)
    assert p.wait_time(10.006) < 0.0
    p.stepped(10.006)
    assert p.wait_time(10.006) == pytest.approx(0.004)
    p.stepped(11.0)  # a second late
    assert p.wait_time(11.0) == pytest.approx(0.005)


# --- the harness's shared parameters (quadruped_grasp.approach) -----------------------------
def test_a_shared_parameter_given_to_one_node_goes_to_both():
    assert with_shared_parameters(["jtp:d_min:=0.3"]) == ["*:d_min:=0.3"]
    both = ["jtp:d_min:=0.3", "gdc:d_min:=0.22"]
    with pytest.raises(ValueError, match="shared by gdc and jtp"):
        with_shared_parameters(both)
    assert with_shared_parameters(["gdc:d_min:=0.3", "jtp:d_min:=0.3", "gdc:threads:=2"]) == [
        "gdc:threads:=2",
        "*:d_min:=0.3",
    ]


# --- Timeline ---------------------------------------------------------------------------------
def test_timeline_ignores_one_old_stamp_and_follows_a_reset():
    from quadruped_grasp.timeline import Stamp, Timeline

    tl = Timeline(jump=0.5, confirm=3)
    assert [tl.observe(t) for t in (10.0, 10.1, 9.8)] == [Stamp.ON_TIME] * 3  # small reorder
    assert tl.observe(1.0) is Stamp.OLD and tl.newest == pytest.approx(10.1)
    assert tl.observe(10.2) is Stamp.ON_TIME  # the old one was a stray
    assert [tl.observe(t) for t in (0.0, 0.005, 0.01)] == [Stamp.OLD, Stamp.OLD, Stamp.RESET]
    assert tl.newest == pytest.approx(0.01) and tl.resets == 1
    assert [tl.observe(t) for t in (0.3, -0.6, 0.5)] == [Stamp.ON_TIME, Stamp.OLD, Stamp.ON_TIME]
    assert [tl.observe(t) for t in (-1.0, -1.5, -0.9)] == [Stamp.OLD] * 3  # not in order: no reset
    assert tl.observe(float("nan")) is Stamp.INVALID
    with pytest.raises(ValueError):
        Timeline(jump=0.0)


def test_timeline_drops_another_clocks_stamp_and_follows_a_jump_seen_consistently():
    """Issue 27: one wall-clock stamp among sim-time ones is dropped and never moves the
    timeline (the next sim-time state is on time: no reset); a forward jump seen 3 times in a
    row is followed; a stamp at most `jump` ahead is on time and leaves the clock on time."""
    from quadruped_grasp.timeline import Stamp, Timeline

    tl = Timeline(jump=0.5, confirm=3)
    assert tl.observe(10.0) is Stamp.ON_TIME
    assert tl.observe(1.8e9) is Stamp.AHEAD and tl.newest == 10.0
    assert tl.observe(10.005) is Stamp.ON_TIME and tl.resets == 0
    assert [tl.observe(t) for t in (1.8e9, 10.01, 1.8e9 + 1, 10.015)] == [
        Stamp.AHEAD,
        Stamp.ON_TIME,
        Stamp.AHEAD,
        Stamp.ON_TIME,
    ]
    assert tl.observe(10.5) is Stamp.ON_TIME  # within jump: on time
    assert [tl.observe(t) for t in (10.1, 10.2)] == [Stamp.ON_TIME] * 2  # still within jump
    assert [tl.observe(t) for t in (30.0, 30.005, 30.01)] == [
        Stamp.AHEAD,
        Stamp.AHEAD,
        Stamp.ON_TIME,
    ]
    assert tl.newest == pytest.approx(30.01) and tl.leaps == 1 and tl.resets == 0
    # ahead, but not one clock running on (out of order, or far apart): counted again
    assert [tl.observe(t) for t in (90.0, 80.0, 95.0, 70.0)] == [Stamp.AHEAD] * 4
    assert tl.leaps == 1 and tl.observe(30.02) is Stamp.ON_TIME
    assert Stamp.AHEAD.ignored and Stamp.OLD.ignored and not Stamp.RESET.ignored


def test_the_barrier_waits_for_acks_and_for_the_planner_to_handle_a_frames_pose():
    now = [0.0]
    b = LockstepBarrier(
        ["leg_controller"],
        perception=True,
        perception_timeout=3.0,
        resend_after=2.0,
        clock=lambda: now[0],
        acks=["jtp"],
    )
    b.state_published()
    b.answered("leg_controller")
    assert b.ready() == (False, None) and b.missing == ["jtp"]  # jtp has not acked the state
    b.answered("jtp")
    assert b.ready()[0]
    b.frame_published(0.07)
    assert not b.ready()[0]  # gdc owes the frame
    b.frame_done(0.07, pose_acks=["jtp"])  # it gave a grasp pose: jtp must handle it first
    assert not b.ready()[0]
    b.pose_acked("jtp", 0.07)
    assert b.ready()[0]
    b.pose_acked("jtp", 0.14)  # the ack can come before gdc's frame_done
    b.frame_published(0.14)
    b.frame_done(0.14, pose_acks=["jtp"])
    assert b.ready()[0]
    b.frame_published(0.21)
    b.frame_done(0.21, pose_acks=["jtp"])
    now[0] = 3.5  # a planner that never answers is waited for perception_timeout, no longer
    assert b.ready()[0]


def test_gdc_health_reflects_the_last_report_period_only():
    from diagnostic_msgs.msg import DiagnosticStatus

    from des_lgcnn_grasp.gdc_node import gdc_health

    base = {"frames": 10, "grasps": 4, "bad_image": 1}
    ok = gdc_health(base, {**base, "frames": 25, "grasps": 9}, stopped=False)
    assert ok == (DiagnosticStatus.OK, "")
    silent = gdc_health(base, dict(base), stopped=False)
    assert silent[0] == DiagnosticStatus.WARN and "no camera frames" in silent[1]
    assert gdc_health(base, dict(base), stopped=True)[0] == DiagnosticStatus.OK  # within d_min
    bad = gdc_health(base, {**base, "frames": 12, "bad_image": 3}, stopped=False)
    assert bad[0] == DiagnosticStatus.WARN and "bad_image +2" in bad[1]
    # an old malformed frame does not keep it WARN (the level is the present's)
    assert gdc_health({**base, "bad_image": 3}, {**base, "frames": 14, "bad_image": 3}, False)[
        0
    ] == (DiagnosticStatus.OK)
    # issue 29: slower than the planner needs (a starved gdc), but not while d_min stops it
    slow = gdc_health(base, {**base, "frames": 12}, False, frame_rate_hz=2.0, min_frame_rate_hz=5.0)
    assert slow[0] == DiagnosticStatus.WARN and "2.0 frames/s" in slow[1]
    assert gdc_health(base, {**base, "frames": 12}, True, 2.0, 5.0)[0] == DiagnosticStatus.OK
    assert gdc_health(base, {**base, "frames": 30}, False, 9.5, 5.0)[0] == DiagnosticStatus.OK


def test_stamp_pairs_give_the_same_pairs_whatever_the_arrival_order():
    """The leg odometry pairs each state with the IMU sample of its stamp (issue 28: the
    odometry, and so odometry_error_m, differed between two lockstep runs of one seed when the
    IMU came before or after the state)."""
    from quadruped_grasp.timeline import StampPairs

    states = [(0.005 * k, f"q{k}") for k in range(0, 40, 4)]  # 50 Hz of 200 Hz stamps
    imus = [(0.005 * k, f"imu{k}") for k in range(40)]
    rng = np.random.default_rng(1)
    results = []
    for _ in range(6):
        pairs = StampPairs(tolerance=1e-6)
        out = []
        si = ii = 0
        while si < len(states) or ii < len(imus):  # the two topics interleaved at random
            if ii >= len(imus) or (si < len(states) and rng.random() < 0.3):
                out += pairs.add(0, *states[si])
                si += 1
            else:
                out += pairs.add(1, *imus[ii])
                ii += 1
        results.append(out)
    assert all(r == results[0] for r in results)
    assert [(round(t, 6), a, b) for t, a, b in results[0]] == [
        (round(t, 6), q, f"imu{q[1:]}") for t, q in states
    ]
    # another driver's IMU (its own stamps, 400 Hz): the nearest sample within tolerance,
    # decided once the IMU has passed the state's stamp, whatever the order of arrival
    pairs = StampPairs(tolerance=0.0025)
    assert pairs.add(1, 0.9990, "i0") == [] and pairs.add(0, 1.0, "q") == []
    assert pairs.add(1, 1.0015, "i1") == [(1.0, "q", "i0")]  # 1 ms beats 1.5 ms
    pairs = StampPairs(tolerance=0.0025)
    assert pairs.add(0, 2.0, "q") == [] and pairs.add(1, 2.004, "far") == []
    assert pairs.dropped == 1  # no sample within 2.5 ms
    lonely = StampPairs(keep=3)
    for k in range(5):
        assert lonely.add(0, float(k), k) == []
    assert lonely.dropped == 2  # the oldest two left the queue
    assert lonely.add(1, 4.0, "x") == [(4.0, 4, "x")] and lonely.dropped == 4  # 2, 3: no sample
