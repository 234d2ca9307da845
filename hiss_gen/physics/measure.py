"""Measurements on the TRUE meshes of a scene (never the engine's own report): how deep objects
interpenetrate, how far each object's lowest point is from its support surface."""

from __future__ import annotations

import numpy as np
from hiss_gen.assets import is_hollow, load_mesh
from hiss_gen.physics.collision import _bodies, collision_parts
from hiss_gen.physics.config import SettleConfig


def object_mesh(obj, posed: bool = True):
    """The true mesh of an ObjectInstance: scaled (per axis, object frame) and, with ``posed``,
    moved to its world pose. Returns a new ``trimesh.Trimesh`` (metres)."""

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


def penetration_depths(
    scene,
    n_points: int = 2000,
    rng: np.random.Generator | None = None,
    meshes: dict | None = None,
    config=None,
) -> dict[tuple[str, str], float]:
    """{(name_a, name_b): depth m} for every object pair whose bounding boxes touch.

    depth: the largest distance from the surface of one object to the surface of the other,
    over the points of each object's surface (``n_points`` uniform samples and all vertices)
    that lie inside the other's true mesh (exact containment, :class:`TrueSolid`, then exact
    closest-point distance with trimesh). 0.0 where nothing is inside. For thin walls this
    reads at most about half the wall thickness even when walls cross (a point inside a wall
    is never deeper than that); ``settle`` also bounds the collision shapes' contact depth. rng:
    for the samples (default seed 0).
    meshes: posed true meshes by object name, if already built. Points that are outside every
    collision piece of the other object (which together contain its true mesh, see
    :mod:`hiss_gen.physics.collision`) are skipped before the exact test: same result, much
    faster for nested objects. config: the SettleConfig whose pieces to use (default).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    objs = list(scene.objects)
    meshes = meshes or {o.name: object_mesh(o) for o in objs}
    pts, planes, solids = {}, {}, {}
    out = {}
    for i, a in enumerate(objs):
        for b in objs[i + 1 :]:
            ma, mb = meshes[a.name], meshes[b.name]
            if not _boxes_touch(ma.bounds, mb.bounds, 1e-4):
                continue
            for o in (a, b):
                if o.name not in pts:
                    m = meshes[o.name]
                    pts[o.name] = np.vstack([sample_surface(m, n_points, rng), m.vertices])
                    planes[o.name] = _piece_planes(o, config)
                    solids[o.name] = TrueSolid(o)
            d = max(
                _depth_inside(pts[a.name], mb, planes[b.name], solids[b.name]),
                _depth_inside(pts[b.name], ma, planes[a.name], solids[a.name]),
            )
            out[(a.name, b.name)] = d
    return out


def _piece_planes(obj, config) -> list:
    """World-frame face planes (normals (k, 3), offsets (k,)) of each collision piece of obj."""

    try:
        hollow = bool(is_hollow(obj.family))
    except Exception:
        hollow = True
    pose = obj.pose.matrix()
    scale = np.asarray(obj.scale, dtype=np.float64)
    out = []
    for v, f in collision_parts(obj.mesh, hollow, config or SettleConfig()):
        w = (v * scale) @ pose[:3, :3].T + pose[:3, 3]
        tri = w[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        out.append((n, np.einsum("ij,ij->i", n, tri[:, 0])))
    return out


def _boxes_touch(ba, bb, pad: float) -> bool:
    return bool((ba[0] <= bb[1] + pad).all() and (bb[0] <= ba[1] + pad).all())


class TrueSolid:
    """Exact point containment in an object's true (posed, scaled) mesh.

    Lathe bodies (recognised by :func:`hiss_gen.physics.collision.revolved_profile`) are tested
    exactly and fast in their profile: a point at angle theta in the sector between meridians
    k and k + 1 is inside the polygonal solid iff (r / c(theta), z) lies in the profile, with
    c(theta) = cos(d / 2) / cos(theta - theta_mid) the radius of the facet chord (d = 2 pi / S).
    Other bodies use trimesh's ray test. A point is inside if it is inside any body.
    """

    def __init__(self, obj):

        self.pose = obj.pose.matrix()
        self.scale = np.asarray(obj.scale, dtype=np.float64)
        self.bodies = _bodies(load_mesh(obj.mesh))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(n,) bool for world points (n, 3)."""
        import shapely

        local = (
            (np.asarray(points, dtype=np.float64) - self.pose[:3, 3])
            @ self.pose[:3, :3]
            / self.scale
        )
        inside = np.zeros(len(local), dtype=bool)
        for body, prof in self.bodies:
            if prof is None:
                inside |= np.asarray(body.contains(local), dtype=bool)
                continue
            ring, ang = prof
            step = 2 * np.pi / len(ang)
            r = np.hypot(local[:, 0], local[:, 1])
            th = np.mod(np.arctan2(local[:, 1], local[:, 0]) - ang[0], 2 * np.pi)
            mid = (np.floor(th / step) + 0.5) * step
            chord = np.cos(step / 2) / np.cos(th - mid)
            inside |= shapely.contains_xy(shapely.Polygon(ring), r / chord, local[:, 2])
        return inside

    def depth_estimate(self, points: np.ndarray) -> np.ndarray:
        """(n,) approximate depth (m) of inside world points below the surface, to rank them:
        the distance to the profile in the meridian plane for lathe bodies (exact for the ideal
        surface of revolution, scaled by the mean scale), the hull-plane distance otherwise."""
        import shapely

        local = (
            (np.asarray(points, dtype=np.float64) - self.pose[:3, 3])
            @ self.pose[:3, :3]
            / self.scale
        )
        best = np.zeros(len(local))
        for body, prof in self.bodies:
            if prof is None:
                hull = body.convex_hull
                d = (
                    np.asarray(hull.face_normals) @ local.T * -1.0
                    + np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0])[:, None]
                ).min(axis=0)
            else:
                ring = shapely.LinearRing(prof[0])
                r = np.hypot(local[:, 0], local[:, 1])
                d = shapely.distance(shapely.points(np.column_stack([r, local[:, 2]])), ring)
            best = np.maximum(best, d)
        return best * float(np.mean(self.scale))


def _depth_inside(points: np.ndarray, mesh, planes, solid=None, pad: float = 1e-4) -> float:
    lo, hi = mesh.bounds
    p = points[((points >= lo) & (points <= hi)).all(axis=1)]
    if len(p) and planes:
        near = np.zeros(len(p), dtype=bool)
        for n, off in planes:
            near |= (p @ n.T - off).max(axis=1) <= pad
        p = p[near]
    if not len(p):
        return 0.0
    inside = solid.contains(p) if solid is not None else np.asarray(mesh.contains(p), dtype=bool)
    if not inside.any():
        return 0.0
    from trimesh.proximity import closest_point

    p = p[inside]
    if solid is not None and len(p) > _EXACT:
        # Exact distances (trimesh, slow per point) only for the deepest candidates.
        p = p[np.argsort(-solid.depth_estimate(p), kind="stable")[:_EXACT]]
    _, dist, _ = closest_point(mesh, p)
    return float(np.max(dist))


_EXACT = 48  # inside points whose exact depth is computed (the deepest by estimate)
