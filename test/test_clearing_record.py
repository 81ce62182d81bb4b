"""A clear episode's figures (grasp_eval/clearing_record.py, issue 33) from a synthetic log:
the bags in the drop box, a distractor lifted, the picks per hour and the time per pick, the
view while approaching."""

from __future__ import annotations

import math

import numpy as np
import pytest

from grasp_eval.clearing_record import ClearingLog, clearing_figures, in_drop_box
from grasp_eval.scenario_summary import clearing_summary
from quadruped_grasp.world_model import DROP_BOX_HALF_SIZE, DROP_BOX_XY_YAW
from sim_bridge.scenarios import clear_bodies, make_scenario


def test_the_drop_box_test_is_its_walls():
    x, y, _ = DROP_BOX_XY_YAW
    hx, hy, hz = DROP_BOX_HALF_SIZE
    assert in_drop_box((x, y, 0.08)) and in_drop_box((x + hx - 0.01, y - hy + 0.01, 0.1))
    assert not in_drop_box((x + hx + 0.01, y, 0.08))  # beside it
    assert not in_drop_box((x, y, 2 * hz + 0.01))  # above its walls (still held)
    assert in_drop_box((0.25, 0.05, 0.05), (0.0, 0.0, math.pi / 2), (0.1, 0.3, 0.1))  # turned
    assert not in_drop_box((0.25, 0.05, 0.05), (0.0, 0.0, 0.0), (0.1, 0.3, 0.1))


def test_the_figures_of_a_clear_episode():
    bodies = clear_bodies(make_scenario("clear", 7).layout)
    kinds = [k for _, k in bodies]
    assert kinds.count("bag") == 5 and kinds[:5] == ["bag"] * 5 and "distractor" in kinds
    log = ClearingLog(bodies)
    start = np.array([[1.0 + i, 0.5, 0.06] for i in range(len(bodies))])
    log.add_objects(start)
    log.add_status({"stamp": "2.0", "state": "no_bag", "placed": "0"})  # refused before a start
    assert log.ended_at is None
    log.add_status({"stamp": "3.0", "state": "picking", "placed": "0", "drops": "0"})
    lifted = start.copy()
    lifted[5, 2] += 0.3  # the first distractor lifted (a wrong pick) and put back
    log.add_objects(lifted)
    end = start.copy()
    end[6, 0] += 0.2  # the second distractor pushed 20 cm over the floor (a collision)
    end[5, 0] += 0.3  # the lifted one put down elsewhere: a wrong pick, not a push
    box = (*DROP_BOX_XY_YAW[:2], 0.08)
    end[0], end[1] = box, box  # two bags in the box
    end[2, 2] = 0.4  # one still held above the floor
    log.add_objects(end)
    log.add_status({"stamp": "63.0", "state": "picking", "placed": "1", "drops": "0"})
    log.add_status({"stamp": "123.0", "state": "carrying", "placed": "2", "drops": "1"})
    log.add_status(
        {"stamp": "130.0", "state": "no_bag", "placed": "2", "drops": "1"}
        | {"approach_ticks": "40", "approach_in_view": "20"}
    )
    fig = clearing_figures(log, sim_time_s=180.0, fell=False)
    assert fig["bags"] == 5 and fig["bags_in_box"] == 2
    assert fig["clearance_rate"] == pytest.approx(0.4)
    assert fig["picks_per_hour"] == pytest.approx(2 / (180.0 / 3600.0))
    assert fig["wrong_picks"] == 1 and fig["bags_lifted"] == 1  # the held one rose 0.34 m
    assert fig["distractors_pushed"] == 1
    assert fig["drops"] == 1 and fig["placed"] == 2 and fig["falls"] == 0
    assert fig["time_per_pick_s"] == pytest.approx((123.0 - 3.0) / 2)
    assert fig["visibility_approaching"] == pytest.approx(0.5)
    assert fig["started_at_s"] == 3.0 and fig["ended_at_s"] == 130.0
    rows = fig["objects"]
    assert [r["kind"] for r in rows] == kinds and [r["body"] for r in rows] == [
        b for b, _ in bodies
    ]
    assert [r["in_box"] for r in rows[:5]] == [True, True, False, False, False]
    assert "in_box" not in rows[5] and rows[5]["lifted"] and not rows[5]["pushed"]
    assert rows[6]["pushed"] and not rows[6]["lifted"]
    assert rows[2]["lifted"] and rows[2]["last_m"] == [3.0, 0.5, 0.4]
    assert rows[0]["first_m"] == [1.0, 0.5, 0.06]
    log.add_objects(np.zeros((2, 3)))  # not this layout's count: ignored
    assert clearing_figures(log, 180.0, True)["falls"] == 1


def test_a_batch_of_clear_episodes_pools_the_bags():
    def fig(bags, in_box, drops, pph, tpp):
        return {
            "bags": bags,
            "bags_in_box": in_box,
            "picks_per_hour": pph,
            "time_per_pick_s": tpp,
            "visibility_approaching": 0.9,
            "wrong_picks": 0,
            "distractors_pushed": 1,
            "drops": drops,
            "falls": 0,
            "placed": in_box,
        }

    out = clearing_summary([fig(4, 4, 0, 60.0, 50.0), fig(5, 3, 2, 40.0, math.nan)])
    assert out["bags"] == 9 and out["bags_in_box"] == 7
    assert out["clearance_rate"] == pytest.approx(7 / 9)
    lo, hi = out["clearance_rate_ci95"]
    assert lo < 7 / 9 < hi and hi < 1.0
    assert out["episodes_cleared"] == 1 and out["drops"] == 2 and out["distractors_pushed"] == 2
    assert out["picks_per_hour_median"] == pytest.approx(50.0)
    assert out["time_per_pick_median_s"] == pytest.approx(50.0)  # the NaN one left out


def test_the_record_says_how_each_bag_lay_at_each_place_and_its_tilt_at_the_end():
    """Where a placed bag that did not count came to rest, and which release moved it: each
    bag's position at every place's status (``at_places_m``) and each body's tilt at the end
    (its z axis from the vertical; 0 flat, 90 on its side)."""
    from grasp_eval.clearing_record import tilts_deg

    s = math.sin(math.radians(15.0))  # 30 deg about x
    c = math.cos(math.radians(15.0))
    assert tilts_deg([(0, 0, 0, 1), (s, 0, 0, c), (0, 0, 1, 0), (0, 0, 0, 2)]) == pytest.approx(
        [0.0, 30.0, 0.0, 0.0]
    )
    assert math.isnan(tilts_deg([(0, 0, 0, 0)])[0])
    bodies = clear_bodies(make_scenario("clear", 7).layout)
    n = len(bodies)
    log = ClearingLog(bodies)
    p = np.array([[1.0 + i, 0.5, 0.06] for i in range(n)])
    log.add_objects(p)
    log.add_status({"stamp": "3.0", "state": "picking", "placed": "0"})
    box = np.array([*DROP_BOX_XY_YAW[:2], 0.08])
    p[0] = box
    log.add_objects(p, [(0, 0, 0, 1)] * n)
    log.add_status({"stamp": "60.0", "state": "picking", "placed": "1"})
    p[1], p[0] = box + [0.0, 0.0, 0.12], box + [0.0, -0.03, 0.065]  # the second tilts the first
    q = [(0, 0, 0, 1)] * n
    q[0] = (s, 0, 0, c)
    log.add_objects(p, q)
    log.add_status({"stamp": "120.0", "state": "picking", "placed": "2"})
    rows = clearing_figures(log, sim_time_s=180.0, fell=False)["objects"]
    first, second = rows[0], rows[1]
    assert first["at_places_m"] == [
        [round(float(v), 3) for v in box],
        [round(float(v), 3) for v in box + [0.0, -0.03, 0.065]],
    ]
    assert second["at_places_m"][1] == [round(float(v), 3) for v in box + [0.0, 0.0, 0.12]]
    assert first["tilt_deg"] == pytest.approx(30.0) and second["tilt_deg"] == 0.0
    assert "at_places_m" not in rows[5] and rows[5]["tilt_deg"] == 0.0  # a distractor


def test_the_record_says_how_a_bag_hung_while_it_was_carried():
    """A bag that turns in the jaw during the carry lands on its end: the record gives each
    bag's largest tilt while carried and its last, over the box before it went in; samples on
    the floor, and inside the box's walls, do not count."""
    from grasp_eval.clearing_record import LIFTED_M

    bodies = clear_bodies(make_scenario("clear", 7).layout)
    n = len(bodies)
    log = ClearingLog(bodies)
    flat, p = [(0, 0, 0, 1)] * n, np.array([[1.0 + i, 0.5, 0.06] for i in range(n)])

    def about_x(deg: float) -> tuple[float, float, float, float]:
        return (math.sin(math.radians(deg / 2)), 0.0, 0.0, math.cos(math.radians(deg / 2)))

    q = list(flat)
    q[1] = about_x(80.0)  # tipped over on the floor: not carried
    log.add_objects(p, q)
    for z, deg in ((0.06 + LIFTED_M / 2, 50.0), (0.5, 10.0), (0.6, 70.0), (0.55, 40.0)):
        p[0, 2], q[0] = z, about_x(deg)  # the first below LIFTED_M: not yet carried
        log.add_objects(p, q)
    p[0] = [*DROP_BOX_XY_YAW[:2], 0.15]  # lowered inside the walls: not carried
    q[0] = about_x(85.0)
    log.add_objects(p, q)
    rows = clearing_figures(log, sim_time_s=60.0, fell=False)["objects"]
    assert rows[0]["carried_tilt_max_deg"] == pytest.approx(70.0)
    assert rows[0]["carried_tilt_last_deg"] == pytest.approx(40.0)
    assert rows[0]["tilt_deg"] == pytest.approx(85.0)
    assert "carried_tilt_max_deg" not in rows[1] and rows[1]["tilt_deg"] == pytest.approx(80.0)
