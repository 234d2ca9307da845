"""Camera views: stereo-rig poses that look at support surfaces with objects on them.

A view aims the left IR camera at a target point on a support (near one of its objects) from a
distance, elevation (angle above the horizontal) and azimuth, with a small roll about the optical
axis. Candidates are rejected when the camera is outside the room, inside furniture or under
it, when it is pressed against a surface, when furniture or walls block the line of sight to the
target, or when a coarse grid of rays (default 40 x 23, :mod:`hiss_gen.compose.raycast`) sees
fewer than ``min_object_rays`` rays on the target support's objects.
"""

from __future__ import annotations

import math

import numpy as np

from hiss_gen.compose.raycast import first_hits, upward_hits
from hiss_gen.compose.sampling import uniform, weighted
from hiss_gen.errors import HissError
from hiss_gen.spec import Scene, View, ViewDistribution, ViewOverrides, resolve_views
from hiss_gen.compose.geometry import posed_mesh, scene_mesh


#: A camera with furniture less than this far (m) straight above it is rejected.
UNDER_FURNITURE = 1.0


def look_at(eye, target, roll: float = 0.0, azimuth: float | None = None) -> np.ndarray:
    """(4, 4) camera->world pose at ``eye`` looking at ``target`` (OpenCV axes: +z forward,
    +y down, +x right; image "up" is world +z), rolled by ``roll`` radians about the optical
    axis.

    A vertical view direction (straight down or up) leaves image "up" undefined: there image
    right is ``(-sin(azimuth), cos(azimuth), 0)`` for the camera's azimuth ``azimuth`` (radians,
    the direction target -> eye in the xy plane), which is what any less steep view from that
    azimuth has, so poses stay continuous up to 90 degrees elevation. Without ``azimuth`` a
    vertical view is a ValueError."""
    eye, target = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    f = target - eye
    f /= np.linalg.norm(f)
    right = np.cross(f, [0.0, 0.0, 1.0])
    n = np.linalg.norm(right)
    if n < 1e-6:  # vertical: cross product is (near) zero and its direction noise
        if azimuth is None:
            raise ValueError("look_at: vertical view direction; pass the camera's azimuth")
        right = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
        right -= f * float(right @ f)
        right /= np.linalg.norm(right)
    else:
        right /= n
    down = np.cross(f, right)
    r = np.column_stack([right, down, f])
    c, s = math.cos(roll), math.sin(roll)
    r = r @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = eye
    return m


def furniture_boxes(furniture):
    """(centre (3,), rotation (3, 3), half extents (3,)) of every box part of ``furniture``."""
    out = []
    for f in furniture:
        for p in f.parts:
            if p.mesh.source == "procedural" and p.mesh.family == "box":
                m = p.pose.matrix()
                half = (
                    np.array([p.mesh.params["sx"], p.mesh.params["sy"], p.mesh.params["sz"]])
                    * np.asarray(p.scale)
                    / 2
                )
                out.append((m[:3, 3], m[:3, :3], half))
    return out


def inside_boxes(point, boxes, margin: float) -> bool:
    """Whether ``point`` (3,) lies within ``margin`` m of any box of :func:`furniture_boxes`."""
    for c, r, half in boxes:
        local = r.T @ (point - c)
        if np.all(np.abs(local) <= half + margin):
            return True
    return False


def sample_views(
    scene: Scene,
    rng: np.random.Generator,
    n: int,
    views: ViewDistribution | None = None,
    *,
    distance: tuple[float, float] | None = None,
    elevation_deg: tuple[float, float] | None = None,
    roll_deg: tuple[float, float] | None = None,
    target_jitter: float | None = None,
    max_tries: int = 200,
    grid: tuple[int, int] = (40, 23),
    min_object_rays: int = 3,
    room_margin: float = 0.1,
) -> Scene:
    """Return ``scene`` with ``n`` views (replacing any it had), index 0..n-1, and
    ``view_distribution`` set to the distribution they were drawn from: ``views`` (default: the
    ``tabletop`` profile, :mod:`hiss_gen.spec.views`) with any of ``distance``,
    ``elevation_deg``, ``roll_deg``, ``target_jitter`` given here replacing its fields.

    Each view: support drawn with weight = its number of objects, target = one of its objects'
    xy (+- ``target_jitter`` m, kept on the surface) at the surface height, then distance (m),
    elevation and roll (degrees) uniform in their ranges and azimuth uniform in [0, 360).
    ``View.cam_to_world`` is the left IR camera of ``scene.rig`` (OpenCV axes; at 90 degrees
    elevation image right is perpendicular to the azimuth, see :func:`look_at`). A candidate is
    kept only if the camera is inside the room (``room_margin`` m from its walls, floor,
    ceiling), outside furniture and not under it (no furniture within 1 m straight above), at
    most 5 % of the ``grid`` rays hit within 0.15 m, the optical-axis ray reaches the target
    (first hit an object or at >= 85 % of the distance), and at least ``min_object_rays`` grid
    rays hit objects of the target support. Raises HissError (with the rejection counts) if a
    view is not found in ``max_tries`` candidates.
    """

    dist = views if views is not None else resolve_views()
    extra = ViewOverrides(
        distance=distance,
        elevation_deg=elevation_deg,
        roll_deg=roll_deg,
        target_jitter=target_jitter,
    )
    if not extra.is_empty():
        dist = extra.apply(dist)
    if n <= 0:
        return scene.model_copy(update={"views": (), "view_distribution": None})
    if not scene.objects:
        raise HissError(f"{scene.scene_id}: no objects in the scene, no view can see one")
    mesh, owner = scene_mesh(scene)
    tri = np.asarray(mesh.triangles)
    boxes = furniture_boxes(scene.furniture)
    furn_tri = _furniture_triangles(scene)
    supports = {s.name: s for s in scene.supports}
    by_support: dict[str, list] = {}
    for o in scene.objects:
        if o.support in supports:
            by_support.setdefault(o.support, []).append(o)
    if not by_support:
        raise HissError(f"{scene.scene_id}: no object rests on a named support")
    weights = {k: float(len(v)) for k, v in by_support.items()}
    ids_on = {k: np.array([o.id for o in v]) for k, v in by_support.items()}

    ir = scene.rig.ir
    K = ir.matrix()
    gx, gy = grid
    uu = (np.arange(gx) + 0.5) * ir.width / gx - 0.5
    vv = (np.arange(gy) + 0.5) * ir.height / gy - 0.5
    u, v = (a.ravel() for a in np.meshgrid(uu, vv))
    u = np.r_[u, ir.cx]  # the last ray is the optical axis, through the target
    v = np.r_[v, ir.cy]
    sx, sy, sz = scene.room.size

    views = []
    for index in range(n):
        reasons: dict[str, int] = {}
        for _ in range(max_tries):
            name = weighted(rng, weights)
            s = supports[name]
            objs = by_support[name]
            o = objs[int(rng.integers(len(objs)))]
            target = _target(s, o, rng, dist.target_jitter)
            d = uniform(rng, dist.distance)
            el = math.radians(uniform(rng, dist.elevation_deg))
            az = uniform(rng, (0.0, 2 * math.pi))
            roll = math.radians(uniform(rng, dist.roll_deg))
            eye = target + d * np.array(
                [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
            )
            why = _reject_pose(eye, sx, sy, sz, room_margin, boxes, furn_tri)
            if why is None:
                pose = look_at(eye, target, roll, azimuth=az)
                depth, face = first_hits(tri, pose, K, u, v)
                why = _reject_rays(depth, face, owner, ids_on[name], d, min_object_rays)
            if why is not None:
                reasons[why] = reasons.get(why, 0) + 1
                continue
            views.append(
                View(
                    index=index,
                    cam_to_world=tuple(tuple(float(x) for x in row) for row in pose),
                    target=tuple(float(x) for x in target),
                    support=name,
                )
            )
            break
        else:
            detail = ", ".join(f"{k}: {c}" for k, c in sorted(reasons.items()))
            raise HissError(
                f"{scene.scene_id}: no acceptable view {index} after {max_tries} "
                f"tries ({detail}) with distance {list(dist.distance)} m, elevation "
                f"{list(dist.elevation_deg)} degrees; widen them (recipe 'views:', "
                f"--view-distance, --view-elevation) or add objects"
            )
    return scene.model_copy(update={"views": tuple(views), "view_distribution": dist})


def _target(s, o, rng, jitter: float) -> np.ndarray:
    """A point on support ``s`` near object ``o`` (xy +- ``jitter`` m, clipped to the
    rectangle)."""
    c, si = math.cos(s.yaw), math.sin(s.yaw)
    d = np.asarray(o.pose.position[:2]) - np.asarray(s.center[:2])
    lx, ly = c * d[0] + si * d[1], -si * d[0] + c * d[1]
    jx, jy = rng.uniform(-jitter, jitter, 2)
    hx, hy = s.size[0] / 2 - s.margin, s.size[1] / 2 - s.margin
    lx, ly = float(np.clip(lx + jx, -hx, hx)), float(np.clip(ly + jy, -hy, hy))
    return np.array([s.center[0] + c * lx - si * ly, s.center[1] + si * lx + c * ly, s.center[2]])


def _furniture_triangles(scene: Scene) -> np.ndarray:
    """(F, 3, 3) world triangles of all furniture parts (empty for external scenes)."""

    tris = [
        np.asarray(posed_mesh(p.mesh, p.pose, p.scale).triangles)
        for f in scene.furniture
        for p in f.parts
    ]
    return np.vstack(tris) if tris else np.zeros((0, 3, 3))


def _reject_pose(eye, sx, sy, sz, margin, boxes, furn_tri) -> str | None:

    if abs(eye[0]) > sx / 2 - margin or abs(eye[1]) > sy / 2 - margin:
        return "outside room"
    if eye[2] < margin or eye[2] > sz - margin:
        return "outside room"
    if inside_boxes(eye, boxes, 0.05):
        return "inside furniture"
    # A camera under a table top, shelf board or wall cabinet is not where people hold one.
    if len(furn_tri) and upward_hits(furn_tri, eye[None])[0] < UNDER_FURNITURE:
        return "under furniture"
    return None


def _reject_rays(depth, face, owner, ids, dist, min_object_rays) -> str | None:
    grid_depth, grid_face = depth[:-1], face[:-1]
    if np.mean(grid_depth < 0.15) > 0.05:
        return "too close to a surface"
    axis_face = face[-1]
    axis_obj = axis_face >= 0 and owner[axis_face] > 0
    if not axis_obj and not depth[-1] >= 0.85 * dist:
        return "target occluded"
    hit = grid_face >= 0
    on_support = np.isin(owner[grid_face[hit]], ids)
    if int(on_support.sum()) < min_object_rays:
        return "objects not visible"
    return None
