"""Procedural furniture from box primitives, in a local frame, plus the support surfaces it offers.

Local frame of every piece (metres): origin on the floor under the centre of its main body,
+x along its width, +y towards its back (the back faces the wall when placed against one),
+z up. A builder returns :class:`Part` boxes (centre, size, yaw about z) tagged with the finish
they take (``body``, ``top`` or ``accent``) and :class:`LocalSupport` rectangles; the layout
(:mod:`hiss_gen.compose.layout`) moves them into the room.

==============  ==========================================================  ====================
kind            geometry                                                    supports
==============  ==========================================================  ====================
table           top slab on 4 legs                                          top
dining_table    top slab, apron, 4 legs (+ chairs)                          top
coffee_table    low top slab on 4 legs, optional lower board                top
desk            top on two side panels, drawer pedestal                     top
counter         plinth, carcass with door fronts, overhanging worktop       top
cabinet         sideboard: carcass on feet, door fronts, top slab           top
shelf           two sides, back panel, ``levels`` boards                    level1 .. levelN
nightstand      small carcass with drawer fronts and a top                  top
workbench       thick top on 4 legs, lower board, back panel                top, lower
wall_cabinet    wall-hung carcass with doors (no support: too high)         -
sofa            base, seat cushions, back, arms                             -
chair           4 legs, seat, back                                          -
bed             frame, mattress, headboard (no support)                     -
==============  ==========================================================  ====================

Support names never contain the words the D3RoMa loader skips (``glass``, ``mirror``, ``bed``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hiss_gen.compose.sampling import integer, uniform

#: Default (width, depth, height) ranges per kind, metres (common retail dimensions).
DEFAULT_SIZES: dict[str, tuple[tuple[float, float], ...]] = {
    "table": ((0.9, 1.5), (0.6, 0.85), (0.72, 0.78)),
    "dining_table": ((1.2, 1.9), (0.8, 1.0), (0.73, 0.77)),
    "coffee_table": ((0.8, 1.2), (0.5, 0.7), (0.38, 0.48)),
    "desk": ((1.0, 1.6), (0.6, 0.8), (0.72, 0.76)),
    "counter": ((1.2, 2.6), (0.58, 0.65), (0.88, 0.94)),
    "cabinet": ((0.8, 1.6), (0.4, 0.5), (0.75, 0.95)),
    "shelf": ((0.6, 1.2), (0.28, 0.4), (1.2, 2.0)),
    "nightstand": ((0.4, 0.55), (0.35, 0.45), (0.5, 0.65)),
    "workbench": ((1.2, 2.0), (0.7, 0.9), (0.86, 0.95)),
    "wall_cabinet": ((0.6, 1.6), (0.3, 0.36), (0.6, 0.75)),
    "sofa": ((1.6, 2.2), (0.8, 0.95), (0.75, 0.9)),
    "chair": ((0.42, 0.5), (0.42, 0.5), (0.8, 0.95)),
    "bed": ((1.4, 1.8), (1.95, 2.1), (0.45, 0.6)),
}

#: Default placement per kind (``wall``, ``corner``, ``center``, ``any``).
DEFAULT_PLACE: dict[str, str] = {
    "table": "any",
    "dining_table": "center",
    "coffee_table": "center",
    "desk": "wall",
    "counter": "wall",
    "cabinet": "wall",
    "shelf": "wall",
    "nightstand": "wall",
    "workbench": "wall",
    "wall_cabinet": "wall",
    "sofa": "wall",
    "chair": "center",
    "bed": "wall",
}

#: Default ``levels`` (shelf boards) and bottom height of wall cabinets.
DEFAULT_LEVELS = (3, 5)
DEFAULT_MOUNT = (1.4, 1.5)


@dataclass
class Part:
    """A box part: ``center`` (3,) and ``size`` (sx, sy, sz) metres in the local frame, ``yaw``
    radians about z; ``finish`` picks the material (``body``, ``top`` or ``accent``)."""

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    finish: str = "body"
    yaw: float = 0.0


@dataclass
class LocalSupport:
    """A support rectangle in the local frame: ``center`` (x, y, z = top) and ``size`` (sx, sy),
    ``clearance`` = free height above it (m), ``weight`` scales its share of objects."""

    surface: str
    center: tuple[float, float, float]
    size: tuple[float, float]
    clearance: float = math.inf
    weight: float = 1.0


@dataclass
class Piece:
    """A built piece in its local frame; ``z_range`` (lo, hi) is the height it occupies (a wall
    cabinet hangs above the floor)."""

    kind: str
    parts: list[Part]
    supports: list[LocalSupport] = field(default_factory=list)
    z_range: tuple[float, float] = (0.0, 0.0)

    def footprint(self) -> tuple[float, float, float, float]:
        """Local (xmin, xmax, ymin, ymax) bounds of all parts (yaw of parts included)."""
        pts = []
        for p in self.parts:
            c, s = math.cos(p.yaw), math.sin(p.yaw)
            hx, hy = p.size[0] / 2, p.size[1] / 2
            for dx, dy in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)):
                pts.append((p.center[0] + c * dx - s * dy, p.center[1] + s * dx + c * dy))
        a = np.array(pts)
        return (
            float(a[:, 0].min()),
            float(a[:, 0].max()),
            float(a[:, 1].min()),
            float(a[:, 1].max()),
        )


def _legs(w, d, h_leg, leg, inset, z0=0.0, name="leg"):
    """4 square legs of side ``leg`` under a w x d top, inset from its edges."""
    out = []
    for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
        x = sx * (w / 2 - inset - leg / 2)
        y = sy * (d / 2 - inset - leg / 2)
        out.append(Part(f"{name}{i}", (x, y, z0 + h_leg / 2), (leg, leg, h_leg), "accent"))
    return out


def _fronts(w, y_front, z0, z1, n, name="door", t=0.018, gap=0.004):
    """``n`` door / drawer fronts side by side across width ``w`` on the plane y = y_front."""
    out = []
    dw = w / n
    for i in range(n):
        x = -w / 2 + dw * (i + 0.5)
        out.append(
            Part(f"{name}{i}", (x, y_front - t / 2, (z0 + z1) / 2), (dw - gap, t, z1 - z0 - gap))
        )
    return out


def _table(rng, w, d, h, opt):
    t = uniform(rng, (0.025, 0.045))
    leg = uniform(rng, (0.04, 0.07))
    inset = uniform(rng, (0.02, 0.08))
    parts = [Part("top", (0.0, 0.0, h - t / 2), (w, d, t), "top")]
    parts += _legs(w, d, h - t, leg, inset)
    if opt.get("apron"):
        a = 0.08
        for i, (x, y, sx, sy) in enumerate(
            (
                (0, -(d / 2 - inset - leg / 2), w - 2 * inset - 2 * leg, 0.02),
                (0, d / 2 - inset - leg / 2, w - 2 * inset - 2 * leg, 0.02),
                (-(w / 2 - inset - leg / 2), 0, 0.02, d - 2 * inset - 2 * leg),
                (w / 2 - inset - leg / 2, 0, 0.02, d - 2 * inset - 2 * leg),
            )
        ):
            parts.append(Part(f"apron{i}", (x, y, h - t - a / 2), (sx, sy, a), "accent"))
    if opt.get("lower_board"):
        zb = uniform(rng, (0.1, 0.16))
        parts.append(Part("board", (0.0, 0.0, zb), (w - 2 * inset, d - 2 * inset, 0.02), "top"))
    n_ch = opt.get("chairs", 0)
    if n_ch:
        parts += _chairs_around(rng, w, d, n_ch)
    return Piece("table", parts, [LocalSupport("top", (0.0, 0.0, h), (w, d))], (0.0, h))


def _chairs_around(rng, w, d, n):
    """``n`` chairs along the two long sides of a w x d table, pushed half under it."""
    cw = uniform(rng, (0.42, 0.48))
    ch = uniform(rng, (0.82, 0.92))
    per_side = [int(math.ceil(n / 2)), n // 2]
    parts = []
    k = 0
    for side, m in zip((-1, 1), per_side):
        if m == 0:
            continue
        m = min(m, max(1, int(w // (cw + 0.1))))
        xs = (np.arange(m) + 0.5) / m * w - w / 2
        for x in xs:
            # Chair back away from the table: chair local front (-y) faces the table.
            yaw = 0.0 if side < 0 else math.pi
            yc = side * (d / 2 + cw / 2 - 0.12)
            for p in _chair_parts(cw, cw, ch):
                c, s = math.cos(yaw), math.sin(yaw)
                # Chair local: back at -y side facing +y (towards the table when side < 0).
                px, py = p.center[0], -p.center[1]
                parts.append(
                    Part(
                        f"chair{k}_{p.name}",
                        (x + c * px - s * py, yc + s * px + c * py, p.center[2]),
                        p.size,
                        "accent",
                    )
                )
            k += 1
    return parts


def _chair_parts(w, d, h):
    seat_h, t, leg = 0.45, 0.035, 0.035
    parts = [Part("seat", (0.0, 0.0, seat_h - t / 2), (w, d, t))]
    parts += _legs(w, d, seat_h - t, leg, 0.01)
    parts.append(Part("back", (0.0, d / 2 - 0.015, (seat_h + h) / 2), (w, 0.03, h - seat_h)))
    return parts


def _chair(rng, w, d, h, opt):
    return Piece("chair", _chair_parts(w, d, h), [], (0.0, h))


def _coffee_table(rng, w, d, h, opt):
    p = _table(rng, w, d, h, {"lower_board": rng.random() < 0.5})
    p.kind = "coffee_table"
    return p


def _dining_table(rng, w, d, h, opt):
    p = _table(rng, w, d, h, {"apron": True, "chairs": opt.get("chairs", 0)})
    p.kind = "dining_table"
    return p


def _desk(rng, w, d, h, opt):
    t = uniform(rng, (0.025, 0.04))
    s = uniform(rng, (0.02, 0.03))
    ped = min(0.42, 0.35 * w)
    parts = [
        Part("top", (0.0, 0.0, h - t / 2), (w, d, t), "top"),
        Part("side0", (-(w / 2 - s / 2), 0.0, (h - t) / 2), (s, d - 0.02, h - t), "accent"),
        Part("side1", (w / 2 - s / 2, 0.0, (h - t) / 2), (s, d - 0.02, h - t), "accent"),
        Part("modesty", (0.0, d / 2 - 0.1, (h - t) - 0.2), (w - 2 * s, 0.015, 0.35), "accent"),
    ]
    side = -1 if rng.random() < 0.5 else 1
    xp = side * (w / 2 - s - ped / 2)
    ph = h - t - 0.02
    parts.append(Part("pedestal", (xp, 0.0, ph / 2), (ped, d - 0.06, ph)))
    n_ch = opt.get("chairs", 0)
    if n_ch:
        parts += [
            Part(
                f"chair0_{p.name}",
                (p.center[0] - side * w * 0.15, -(d / 2) - 0.1 - p.center[1], p.center[2]),
                p.size,
                "accent",
            )
            for p in _chair_parts(0.46, 0.46, 0.9)
        ]
    return Piece("desk", parts, [LocalSupport("top", (0.0, 0.0, h), (w, d))], (0.0, h))


def _carcass(w, d, h, z0, doors, name="body"):
    """A closed carcass box from z0 to z0 + h with ``doors`` fronts on its -y face."""
    parts = [Part(name, (0.0, 0.0, z0 + h / 2), (w, d, h))]
    parts += _fronts(w, -d / 2, z0 + 0.01, z0 + h - 0.005, max(1, doors), name=f"{name}_door")
    return parts


def _counter(rng, w, d, h, opt):
    t = uniform(rng, (0.028, 0.04))
    plinth = uniform(rng, (0.08, 0.12))
    body_d = d - 0.04
    parts = [
        Part("plinth", (0.0, 0.02 + 0.03, plinth / 2), (w - 0.02, body_d - 0.06, plinth), "accent")
    ]
    for p in _carcass(w, body_d, h - t - plinth, plinth, int(round(w / 0.6))):
        parts.append(Part(p.name, (p.center[0], p.center[1] + 0.02, p.center[2]), p.size, p.finish))
    parts.append(Part("top", (0.0, 0.0, h - t / 2), (w, d, t), "top"))
    # Back splash strip against the wall (objects keep clear of it).
    parts.append(Part("splash", (0.0, d / 2 - 0.01, h + 0.05), (w, 0.02, 0.1), "top"))
    sup = LocalSupport("top", (0.0, -0.01, h), (w, d - 0.02))
    return Piece("counter", parts, [sup], (0.0, h + 0.1))


def _cabinet(rng, w, d, h, opt):
    t = uniform(rng, (0.02, 0.035))
    foot = uniform(rng, (0.05, 0.12))
    parts = _legs(w - 0.04, d - 0.04, foot, 0.04, 0.0, name="foot")
    parts += _carcass(w - 0.02, d - 0.02, h - t - foot, foot, int(round(w / 0.45)))
    parts.append(Part("top", (0.0, 0.0, h - t / 2), (w, d, t), "top"))
    return Piece("cabinet", parts, [LocalSupport("top", (0.0, 0.0, h), (w, d))], (0.0, h))


def _nightstand(rng, w, d, h, opt):
    t = uniform(rng, (0.02, 0.03))
    foot = uniform(rng, (0.05, 0.1))
    parts = _legs(w - 0.02, d - 0.02, foot, 0.035, 0.0, name="foot")
    body_h = h - t - foot
    parts.append(Part("body", (0.0, 0.0, foot + body_h / 2), (w - 0.02, d - 0.02, body_h)))
    n = 2 if body_h > 0.35 else 1
    for i in range(n):
        z0 = foot + body_h * i / n
        parts += _fronts(
            w - 0.02, -(d - 0.02) / 2, z0 + 0.005, z0 + body_h / n, 1, name=f"drawer{i}_"
        )
    parts.append(Part("top", (0.0, 0.0, h - t / 2), (w, d, t), "top"))
    return Piece("nightstand", parts, [LocalSupport("top", (0.0, 0.0, h), (w, d))], (0.0, h))


def _shelf(rng, w, d, h, opt):
    s = uniform(rng, (0.018, 0.028))
    bt = uniform(rng, (0.018, 0.025))
    n = integer(rng, opt.get("levels") or DEFAULT_LEVELS)  # boards above the bottom one
    z_bottom = uniform(rng, (0.06, 0.1))  # top of the bottom board
    parts = [
        Part("side0", (-(w / 2 - s / 2), 0.0, h / 2), (s, d, h), "accent"),
        Part("side1", (w / 2 - s / 2, 0.0, h / 2), (s, d, h), "accent"),
        Part("back", (0.0, d / 2 - 0.005, h / 2), (w - 2 * s, 0.01, h)),
    ]
    tops = [z_bottom + (h - z_bottom) * k / n for k in range(n + 1)]
    supports = []
    inner_w, inner_d = w - 2 * s, d - 0.01
    for k, z in enumerate(tops):
        parts.append(Part(f"board{k}", (0.0, -0.005, z - bt / 2), (inner_w, inner_d, bt), "top"))
        if k == 0:
            continue  # the bottom board is too low to see from a standing camera
        clear = (tops[k + 1] - bt - z) if k < n else math.inf
        supports.append(
            LocalSupport(
                f"level{k}",
                (0.0, -0.005, z),
                (inner_w, inner_d),
                clear,
                weight=0.5 if k < n else 0.3,
            )
        )
    return Piece("shelf", parts, supports, (0.0, h))


def _workbench(rng, w, d, h, opt):
    t = uniform(rng, (0.04, 0.06))
    leg = uniform(rng, (0.05, 0.08))
    parts = [Part("top", (0.0, 0.0, h - t / 2), (w, d, t), "top")]
    parts += _legs(w, d, h - t, leg, 0.03)
    zb = uniform(rng, (0.15, 0.25))
    inner = (w - 0.06, d - 0.06)
    parts.append(Part("board", (0.0, 0.0, zb - 0.01), (*inner, 0.02), "top"))
    panel_h = uniform(rng, (0.4, 0.7))
    parts.append(Part("panel", (0.0, d / 2 - 0.01, h + panel_h / 2), (w, 0.02, panel_h), "accent"))
    sups = [
        LocalSupport("top", (0.0, -0.01, h), (w, d - 0.02)),
        LocalSupport("lower", (0.0, 0.0, zb), inner, clearance=h - t - zb, weight=0.1),
    ]
    return Piece("workbench", parts, sups, (0.0, h + panel_h))


def _wall_cabinet(rng, w, d, h, opt):
    z0 = uniform(rng, opt.get("mount_height") or DEFAULT_MOUNT)
    parts = _carcass(w, d, h, z0, int(round(w / 0.5)))
    return Piece("wall_cabinet", parts, [], (z0, z0 + h))


def _sofa(rng, w, d, h, opt):
    seat_h = uniform(rng, (0.4, 0.46))
    arm = uniform(rng, (0.12, 0.22))
    arm_h = uniform(rng, (0.55, 0.68))
    back_d = uniform(rng, (0.15, 0.22))
    base_h = seat_h - 0.14
    parts = [
        Part("base", (0.0, 0.0, base_h / 2), (w, d, base_h), "accent"),
        Part(
            "back", (0.0, d / 2 - back_d / 2, (base_h + h) / 2), (w - 2 * arm, back_d, h - base_h)
        ),
        Part("arm0", (-(w / 2 - arm / 2), 0.0, arm_h / 2), (arm, d, arm_h)),
        Part("arm1", (w / 2 - arm / 2, 0.0, arm_h / 2), (arm, d, arm_h)),
    ]
    n = 2 if w < 1.9 else 3
    cw = (w - 2 * arm) / n
    for i in range(n):
        x = -w / 2 + arm + cw * (i + 0.5)
        parts.append(
            Part(
                f"cushion{i}", (x, -back_d / 2, base_h + 0.07), (cw - 0.01, d - back_d - 0.01, 0.14)
            )
        )
    return Piece("sofa", parts, [], (0.0, h))


def _bed(rng, w, d, h, opt):
    frame_h = max(0.15, h - 0.22)
    head_h = uniform(rng, (0.9, 1.15))
    parts = [
        Part("frame", (0.0, 0.0, frame_h / 2), (w, d, frame_h), "accent"),
        Part(
            "mattress", (0.0, -0.02, frame_h + (h - frame_h) / 2), (w - 0.04, d - 0.08, h - frame_h)
        ),
        Part("headboard", (0.0, d / 2 - 0.03, head_h / 2), (w + 0.04, 0.06, head_h), "accent"),
    ]
    return Piece("bed", parts, [], (0.0, head_h))


BUILDERS = {
    "table": _table,
    "dining_table": _dining_table,
    "coffee_table": _coffee_table,
    "desk": _desk,
    "counter": _counter,
    "cabinet": _cabinet,
    "shelf": _shelf,
    "nightstand": _nightstand,
    "workbench": _workbench,
    "wall_cabinet": _wall_cabinet,
    "sofa": _sofa,
    "chair": _chair,
    "bed": _bed,
}


def build_piece(
    kind: str, size: tuple[float, float, float], rng: np.random.Generator, **opt
) -> Piece:
    """Build a piece of ``kind`` with ``size`` (width, depth, height) metres in its local frame.

    ``opt``: ``chairs`` (int, tables/desks), ``levels`` ((lo, hi) range, shelf),
    ``mount_height`` ((lo, hi), wall cabinet). Deterministic in (kind, size, rng state)."""
    w, d, h = (float(v) for v in size)
    return BUILDERS[kind](rng, w, d, h, opt)
