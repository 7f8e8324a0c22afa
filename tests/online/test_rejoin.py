"""A robot pushed off its route (a leg the guard skipped) links back to the route's next segment
and drives the rest of the plan, instead of re-planning everything that is left from there."""

from __future__ import annotations

import json

import numpy as np

from covplan.mission import load_mission
from covplan.online import run_online
from covplan.planner import plan_mission

from ._loops import PERFECT, begun_loop

ROOM = [[0, 0], [3, 0], [3, 2], [0, 2]]
BOX = [[1.3, 0.6], [1.7, 0.6], [1.7, 1.4], [1.3, 1.4]]  # in the world, not in the map


def _run(tmp_path, registry, replan: bool):
    d = {"name": "rejoin", "seed": 5, "area": {"polygon": ROOM}, "start": [0.4, 0.4],
         "robot": {"plugin": "simulated", "coverage_width": 0.5, **PERFECT, "world": {"polygon": ROOM, "holes": [BOX]}},
         "decomposition": "msa_ear_clip", "stitching": "modified_tsp", "transit": "visibility", "slam": "odometry",
         "online": {"max_duration": 400, "area_update_interval": 5.0, "replan": replan}}
    mission = load_mission(d, registry)
    plan = plan_mission(mission, registry)
    result = run_online(mission, plan, tmp_path, figures=False, registry=registry)
    return plan, result, json.loads((tmp_path / "replans.json").read_text())


def _loop(registry, replan: bool = True):
    return begun_loop(registry, "rejoin", {"polygon": ROOM, "holes": [BOX]}, [0.4, 0.4], {"replan": replan})


def test_rejoin_links_to_the_next_segment_and_keeps_the_rest_of_the_route(registry):
    loop = _loop(registry)
    p = loop.parts
    before = list(p.route.segments)
    k = p.route.current()
    assert k >= 0 and len(before) > k + 2
    assert p.replanner.rejoin("test")
    after = p.route.segments
    assert after[0].kind == "transit"
    e = p.poses.follow()
    assert np.allclose(after[0].points[0], [e.x, e.y]) and np.allclose(after[0].points[-1], before[k + 1].points[0])
    # the rest of the route is the old one from its next segment on (moved off walls as before)
    assert len(after) >= len(before) - k - 1
    assert np.allclose(after[-1].points[-1], before[-1].points[-1])
    record = p.replanner.replans[-1]
    assert record["action"] == "re-joined the route" and record["segment"] == k + 1
    # a second re-join within replan_min_interval is refused (a re-plan decides then)
    assert not p.replanner.rejoin("again")


def test_no_rejoin_with_replanning_off(tmp_path, registry):
    assert not _loop(registry, replan=False).parts.replanner.rejoin("test")
    _, _, replans = _run(tmp_path, registry, replan=False)  # the guard's skips push it off: no link back
    assert not any(r["action"] == "re-joined the route" for r in replans)


def test_a_second_rejoin_to_a_segment_it_did_not_reach_goes_past_it(registry):
    """The link of a re-join refused or left (the robot never reached the segment's start): the
    next re-join links to the segment after it, not to the same start again (a loop of re-joins
    and refusals that ends the run stuck)."""
    loop = _loop(registry, replan=True)
    p = loop.parts
    p.replanner.online.replan_min_interval = 0.0  # this test drives both re-joins at once
    k = p.route.current()
    target = p.route.segments[k + 1].points.copy()
    after_target = p.route.segments[k + 2].points.copy()
    assert p.replanner.rejoin("first")
    # the robot has not moved: it is still on the link, short of the segment it linked to
    assert p.route.current() == 0 and np.array_equal(p.route.segments[1].points, target)
    assert p.replanner.rejoin("refused again")
    record = p.replanner.replans[-1]
    assert record["passed_over"] == 1 and record["segment"] == 2
    # linked to the segment after it, which follows the link; the one passed over is gone
    assert np.allclose(p.route.segments[0].points[-1], after_target[0])
    assert np.array_equal(p.route.segments[1].points, after_target)
    assert "which the last re-join did not reach" in p.replanner.notes[-1]


def test_a_rejoin_from_the_segment_it_linked_to_passes_nothing(registry):
    loop = _loop(registry, replan=True)
    p = loop.parts
    p.replanner.online.replan_min_interval = 0.0
    assert p.replanner.rejoin("first")
    nxt = p.route.segments[2].points[0].copy()
    # the robot drove the link and is pushed off the segment it linked to
    p.route.current = lambda: 1
    assert p.replanner.rejoin("pushed off the segment")
    assert "passed_over" not in p.replanner.replans[-1]
    assert np.allclose(p.route.segments[0].points[-1], nxt)
