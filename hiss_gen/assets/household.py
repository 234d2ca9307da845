"""Procedural families of the shapes real STD test sets hold beyond lathe vessels: crumpled foil,
cutlery, a PET bottle with cap and label, a clear food clamshell, a pot with a handle and a glass
holding liquid. Registered in :mod:`hiss_gen.assets.families` (same frame: +z up, base on
z = 0, metres; same params conventions).

Thin flat things (foil, knife, fork, spoon) are closed slabs (:func:`grid_slab`): a structured
grid surface lifted by the thickness, with side walls, so each is watertight with real thickness
(a foil sheet 0.4-1 mm, which renders like foil and keeps ray casts and physics well posed).

Multi-material families return their parts by name (:data:`FAMILY_PARTS`); each part is a
watertight body, rendered as its own shape with its own material, mask id and class:

* ``pet_bottle``: ``body`` (clear PET, T), ``label`` (a paper band 0.3 mm off the straight wall,
  D) and ``cap`` (a solid screw cap enclosing the neck top, D plastic or S aluminium).
* ``glass_liquid``: ``glass`` (T) and ``liquid`` (T, its own dielectric, IOR ~1.33). The liquid
  is the glass's cavity up to the fill level, inset by :data:`LIQUID_GAP` from the inner wall
  and floor. Approximation: the renderers' dielectrics border air on every side, so the
  glass/liquid interface (real IOR ratio 1.33/1.5) becomes glass -> air film -> liquid. Across a
  thin parallel film Snell's law gives the same final direction, so refraction through the
  filled glass is right; the differences are the film's extra Fresnel reflection (about 4 % + 2 %
  at normal incidence, instead of 0.4 %) and total internal reflection at the glass -> air
  surface beyond ~42 deg (glass -> water would pass up to ~63 deg).
"""

from __future__ import annotations

import numpy as np
import trimesh
from hiss_gen.assets.lathe import (
    N_WALL,
    arc,
    fit_top,
    flat_bottom,
    open_vessel,
    revolve_profile,
    smooth_curve,
    tube,
    vessel_profile,
)
from hiss_gen.spec import Material

#: Gap between a glass's inner wall and its liquid (m); see the module docstring.
LIQUID_GAP = 0.0002
#: Gap between a PET bottle's wall and its label band, and the band's thickness (m).
LABEL_GAP, LABEL_THICKNESS = 0.0003, 0.0003

HOUSEHOLD_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "foil": {  # a crumpled piece of kitchen foil, flattened-ish, lying on the table
        "sx": (0.07, 0.16),
        "sy": (0.06, 0.13),
        "crumple": (0.004, 0.018),  # peak-to-peak height of the creases, m
        "thickness": (0.0004, 0.001),
        "shape_seed": (0.0, 1000.0),  # seeds the crease pattern (floored to an integer)
    },
    "knife": {  # table knife, lying flat; length along x
        "length": (0.2, 0.24),
        "blade_width": (0.016, 0.022),
        "handle_width": (0.012, 0.018),
        "thickness": (0.002, 0.004),
        "bend": (0.002, 0.008),  # how far the handle end rises off the table
    },
    "fork": {
        "length": (0.18, 0.21),
        "head_width": (0.022, 0.028),
        "handle_width": (0.011, 0.016),
        "thickness": (0.0015, 0.0025),
        "bend": (0.004, 0.012),  # rise of the handle end and of the tine tips
    },
    "spoon": {
        "length": (0.15, 0.2),
        "bowl_width": (0.032, 0.044),
        "handle_width": (0.01, 0.015),
        "thickness": (0.0015, 0.0025),
        "bowl_depth": (0.006, 0.011),
        "bend": (0.004, 0.012),
    },
    "pet_bottle": {  # 0.33-1.5 l water / soda bottle with a screw cap and a label
        "height": (0.18, 0.3),  # including the cap
        "radius": (0.03, 0.045),
        "neck_radius": (0.0125, 0.0145),  # outside, 28 mm PCO neck
        "shoulder_frac": (0.12, 0.2),
        "wall": (0.0004, 0.0008),
        "base": (0.0015, 0.0025),
        "cap_height": (0.012, 0.018),
        "label_frac": (0.3, 0.5),  # label height / straight-wall height
    },
    "food_container": {  # clear closed clamshell (salad / berry box), widest at the seam
        "sx": (0.1, 0.19),
        "sy": (0.08, 0.14),
        "height": (0.04, 0.08),
        "taper": (0.03, 0.1),  # top and bottom inset / width
        "wall": (0.0004, 0.0008),
        "bevel": (0.006, 0.012),
    },
    "pot": {  # saucepan: straight-walled vessel with a long stick handle
        "height": (0.07, 0.13),
        "radius": (0.07, 0.1),
        "wall": (0.002, 0.0035),
        "base": (0.003, 0.006),
        "handle_length": (0.12, 0.18),
        "handle_thickness": (0.012, 0.018),
        "handle_rise": (0.05, 0.35),  # radians above horizontal
    },
    "glass_liquid": {  # a tumbler partly filled with water / juice / tea
        "height": (0.08, 0.14),
        "radius": (0.03, 0.042),
        "base_ratio": (0.78, 0.95),
        "wall": (0.0015, 0.003),
        "base": (0.006, 0.012),
        "fill_frac": (0.3, 0.85),  # liquid height / inner height
    },
}

#: Part names of the multi-material families, main body first (it takes the object's material
#: and id).
FAMILY_PARTS: dict[str, tuple[str, ...]] = {
    "pet_bottle": ("body", "label", "cap"),
    "glass_liquid": ("glass", "liquid"),
}

#: Material choice of every part but the first: preset weights, or ``"liquid"``
#: (:func:`sample_liquid`).
PART_MATERIALS: dict[str, dict[str, dict[str, float] | str]] = {
    "pet_bottle": {
        "label": {"paper": 2.0, "plastic_matte": 1.0},
        "cap": {"plastic_matte": 3.0, "brushed_aluminium": 1.0},
    },
    "glass_liquid": {"liquid": "liquid"},
}

#: Liquids: (IOR range, transmittance tint range per channel (lo, hi) linear RGB).
LIQUIDS: dict[str, tuple[tuple[float, float], tuple[tuple[float, float], ...]]] = {
    "water": ((1.333, 1.334), ((0.96, 1.0), (0.97, 1.0), (0.98, 1.0))),
    "tea": ((1.334, 1.337), ((0.7, 0.85), (0.4, 0.55), (0.15, 0.25))),
    "juice": ((1.345, 1.36), ((0.9, 1.0), (0.5, 0.7), (0.05, 0.2))),
}

HOLLOW = {"pot", "glass_liquid"}


def sample_liquid(rng: np.random.Generator):
    """A class-T dielectric :class:`hiss_gen.spec.Material` of a random liquid (preset name
    ``liquid_<kind>``). Draw order: kind, ior, tint."""

    kinds = sorted(LIQUIDS)
    kind = kinds[int(rng.integers(len(kinds)))]
    ior_r, tint_r = LIQUIDS[kind]
    ior = float(rng.uniform(*ior_r))
    tint = tuple(float(rng.uniform(lo, hi)) for lo, hi in tint_r)
    return Material(
        preset=f"liquid_{kind}",
        cls="T",
        bsdf="dielectric",
        ior=ior,
        tint=tint,
        roughness=0.0,
        ir_albedo=0.02,
    )


# --------------------------------------------------------------------------------------------
# Slabs


def grid_slab(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, thickness: float, keep: np.ndarray | None = None
) -> trimesh.Trimesh:
    """Closed slab over a structured grid: the grid surface (x, y, z) lifted by ``thickness``
    along +z is the top, the surface itself the bottom, with side walls along every boundary
    edge of the kept cells.

    x, y, z : (n, m) float metres, x increasing with the first index and y with the second.
    keep : (n - 1, m - 1) bool cells to keep (default all); the kept cells must be edge-connected.
    Returns a watertight trimesh with outward normals.
    """
    n, m = x.shape
    keep = np.ones((n - 1, m - 1), bool) if keep is None else np.asarray(keep, bool)
    base = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    verts = np.vstack([base, base + [0.0, 0.0, thickness]])
    top = n * m

    def vid(i, j):
        return i * m + j

    faces = []
    for i, j in zip(*np.nonzero(keep)):
        a, b, c, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
        faces += [[a + top, b + top, c + top], [a + top, c + top, d + top]]  # up
        faces += [[a, c, b], [a, d, c]]  # down
        # Cell edges counter-clockwise, each with the neighbour across it.
        for (p, q), (ni, nj) in (
            ((a, b), (i, j - 1)),
            ((b, c), (i + 1, j)),
            ((c, d), (i, j + 1)),
            ((d, a), (i - 1, j)),
        ):
            inside = 0 <= ni < n - 1 and 0 <= nj < m - 1 and keep[ni, nj]
            if not inside:
                faces += [[q + top, p + top, p], [q + top, p, q]]
    mesh = trimesh.Trimesh(verts, np.asarray(faces), process=True)
    mesh.remove_unreferenced_vertices()
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _foil(p):
    rng = np.random.default_rng(int(p["shape_seed"]))
    n = 41
    x, y = np.meshgrid(
        np.linspace(-p["sx"] / 2, p["sx"] / 2, n),
        np.linspace(-p["sy"] / 2, p["sy"] / 2, n),
        indexing="ij",
    )
    # Creases: ridged waves (|sin|, sharp folds) in random directions and wavelengths, plus a
    # gentle overall warp; a height field, so the slab never intersects itself.
    h = np.zeros_like(x)
    for k in range(7):
        ang = rng.uniform(0, np.pi)
        lam = rng.uniform(0.015, 0.06)
        phase = rng.uniform(0, np.pi)
        u = np.cos(ang) * x + np.sin(ang) * y
        h += rng.uniform(0.5, 1.0) * (1.0 - 2.0 * np.abs(np.sin(np.pi * u / lam + phase)))
    h += (
        1.5 * rng.uniform(-1, 1) * (x / p["sx"]) ** 2
        + 1.5 * rng.uniform(-1, 1) * (y / p["sy"]) ** 2
    )
    h = (h - h.min()) / max(np.ptp(h), 1e-9) * p["crumple"]
    return grid_slab(x, y, h, p["thickness"])


def _strip(xs, y_lo, y_hi, m: int):
    """(n, m) grid across a strip: row i spans y_lo[i]..y_hi[i] at x = xs[i]."""
    t = np.linspace(0.0, 1.0, m)[None, :]
    y = y_lo[:, None] * (1 - t) + y_hi[:, None] * t
    return np.repeat(xs[:, None], m, axis=1), y


def _rounded_width(xs, x0, x1, w0, w1, r_end=0.0):
    """Width along a strip: linear w0 -> w1 from x0 to x1, rounded to a half-ellipse over the
    last ``r_end`` metres before x1 (min 0.6 mm so the tip row keeps an area)."""
    w = np.interp(xs, [x0, x1], [w0, w1])
    if r_end > 0:
        s = np.clip((xs - (x1 - r_end)) / r_end, 0.0, 1.0)
        w = w * np.sqrt(np.clip(1.0 - s**2, 0.0, 1.0))
    return np.maximum(w, 0.0006)


def _handle_width(xs, length, w_end, w_neck, x_neck):
    """Handle outline from the butt (x = -length/2, width w_end, rounded) to the neck."""
    x0 = -length / 2
    w = np.interp(xs, [x0, x_neck], [w_end, w_neck])
    s = np.clip((x0 + w_end / 2 - xs) / (w_end / 2), 0.0, 1.0)  # rounded butt
    return np.maximum(w * np.sqrt(np.clip(1.0 - s**2, 0.0, 1.0)), 0.0006)


def _finish_flat(x, y, z, p, keep=None):
    mesh = grid_slab(x, y, z, p["thickness"], keep)
    mesh.apply_translation(
        [
            -(mesh.bounds[0, 0] + mesh.bounds[1, 0]) / 2,
            -(mesh.bounds[0, 1] + mesh.bounds[1, 1]) / 2,
            0.0,
        ]
    )
    return mesh


def _lift(x, length, bend, butt):
    """Upward curve of the handle end: 0 from the middle on, ``bend`` over the rounded butt
    (its last ``butt`` metres are level, so the piece rests on the butt's width, not a point)."""
    s = np.clip((-x) / (length / 2 - butt), 0.0, 1.0)
    return bend * s**2


def _knife(p):
    L, wb, wh = p["length"], p["blade_width"], p["handle_width"]
    xs = np.linspace(-L / 2, L / 2, 97)
    x_bolster = -L / 2 + 0.45 * L
    hw = _handle_width(xs, L, wh, 0.8 * wh, x_bolster)
    # Blade: the spine nearly straight at y = +wb/2, the edge curving up to it at the tip.
    s = np.clip((xs - x_bolster) / (L / 2 - x_bolster), 0.0, 1.0)
    spine = wb / 2 - 0.15 * wb * s**3
    ramp = np.clip((s - 0.55) / 0.45, 0.0, 1.0) ** 2  # the edge meets the spine at the tip
    edge = -wb / 2 + (spine + wb / 2 - 0.0006) * ramp
    blade = xs >= x_bolster
    y_lo = np.where(blade, edge, -hw / 2)
    y_hi = np.where(blade, spine, hw / 2)
    y_hi = np.maximum(y_hi, y_lo + 0.0006)
    x, y = _strip(xs, y_lo, y_hi, 7)
    z = _lift(x, L, p["bend"], wh / 2)
    return _finish_flat(x, y, z, p)


def _fork(p):
    L, wf, wh = p["length"], p["head_width"], p["handle_width"]
    n_tine, c_tine, c_slot = 4, 3, 2
    m = n_tine * c_tine + (n_tine - 1) * c_slot + 1
    xs = np.linspace(-L / 2, L / 2, 121)
    tine_len, head_len = 0.3 * L * 0.65, 0.3 * L
    x_head = L / 2 - head_len
    w = _handle_width(xs, L, wh, 0.45 * wh, x_head - 0.015)
    flare = np.clip((xs - (x_head - 0.015)) / 0.022, 0.0, 1.0)
    w = np.where(xs > x_head - 0.015, 0.45 * wh + (wf - 0.45 * wh) * np.sin(flare * np.pi / 2), w)
    x, y = _strip(xs, -w / 2, w / 2, m)
    keep = np.ones((len(xs) - 1, m - 1), bool)
    col = np.arange(m - 1)
    slot = (col % (c_tine + c_slot)) >= c_tine
    rows = (xs[:-1] + xs[1:]) / 2 > L / 2 - tine_len
    keep[np.ix_(rows, slot)] = False
    tip = np.clip((x - x_head) / head_len, 0.0, 1.0)
    z = _lift(x, L, p["bend"], wh / 2) + 0.5 * p["bend"] * tip**2
    return _finish_flat(x, y, z, p, keep)


def _spoon(p):
    L, wb, wh = p["length"], p["bowl_width"], p["handle_width"]
    a = 0.32 * L / 2  # bowl half length
    xc = L / 2 - a
    xs = np.linspace(-L / 2, L / 2, 121)
    w = _handle_width(xs, L, wh, 0.5 * wh, xc - a)
    in_bowl = np.abs(xs - xc) <= a
    ell = wb * np.sqrt(np.clip(1.0 - ((xs - xc) / a) ** 2, 0.0, 1.0))
    # Past the bowl's middle its outline is the ellipse; towards the neck it never dips below
    # the handle's width (a smooth neck).
    w = np.where(in_bowl & (xs >= xc), ell, np.where(in_bowl, np.maximum(ell, w), w))
    w = np.maximum(w, 0.0006)
    x, y = _strip(xs, -w / 2, w / 2, 15)
    rho2 = ((x - xc) / a) ** 2 + (y / (wb / 2)) ** 2
    dish = -p["bowl_depth"] * np.clip(1.0 - rho2, 0.0, 1.0) ** 2
    z = _lift(x, L, p["bend"], wh / 2) + dish
    z = z - z.min()
    return _finish_flat(x, y, z, p)


# --------------------------------------------------------------------------------------------
# Vessels and multi-part objects


def _pet_bottle(p) -> dict[str, trimesh.Trimesh]:

    h, r, rn, w = p["height"], p["radius"], p["neck_radius"], p["wall"]
    cap_h = p["cap_height"]
    cap_top = 0.0015  # cap material above the neck's mouth
    hb = h - cap_top  # mouth of the neck
    neck_l = cap_h + 0.006  # a bit of neck (the support ring) shows below the cap
    sh = p["shoulder_frac"] * h
    z_sh1 = hb - neck_l
    z_sh0 = z_sh1 - sh
    ctrl = [
        (r, 0.0),
        (r, 0.5 * z_sh0),
        (r, z_sh0),
        (0.5 * (r + rn) + 0.18 * (r - rn), z_sh0 + 0.6 * sh),
        (rn, z_sh1),
        (rn, hb - w / 2),
    ]
    f = 0.8 * p["base"]  # base edge fillet: below the inner floor, so the thin wall stays valid
    body = open_vessel(ctrl, {**p, "body_height": hb}, fillet=f)
    rc = rn + 0.0015
    e = 0.0015
    cap_prof = np.vstack(
        [
            [0.0, 0.0],
            arc((rc - e, e), e, -np.pi / 2, 0.0, 5),
            arc((rc - e, cap_h - e), e, 0.0, np.pi / 2, 5),
            [0.0, cap_h],
        ]
    )
    cap = revolve_profile(cap_prof)
    cap.apply_translation([0.0, 0.0, h - cap_h])
    # Label band centred on the straight wall (which runs from the base fillet to z_sh0).
    lh = p["label_frac"] * (z_sh0 - f)
    zc = f + 0.5 * (z_sh0 - f)
    r_in = r + LABEL_GAP
    label = trimesh.creation.annulus(
        r_min=r_in, r_max=r_in + LABEL_THICKNESS, height=lh, sections=96
    )
    label.apply_translation([0.0, 0.0, zc])
    if label.volume < 0:
        label.invert()
    return {"body": body, "label": label, "cap": cap}


def _food_container(p):
    sx, sy, h, w = p["sx"], p["sy"], p["height"], p["wall"]
    b = max(min(p["bevel"], 0.3 * h, 0.2 * min(sx, sy)), 2.0 * w)
    t = p["taper"]
    # Core: rectangles at the bottom, the seam (mid-height, full size) and the top; the shell
    # is the core grown by a ball (outer, radius b) minus the core grown by b - w (cavity), so
    # the wall is w thick everywhere.
    hx, hy = sx / 2 - b, sy / 2 - b
    core = []
    for z, s in ((b, 1 - t), (h / 2, 1.0), (h - b, 1 - t)):
        for cx in (-1, 1):
            for cy in (-1, 1):
                core.append([cx * hx * s, cy * hy * s, z])
    core = np.asarray(core)
    ball = trimesh.creation.icosphere(subdivisions=2, radius=1.0).vertices

    def grown(rad):
        return trimesh.convex.convex_hull((core[:, None, :] + rad * ball[None]).reshape(-1, 3))

    outer, inner = grown(b), grown(b - w)
    inner.invert()  # the cavity's surface faces into the cavity
    return trimesh.util.concatenate([outer, inner])


def _pot(p):

    h, r, w = p["height"], p["radius"], p["wall"]
    body = open_vessel([(r, 0.0), (r, 0.5 * h), (r, h - w / 2)], p, fillet=min(0.006, 0.3 * h))
    tube_r = p["handle_thickness"] / 2
    z0 = min(0.72 * h, h - w - 1.5 * tube_r)
    # The handle leaves the wall horizontally (its flat end cap sinks into the wall and stays
    # inside it) and then rises at handle_rise.
    sag = tube_r**2 / (2 * r)  # the flat cap vs the curved wall
    sink = min(0.8 * w, 0.5 * w + sag)
    s = np.linspace(0.0, p["handle_length"], 40)
    straight = 1.5 * tube_r
    run = np.maximum(s - straight, 0.0)
    ang = p["handle_rise"] * np.clip(run / 0.03, 0.0, 1.0)
    dz = np.r_[0.0, np.cumsum(np.sin(ang[1:]) * np.diff(s))]
    dx = np.r_[0.0, np.cumsum(np.cos(ang[1:]) * np.diff(s))]
    path = np.column_stack([r - sink + dx, np.zeros_like(s), z0 + dz])
    handle = tube(path, tube_r, sections=16)
    return trimesh.util.concatenate([body, handle])


def _glass_liquid(p) -> dict[str, trimesh.Trimesh]:
    import shapely.affinity as sa
    import shapely.geometry as sg

    h, r, w = p["height"], p["radius"], p["wall"]
    rb = r * p["base_ratio"]
    ctrl = np.array([(rb, 0.0), (rb + 0.55 * (r - rb), 0.55 * h), (r, h - w / 2)])
    bottom, start = flat_bottom(ctrl[0, 0], min(w, 0.003))
    ctrl = np.vstack([start, ctrl[1:]])

    def profile(c):
        return vessel_profile(bottom, smooth_curve(c, N_WALL), w, floor_z=p["base"])

    prof = fit_top(profile, ctrl, h)
    glass = revolve_profile(prof)
    # Liquid: the cavity below the fill level, mirrored about the axis so the inset does not
    # pull it off the axis, shrunk by LIQUID_GAP, cut back to r >= 0.
    z_fill = p["base"] + p["fill_frac"] * (h - p["base"])
    cavity = sg.box(0.0, p["base"] - 1.0, 2.0 * r, z_fill).difference(sg.Polygon(prof))
    pieces = getattr(cavity, "geoms", [cavity])
    probe = sg.Point(1e-5, (p["base"] + z_fill) / 2)
    inside = next(g for g in pieces if g.buffer(1e-9).contains(probe))
    both = inside.union(sa.scale(inside, xfact=-1.0, origin=(0.0, 0.0)))
    liquid2d = both.buffer(-LIQUID_GAP, join_style=2).intersection(sg.box(0.0, -1.0, 1.0, 1.0))
    ring = np.asarray(sg.polygon.orient(liquid2d, 1.0).exterior.coords)[:-1]
    on_axis = np.nonzero(np.abs(ring[:, 0]) < 1e-12)[0]
    # Counter-clockwise ring: ... axis-top, axis-bottom, ...: start at the bottom axis point.
    k = next(i for i in on_axis if ring[(i - 1) % len(ring), 0] < 1e-12)
    chain = np.roll(ring, -k, axis=0)
    liquid = revolve_profile(chain)
    return {"glass": glass, "liquid": liquid}


HOUSEHOLD_BUILDERS = {
    "foil": _foil,
    "knife": _knife,
    "fork": _fork,
    "spoon": _spoon,
    "pet_bottle": _pet_bottle,
    "food_container": _food_container,
    "pot": _pot,
    "glass_liquid": _glass_liquid,
}
