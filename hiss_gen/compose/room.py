"""The room shell: floor, ceiling and four walls (with window cut-outs) as :class:`Shape`.

Room frame (:class:`hiss_gen.spec.Room`): interior x in [-sx/2, sx/2], y in [-sy/2, sy/2], floor
z = 0, ceiling z = sz. Walls stand outside the interior (inner face on the interior boundary),
walls 0 and 2 span the full outer length so the corners are closed. Wall numbering and the
``along`` axis of window offsets follow :mod:`hiss_gen.compose.layout`.
"""

from __future__ import annotations

import math

import numpy as np

from hiss_gen.compose.appearance import sample_finish
from hiss_gen.compose.layout import WALL_OUTWARD, WindowCut, wall_length
from hiss_gen.compose.sampling import integer, uniform, yaw_quat
from hiss_gen.spec import MeshRef, Pose, Shape

WINDOW_MARGIN = 0.25  # m of wall kept beside a window (corners, adjacent walls)


def sample_windows(spec, size, rng: np.random.Generator) -> list[WindowCut]:
    """Windows on ``spec.count`` distinct walls, each ``width`` x ``height`` m with its bottom at
    ``sill``; clipped so every window stays inside its wall (0.25 m margin, 0.1 m below the
    ceiling). Returns [] for rooms without windows."""
    n = integer(rng, spec.count)
    walls = [int(w) for w in rng.permutation(4)[:n]]
    out = []
    for w in sorted(walls):
        length = wall_length(size, w)
        width = min(uniform(rng, spec.width), length - 2 * WINDOW_MARGIN)
        sill = uniform(rng, spec.sill)
        height = min(uniform(rng, spec.height), size[2] - 0.1 - sill)
        half = length / 2 - WINDOW_MARGIN - width / 2
        along = uniform(rng, (-half, half))
        if width > 0.2 and height > 0.2:
            out.append(WindowCut(w, along, width, height, sill))
    return out


def build_shell(
    spec, size, windows: list[WindowCut], rng: np.random.Generator
) -> tuple[Shape, ...]:
    """Floor (``quad``), ceiling (``quad`` facing down) and 4 ``wall`` slabs (thickness
    ``spec.wall_thickness``) with their windows; one material each for floor, walls, ceiling."""
    sx, sy, sz = size
    t = spec.wall_thickness
    floor_m = sample_finish(spec.floor, rng)
    wall_m = sample_finish(spec.walls, rng)
    ceil_m = sample_finish(spec.ceiling, rng)
    shapes = [
        Shape(
            name="floor",
            mesh=MeshRef(source="procedural", family="quad", params={"sx": sx, "sy": sy}),
            pose=Pose(position=(0.0, 0.0, 0.0)),
            material=floor_m,
        ),
        # Quad faces +z; a half turn about x makes the ceiling face the room (-z).
        Shape(
            name="ceiling",
            mesh=MeshRef(source="procedural", family="quad", params={"sx": sx, "sy": sy}),
            pose=Pose(position=(0.0, 0.0, sz), quat=(0.0, 1.0, 0.0, 0.0)),
            material=ceil_m,
        ),
    ]
    by_wall = {w.wall: w for w in windows}
    for w in range(4):
        ox, oy = WALL_OUTWARD[w]
        inner_half = (sy if w in (0, 2) else sx) / 2
        d = inner_half + t / 2
        length = sx + 2 * t if w in (0, 2) else sy
        params = {"sx": float(length), "sz": float(sz), "thickness": float(t)}
        if w in by_wall:
            c = by_wall[w]
            params.update(
                window_w=c.width,
                window_h=c.height,
                window_x=c.along,
                window_z=c.z0 + c.height / 2 - sz / 2,
            )
        # The wall slab spans x-z; walls 1 and 3 turn by 90 degrees so their x runs along +y,
        # the same "along" axis the window offsets use.
        yaw = 0.0 if w in (0, 2) else math.pi / 2
        shapes.append(
            Shape(
                name=f"wall{w}",
                mesh=MeshRef(source="procedural", family="wall", params=params),
                pose=Pose(position=(ox * d, oy * d, sz / 2), quat=yaw_quat(yaw)),
                material=wall_m,
            )
        )
    return tuple(shapes)
