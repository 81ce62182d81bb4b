"""A stamped cmd_vel (issue 28's lockstep promise for walking): it takes effect at the first
state after its stamp whenever DDS delivers it, and the lockstep barrier waits until every
command sent was received."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from leg_joint_controller.stamped_command import StampedCommands
from sim_bridge.lockstep import LockstepBarrier

GO = (0.1, 0.0, 0.0)


def test_a_command_takes_effect_at_the_state_after_its_stamp_however_early_it_came():
    # jtp answered state 1.000 before the leg controller handled it (last state 0.995) ...
    early = StampedCommands(horizon=0.5)
    assert early.receive(1.000, GO, last_state=0.995) is None
    assert early.due(1.000) == []  # ... so at state 1.000 it is not yet in force
    assert early.due(1.005) == [(1.000, GO)]
    # ... or after: the same state
    late = StampedCommands(horizon=0.5)
    assert late.receive(1.000, GO, last_state=1.000) is None
    assert late.due(1.005) == [(1.000, GO)]
    assert late.due(1.010) == []


def test_unset_other_clock_and_non_finite_stamps():
    c = StampedCommands(horizon=0.5)
    assert c.receive(0.0, GO, last_state=2.0) is None  # unset: now
    assert c.due(2.005) == [(2.0, GO)]
    assert "another clock" in c.receive(1.7e9, GO, last_state=2.0)
    assert "another clock" in c.receive(1.0, GO, last_state=2.0)
    assert "finite" in c.receive(math.nan, GO, last_state=2.0)
    assert c.receive(0.0, GO, last_state=None) is None  # before any state: at the first
    assert c.due(0.005) == [(0.005, GO)]
    assert c.pending == []


def _barrier(clock):
    return LockstepBarrier(["legs"], False, perception_timeout=2.0, resend_after=1.0, clock=clock)


@given(st.permutations(["sent", "received", "sent2", "received2"]))
def test_the_barrier_waits_for_every_command_sent_in_either_order(order):
    b = _barrier(lambda: 0.0)
    b.answered("legs")
    stamps = {"sent": 1.0, "received": 1.0, "sent2": 1.005, "received2": 1.005}
    done = set()
    for event in order:
        (b.command_sent if event.startswith("sent") else b.command_received)(stamps[event])
        done.add(event)
        owed = any(
            s in done and s.replace("sent", "received") not in done for s in ("sent", "sent2")
        )
        assert b.ready()[0] is (not owed)
    assert b.commands_in_flight == 0 and b.ready()[0]


def test_a_command_never_received_is_waited_for_only_perception_timeout():
    now = [0.0]
    b = _barrier(lambda: now[0])
    b.answered("legs")
    b.command_sent(1.0)
    assert not b.ready()[0]
    now[0] = 2.5
    assert b.ready()[0] and b.commands_in_flight == 0
