"""Room lights: ceiling area panels, lamps (point lights) and daylight behind windows.

An area light emits along -z of its pose (:class:`hiss_gen.spec.Light`): ceiling panels keep
the identity orientation (facing down); a window light is turned so that its -z points into the
room through the window.
"""

from __future__ import annotations

import numpy as np

from hiss_gen.compose.layout import WALL_ALONG, WALL_OUTWARD, WindowCut
from hiss_gen.compose.sampling import integer, quat_from_matrix, uniform
from hiss_gen.spec import Light, Pose, SupportSurface


def ceiling_lights(spec, size, rng: np.random.Generator) -> list[Light]:
    """``spec.ceiling`` panels spread over the ceiling along the room's long axis (one cell
    each, jittered), 1 cm below it."""
    sx, sy, sz = size
    n = integer(rng, spec.ceiling)
    out = []
    long_x = sx >= sy
    for i in range(n):
        w, d = uniform(rng, spec.ceiling_size[0]), uniform(rng, spec.ceiling_size[1])
        cell = (sx if long_x else sy) / n
        u = -((sx if long_x else sy) / 2) + cell * (i + 0.5) + uniform(rng, (-0.15, 0.15)) * cell
        v = uniform(rng, (-0.2, 0.2)) * (sy if long_x else sx)
        x, y = (u, v) if long_x else (v, u)
        x = float(np.clip(x, -sx / 2 + w / 2 + 0.05, sx / 2 - w / 2 - 0.05))
        y = float(np.clip(y, -sy / 2 + d / 2 + 0.05, sy / 2 - d / 2 - 0.05))
        out.append(
            Light(
                name=f"ceiling{i}",
                kind="area",
                pose=Pose(position=(x, y, sz - 0.01)),
                size=(w, d),
                power=uniform(rng, spec.ceiling_power),
                temperature=uniform(rng, spec.temperature),
                ir_fraction=uniform(rng, spec.ir_fraction),
            )
        )
    return out


def lamps(
    spec,
    size,
    supports: list[SupportSurface],
    rng: np.random.Generator,
    blocked=None,
    tries: int = 20,
) -> list[Light]:
    """``spec.lamps`` point lights: a desk lamp 0.35-0.5 m above a support (when there is one
    below 1.2 m) or a floor lamp at 1.5-1.7 m near a room corner. ``blocked(point) -> bool``
    rejects positions inside furniture (redrawn up to ``tries`` times, then the lamp is left
    out)."""
    sx, sy, sz = size
    n = integer(rng, spec.lamps)
    low = [s for s in supports if s.center[2] < 1.2]
    out = []
    for i in range(n):
        power = uniform(rng, spec.lamp_power)
        temp = uniform(rng, spec.temperature)
        irf = uniform(rng, spec.ir_fraction)
        for _ in range(tries):
            if low and rng.random() < 0.6:
                s = low[int(rng.integers(len(low)))]
                cx, cy = rng.uniform(-0.4, 0.4, 2) * np.asarray(s.size)
                c, si = np.cos(s.yaw), np.sin(s.yaw)
                x = s.center[0] + c * cx - si * cy
                y = s.center[1] + si * cx + c * cy
                z = s.center[2] + uniform(rng, (0.35, 0.5))
            else:
                x = float(np.sign(rng.random() - 0.5)) * (sx / 2 - 0.3)
                y = float(np.sign(rng.random() - 0.5)) * (sy / 2 - 0.3)
                z = uniform(rng, (1.5, 1.7))
            p = (float(x), float(y), min(float(z), sz - 0.1))
            if blocked is None or not blocked(np.array(p)):
                out.append(
                    Light(
                        name=f"lamp{i}",
                        kind="point",
                        pose=Pose(position=p),
                        size=(0.05, 0.05),
                        power=power,
                        temperature=temp,
                        ir_fraction=irf,
                    )
                )
                break
    return out


def window_lights(
    spec, size, windows: list[WindowCut], wall_thickness: float, rng: np.random.Generator
) -> list[Light]:
    """One daylight area light per window, the window's size, 5 cm outside the wall, emitting
    into the room (skipped when ``spec.window_power`` is 0)."""
    sx, sy, _ = size
    out = []
    for win in windows:
        power = uniform(rng, spec.window_power)
        temp = uniform(rng, spec.window_temperature)
        irf = uniform(rng, spec.ir_fraction)
        if power <= 0:
            continue
        o = np.array([*WALL_OUTWARD[win.wall], 0.0])
        a = np.array([*WALL_ALONG[win.wall], 0.0])
        half = (sy if win.wall in (0, 2) else sx) / 2
        p = o * (half + wall_thickness + 0.05) + a * win.along
        p[2] = win.z0 + win.height / 2
        # Local axes: x along the wall, -z = into the room (-outward), y = z cross x.
        z = o
        x = a
        y = np.cross(z, x)
        r = np.column_stack([x, y, z])
        out.append(
            Light(
                name=f"window{win.wall}",
                kind="area",
                pose=Pose(position=tuple(float(v) for v in p), quat=quat_from_matrix(r)),
                size=(win.width, win.height),
                power=power,
                temperature=temp,
                ir_fraction=irf,
            )
        )
    return out
