"""JointHistory: the arm pose at a camera frame's own stamp."""

from __future__ import annotations

import math

import pytest

from quadruped_grasp.joint_history import JointHistory
from quadruped_grasp.timeline import Stamp


def test_interpolates_between_the_samples_around_a_stamp():
    h = JointHistory()
    h.add(1.0, ["a", "b"], [0.0, 1.0])
    h.add(1.1, ["a", "b"], [0.2, 0.0])
    joints, gap = h.at(1.025)
    assert joints == pytest.approx({"a": 0.05, "b": 0.75})
    assert gap == pytest.approx(0.025)
    joints, gap = h.at(1.1)
    assert joints == pytest.approx({"a": 0.2, "b": 0.0}) and gap == pytest.approx(0.0)


def test_outside_the_history_the_nearest_sample_and_its_distance():
    h = JointHistory()
    assert h.at(1.0) is None
    h.add(1.0, ["a"], [0.3])
    h.add(1.2, ["a"], [0.5])
    assert h.at(0.7) == (pytest.approx({"a": 0.3}), pytest.approx(0.3))
    assert h.at(1.5) == (pytest.approx({"a": 0.5}), pytest.approx(0.3))


def test_partial_and_nan_messages_keep_the_other_joints():
    h = JointHistory()
    h.add(1.0, ["a", "b"], [0.1, 0.2])
    h.add(1.1, ["b"], [0.4])
    h.add(1.2, ["a"], [math.nan])
    assert h.latest[1] == {"a": 0.1, "b": 0.4}


def test_old_samples_leave_and_a_clock_reset_restarts():
    h = JointHistory(horizon_s=0.5)
    for k in range(20):
        h.add(0.1 * k, ["a"], [float(k)])
    assert len(h) == 6 and h.at(0.0)[1] == pytest.approx(1.4)  # only the last 0.5 s kept
    assert h.add(1.85, ["a"], [7.0]) is Stamp.OLD  # reordered: the newest stays
    assert h.add(0.05, ["a"], [7.0]) is Stamp.OLD  # one late or injected sample: ignored
    assert len(h) == 6 and h.latest[0] == pytest.approx(1.9)
    assert h.add(0.06, ["a"], [7.0]) is Stamp.OLD
    assert h.add(0.07, ["a"], [7.0]) is Stamp.RESET  # a new episode: the clock went back
    assert len(h) == 1 and h.latest == (0.07, {"a": 7.0})
    assert h.add(0.08, ["a"], [8.0]) is Stamp.ON_TIME and len(h) == 2
    with pytest.raises(ValueError):
        JointHistory(horizon_s=0.0)
