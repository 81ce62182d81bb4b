"""The runner's faults (grasp_eval.episode_runner.FaultInjector) without a graph: gdc stopped
and started again, a node killed, each once and at its time after jtp's first plan."""

from __future__ import annotations

from types import SimpleNamespace

from grasp_eval import episode_runner
from grasp_eval.episode_graph import Faults
from grasp_eval.episode_runner import FaultInjector, launcher_respawns


class _Graph:
    def __init__(self, name):
        self.name, self.pid, self.running = name, 1234, True

    def poll(self):
        return None if self.running else 0


def _recorder(approach_at):
    rec = SimpleNamespace(now=0.0)
    rec.entered = lambda phase: approach_at if phase == "approach" else None
    return rec


def test_gdc_is_stopped_and_started_again_and_a_node_killed_once(monkeypatch):
    stopped, killed, started = [], [], []

    def stop(graph):
        graph.running = False
        stopped.append(graph.name)

    def start_gdc(tag):
        started.append(tag)
        return _Graph(tag)

    monkeypatch.setattr(episode_runner, "stop_graph", stop)
    monkeypatch.setattr(
        episode_runner, "kill_node", lambda pid, node, now: killed.append((pid, node)) or "k"
    )
    faults = Faults(gdc_stop_at=1.0, gdc_down_s=2.0, kill=("jtp", 1.5), camera_drop_rate=0.1)
    injector = FaultInjector(faults, _Graph("graph"), start_gdc)
    assert started == ["gdc_first"]
    rec = _recorder(approach_at=0.5)
    for now in (0.4, 1.49, 1.5, 1.6, 2.0, 3.49, 3.5, 3.6, 10.0):
        rec.now = now
        injector.poll(rec)
    assert stopped == ["gdc_first"] and started == ["gdc_first", "gdc_restarted"]
    assert killed == [(1234, "jtp")]
    assert injector.log == ["gdc stopped at 1.50 s", "k", "gdc restarted at 3.50 s"]
    injector.stop()  # the restarted gdc still runs: stopped with the graph
    assert stopped == ["gdc_first", "gdc_restarted"]
    assert injector.finish({"jtp": 1})[-2:] == [
        "camera frames dropped at rate 0.1",
        "jtp respawned 1 times",
    ]


def _never(*_args):
    raise AssertionError("no fault was due")


def test_no_fault_before_jtp_plans_and_none_without_faults(monkeypatch):
    monkeypatch.setattr(episode_runner, "stop_graph", _never)
    monkeypatch.setattr(episode_runner, "kill_node", _never)
    injector = FaultInjector(Faults(), _Graph("graph"), _never)
    rec = _recorder(approach_at=0.5)
    rec.now = 100.0
    injector.poll(rec)
    injector.stop()
    assert injector.finish({}) == []
    planless = FaultInjector(Faults(gdc_stop_at=0.0, kill=("gdc", 0.0)), _Graph("g"), _Graph)
    rec = _recorder(approach_at=None)  # jtp never planned: nothing is due
    rec.now = 100.0
    planless.poll(rec)
    assert planless.log == []


def test_respawns_are_summed_from_the_launchers_statuses():
    diag = {
        "grasp_launch: processes": {"jtp_respawns": "2", "gdc_respawns": "0", "jtp_pid": "7"},
        "grasp_launch: processes (gdc)": {"gdc_respawns": "1", "gdc_state": "running"},
        "jtp: planner": {"jtp_respawns": "9"},  # not a launcher's
    }
    assert launcher_respawns(diag) == {"jtp": 2, "gdc": 1}


def test_the_hold_is_judged_from_the_stamp_jtp_entered_done_at():
    """done at 5.0 s (the phase event's stamp): judged at the first state 2 s later, whichever
    state the recorder held when the event came; lifted when the target stayed up, dropped when
    it fell."""
    from grasp_eval.episode_runner import HOLD_S, hold_judged
    from quadruped_grasp.wire import EpisodeOutcome, Phase

    phases = [(1.0, Phase.APPROACH), (5.0, Phase.DONE)]
    up = [0.3] * 200
    assert hold_judged(phases, 5.0 + HOLD_S - 0.005, up, z0=0.1) is None
    assert hold_judged(phases, 5.0 + HOLD_S, up, z0=0.1) == EpisodeOutcome.LIFTED.text()
    fell = [*up[:150], *[0.1] * 50]
    assert hold_judged(phases, 5.0 + HOLD_S, fell, z0=0.1) == EpisodeOutcome.DROPPED.text()
    assert hold_judged(phases[:1], 99.0, up, z0=0.1) is None  # never done


def test_a_failed_jtp_ends_the_episode_only_after_staying_failed():
    """failed at 3.0 s: no outcome before FAILED_FOR_S of stamps, then FAILED with jtp's last
    rejection; a later phase (a valid pose again) starts over."""
    from grasp_eval.episode_runner import FAILED_FOR_S, jtp_failed
    from quadruped_grasp import names
    from quadruped_grasp.wire import Phase

    phases = [(1.0, Phase.APPROACH), (3.0, Phase.FAILED)]
    diag = {names.JTP_DIAGNOSTIC_STATUS: {"last_rejection": "unreachable"}}
    assert jtp_failed(phases, 3.0 + FAILED_FOR_S - 0.01, diag) is None
    out = jtp_failed(phases, 3.0 + FAILED_FOR_S, diag)
    assert out is not None and "unreachable" in out
    assert jtp_failed([*phases, (3.5, Phase.APPROACH)], 99.0, diag) is None
