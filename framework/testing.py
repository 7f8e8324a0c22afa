"""Contract checks for plugin authors: run them from your own plugin's test suite.

Each function raises ``AssertionError`` with a message saying which invariant failed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from shapely.geometry import LineString, Polygon

from covplan.geometry import is_convex, partition_mismatch
from covplan.interfaces import (
    Controller,
    Decomposer,
    PatternPlanner,
    PlanContext,
    Robot,
    Slam,
    Stitcher,
    TransitPlanner,
)
from covplan.types import CellPattern, Odometry, Pose2D, Scan, Visit, wrap_angle


def check_partition(area: Polygon, cells: Sequence[Polygon], rel_tol: float = 1e-9) -> None:
    """The cells' union is the area (to ``rel_tol`` of its area) and their interiors are disjoint."""
    assert cells, "no cells"
    for i, c in enumerate(cells):
        assert isinstance(c, Polygon) and c.is_valid and c.area > 0, f"cell {i} is not a valid polygon with area"
    a = area.area
    diff = partition_mismatch(area, cells, rel_tol)
    assert diff <= rel_tol * a * 10 + 1e-12, f"union differs from the area by {diff:.3g} m^2 (area {a:.6g})"
    total = sum(c.area for c in cells)
    assert abs(total - a) <= max(rel_tol * a * 10, 1e-9), f"cells sum to {total:.9g} m^2, area is {a:.9g}: overlap"


def check_decomposition(decomposer: Decomposer, area: Polygon, context: PlanContext, convex: bool = True) -> list[Polygon]:
    """Run ``decomposer`` on ``area``; check the partition and (optionally) convexity."""
    cells = decomposer.decompose(area, context)
    check_partition(area, cells)
    if convex:
        bad = [i for i, c in enumerate(cells) if not is_convex(c, tol=1e-7)]
        assert not bad, f"cells {bad[:10]} are not convex"
    return cells


def check_stitching(stitcher: Stitcher, patterns: Sequence[CellPattern], start: np.ndarray,
                    transit: TransitPlanner) -> list[Visit]:
    """Every cell visited exactly once with a valid variant."""
    visits = stitcher.stitch(patterns, start, transit)
    cells = sorted(v.cell for v in visits)
    assert cells == list(range(len(patterns))), f"cells visited {cells}, expected each of 0..{len(patterns) - 1} once"
    assert all(v.variant in (0, 1, 2, 3) for v in visits), "variants must be 0..3"
    return visits


def check_transit(transit: TransitPlanner, area: Polygon, pairs: Sequence[tuple[np.ndarray, np.ndarray]],
                  tol: float = 1e-6) -> None:
    """Every link starts and ends at its query points and lies in the area (within ``tol``)."""
    transit.prepare(area, 0)
    grown = area.buffer(tol)
    for a, b in pairs:
        p = transit.link(np.asarray(a, float), np.asarray(b, float))
        assert np.allclose(p[0], a, atol=tol) and np.allclose(p[-1], b, atol=tol), "link endpoints differ from the query"
        assert grown.covers(LineString(p)) if len(p) > 1 else True, f"link {a} -> {b} leaves the area"


def rect_pattern(index: int, x: float, y: float, w: float, h: float, n_lines: int, vertical: bool) -> CellPattern:
    """A w x h rectangle at (x, y) swept by ``n_lines`` lines along x (or y when vertical)."""
    from shapely.geometry import box

    lines = []
    for t in np.linspace(0.15, 0.85, n_lines):
        if vertical:
            lines.append(np.array([[x + t * w, y + 0.1 * h], [x + t * w, y + 0.9 * h]]))
        else:
            lines.append(np.array([[x + 0.1 * w, y + t * h], [x + 0.9 * w, y + t * h]]))
    return CellPattern(index, box(x, y, x + w, y + h), np.pi / 2 if vertical else 0.0, lines)


def rectangle_patterns(n: int, rng: np.random.Generator, pitch: float = 4.0,
                       size: tuple[float, float] = (1.5, 3.0)) -> list[CellPattern]:
    """``n`` synthetic cells for stitcher tests and benchmarks: rectangles on a jittered grid of
    ``pitch`` metres, sides drawn from ``size``, each with 1-4 sweep lines along x or y."""
    side = int(np.ceil(np.sqrt(n)))
    pats = []
    for i in range(n):
        gx, gy = divmod(i, side)
        x, y = gx * pitch + rng.uniform(0, 0.5), gy * pitch + rng.uniform(0, 0.5)
        w, h = rng.uniform(size[0], size[1], 2)
        k = int(rng.integers(1, 5))
        vertical = bool(rng.integers(0, 2))
        pats.append(rect_pattern(i, x, y, w, h, k, vertical))
    return pats


def pillar_room(n: int, seed: int) -> tuple[list[CellPattern], np.ndarray, Polygon]:
    """A stitching instance at scale: ``n`` :func:`rectangle_patterns` cells on a jittered 5 m
    grid in a room with a pillar between every 2 x 2 block (so many straight joins are blocked
    and transits bend); (patterns, start point in a corner, area oriented CCW)."""
    from shapely.geometry.polygon import orient

    rng = np.random.default_rng(seed)
    pats = rectangle_patterns(n, rng, pitch=5.0, size=(2.0, 3.5))
    side = int(np.ceil(np.sqrt(n)))
    size = side * 5.0
    pillars = [
        [(gx * 5 + 4.1, gy * 5 + 4.1), (gx * 5 + 4.1, gy * 5 + 4.9), (gx * 5 + 4.9, gy * 5 + 4.9), (gx * 5 + 4.9, gy * 5 + 4.1)]
        for gx in range(side - 1)
        for gy in range(side - 1)
    ]
    area = orient(Polygon([(-1, -1), (size, -1), (size, size), (-1, size)], pillars), 1.0)
    return pats, np.array([-0.5, -0.5]), area


# ----- Every kind: the class, and one run of its methods ----------------------------------


def check_plugin_class(cls: type) -> None:
    """The class a registry entry names: a ``name``, a ``description``, a ``Params`` model that
    forbids unknown options and builds with its defaults, every option described, every preset
    valid."""
    from pydantic import ValidationError

    from covplan.interfaces import KINDS, Options, Plugin

    assert isinstance(cls, type) and issubclass(cls, Plugin), f"{cls!r} is not a covplan Plugin class"
    assert any(issubclass(cls, base) for base in KINDS.values()), f"{cls.__name__} derives from no stage interface"
    assert isinstance(cls.name, str) and cls.name.isidentifier(), f"{cls.__name__}.name {cls.name!r} is not an identifier"
    assert cls.description.strip(), f"plugin {cls.name!r} has no description"
    assert issubclass(cls.Params, Options), f"{cls.name}.Params does not derive from covplan.interfaces.Options"
    try:
        cls.Params(no_such_option_for_the_contract=1)
    except ValidationError:
        pass
    else:
        raise AssertionError(f"{cls.name}.Params accepts unknown options")
    cls.Params()  # every option has a default
    undocumented = [k for k, f in cls.Params.model_fields.items() if not (f.description or "").strip()]
    assert not undocumented, f"{cls.name}: options without a description: {undocumented}"
    for preset, options in cls.presets.items():
        try:
            cls.Params.model_validate(options)
        except ValidationError as exc:
            raise AssertionError(f"{cls.name}: preset {preset!r} does not validate: {exc.errors()[0]['msg']}") from None


def check_pattern(planner: PatternPlanner, cell: Polygon, spacing: float, width: float) -> CellPattern:
    """A pattern of ``cell`` (the whole area): its lines lie in the cell, its four variants start
    and end where :meth:`CellPattern.endpoints` says, and their union of swaths covers the cell's
    interior away from the walls."""
    pat = planner.pattern(cell, spacing, width, index=0, area=cell, clearance=0.0)
    assert isinstance(pat, CellPattern), f"pattern() returned {type(pat).__name__}, not CellPattern"
    assert pat.lines, "no sweep lines in a cell many swaths wide"
    grown = cell.buffer(1e-6)
    for i, line in enumerate(pat.lines):
        assert np.shape(line) == (2, 2), f"line {i} has shape {np.shape(line)}, expected (2, 2)"
        assert grown.covers(LineString(line)), f"line {i} leaves the cell"
    for k in range(4):
        poly = pat.variant(k)
        a, b = pat.endpoints(k)
        assert np.allclose(poly[0], a) and np.allclose(poly[-1], b), f"variant {k} does not start/end at endpoints({k})"
        assert grown.covers(LineString(poly)), f"variant {k} leaves the cell"
    swath = LineString(pat.variant(0)).buffer(width / 2, cap_style="flat")
    core = cell.buffer(-width)
    if not core.is_empty:
        missed = core.difference(swath).area / core.area
        assert missed < 0.02, f"the swath misses {missed:.1%} of the cell's interior"
    return pat


def _box_scan(pose: np.ndarray, half: tuple[float, float], n: int, max_range: float) -> Scan:
    """The exact scan of an axis-aligned box room centred at the origin, from ``pose``."""
    x, y, th = pose
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False)
    world = th + angles
    c, s = np.cos(world), np.sin(world)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (half[0] - x) / c, np.where(c < 0, (-half[0] - x) / c, np.inf))
        ty = np.where(s > 0, (half[1] - y) / s, np.where(s < 0, (-half[1] - y) / s, np.inf))
    r = np.minimum(tx, ty)
    r = np.where(r < max_range, r, np.nan)
    return Scan(0.0, angles, r, max_range)


def check_slam(slam: Slam, seed: int = 0, steps: int = 20) -> None:
    """Drive ``slam`` 1 m along +x in a 6 x 4 m box room with exact odometry and scans: the pose
    stays within 0.2 m / 5 deg of the truth, the trajectory has rows (t, x, y, theta), and the
    map marks walls occupied and the robot's surroundings free."""
    from covplan.grid import OccupancyGrid

    half = (3.0, 2.0)
    start = Pose2D(-0.5, 0.0, 0.0)
    slam.reset(start, seed)
    truth = np.array([start.x, start.y, start.theta])
    step = 1.0 / steps
    for i in range(steps):
        slam.predict(Odometry(0.1 * (i + 1), Pose2D(step, 0.0, 0.0)))
        truth[0] += step
        scan = _box_scan(truth, half, 360, 8.0)
        scan.t = 0.1 * (i + 1)
        slam.correct(scan)
    pose = slam.pose
    assert isinstance(pose, Pose2D), f"pose is {type(pose).__name__}, not Pose2D"
    err = float(np.hypot(pose.x - truth[0], pose.y - truth[1]))
    assert err < 0.2, f"after 1 m with exact odometry the pose is {err:.3f} m off"
    assert abs(float(wrap_angle(pose.theta - truth[2]))) < np.radians(5), "heading drifted by over 5 deg"
    traj = np.asarray(slam.trajectory())
    assert traj.ndim == 2 and traj.shape[1] == 4 and len(traj) >= 1, f"trajectory has shape {traj.shape}, expected (n, 4)"
    assert np.all(np.isfinite(traj)), "trajectory has non-finite values"
    grid = slam.occupancy_grid()
    assert isinstance(grid, OccupancyGrid), f"occupancy_grid() is {type(grid).__name__}"
    wall = grid.world_to_cell(np.array([[half[0], 0.0], [-half[0], 0.0], [0.0, half[1]]]))
    assert grid.in_grid(wall).all(), "the walls seen are outside the map"
    here = grid.world_to_cell(np.array([[truth[0], truth[1]]]))[0]
    assert grid.in_grid(here), "the robot's position is outside the map"
    probs = grid.probabilities()
    assert probs[here[1], here[0]] < 0.5, "the robot's cell is not free in the map"
    near = [probs[max(0, iy - 1):iy + 2, max(0, ix - 1):ix + 2].max() for ix, iy in wall]
    assert min(near) > 0.5, "a wall the scans saw is not occupied in the map"


def check_robot(robot: Robot, world: Polygon | None, seed: int = 0) -> None:
    """Use ``robot`` as the online loop does: configure, enter, drive, wait, read odometry and
    scans, stop, exit; its clock advances, its odometry follows the command, exit is idempotent."""
    robot.configure(world, Pose2D(0.0, 0.0, 0.0), seed, radius=0.17)
    with robot:
        t0 = robot.now()
        robot.read_odometry()
        robot.drive(0.1, 0.0)
        travelled = 0.0
        for _ in range(10):
            robot.wait(0.1)
            odo = robot.read_odometry()
            assert isinstance(odo, Odometry), f"read_odometry() gave {type(odo).__name__}"
            travelled += odo.delta.x
        scan = robot.read_scan()
        assert scan is None or (isinstance(scan, Scan) and len(scan.angles) == len(scan.ranges)), "bad scan"
        robot.stop()
        assert robot.now() > t0, "the robot's clock did not advance"
        assert 0.05 < travelled < 0.2, f"driving 0.1 m/s for 1 s gave {travelled:.3f} m of odometry"
        assert robot.health() is not None
    robot.close()  # a second close is safe


def check_controller(controller: Controller, max_steps: int = 4000, dt: float = 0.05) -> None:
    """Follow an L-shaped path with a perfect unicycle: ``done`` comes, the end is within 0.3 m,
    and the cross-track error stays under half a metre."""
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0]])
    controller.reset(path)
    x = y = th = 0.0
    worst = 0.0
    for _ in range(max_steps):
        if controller.done:
            break
        v, w = controller.command(Pose2D(x, y, th))
        assert np.isfinite(v) and np.isfinite(w), "non-finite command"
        x += v * np.cos(th) * dt
        y += v * np.sin(th) * dt
        th = float(wrap_angle(th + w * dt))
        worst = max(worst, abs(controller.cross_track_error))
    assert controller.done, f"not done after {max_steps * dt:.0f} s on a 5 m path"
    assert np.hypot(x - 3.0, y - 2.0) < 0.3, f"stopped at ({x:.2f}, {y:.2f}), not at the path's end"
    assert worst < 0.5, f"cross-track error reached {worst:.2f} m"
