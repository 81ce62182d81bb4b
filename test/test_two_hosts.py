"""Two hosts, tested: the graph split over two network namespaces joined by a veth pair
(sim_bridge + both controllers in one, gdc + jtp in the other), one lockstep grasp episode
across them to a lifted bag, and the veth's byte counters show that the traffic crossed.

Needs root and ``ip netns`` (skipped cleanly where namespaces cannot be made). Only addresses
inside the namespaces the test makes are used (grasp_eval.two_hosts)."""

from __future__ import annotations

import pytest

from grasp_eval.two_hosts import NamespacesUnavailable, split_episode, two_hosts

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_a_lockstep_episode_across_two_hosts_lifts_the_bag(tmp_path):
    try:
        with two_hosts() as hosts:
            r = split_episode(hosts, seed=3, log_dir=tmp_path)
    except NamespacesUnavailable as exc:
        pytest.skip(str(exc))
    assert r["success"], (r["outcome"], (tmp_path / "run_3.log").read_text()[-3000:])
    # the camera (sim_bridge, host A) reached gdc (host B): hundreds of 640x480 frames
    assert r["veth_bytes"] > 50e6, f"only {r['veth_bytes']} bytes crossed the veth"
