"""The harness's clearing request in lockstep (``grasp_eval.episode_runner.ClearRequest``): tied
to one state, sent only once jtp has handled that state, so two runs of one seed send it between
the same two states (a request at the first state was refused in some runs and not others)."""

from __future__ import annotations

import math
from types import SimpleNamespace

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from grasp_eval.episode_runner import ClearRequest
from quadruped_grasp import names


class FakeFuture:
    def __init__(self):
        self.response = None

    def done(self) -> bool:
        return self.response is not None

    def result(self):
        return self.response


class FakeClient:
    def __init__(self):
        self.ready = True
        self.calls: list[FakeFuture] = []

    def service_is_ready(self) -> bool:
        return self.ready

    def call_async(self, _request) -> FakeFuture:
        self.calls.append(FakeFuture())
        return self.calls[-1]


class FakeRecorder:
    """What ClearRequest uses of an EpisodeRecorder in lockstep."""

    def __init__(self):
        self.ack_pub = object()
        self.ack_gate = None
        self.client = FakeClient()
        self.subscriptions: dict[str, object] = {}
        self.releases = 0
        self.now = 0.0

    def create_client(self, _type, _name):
        return self.client

    def create_subscription(self, _type, topic, callback, _qos):
        self.subscriptions[topic] = callback

    def release_ack(self) -> None:
        self.releases += 1

    def get_logger(self):
        return SimpleNamespace(info=lambda _text: None)

    def wired(self) -> bool:
        return True


def ack(rec: FakeRecorder, node: str, t: float) -> None:
    sec = math.floor(t)
    stamp = Time(sec=sec, nanosec=round((t - sec) * 1e9))
    rec.subscriptions[names.LOCKSTEP_ACK](Header(stamp=stamp, frame_id=node))


def test_the_request_waits_for_its_state_and_for_jtp_to_have_handled_it():
    rec = FakeRecorder()
    request = ClearRequest(rec)
    assert rec.ack_gate is not None and names.LOCKSTEP_ACK in rec.subscriptions
    start = 3.0  # the first state the gate sees: time need not start at 0
    due = start + ClearRequest.FIRST_AFTER_S
    states = [start + 0.005 * k for k in range(60)]
    passed = [t for t in states if rec.ack_gate(t)]
    held = states[len(passed)]
    assert math.isclose(held, due, abs_tol=1e-6)  # every state before it acknowledged at once
    assert not rec.ack_gate(held)  # re-published while held: still held
    request.poll()
    assert rec.client.calls == []  # jtp has not handled the held state yet
    ack(rec, names.JTP_NODE, held - 0.005)
    ack(rec, names.JTP_NODE + names.POSE_ACK_SUFFIX, held)  # a pose's ack is not the state's
    request.poll()
    assert rec.client.calls == []
    rec.client.ready = False
    ack(rec, names.JTP_NODE, held)
    request.poll()
    assert rec.client.calls == []  # its service not seen yet: still held, asked later
    rec.client.ready = True
    request.poll()
    assert len(rec.client.calls) == 1
    request.poll()
    assert len(rec.client.calls) == 1  # one request in flight
    rec.client.calls[0].response = SimpleNamespace(success=False, message="no odometry yet")
    request.poll()
    assert rec.releases == 1 and not request.accepted
    assert rec.ack_gate(held + 0.005)  # the next try is RETRY_S later in sim time
    retry = held + ClearRequest.RETRY_S
    assert rec.ack_gate(retry - 0.005) and not rec.ack_gate(retry)
    ack(rec, names.JTP_NODE, retry)
    request.poll()
    rec.client.calls[1].response = SimpleNamespace(success=True, message="searching")
    request.poll()
    assert request.accepted and rec.releases == 2
    assert rec.ack_gate(retry + ClearRequest.RETRY_S)  # accepted: nothing is held again
