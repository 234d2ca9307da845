"""Procedural STD objects (cups, glasses, bottles, ...) with real-world dimensions.

Every object is built in its own frame: +z up, centred on the z axis, base resting on z = 0,
metres. Revolved objects are closed lathe profiles (see :mod:`hiss_gen.assets.lathe`) with real
wall thickness, so each is a watertight shell with outward normals and positive volume, and a
transparent one refracts like the real object (two interfaces per wall).

Common params: ``height`` (total height, z extent, including a jar's lid) and, for round objects,
``radius`` (the largest radius of the revolved body; the mug handle sticks out beyond it). Other
params are wall/base thicknesses in metres and dimensionless shape ratios; the ranges sampled by
:func:`sample_object_params` are listed in :data:`OBJECT_PARAM_RANGES` (real objects measured or
taken from product sheets: a 250 ml cup, a 330 ml can, a 750 ml wine bottle, ...).

The families after ``box_object`` (crumpled foil, cutlery, PET bottle, food clamshell, pot,
glass with liquid) live in :mod:`hiss_gen.assets.household`; ``pet_bottle`` and
``glass_liquid`` are made of parts with their own materials (:data:`FAMILY_PARTS`,
:func:`build_parts`; ``build_mesh("pet_bottle/label", params)`` is one part).

Multi-body objects: ``mug`` is the cup body plus a swept-tube handle whose flat end caps sink
60 % of the way into the wall (two watertight bodies in one mesh that overlap inside the wall
material only; no boolean union because no boolean engine is a dependency); ``jar`` is the open jar
plus a lid resting exactly on the rim
(two watertight bodies touching). Every other family above is one body; the pot has a tube
handle like the mug, and the food clamshell is a closed shell around a sealed cavity (its inner
surface faces into the cavity).
"""

from __future__ import annotations

import numpy as np
import trimesh

from hiss_gen.assets.household import (
    HOLLOW as _HOUSEHOLD_HOLLOW,
    HOUSEHOLD_BUILDERS,
    HOUSEHOLD_RANGES,
)
from hiss_gen.assets.lathe import (
    N_WALL,
    arc,
    fit_top,
    open_vessel,
    revolve_profile,
    smooth_curve,
    tube,
    vessel_profile,
)
from hiss_gen.assets.primitives import PRIMITIVE_FAMILIES, build_primitive, check_params
from hiss_gen.errors import AssetError, unknown_name

OBJECT_FAMILIES: tuple[str, ...] = (
    "cup",
    "mug",
    "tumbler",
    "wine_glass",
    "bottle",
    "jar",
    "bowl",
    "vase",
    "plate",
    "can",
    "box_object",
    # hiss_gen.assets.household: shapes real STD test sets hold
    "foil",
    "knife",
    "fork",
    "spoon",
    "pet_bottle",
    "food_container",
    "pot",
    "glass_liquid",
)

#: Uniform sampling ranges (lo, hi) of every param of every family; metres unless the name ends
#: in ``_ratio`` / ``_frac`` (dimensionless, relative to ``radius`` / ``height``).
OBJECT_PARAM_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "cup": {  # tapered ceramic or paper cup, 180-300 ml
        "height": (0.08, 0.11),
        "radius": (0.035, 0.045),
        "base_ratio": (0.72, 0.9),
        "wall": (0.002, 0.004),
        "base": (0.004, 0.008),
    },
    "mug": {  # straight-walled mug with a handle, 250-350 ml
        "height": (0.085, 0.11),
        "radius": (0.038, 0.047),
        "base_ratio": (0.9, 1.0),
        "wall": (0.003, 0.006),
        "base": (0.005, 0.009),
        "handle_frac": (0.5, 0.7),  # vertical span of the handle / height
        "handle_reach": (0.022, 0.032),  # how far the handle stands off the wall
        "handle_thickness": (0.007, 0.012),  # tube diameter
    },
    "tumbler": {  # drinking glass with a heavy bottom
        "height": (0.08, 0.15),
        "radius": (0.03, 0.045),
        "base_ratio": (0.75, 0.95),
        "wall": (0.0015, 0.003),
        "base": (0.006, 0.015),
    },
    "wine_glass": {
        "height": (0.18, 0.24),
        "radius": (0.036, 0.048),  # widest point of the bowl
        "rim_ratio": (0.72, 0.92),  # rim radius / widest radius
        "bowl_frac": (0.45, 0.58),  # bowl height / total height
        "stem_radius": (0.003, 0.005),
        "foot_ratio": (0.8, 1.0),  # foot radius / widest radius
        "foot_thickness": (0.003, 0.005),
        "wall": (0.001, 0.002),
        "base": (0.004, 0.008),  # glass below the bowl's inner floor
    },
    "bottle": {  # wine / beer / water bottle, open mouth
        "height": (0.2, 0.32),
        "radius": (0.03, 0.045),
        "neck_radius": (0.01, 0.016),  # outside; at least wall + 4 mm so the mouth stays open
        "neck_frac": (0.18, 0.3),  # neck length / height
        "shoulder_frac": (0.12, 0.22),  # shoulder height / height
        "wall": (0.0015, 0.003),
        "base": (0.003, 0.008),
    },
    "jar": {  # storage jar with a lid
        "height": (0.09, 0.17),
        "radius": (0.035, 0.06),
        "mouth_ratio": (0.75, 0.92),
        "wall": (0.002, 0.004),
        "base": (0.004, 0.008),
        "lid_thickness": (0.008, 0.015),
    },
    "bowl": {
        "height": (0.045, 0.09),
        "radius": (0.065, 0.11),
        "base_ratio": (0.38, 0.55),
        "wall": (0.003, 0.005),
        "base": (0.004, 0.007),
    },
    "vase": {
        "height": (0.15, 0.3),
        "radius": (0.04, 0.07),  # belly
        "belly_frac": (0.3, 0.5),
        "neck_ratio": (0.4, 0.65),
        "mouth_ratio": (0.55, 0.85),
        "base_ratio": (0.6, 0.85),
        "wall": (0.002, 0.004),
        "base": (0.006, 0.012),
    },
    "plate": {
        "height": (0.015, 0.03),
        "radius": (0.09, 0.14),
        "foot_ratio": (0.5, 0.7),
        "wall": (0.003, 0.006),
    },
    "can": {  # beverage can, closed
        "height": (0.1, 0.17),
        "radius": (0.026, 0.034),
    },
    "box_object": {  # closed box with slightly rounded edges (a carton, a tea box)
        "sx": (0.05, 0.2),
        "sy": (0.04, 0.15),
        "height": (0.03, 0.2),
        "bevel": (0.001, 0.004),
    },
}

OBJECT_PARAM_RANGES.update(HOUSEHOLD_RANGES)

_HOLLOW = {"cup", "mug", "tumbler", "wine_glass", "bowl", "vase", "plate"} | _HOUSEHOLD_HOLLOW


def is_hollow(family: str) -> bool:
    """True where the convex hull would be a bad collision shape (open vessels and plates: other
    objects fall into them or rest on their inner floor), so physics decomposes them with CoACD.

    Bottles (narrow mouth), lidded jars, cans and boxes collide well as their hulls; primitives
    are convex (box, cylinder, sphere) or static (quad, wall).
    """

    if family not in OBJECT_FAMILIES and family not in PRIMITIVE_FAMILIES:
        raise _unknown(family)
    return family in _HOLLOW


def _unknown(family: str) -> AssetError:

    e = unknown_name("mesh family", family, OBJECT_FAMILIES + PRIMITIVE_FAMILIES)
    return AssetError(str(e))


def sample_object_params(family: str, rng: np.random.Generator) -> dict[str, float]:
    """Random real-world dimensions for ``family``: each param uniform in its range of
    :data:`OBJECT_PARAM_RANGES` (drawn in sorted-name order, so the same rng state gives the
    same params). Returns {name: float}; metres / ratios."""
    if family not in OBJECT_PARAM_RANGES:
        raise _unknown(family)
    ranges = OBJECT_PARAM_RANGES[family]
    return {k: float(rng.uniform(*ranges[k])) for k in sorted(ranges)}


def build_mesh(family: str, params: dict[str, float]) -> trimesh.Trimesh:
    """Build the mesh of an object or primitive family from its params (deterministic).

    Objects (:data:`OBJECT_FAMILIES`): base at z = 0, centred on z, watertight bodies. Missing
    params take the middle of their range; unknown params are an error. Primitives
    (:data:`hiss_gen.assets.primitives.PRIMITIVE_FAMILIES`) are centred on the origin.
    Returns a new ``trimesh.Trimesh`` (float64 vertices, int64 faces).
    """

    if family in PRIMITIVE_FAMILIES:
        return build_primitive(family, params)
    base, _, part = family.partition("/")
    if part:
        parts = build_parts(base, params)
        if part not in parts:
            e = unknown_name(f"part of {base}", part, tuple(parts))
            raise AssetError(str(e))
        return parts[part]
    if family not in OBJECT_FAMILIES:
        raise _unknown(family)
    built = _BUILDERS[family](_checked(family, params))
    if isinstance(built, dict):  # a multi-part object as one mesh: the parts side by side
        return _finish(trimesh.util.concatenate(list(built.values())))
    return _finish(built)


def _checked(family: str, params: dict[str, float]) -> dict[str, float]:

    ranges = OBJECT_PARAM_RANGES[family]
    p = check_params(family, params, ((), {k: (lo + hi) / 2 for k, (lo, hi) in ranges.items()}))
    for k, v in p.items():
        if not np.isfinite(v) or (v <= 0 and k != "shape_seed"):
            raise AssetError(f"{family}: parameter {k!r} must be > 0, got {v!r}")
    return p


def build_parts(family: str, params: dict[str, float]) -> dict[str, trimesh.Trimesh]:
    """The named parts of an object family (:data:`FAMILY_PARTS`; a one-material family is the
    single part ``{family: mesh}``), each watertight, in the object frame shared with
    :func:`build_mesh` (the same lift onto z = 0 for all parts). Deterministic."""
    if family not in OBJECT_FAMILIES:
        raise _unknown(family)
    built = _BUILDERS[family](_checked(family, params))
    if not isinstance(built, dict):
        return {family: _finish(built)}
    dz = -min(float(m.vertices[:, 2].min()) for m in built.values())
    for m in built.values():
        m.apply_translation([0.0, 0.0, dz])
    return built


def _finish(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    # Rest exactly on z = 0 (revolved poles can sit a hair off after vertex merging).
    mesh.apply_translation([0.0, 0.0, -mesh.vertices[:, 2].min()])
    return mesh


# --------------------------------------------------------------------------------------------
# Revolved vessels (helpers in :mod:`hiss_gen.assets.lathe`).


def _cup(p):
    h, r, w = p["height"], p["radius"], p["wall"]
    rb = r * p["base_ratio"]
    # The rim point sits w/2 below the top: the rounded rim adds the last w/2.
    ctrl = [(rb, 0.0), (rb + 0.55 * (r - rb), 0.55 * h), (r, h - w / 2)]
    return open_vessel(ctrl, p)


def _tumbler(p):
    return _cup(p)


def _mug(p):
    body = _cup(p)
    handle = _mug_handle(p)
    return trimesh.util.concatenate([body, handle])


def _mug_handle(p) -> trimesh.Trimesh:
    """A tube of diameter ``handle_thickness`` along a D-shaped path in the x-z plane on the +x
    side; its two flat-capped ends sink into the wall (see the module docstring)."""
    h, r = p["height"], p["radius"]
    rb = r * p["base_ratio"]
    span = p["handle_frac"] * h
    zc = 0.55 * h
    z0, z1 = zc - span / 2, zc + span / 2
    tube_r = p["handle_thickness"] / 2

    def wall_r(z):  # outside radius of the straight-ish mug wall at height z
        return rb + (r - rb) * z / h

    s = np.linspace(0.0, np.pi, 33)
    # Superellipse-like D: leaves the wall horizontally, bulges out by handle_reach.
    zz = zc - (span / 2) * np.cos(s)
    reach = p["handle_reach"] * np.sin(s) ** 0.6
    xx = wall_r(zz) + reach
    # Sink the end caps 60 % of the way into the wall: hidden inside the material, never
    # poking through into the cavity (the tube is thicker than many walls).
    sink = 0.6 * p["wall"]
    xx[0] = wall_r(z0) - sink
    xx[-1] = wall_r(z1) - sink
    path = np.column_stack([xx, np.zeros_like(xx), zz])
    return tube(path, tube_r, sections=16)


def _wine_glass(p):
    h, rmax = p["height"], p["radius"]
    rs, rf, tf = p["stem_radius"], p["foot_ratio"] * rmax, p["foot_thickness"]
    bowl_h = p["bowl_frac"] * h
    zb = h - bowl_h  # where the bowl starts (top of the stem)
    rim = p["rim_ratio"] * rmax
    w = p["wall"]
    # Underside: foot disc with a rounded edge, a concave flare into the stem, the stem.
    edge = arc((rf - tf / 2, tf / 2), tf / 2, -np.pi / 2, np.pi / 2, 7)
    flare = smooth_curve([(rf - tf / 2, tf), (rs * 2.5, tf + 0.004), (rs, tf + 0.012)], 10)
    stem_top = zb - 0.006
    bottom = np.vstack([[0.0, 0.0], edge, flare[1:], [(rs, stem_top)]])
    # Bowl outside: from the stem up, out to the widest point, back in to the rim.
    zmax = zb + 0.45 * bowl_h
    ctrl = [
        (rs, stem_top),
        (rs * 1.6 + 0.002, zb),
        (0.72 * rmax, zb + 0.12 * bowl_h),
        (rmax, zmax),
        ((rmax + rim) / 2 + 0.15 * (rmax - rim), zb + 0.78 * bowl_h),
        (rim, h - w / 2),
    ]
    floor = zb + p["base"]

    def profile(c):
        wall = smooth_curve(c, 2 * N_WALL)
        return vessel_profile(np.vstack([bottom, wall[:1]]), wall, w, floor_z=floor)

    return revolve_profile(fit_top(profile, np.asarray(ctrl), h))


def _bottle(p):
    h, r, rn = p["height"], p["radius"], p["neck_radius"]
    w = p["wall"]
    neck_l, sh = p["neck_frac"] * h, p["shoulder_frac"] * h
    z_sh0 = h - neck_l - sh  # top of the straight body
    z_sh1 = h - neck_l  # bottom of the neck
    rn_out = max(rn, w + 0.004)
    ctrl = [
        (r, 0.0),
        (r, 0.5 * z_sh0),
        (r, z_sh0),
        (0.5 * (r + rn_out) + 0.15 * (r - rn_out), z_sh0 + 0.55 * sh),
        (rn_out, z_sh1),
        (rn_out, h - 0.012),
        (rn_out + min(0.0025, w), h - 0.006),  # lip bead
        (rn_out, h - w / 2),
    ]
    return open_vessel(ctrl, p)


def _jar(p):
    h, r = p["height"], p["radius"]
    w, lid_t = p["wall"], p["lid_thickness"]
    hb = h - lid_t  # body height; the lid sits on the rim
    rm = p["mouth_ratio"] * r
    neck = min(0.015, 0.2 * hb)
    ctrl = [
        (0.93 * r, 0.0),
        (r, 0.12 * hb),
        (r, 0.7 * hb),
        (0.5 * (r + rm) + 0.2 * (r - rm), hb - neck),
        (rm, hb - neck * 0.4),
        (rm, hb - w / 2),
    ]
    body = open_vessel(ctrl, {**p, "body_height": hb})
    lid_r = rm + 0.002
    lid_edge = min(0.003, lid_t / 3)
    lid_prof = np.vstack(
        [
            [0.0, 0.0],
            arc((lid_r - lid_edge, lid_edge), lid_edge, -np.pi / 2, 0, 5),
            arc((lid_r - lid_edge, lid_t - lid_edge), lid_edge, 0, np.pi / 2, 5),
            [0.0, lid_t],
        ]
    )
    lid = revolve_profile(lid_prof)
    lid.apply_translation([0, 0, hb])
    return trimesh.util.concatenate([body, lid])


def _bowl(p):
    h, r = p["height"], p["radius"]
    rb = p["base_ratio"] * r
    w = p["wall"]
    # Flat base of radius base_ratio * radius, then a wall flaring out ever more steeply.
    ctrl = [
        (rb, 0.0),
        (rb + 0.35 * (r - rb), 0.22 * h),
        (rb + 0.75 * (r - rb), 0.6 * h),
        (r, h - w / 2),
    ]
    return open_vessel(ctrl, p, fillet=min(0.002, w))


def _vase(p):
    h, r = p["height"], p["radius"]
    rb, rn, rmouth = p["base_ratio"] * r, p["neck_ratio"] * r, p["mouth_ratio"] * r
    zb = p["belly_frac"] * h
    w = p["wall"]
    rmouth = max(rmouth, rn)
    ctrl = [
        (rb, 0.0),
        (0.5 * (rb + r) + 0.2 * (r - rb), 0.45 * zb),
        (r, zb),
        (0.5 * (r + rn) + 0.2 * (r - rn), zb + 0.5 * (0.8 * h - zb)),
        (rn, 0.8 * h),
        (0.5 * (rn + rmouth), 0.92 * h),
        (rmouth - w / 2, h - w / 2),
    ]
    return open_vessel(ctrl, p)


def _plate(p):
    h, r, w = p["height"], p["radius"], p["wall"]
    rf = p["foot_ratio"] * r
    ctrl = [
        (rf, 0.0),
        (rf + 0.25 * (r - rf), 0.35 * h),
        (rf + 0.75 * (r - rf), 0.7 * h),
        (r, h - w / 2),
    ]
    p = {**p, "base": w}
    return open_vessel(ctrl, p, fillet=min(0.0015, w / 2))


def _can(p):
    """Solid beverage can: domed bottom standing on a ring, straight wall, necked top with a
    rolled rim and a recessed lid."""
    h, r = p["height"], p["radius"]
    prof = np.vstack(
        [
            [0.0, 0.007],  # dome apex (underside, raised into the can)
            smooth_curve([(0.0, 0.007), (0.45 * r, 0.0055), (0.74 * r - 0.0015, 0.0015)], 8)[1:],
            arc((0.74 * r, 0.0015), 0.0015, np.pi, 2 * np.pi, 7)[1:],  # standing ring, z = 0
            smooth_curve([(0.74 * r + 0.0015, 0.0015), (0.95 * r, 0.006), (r, 0.012)], 8)[1:],
            [(r, h - 0.014)],
            smooth_curve([(r, h - 0.014), (0.93 * r, h - 0.008), (0.84 * r, h - 0.0025)], 8)[1:],
            # Rolled rim bead; its apex (angle pi/2) is a vertex, so the can is exactly h tall.
            arc((0.84 * r - 0.001, h - 0.001), 0.001, -np.pi / 2 + 0.6, np.pi / 2, 5)[1:],
            arc((0.84 * r - 0.001, h - 0.001), 0.001, np.pi / 2, np.pi, 4)[1:],
            [(0.84 * r - 0.002, h - 0.005)],  # inside of the rim down to the lid
            [(0.0, h - 0.005)],
        ]
    )
    prof = prof[np.r_[True, np.linalg.norm(np.diff(prof, axis=0), axis=1) > 1e-7]]
    return revolve_profile(prof)


def _box_object(p):
    """Closed box with rounded edges: the convex hull of 8 corner spheres (a Minkowski sum of
    a box and a ball of radius ``bevel``); exact outer extents sx x sy x height."""
    sx, sy, sz, b = p["sx"], p["sy"], p["height"], p["bevel"]
    b = min(b, 0.25 * min(sx, sy, sz))
    ball = trimesh.creation.icosphere(subdivisions=2, radius=b).vertices
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    corners = corners * (np.array([sx, sy, sz]) / 2 - b)
    pts = (corners[:, None, :] + ball[None]).reshape(-1, 3)
    mesh = trimesh.convex.convex_hull(pts)
    mesh.apply_translation([0, 0, sz / 2])
    return mesh


_BUILDERS = {
    "cup": _cup,
    "mug": _mug,
    "tumbler": _tumbler,
    "wine_glass": _wine_glass,
    "bottle": _bottle,
    "jar": _jar,
    "bowl": _bowl,
    "vase": _vase,
    "plate": _plate,
    "can": _can,
    "box_object": _box_object,
    **HOUSEHOLD_BUILDERS,
}
