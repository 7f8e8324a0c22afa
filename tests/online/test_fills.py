"""Fill passes over the slivers the swaths left: strips along walls and round obstacles, gaps
between lines; and the fill route the re-planner adopts once nothing is left in pieces worth a
re-plan."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.affinity import rotate
from shapely.geometry import LineString, Point, Polygon, box

from covplan.metrics import swath
from covplan.online.fills import SLACK, FillPass, centre_line, fill_passes, ordered, slivers

from ._loops import begun_loop

WIDTH = 0.5
CLEARANCE = 0.22  # radius + robot.margin


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(kind=st.sampled_from(["wall", "between", "box"]), w=st.floats(0.06, 0.22), angle=st.floats(0.0, 180.0),
       length=st.floats(0.8, 3.0))
def test_a_pass_sweeps_the_sliver_it_is_for_and_keeps_the_robot_in_its_space(kind, w, angle, length):
    room = rotate(box(0, 0, 6, 5), angle, origin=(3, 2.5))
    if kind == "box":
        hole = rotate(box(2.6, 2.1, 3.4, 2.9), angle, origin=(3, 2.5))
        room = room.difference(hole)
        strip = hole.buffer(w, join_style="mitre").difference(hole).intersection(
            rotate(box(2.6 - w, 2.1 - w, 2.6 - w + length, 2.1), angle, origin=(3, 2.5)))
    elif kind == "wall":
        strip = rotate(box(1.0, 0.0, 1.0 + length, w), angle, origin=(3, 2.5))
    else:
        strip = rotate(box(1.0, 2.0, 1.0 + length, 2.0 + w), angle, origin=(3, 2.5))
    left = strip.intersection(room)
    centres = room.buffer(-CLEARANCE, quad_segs=4)
    passes = fill_passes(left, centres, WIDTH, 0.02)
    assert len(passes) == 1
    p = passes[0]
    assert centres.buffer(SLACK + 1e-9).covers(LineString(p.points))
    assert swath(p.points, WIDTH).intersection(left).area >= 0.8 * left.area


def test_dust_and_small_slivers_get_no_pass():
    room = box(0, 0, 6, 5)
    dust = box(2.0, 2.0, 4.0, 2.02)  # 2 cm: within the opening by a twentieth of a swath
    small = box(1.0, 1.0, 1.1, 1.1)  # 0.01 m^2
    assert slivers(shapely.union_all([dust, small]), WIDTH, 0.02) == []
    assert fill_passes(shapely.union_all([dust, small]), room.buffer(-CLEARANCE), WIDTH, 0.02) == []


def test_a_bent_strip_is_followed_along_its_middle():
    bent = LineString([(0, 0), (2, 0), (2, 1.5)]).buffer(0.05, cap_style="flat", join_style="mitre")
    line = centre_line(bent, 0.1)
    assert len(line) >= 10
    assert all(bent.buffer(1e-6).covers(Point(*q)) for q in line)


@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(ends=st.lists(st.tuples(st.floats(0, 10), st.floats(0, 10), st.floats(0, 10), st.floats(0, 10)),
                     min_size=1, max_size=8), here=st.tuples(st.floats(0, 10), st.floats(0, 10)))
def test_passes_are_ordered_nearest_first_and_turned_to_start_near(ends, here):
    passes = [FillPass(np.array([[a, b], [c, d]]), Point(a, b).buffer(0.1)) for a, b, c, d in ends]
    out = ordered(passes, np.array(here))
    assert sorted(map(id, (p.sliver for p in out))) == sorted(map(id, (p.sliver for p in passes)))
    at = np.array(here)
    for k, p in enumerate(out):
        d0 = np.linalg.norm(p.points[0] - at)
        assert d0 <= np.linalg.norm(p.points[-1] - at) + 1e-9
        for q in out[k + 1:]:  # no later pass had an end nearer
            assert d0 <= min(np.linalg.norm(q.points[0] - at), np.linalg.norm(q.points[-1] - at)) + 1e-9
        at = p.points[-1]


ROOM = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]


def test_the_replanner_fills_the_gaps_between_lines_once(registry):
    loop = begun_loop(registry, "fills", {"polygon": ROOM}, [0.3, 0.3])
    parts = loop.parts
    cov, rp = parts.coverage, parts.replanner
    rp.budget.settings = rp.budget.settings.model_copy(update={"close_in_margin": None})
    # lines 0.6 m apart with a 0.5 m swath: 0.1 m gaps between them, and strips along two walls
    for y in np.arange(0.25, 3.0, 0.6):
        cov.sweep(np.array([0.25, y]), np.array([3.75, y]))
    before = cov.ratio
    gaps = Polygon(ROOM).difference(cov.covered_polygon())
    assert rp.fill()
    fills = [sg for sg in parts.route.segments if sg.kind == "sweep"]
    assert len(fills) >= 4
    for sg in fills:
        for a, b in zip(sg.points[:-1], sg.points[1:], strict=True):
            cov.sweep(a, b)
    assert cov.ratio - before >= 0.7 * sliver_area(gaps)
    assert rp.replans[-1]["fill"] and "fill round 1" in rp.replans[-1]["cause"]
    assert not rp.fill()  # every sliver was passed once: nothing for a second round
    assert rp.fills == 2


@settings(max_examples=6, deadline=None, derandomize=True, database=None)
@given(share=st.floats(0.0, 1.0), depth=st.floats(0.1, 0.4), pocket=st.tuples(st.floats(0.8, 1.6), st.floats(0.6, 1.0)),
       angle=st.floats(0.0, 90.0))
def test_the_close_in_round_passes_a_recess_behind_a_gap_only_the_radius_fits(registry, share, depth, pocket, angle):
    """A pocket behind a gap narrower than twice the radius plus the robot's margin, wider than
    twice the radius plus the close-in margin: the ordinary fill rounds sweep none of it, the
    close-in round sweeps most of it, and keeps the close-in margin from every wall."""
    from covplan.mission import RobotSpec
    from covplan.online.settings import ReplanSettings

    robot, close_in = RobotSpec(), ReplanSettings().close_in_margin
    assert close_in is not None
    narrow, wide = 2 * (robot.radius + close_in) + 0.005, 2 * (robot.radius + robot.margin) - 0.005
    gap = narrow + share * (wide - narrow)
    w, h = pocket
    area = shapely.union_all([box(0, 0, 4, 3), box(2 - gap / 2, 2.9, 2 + gap / 2, 3.0 + depth),
                              box(2 - w / 2, 3.0 + depth, 2 + w / 2, 3.0 + depth + h)])
    area, recess = rotate(area, angle, origin=(0, 0)), rotate(box(2 - w / 2, 3.0 + depth, 2 + w / 2, 3.0 + depth + h),
                                                             angle, origin=(0, 0))
    start = np.asarray(rotate(Point(0.4, 0.4), angle, origin=(0, 0)).coords[0])
    loop = begun_loop(registry, "close-in", {"polygon": np.asarray(area.exterior.coords[:-1]).tolist()}, start.tolist())
    parts = loop.parts
    cov, rp = parts.coverage, parts.replanner
    for y in np.arange(0.25, 2.9, 0.25):  # the room swept; the gap and the pocket left
        a, b = rotate(LineString([(0.25, y), (3.75, y)]), angle, origin=(0, 0)).coords
        cov.sweep(np.array(a), np.array(b))
    radius, margin = loop.mission.robot.radius, rp.budget.settings.close_in_margin
    assert margin is not None and margin < loop.mission.robot.margin
    swept: dict[bool, float] = {False: 0.0, True: 0.0}
    while rp.fill():
        closing_in = "close-in" in rp.replans[-1]["cause"]
        passes = [sg.points for sg in parts.route.segments if sg.kind == "sweep"]
        swept[closing_in] = max(swept[closing_in], shapely.union_all([swath(p, WIDTH) for p in passes]).intersection(
            recess).area / recess.area)
        route = np.vstack([sg.points for sg in parts.route.segments])
        # the centre spaces round a corner by chords (8 a quarter circle): up to 4 mm inside the arc
        assert shapely.distance(area.boundary, shapely.points(route)).min() >= radius + margin - 0.004
        for sg in parts.route.segments:
            for a, b in zip(sg.points[:-1], sg.points[1:], strict=True):
                cov.sweep(a, b)
    assert swept[False] < 0.05
    assert swept[True] >= 0.6


def test_a_robot_wedged_on_a_fill_route_goes_on_with_the_passes_clear_of_the_wedge(registry):
    """A fill route wedged at one pass: the passes clear of the wedge are driven on (linked from
    the robot round it), not thrown away by a re-plan that has nothing left in pieces."""
    from covplan.online.settings import GuardSettings

    loop = begun_loop(registry, "fill-wedge", {"polygon": ROOM}, [0.3, 0.3])
    parts = loop.parts
    cov, rp = parts.coverage, parts.replanner
    for y in np.arange(0.25, 3.0, 0.6):
        cov.sweep(np.array([0.25, y]), np.array([3.75, y]))
    assert rp.fill() and rp.on_fill_route
    passes = [sg.points for sg in parts.route.segments if sg.kind == "sweep"]
    assert len(passes) >= 3
    wedge = passes[0][len(passes[0]) // 2]
    n_replans = len(rp.replans)
    assert rp.escape(wedge, GuardSettings())
    assert len(rp.replans) == n_replans  # no re-plan: the fill route goes on
    radius = loop.mission.robot.radius
    after = [sg.points for sg in parts.route.segments if sg.kind == "sweep"]
    assert 1 <= len(after) < len(passes)
    disc = Point(*wedge).buffer(GuardSettings().keep_out + radius)
    assert not any(disc.intersects(LineString(p)) for p in after)
    assert parts.route.segments[0].kind == "transit"


def test_a_replan_with_nothing_left_keeps_the_fill_route_and_a_forced_one_does_not(registry, monkeypatch):
    """An area update or a deviation on a fill route re-plans and finds nothing in pieces worth a
    cell: the fill route is driven on (its slivers are no re-plan's); a forced re-plan (a wedge,
    the route's end) or an urgent one (an obstacle on the route ahead) replaces it."""
    from covplan.online.replanner import Replanner

    def nothing_left(self, here, reach, left):
        self.last_outcome = "nothing left"
        return [], 0, []

    loop = begun_loop(registry, "fill-kept", {"polygon": ROOM}, [0.3, 0.3])
    parts = loop.parts
    cov, rp = parts.coverage, parts.replanner
    for y in np.arange(0.25, 3.0, 0.6):
        cov.sweep(np.array([0.25, y]), np.array([3.75, y]))
    assert rp.fill()
    fill_route = list(parts.route.segments)
    monkeypatch.setattr(Replanner, "_plan_left", nothing_left)
    assert not rp.replan("area error")
    assert rp.replans[-1]["action"] == "kept the fill route"
    assert parts.route.segments == fill_route and rp.on_fill_route
    for how in ({"force": True}, {"urgent": True}):
        rp.on_fill_route, rp._last = True, -np.inf  # the fill route, again
        parts.route.set(fill_route)
        rp.replan("wedged or blocked", **how)
        assert rp.replans[-1]["action"] == "nothing left to cover" and not rp.on_fill_route
        assert not any(len(sg.points) for sg in parts.route.segments)


def sliver_area(region) -> float:
    return sum(g.area for g in slivers(region, WIDTH, 0.02)) / Polygon(ROOM).area


@pytest.mark.parametrize("rounds", [0])
def test_no_fill_round_when_they_are_off(registry, rounds):
    loop = begun_loop(registry, "no-fills", {"polygon": ROOM}, [0.3, 0.3])
    rp = loop.parts.replanner
    rp.budget.settings = rp.budget.settings.model_copy(update={"fill_rounds": rounds})
    loop.parts.coverage.sweep(np.array([0.25, 0.25]), np.array([3.75, 0.25]))
    assert not rp.fill()


def test_a_geometry_failure_in_a_fill_round_ends_it_with_a_note(registry, monkeypatch):
    """A GEOS robustness failure while the slivers are found drives no fill (the run ends as it
    would without fills) and says so, rather than losing the run's end."""
    import covplan.online.fills as fills

    def broken(*args, **kwargs):
        raise shapely.errors.GEOSException("TopologyException: side location conflict")

    loop = begun_loop(registry, "fill-fails", {"polygon": ROOM}, [0.3, 0.3])
    rp = loop.parts.replanner
    loop.parts.coverage.sweep(np.array([0.25, 0.25]), np.array([3.75, 0.25]))
    monkeypatch.setattr(fills, "fill_passes", broken)
    assert not rp.fill()
    assert any("fill round 1 failed" in n for n in rp.notes)


def test_the_close_in_round_keeps_robot_margin_from_obstacles_only_the_slam_map_shows(registry, monkeypatch):
    """The close-in margin is for the mapped walls: the free space of the close-in round keeps
    robot.margin less the close-in margin more from unmapped obstacles than the other rounds."""
    from covplan.online.replanner import Replanner

    loop = begun_loop(registry, "close-in-unmapped", {"polygon": [[0, 0], [4, 0], [4, 3], [0, 3]]}, [0.4, 0.4])
    rp = loop.parts.replanner
    extra: list[tuple[int, float]] = []
    real = Replanner.reach

    def reach(self, grid, here, extra_margin=0.0):
        extra.append((self.fills, extra_margin))
        return real(self, grid, here, extra_margin)

    monkeypatch.setattr(Replanner, "reach", reach)
    for y in (0.25, 1.5, 2.75):  # lines far apart: slivers for every round
        loop.parts.coverage.sweep(np.array([0.25, y]), np.array([3.75, y]))
    while rp.fill():
        pass
    rounds = rp.budget.settings.fill_rounds
    robot = loop.mission.robot
    assert rp.fills == rounds + 1
    assert {m for f, m in extra if f <= rounds} == {0.0}
    close = [m for f, m in extra if f > rounds]
    assert close and close == pytest.approx([robot.margin - rp.budget.settings.close_in_margin] * len(close))
