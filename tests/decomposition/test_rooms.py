"""Room segmentation and the ``rooms`` decomposition over generated floors (a corridor, rooms
behind doors, jagged walls, furniture specks) and the shared IPA maps."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon, box

import covplan
from covplan.geometry import partition_mismatch
from covplan.interfaces import PlanContext
from covplan.planner import check_partition, plan_area
from covplan_plugins.decomposition._rooms_segmentation import (
    dominant_direction,
    order_rooms,
    path_cost,
    regularise,
    segment_rooms,
)

sys.path.insert(0, str(Path(__file__).parent))
from floors import placed, synthetic_floor  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
IPA = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data")) / "maps" / "ipa"
IPA_MAPS = sorted(IPA.glob("*.yaml")) if IPA.is_dir() else []

floors = st.builds(
    synthetic_floor,
    seed=st.integers(0, 10_000),
    n_rooms=st.integers(2, 5),
    jag=st.sampled_from([0.0, 0.03, 0.06]),
    specks=st.integers(0, 3),
)
FEW = settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


@FEW
@given(floors)
def test_rooms_partition_the_floor_and_each_room_is_found(floor) -> None:
    seg = segment_rooms(floor.area, door_width=1.0)
    assert all(isinstance(r, Polygon) and r.is_valid for r in seg.rooms)
    assert partition_mismatch(floor.area, seg.rooms) <= 1e-6 * floor.area.area
    assert abs(sum(r.area for r in seg.rooms) - floor.area.area) <= 1e-6 * floor.area.area
    # a door narrower than door_width splits: every room is (nearly all) one segment of its own
    owner = []
    for r in floor.rooms:
        shares = [r.intersection(s).area / r.area for s in seg.rooms]
        k = int(np.argmax(shares))
        assert shares[k] > 0.95, f"room {r.bounds} split: {sorted(shares)[-3:]}"
        owner.append(k)
    assert len(set(owner)) == len(floor.rooms), "two rooms merged into one segment"
    # the corridor is a segment of its own, joined to every room by a door
    corridor = int(np.argmax([floor.corridor.intersection(s).area for s in seg.rooms]))
    assert corridor not in owner
    for k in owner:
        assert (min(k, corridor), max(k, corridor)) in seg.doors


@pytest.mark.xfail(strict=True, reason="known limitation: on this generated floor the corridor and the "
                   "room below it at x 0-3.75 come out as one segment (found by the property above)")
def test_rooms_known_merge_of_a_corridor_with_a_room() -> None:
    floor = synthetic_floor(15, n_rooms=4, jag=0.0, specks=0)
    seg = segment_rooms(floor.area, door_width=1.0)
    corridor = int(np.argmax([floor.corridor.intersection(s).area for s in seg.rooms]))
    owners = [int(np.argmax([r.intersection(s).area for s in seg.rooms])) for r in floor.rooms]
    assert corridor not in owners


def test_a_passage_wider_than_the_door_width_joins_two_rooms() -> None:
    two = box(0, 0, 4, 4).union(box(4, 1, 4.3, 3.2)).union(box(4.3, 0, 8, 4))  # a 2.2 m gap
    assert len(segment_rooms(two, door_width=1.0).rooms) == 1
    assert len(segment_rooms(two, door_width=1.0, max_door_width=2.4).rooms) == 2
    assert len(segment_rooms(two, door_width=2.4).rooms) == 2


@settings(max_examples=4, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(floors)
def test_cells_partition_and_the_plan_stays_inside(floor) -> None:
    from covplan.plugins import default_registry

    reg = default_registry()
    pattern = reg.get("pattern", "boustrophedon").cls()
    decomposer = reg.get("decomposition", "rooms").cls()
    start = np.array(floor.corridor.representative_point().coords[0])
    ctx = PlanContext(start=start, spacing=0.5, coverage_width=0.5, seed=0, pattern=pattern, clearance=0.17)
    cells = decomposer.decompose(floor.area, ctx)
    check_partition(floor.area, cells)
    # few cells: jags make none (a room near-convex after smoothing them is one or two cells), a
    # furniture speck a few (a cut through it, or cells around it)
    specks = len(floor.area.interiors)
    assert len(cells) <= 3 * (len(floor.rooms) + 1) + 4 * specks
    plan = plan_area(floor.area, start, decomposer=decomposer, pattern=pattern,
                     stitcher=reg.get("stitching", "room_order").cls(),
                     transit=reg.get("transit", "visibility").cls(), spacing=0.5, width=0.5,
                     clearance=0.17, score=True)
    assert floor.area.buffer(1e-6).covers(LineString(plan.path))
    # lines crossing a furniture speck keep their longest piece only (the pattern's clipping)
    assert plan.metrics["coverage_ratio"] > 0.75


def test_cells_come_room_by_room() -> None:
    """The visiting order leaves a room once: each room's cells are consecutive."""
    from covplan.plugins import default_registry

    floor = synthetic_floor(3, n_rooms=5, specks=3)
    reg = default_registry()
    pattern = reg.get("pattern", "boustrophedon").cls()
    start = np.array([0.3, 0.8])
    ctx = PlanContext(start=start, spacing=0.5, coverage_width=0.5, seed=0, pattern=pattern, clearance=0.17)
    cells = reg.get("decomposition", "rooms").cls().decompose(floor.area, ctx)
    which = []
    for c in cells:
        shares = [c.intersection(r).area for r in [*floor.rooms, floor.corridor]]
        which.append(int(np.argmax(shares)) if max(shares) > 0.5 * c.area else -1)
    which = [k for k in which if k >= 0]  # door frames: pieces of no room in particular
    runs = [k for i, k in enumerate(which) if i == 0 or which[i - 1] != k]
    rooms_only = [k for k in runs if k < len(floor.rooms)]
    assert len(rooms_only) == len(set(rooms_only)), f"a room visited twice: {which}"


def test_dominant_direction_of_a_rotated_jagged_rectangle() -> None:
    import shapely.affinity

    floor = synthetic_floor(5, n_rooms=2, jag=0.06)
    for deg in (0.0, 17.0, 40.0):
        rot = shapely.affinity.rotate(floor.area, deg, origin=(0, 0))
        got = np.degrees(dominant_direction(rot))
        assert min(abs(got - deg % 90), 90 - abs(got - deg % 90)) < 1.0


def test_regularise_closes_specks_and_jags() -> None:
    room = box(0, 0, 5, 4).union(box(1, 4, 1.2, 4.04)).difference(box(2, 2, 2.1, 2.1))
    reg = regularise(room, 0.25)
    assert not reg.interiors
    assert len(reg.exterior.coords) - 1 <= 6
    assert reg.symmetric_difference(box(0, 0, 5, 4)).area < 0.05


def test_order_rooms_is_exact_for_few_and_good_for_many() -> None:
    import itertools

    rng = np.random.default_rng(4)
    p = rng.random((8, 2)) * 30
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    best = min(path_cost([0, *q], d) for q in itertools.permutations(range(1, 8)))
    assert path_cost(order_rooms(d, 0), d) == pytest.approx(best)
    p = rng.random((60, 2)) * 30
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    order = order_rooms(d, 0)
    assert sorted(order) == list(range(60)) and order[0] == 0
    # 2-opt leaves no crossing: a random tour of 60 points is about 8x longer than a good one
    assert path_cost(order, d) < 0.2 * path_cost(list(range(60)), d)


@pytest.mark.slow
@pytest.mark.skipif(not IPA_MAPS, reason=f"no IPA maps at {IPA} (set COVPLAN_SHARED_DATA)")
def test_ipa_floors_segment_into_rooms_that_partition_them() -> None:
    from covplan.mission import load_mission
    from covplan.planner import prepare
    from covplan.plugins import default_registry

    reg = default_registry()
    for f in IPA_MAPS[:6]:
        mission = load_mission({"name": f.stem, "area": {"file": str(f)}}, reg)
        area = prepare(mission).polygon
        seg = segment_rooms(area)
        assert partition_mismatch(area, seg.rooms) <= 1e-6 * area.area, f.stem
        # an office floor has rooms: at least one per 100 m2, and no room is a speck
        assert len(seg.rooms) >= area.area / 100.0, f"{f.stem}: {len(seg.rooms)} rooms in {area.area:.0f} m2"
        assert min(r.area for r in seg.rooms) >= 1.0
        assert len(seg.doors) >= len(seg.rooms) - 1


@pytest.mark.slow
@pytest.mark.skipif(not IPA_MAPS, reason=f"no IPA maps at {IPA} (set COVPLAN_SHARED_DATA)")
def test_an_ipa_floor_plans_room_by_room_inside_the_area() -> None:
    f = IPA / "lab_ipa_furnitures.yaml"
    if not f.exists():
        pytest.skip(f"{f} is absent")
    mission = {"name": "lab_ipa", "seed": 1, "area": {"file": str(f)},
               "robot": {"plugin": "simulated", "coverage_width": 0.5},
               "decomposition": {"plugin": "rooms"}, "stitching": {"plugin": "room_order"},
               "transit": {"plugin": "visibility"}, "slam": {"plugin": "odometry"}}
    plan = covplan.plan(mission)
    assert plan.area.buffer(1e-6).covers(LineString(plan.path))
    assert plan.metrics["coverage_ratio"] > 0.8


def test_room_order_keeps_the_order_and_picks_the_best_variants() -> None:
    """The stitcher's variants for the given order are the best of all 4^n (straight transits)."""
    import itertools

    from covplan.plugins import default_registry
    from covplan.types import Visit
    from covplan_plugins.stitching._tsp import route_cost, transit_blocks, variant_lengths

    reg = default_registry()
    pattern = reg.get("pattern", "boustrophedon").cls()
    area = box(0, 0, 12, 8)
    cells = [box(0, 0, 4, 8), box(4, 0, 8, 3), box(4, 3, 8, 8), box(8, 0, 12, 8)]
    pats = [pattern.pattern(c, 0.5, 0.5, i, area) for i, c in enumerate(cells)]
    transit = reg.get("transit", "straight").cls()
    transit.prepare(area, 0)
    start = np.array([0.1, 0.1])
    cls = reg.get("stitching", "room_order").cls
    visits = cls(cls.Params(window=0, exact_window=0)).stitch(pats, start, transit)
    assert [v.cell for v in visits] == [0, 1, 2, 3]
    s0, a = transit_blocks(pats, start, transit)
    w = variant_lengths(pats)
    v0, e = s0 + w, a + w[None, None, :, :]
    best = min(route_cost([Visit(i, k) for i, k in enumerate(ks)], v0, e)
               for ks in itertools.product(range(4), repeat=4))
    assert route_cost(visits, v0, e) == pytest.approx(best)
    # local moves and exact windows (the defaults) never make the route longer
    moved = cls().stitch(pats, start, transit)
    assert sorted(v.cell for v in moved) == [0, 1, 2, 3]
    assert route_cost(moved, v0, e) <= best + 1e-9


def test_room_distances_follow_the_doors() -> None:
    """Two rooms side by side whose door is at the far end: the way between them is longer than
    the straight line through the wall."""
    from covplan_plugins.decomposition._rooms_segmentation import geodesic_distances, room_distances

    a, b = box(0, 0, 4, 10), box(4.2, 0, 8.2, 10)
    floor = a.union(b).union(box(4, 9, 4.2, 9.8))
    seg = segment_rooms(floor)
    assert len(seg.rooms) == 2 and len(seg.doors) == 1
    d = room_distances(seg)
    assert d[0, 1] > 1.5 * 4.2
    g = geodesic_distances(floor, np.array([[2.0, 1.0], [6.2, 1.0]]), 0.1)
    assert g[0, 1] > 16.0  # up to the door at y 9-9.8 and back down


def _plan_guarded(mission: dict, seconds: int = 120):
    """covplan.plan, failing (as a hang) past ``seconds``: planning must end on any floor."""
    import signal

    def hang(*_):
        raise AssertionError(f"planning did not finish in {seconds} s")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(seconds)
    try:
        return covplan.plan(mission)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


placed_floors = st.builds(
    placed,
    floors,
    angle_deg=st.sampled_from([0.0, 17.0, 90.0, 233.0]),
    offset=st.sampled_from([(0.0, 0.0), (-40.0, 12.5), (512_345.0, 5_412_345.0)]),
)


@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(placed_floors, st.sampled_from(["rooms", "auto"]))
def test_a_floor_plan_stays_inside_and_meets_its_target_or_says_so(floor, decomposition) -> None:
    """Turned and moved floors (up to UTM offsets): the route stays inside the area given (in the
    caller's frame), the rooms partition it, and the plan meets the coverage target or a note
    says by how much it falls short."""
    area = floor.area
    seg = segment_rooms(area, door_width=1.0)
    assert partition_mismatch(area, seg.rooms) <= 1e-6 * area.area
    start = floor.corridor.representative_point()
    mission = {"name": "floor", "start": [start.x, start.y],
               "area": {"polygon": [list(p) for p in area.exterior.coords[:-1]],
                        "holes": [[list(p) for p in r.coords[:-1]] for r in area.interiors]},
               "decomposition": decomposition,
               "stitching": "room_order" if decomposition == "rooms" else "modified_tsp"}
    plan = _plan_guarded(mission)
    route = plan.frame.to_output(plan.path)
    scale = max(1.0, *map(abs, area.bounds))
    assert float(shapely.distance(area, shapely.points(route)).max()) <= 1e-6 * scale
    if plan.metrics["coverage_met"] < 1.0:
        assert any("short of the target" in n for n in plan.notes), plan.notes
    else:
        assert plan.metrics["coverage_ratio"] >= plan.metrics["coverage_target"] - 1e-9


def test_auto_plans_rooms_in_its_own_room_order() -> None:
    """auto's rooms candidate is stitched with room_order (a TSP stitcher would mix the rooms);
    the other candidates use the mission's stitcher."""
    from covplan_plugins.decomposition.auto import Auto
    from covplan_plugins.stitching.room_order import RoomOrder

    alts = {lab: own for lab, _, _, own in Auto().alternatives(box(0, 0, 6, 4), None)}
    assert isinstance(alts["rooms"], RoomOrder)
    assert alts["msa_ear_clip"] is None and alts["bcd"] is None
    floor = synthetic_floor(11, n_rooms=4, specks=1)
    start = floor.corridor.representative_point()
    mission = {"name": "floor", "start": [start.x, start.y],
               "area": {"polygon": [list(p) for p in floor.area.exterior.coords[:-1]],
                        "holes": [[list(p) for p in r.coords[:-1]] for r in floor.area.interiors]}}
    # every candidate finished, so that rooms' figures are in the note
    auto = covplan.plan({**mission, "decomposition": {"plugin": "auto", "finished_candidates": 0}})
    rooms = covplan.plan({**mission, "decomposition": "rooms", "stitching": "room_order"})
    note = next(n for n in auto.notes if n.startswith("decomposition auto chose"))
    assert f"rooms: path {rooms.metrics['path_length_m']:.1f} m" in note
    assert auto.metrics["path_length_m"] <= rooms.metrics["path_length_m"] + 1e-6 or not rooms.metrics["coverage_met"]


def test_chain_hops_are_the_transit_costs_pair_by_pair() -> None:
    """The batched hop table equals the transit's 4 x 4 cost blocks asked pair by pair (around a
    hole, where straight hops are blocked)."""
    from covplan.plugins import default_registry
    from covplan_plugins.stitching._tsp import endpoint_table
    from covplan_plugins.stitching.room_order import chain_hops, hop_costs

    reg = default_registry()
    cls = reg.get("pattern", "boustrophedon").cls
    pattern = cls(cls.Params(walls="spurs"))  # every cell, the 1 m strips too, gets lines of its own
    area = box(0, 0, 12, 8).difference(box(5, 1, 7, 7))
    cells = [box(0, 0, 5, 8), box(5, 7, 7, 8), box(7, 0, 12, 8), box(5, 0, 7, 1)]
    pats = [pattern.pattern(c.intersection(area), 0.5, 0.5, i, area) for i, c in enumerate(cells)]
    transit = reg.get("transit", "visibility").cls()
    transit.prepare(area.buffer(-0.2), 0)
    start = np.array([0.5, 0.5])
    pairs = [(-1, 0), (0, 2), (2, 1), (1, 3), (0, 3)]
    got = chain_hops(pats, start, transit, pairs)
    st_, en = endpoint_table(pats)
    for a, b in pairs:
        src = np.repeat(start[None], 4, axis=0) if a < 0 else en[a]
        assert np.allclose(got[(a, b)], hop_costs(transit, src, st_[b]), atol=1e-9), (a, b)
    assert (got[(0, 2)] > np.linalg.norm(en[0][:, None] - st_[2][None], axis=2) + 1e-6).any()
