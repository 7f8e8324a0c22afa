"""Synthetic building floors for the room tests and benchmark: a corridor with rooms on both sides,
doors through the walls, jagged walls and furniture specks, all from one seed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon, box


@dataclass
class Floor:
    area: Polygon
    rooms: list[Polygon]  # each room's rectangle (free space before jags and specks)
    corridor: Polygon


def synthetic_floor(seed: int, n_rooms: int = 4, room_w: float = 4.0, room_d: float = 3.5,
                    corridor_w: float = 1.6, wall: float = 0.15, door: float = 0.8,
                    jag: float = 0.05, specks: int = 2) -> Floor:
    """Rooms ``room_w`` x ``room_d`` (sizes varied by up to 20 %) above and below a corridor
    ``corridor_w`` wide, each joined to it by a door ``door`` wide through a wall ``wall`` thick;
    walls jagged by notches up to ``jag`` deep, and ``specks`` small square obstacles (0.1-0.2 m)
    per room away from its walls. The corridor runs the floor's length."""
    rng = np.random.default_rng(seed)
    top = (n_rooms + 1) // 2
    bottom = n_rooms - top
    rooms, doors = [], []
    y_c0, y_c1 = 0.0, corridor_w
    x = 0.0
    xs_top, xs_bot = [], []
    for _ in range(top):
        w = room_w * rng.uniform(0.8, 1.2)
        xs_top.append((x, x + w))
        x += w + wall
    length_top = x - wall
    x = 0.0
    for _ in range(bottom):
        w = room_w * rng.uniform(0.8, 1.2)
        xs_bot.append((x, x + w))
        x += w + wall
    length = max(length_top, x - wall if bottom else 0.0)
    corridor = box(0.0, y_c0, length, y_c1)
    for (x0, x1), up in [(s, True) for s in xs_top] + [(s, False) for s in xs_bot]:
        d = room_d * rng.uniform(0.8, 1.2)
        r = box(x0, y_c1 + wall, x1, y_c1 + wall + d) if up else box(x0, y_c0 - wall - d, x1, y_c0 - wall)
        rooms.append(r)
        cx = rng.uniform(x0 + 0.3 + door / 2, x1 - 0.3 - door / 2)
        doors.append(box(cx - door / 2, y_c1, cx + door / 2, y_c1 + wall) if up
                     else box(cx - door / 2, y_c0 - wall, cx + door / 2, y_c0))
    free = shapely.union_all([corridor, *rooms, *doors])
    notches = []
    if jag > 0:
        for r in rooms:
            x0, y0, x1, y1 = r.bounds
            for _ in range(6):  # notches into the walls, never through them
                along = rng.uniform(x0 + 0.2, x1 - 0.6)
                depth = rng.uniform(0.01, jag)
                wide = rng.uniform(0.05, 0.4)
                y_edge = y1 if rng.random() < 0.5 else y0
                if (y_edge == y0 and y0 > 0) or (y_edge == y1 and y1 < 0):
                    continue  # that wall faces the corridor: leave its door alone
                notches.append(box(along, y_edge, along + wide, y_edge + depth) if y_edge == y1
                               else box(along, y_edge - depth, along + wide, y_edge))
    area = shapely.union_all([free, *notches]) if notches else free
    holes = []
    for r in rooms:
        x0, y0, x1, y1 = r.bounds
        for _ in range(specks):
            s = rng.uniform(0.1, 0.2)
            cx, cy = rng.uniform(x0 + 0.8, x1 - 0.8), rng.uniform(y0 + 0.8, y1 - 0.8)
            holes.append(box(cx - s / 2, cy - s / 2, cx + s / 2, cy + s / 2))
    if holes:
        area = area.difference(shapely.union_all(holes))
    area = shapely.geometry.polygon.orient(area, 1.0)
    assert isinstance(area, Polygon) and area.is_valid
    return Floor(area, rooms, corridor)


def placed(floor: Floor, angle_deg: float = 0.0, offset: tuple[float, float] = (0.0, 0.0)) -> Floor:
    """The same floor turned by ``angle_deg`` about the origin, then moved by ``offset`` (a
    surveyed frame: UTM-sized offsets are what a floor plan or a field comes in)."""
    from shapely import affinity

    def move(g):
        return affinity.translate(affinity.rotate(g, angle_deg, origin=(0.0, 0.0)), *offset)

    return Floor(move(floor.area), [move(r) for r in floor.rooms], move(floor.corridor))
