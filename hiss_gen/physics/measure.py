"""Measurements on the TRUE meshes of a scene (never the engine's own report): how deep objects
interpenetrate, how far each object's lowest point is from its support surface."""

from __future__ import annotations

import numpy as np


def object_mesh(obj, posed: bool = True):
    """The true mesh of an ObjectInstance: scaled (per axis, object frame) and, with ``posed``,
    moved to its world pose. Returns a new ``trimesh.Trimesh`` (metres)."""
    from hiss_gen.physics._assets import load_mesh

    mesh = load_mesh(obj.mesh)
    scale = np.asarray(obj.scale, dtype=np.float64)
    if not np.allclose(scale, 1.0):
        mesh.apply_transform(np.diag([*scale, 1.0]))
    if posed:
        mesh.apply_transform(obj.pose.matrix())
    return mesh


def outside_distance(support, xy) -> float:
    """How far (m) the world point ``xy`` (2,) lies outside the support rectangle, measured
    along its own axes (0 when inside; negative never)."""
    cx, cy, _ = support.center
    c, s = np.cos(support.yaw), np.sin(support.yaw)
    dx, dy = xy[0] - cx, xy[1] - cy
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    return float(max(abs(lx) - support.size[0] / 2, abs(ly) - support.size[1] / 2, 0.0))


def supports_under(supports, xy, overhang: float = 0.0) -> list:
    """The support surfaces whose rectangle (grown by ``overhang`` m) contains ``xy``."""
    return [s for s in supports if outside_distance(s, xy) <= overhang]


def resting_check(scene) -> dict[str, float]:
    """{object name: gap (m)}: its true mesh's lowest point minus the top of its support surface
    (the one named by ``obj.support``, else the highest surface under its centre of mass at or
    below the lowest point; ``nan`` when no surface is under it). ~0 for an object at rest on a
    surface; a few mm positive when it sits on something else; negative when it sank or fell."""
    out = {}
    by_name = {s.name: s for s in scene.supports}
    for obj in scene.objects:
        mesh = object_mesh(obj)
        lowest = float(mesh.vertices[:, 2].min())
        sup = by_name.get(obj.support)
        if sup is None:
            com = np.asarray(mesh.center_mass)
            cands = supports_under(scene.supports, com[:2])
            below = [s for s in cands if s.center[2] <= lowest + 0.01]
            sup = max(below, key=lambda s: s.center[2]) if below else None
        out[obj.name] = lowest - sup.center[2] if sup is not None else float("nan")
    return out


def sample_surface(mesh, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) float64 points uniformly distributed on the surface of ``mesh`` (area-weighted
    triangle choice, uniform barycentric), drawn from ``rng``."""
    tri = np.asarray(mesh.triangles)
    area = np.asarray(mesh.area_faces)
    idx = rng.choice(len(tri), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[idx]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def penetration_depths(scene, n_points: int = 2000, rng: np.random.Generator | None = None,
                       meshes: dict | None = None) -> dict[tuple[str, str], float]:
    """{(name_a, name_b): depth m} for every object pair whose bounding boxes touch.

    depth: the largest distance from the surface of one object to the surface of the other,
    over the points of each object's surface (``n_points`` uniform samples and all vertices)
    that lie inside the other's true mesh (``trimesh`` ray containment, then exact closest
    point distance). 0.0 where nothing is inside. rng: for the samples (default seed 0).
    meshes: posed true meshes by object name, if already built.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    objs = list(scene.objects)
    meshes = meshes or {o.name: object_mesh(o) for o in objs}
    pts = {}
    out = {}
    for i, a in enumerate(objs):
        for b in objs[i + 1:]:
            ma, mb = meshes[a.name], meshes[b.name]
            if not _boxes_touch(ma.bounds, mb.bounds, 1e-4):
                continue
            for o in (a, b):
                if o.name not in pts:
                    m = meshes[o.name]
                    pts[o.name] = np.vstack([sample_surface(m, n_points, rng), m.vertices])
            d = max(_depth_inside(pts[a.name], mb), _depth_inside(pts[b.name], ma))
            out[(a.name, b.name)] = d
    return out


def _boxes_touch(ba, bb, pad: float) -> bool:
    return bool((ba[0] <= bb[1] + pad).all() and (bb[0] <= ba[1] + pad).all())


def _depth_inside(points: np.ndarray, mesh) -> float:
    lo, hi = mesh.bounds
    p = points[((points >= lo) & (points <= hi)).all(axis=1)]
    if not len(p):
        return 0.0
    inside = np.asarray(mesh.contains(p), dtype=bool)
    if not inside.any():
        return 0.0
    from trimesh.proximity import closest_point

    _, dist, _ = closest_point(mesh, p[inside])
    return float(np.max(dist))
