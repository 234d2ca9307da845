"""Furniture layout: put pieces into an axis-aligned room without overlaps (shapely polygons).

Room frame: floor z = 0, interior x in [-sx/2, sx/2], y in [-sy/2, sy/2]. Walls are numbered
0 (y = -sy/2), 1 (x = +sx/2), 2 (y = +sy/2), 3 (x = -sx/2); a wall's ``along`` axis is +x for
walls 0 and 2 and +y for walls 1 and 3 (the window offsets of :mod:`hiss_gen.compose.room` use
the same axis).

Every placed piece keeps its ``body`` (footprint, with the height range it occupies) and a
``zone``: the floor space in front of it (0.5 m for wall pieces, all around for free-standing
ones) that must stay free so it can be reached and seen. A new piece is accepted when its body
misses every other body and zone whose height range it shares, its zone misses every other
floor-standing body, and it does not cover a window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon, box
from shapely.affinity import rotate, translate

from hiss_gen.compose.sampling import uniform

WALL_OUTWARD = ((0.0, -1.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0))
WALL_ALONG = ((1.0, 0.0), (0.0, 1.0), (1.0, 0.0), (0.0, 1.0))
#: Yaw that turns a piece's local +y (its back) towards each wall.
WALL_YAW = (math.pi, -math.pi / 2, 0.0, math.pi / 2)

FRONT_CLEARANCE = 0.5  # m of free floor in front of a wall piece
FREE_CLEARANCE = 0.45  # m around a free-standing piece
WALL_GAP = 0.01  # m between a piece's back and the wall
BODY_GAP = 0.03  # m between bodies


@dataclass
class WindowCut:
    """A window on ``wall``: centre ``along`` (m, on the wall's along axis), ``width``, and its
    bottom/top heights ``z0``/``z1`` above the floor."""

    wall: int
    along: float
    width: float
    height: float
    z0: float

    @property
    def z1(self) -> float:
        return self.z0 + self.height


@dataclass
class Placed:
    body: Polygon
    zone: Polygon
    z_range: tuple[float, float]
    wall: int | None = None
    along: tuple[float, float] | None = None


@dataclass
class Placement:
    """Where a piece went: local frame origin ``(x, y)`` on the floor and ``yaw`` radians;
    ``footprint`` its local (xmin, xmax, ymin, ymax); ``slot`` its index in the layout."""

    x: float
    y: float
    yaw: float
    wall: int | None
    footprint: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    slot: int = -1


def wall_length(room_xy, wall: int) -> float:
    return float(room_xy[0] if wall in (0, 2) else room_xy[1])


def _overlaps(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] < b[1] and b[0] < a[1]


def _poly(fp, x, y, yaw) -> Polygon:
    xmin, xmax, ymin, ymax = fp
    p = box(xmin, ymin, xmax, ymax)
    return translate(rotate(p, yaw, origin=(0, 0), use_radians=True), x, y)


class Layout:
    """Placement state of one room (``room_xy`` = (sx, sy) interior metres)."""

    def __init__(self, room_xy, windows: list[WindowCut]):
        self.room_xy = (float(room_xy[0]), float(room_xy[1]))
        self.windows = windows
        self.placed: list[Placed] = []
        hx, hy = self.room_xy[0] / 2, self.room_xy[1] / 2
        self.room = box(-hx, -hy, hx, hy)

    def try_place(
        self, rng: np.random.Generator, footprint, z_range, place: str, tries: int = 200
    ) -> Placement | None:
        """Sample a pose for a piece with local ``footprint`` (xmin, xmax, ymin, ymax) occupying
        heights ``z_range``; ``place`` in wall/corner/center/any. Returns None after ``tries``."""
        for _ in range(tries):
            mode = place
            if mode == "any":
                mode = "wall" if rng.random() < 0.5 else "center"
            cand = (
                self._wall_candidate(rng, footprint, z_range, mode == "corner")
                if mode in ("wall", "corner")
                else self._free_candidate(rng, footprint)
            )
            if cand is None:
                continue
            placement, placed = cand
            placed.z_range = (float(z_range[0]), float(z_range[1]))
            if self._accept(placed):
                return self._commit(placement, placed, footprint)
        return None

    def _commit(self, placement, placed, footprint) -> Placement:
        placement.footprint = tuple(float(v) for v in footprint)
        placement.slot = len(self.placed)
        self.placed.append(placed)
        return placement

    def try_place_near(
        self,
        rng: np.random.Generator,
        footprint,
        z_range,
        ref: Placement,
        relation: str,
        tries: int = 60,
    ) -> Placement | None:
        """Place a piece relative to an already placed one (``ref``), with the same yaw:

        * ``front``: centred (+- 10 % of its width) 0.3-0.5 m in front of it (a coffee table
          before a sofa);
        * ``side``: beside it, 2-10 cm away, backs aligned (nightstands by a bed); alternates
          left / right;
        * ``above``: same back line, somewhere along its width (wall cabinets over a counter).

        The new piece may enter ``ref``'s clearance zone (not its body). None after ``tries``."""
        xmin, xmax, ymin, ymax = footprint
        rx0, rx1, ry0, ry1 = ref.footprint
        c, s = math.cos(ref.yaw), math.sin(ref.yaw)
        for k in range(tries):
            if relation == "front":
                lx = (rx0 + rx1) / 2 + uniform(rng, (-0.1, 0.1)) * (rx1 - rx0) - (xmin + xmax) / 2
                ly = ry0 - uniform(rng, (0.3, 0.5)) - ymax
            elif relation == "side":
                gap = uniform(rng, (0.02, 0.1))
                left = (k + int(rng.integers(0, 2))) % 2 == 0
                lx = (rx0 - gap - xmax) if left else (rx1 + gap - xmin)
                ly = ry1 - ymax
            else:  # above
                lo, hi = rx0 - xmin, rx1 - xmax
                lx = uniform(rng, (min(lo, hi), max(lo, hi)))
                ly = ry1 - ymax
            x = ref.x + c * lx - s * ly
            y = ref.y + s * lx + c * ly
            body = _poly(footprint, x, y, ref.yaw)
            if relation == "front":
                zone = body.buffer(FREE_CLEARANCE, join_style=2)
            elif z_range[0] < 1.0:
                zone = body.union(_poly((xmin, xmax, ymin - FRONT_CLEARANCE, ymin), x, y, ref.yaw))
            else:
                zone = body
            wall = ref.wall if relation != "front" else None
            placed = Placed(body, zone, (float(z_range[0]), float(z_range[1])), wall, None)
            if wall is not None:
                b = body.bounds
                placed.along = (b[0], b[2]) if wall in (0, 2) else (b[1], b[3])
            if self._accept(placed, exempt=ref.slot):
                placement = Placement(x, y, ref.yaw, wall)
                return self._commit(placement, placed, footprint)
        return None

    def _wall_candidate(self, rng, fp, z_range, corner: bool):
        wall = int(rng.integers(0, 4))
        length = wall_length(self.room_xy, wall)
        xmin, xmax, ymin, ymax = fp
        # After the wall's yaw the local +x runs along +/- the wall's along axis.
        sign = self._along_sign(wall)
        e_lo, e_hi = min(sign * xmin, sign * xmax), max(sign * xmin, sign * xmax)
        lo, hi = -length / 2 + WALL_GAP - e_lo, length / 2 - WALL_GAP - e_hi
        if lo > hi:
            return None
        u = rng.random()
        a = (lo if u < 0.5 else hi) if corner else lo + (hi - lo) * u
        ox, oy = WALL_OUTWARD[wall]
        ax, ay = WALL_ALONG[wall]
        yaw = WALL_YAW[wall]
        # Origin distance from the room centre: the piece's back (local ymax) touches the wall.
        half = (self.room_xy[1] if wall in (0, 2) else self.room_xy[0]) / 2
        back = half - WALL_GAP - ymax
        x = ax * a + ox * back
        y = ay * a + oy * back
        body = _poly(fp, x, y, yaw)
        if z_range[0] < 1.0:
            front = _poly((xmin, xmax, ymin - FRONT_CLEARANCE, ymin), x, y, yaw)
            zone = body.union(front)
        else:
            zone = body
        return Placement(x, y, yaw, wall), Placed(body, zone, z_range, wall, (a + e_lo, a + e_hi))

    @staticmethod
    def _along_sign(wall: int) -> float:
        """+1 if a piece's local +x (after WALL_YAW[wall]) points along the wall's along axis."""
        c, s = math.cos(WALL_YAW[wall]), math.sin(WALL_YAW[wall])
        ax, ay = WALL_ALONG[wall]
        return 1.0 if (c * ax + s * ay) > 0 else -1.0

    def _free_candidate(self, rng, fp):
        yaw = (math.pi / 2) * int(rng.integers(0, 4)) + uniform(rng, (-0.12, 0.12))
        hx, hy = self.room_xy[0] / 2, self.room_xy[1] / 2
        x = uniform(rng, (-hx, hx))
        y = uniform(rng, (-hy, hy))
        body = _poly(fp, x, y, yaw)
        zone = body.buffer(FREE_CLEARANCE, join_style=2)
        return Placement(x, y, yaw, None), Placed(body, zone, (0.0, 0.0), None, None)

    def _accept(self, new: Placed, exempt: int = -1) -> bool:
        # The zone of a floor piece must stay inside the room (reachable, viewable).
        inside = self.room.buffer(1e-9)
        if not new.body.within(inside):
            return False
        if new.z_range[0] < 1.0 and not new.zone.within(inside):
            return False
        grown = new.body.buffer(BODY_GAP, join_style=2)
        for i, old in enumerate(self.placed):
            share = _overlaps(new.z_range, old.z_range)
            if share and grown.intersects(old.body):
                return False
            if i == exempt:
                continue
            if old.z_range[0] < 1.0 and new.z_range[0] < 1.0:
                if new.body.intersects(old.zone) or new.zone.intersects(old.body):
                    return False
        if new.wall is not None:
            for w in self.windows:
                if w.wall == new.wall and _overlaps(
                    new.along, (w.along - w.width / 2 - 0.05, w.along + w.width / 2 + 0.05)
                ):
                    if _overlaps(new.z_range, (w.z0, w.z1)):
                        return False
        return True
