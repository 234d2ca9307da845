"""Collision shapes of meshes: lists of convex pieces, cached in memory (and on disk when slow).

MuJoCo collides every mesh geom as its convex hull, so a cup's hull would be a solid cylinder.
Hollow shapes (``hiss_gen.assets.is_hollow``) are therefore split into convex pieces:

* ``sectors`` (default for procedural meshes): cut into z-slabs (extra cuts just above every
  upward-facing flat face, e.g. a cup's inner floor); a slab with a cavity on the z axis is
  split into K angular sectors, then vertically adjacent pieces are merged while their joint
  hull stays close to the surface. Every piece contains the part of the solid in its cell, so
  **the union of the pieces contains the true mesh**: nothing can sink into the true surface
  further than into the collision pieces. They only add volume: the chord of each sector across
  the cavity (``sector_fill``) and what merging accepts (``merge_fill``, 1 mm). Lathe bodies
  (every revolved vessel; recognised from the mesh itself) are cut in their 2-D (r, z)
  profile, exactly (see :func:`_lathe_pieces`); other bodies (a mug's handle) are clipped in
  3-D (:func:`_clip_pieces`). 20 to 80 ms per shape, so every randomised instance gets its own
  exact decomposition: there is no canonical base shape to approximate, and nothing to bin.
* ``coacd`` (default for imported files, whose shapes can be anything): CoACD on the exact mesh
  (no voxel remesh when the mesh is watertight), 4.5 to 10 s per shape, cached on disk by
  content hash, so each imported shape is decomposed once.

Solid shapes use one piece, their convex hull (lathe bodies: the hull of the 2-D profile hull on
a circumscribed polygon, a superset at most ``hull_bulge`` larger with far fewer vertices).

Pieces are in the unscaled object frame; an instance's ``scale`` (per axis) is applied to their
vertices, which keeps each piece convex. Internally a decomposition is a list of *templates*
(vertices, faces, angles): the piece turned about z by each angle; the K sectors of a lathe
slab are one template, so MuJoCo processes one mesh for them. The cache key is
``mesh_key(ref)`` plus the settings that change the result; decompositions that took longer
than ``disk_cache_min_s`` (CoACD always) are also written as npz (atomically, via
:mod:`hiss_gen.io`): recomputing a 30 ms decomposition is as fast as reading it back.
"""

from __future__ import annotations

import hashlib
import json
import threading
import time
import warnings
from collections import OrderedDict
from pathlib import Path

import numpy as np

from hiss_gen.physics.config import SettleConfig
from hiss_gen.io import atomic_write_with
from hiss_gen.assets import load_mesh, mesh_key

Piece = tuple[np.ndarray, np.ndarray]  # vertices (n, 3) float64, faces (m, 3) int32
Template = tuple[np.ndarray, np.ndarray, tuple[float, ...]]  # a piece and its turns about z (rad)

#: Bumped when a decomposition algorithm changes, so stale cache files are not reused.
DECOMPOSITION_VERSION = 2

_LRU_SIZE = 512
_lock = threading.Lock()
_memory: OrderedDict[str, list[Template]] = OrderedDict()
_stats = {"memory_hits": 0, "disk_hits": 0, "computed": 0, "coacd_calls": 0, "disk_writes": 0}


def cache_info() -> dict[str, int]:
    """Counters since the last :func:`clear_memory_cache`: ``memory_hits``, ``disk_hits``,
    ``computed`` (decompositions made), ``coacd_calls``, ``disk_writes`` and ``size``
    (entries in memory)."""
    with _lock:
        return {**_stats, "size": len(_memory)}


def clear_memory_cache() -> None:
    """Empty the in-memory cache and reset the counters (the disk cache stays)."""
    with _lock:
        _memory.clear()
        for k in _stats:
            _stats[k] = 0


def resolve_method(ref, hollow: bool, config: SettleConfig) -> str:
    """``hull``, ``sectors`` or ``coacd`` for this mesh reference."""
    if not hollow:
        return "hull"
    if config.hollow_method != "auto":
        return config.hollow_method
    return "sectors" if ref.source == "procedural" else "coacd"


def cache_path(ref, hollow: bool, config: SettleConfig | None = None) -> Path:
    """The npz file that holds (or would hold) the decomposition of ``ref``."""
    config = config or SettleConfig()
    return config.collision_cache_dir() / f"{_cache_key(ref, hollow, config)}.npz"


def _cache_key(ref, hollow: bool, config: SettleConfig) -> str:

    method = resolve_method(ref, hollow, config)
    content = {
        "v": DECOMPOSITION_VERSION,
        "mesh": mesh_key(ref),
        **config.decomposition_settings(method),
    }
    blob = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def collision_parts(
    ref, hollow: bool, config: SettleConfig | None = None, mesh=None
) -> list[Piece]:
    """Convex collision pieces of the mesh of ``ref`` in its unscaled object frame.

    ref : MeshRef. hollow : decompose (True) or use the convex hull (False).
    config : decomposition settings and cache folder (default ``SettleConfig()``).
    mesh : the already loaded ``trimesh.Trimesh`` of ``ref`` (saves loading it again).
    Returns a list of (vertices (n, 3) float64, faces (m, 3) int32) convex hulls with outward
    triangles, whose union contains the mesh; deterministic for the same mesh and settings.
    """
    return expand(collision_templates(ref, hollow, config, mesh))


def expand(templates: list[Template]) -> list[Piece]:
    """Pieces of templates: each template's vertices turned about z by each of its angles."""
    out = []
    for v, f, angles in templates:
        for a in angles:
            out.append((v if a == 0.0 else np.ascontiguousarray(v @ _turn(a).T), f))
    return out


def _turn(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def collision_templates(
    ref, hollow: bool, config: SettleConfig | None = None, mesh=None
) -> list[Template]:
    """The cached decomposition of ``ref`` as templates (see the module docstring). The arrays
    are shared with the cache and read-only."""
    config = config or SettleConfig()
    key = _cache_key(ref, hollow, config)
    with _lock:
        hit = _memory.get(key)
        if hit is not None:
            _memory.move_to_end(key)
            _stats["memory_hits"] += 1
            return list(hit)
    method = resolve_method(ref, hollow, config)
    path = config.collision_cache_dir() / f"{key}.npz"
    templates = _read_npz(path)
    if templates is not None:
        with _lock:
            _stats["disk_hits"] += 1
    else:
        if mesh is None:
            mesh = load_mesh(ref)
        t0 = time.process_time()
        templates = decompose(mesh, method, config)
        with _lock:
            _stats["computed"] += 1
        if method == "coacd" or time.process_time() - t0 >= config.disk_cache_min_s:
            _write_npz(path, templates)
    for v, f, _ in templates:
        v.setflags(write=False)
        f.setflags(write=False)
    with _lock:
        _memory[key] = templates
        _memory.move_to_end(key)
        while len(_memory) > _LRU_SIZE:
            _memory.popitem(last=False)
    return list(templates)


def decompose(mesh, method: str, config: SettleConfig | None = None) -> list[Template]:
    """Decompose ``mesh`` (object frame) by ``method`` (``hull``, ``sectors``, ``coacd``);
    no caching. Returns templates."""
    config = config or SettleConfig()
    if method == "hull":
        p = hull_piece(mesh, config)
        return [] if p is None else [(p[0], p[1], (0.0,))]
    if method == "sectors":
        out: list[Template] = []
        for body, prof in _bodies(mesh):
            if prof is not None:
                out += _lathe_pieces(body, prof, config)
            else:
                out += [(v, f, (0.0,)) for v, f in _clip_pieces(body, config)]
        return out
    if method == "coacd":
        return [(v, f, (0.0,)) for v, f in coacd_decomposition(mesh, config)]
    raise ValueError(f"unknown decomposition method {method!r}; allowed: hull, sectors, coacd")


def sector_decomposition(mesh, config: SettleConfig | None = None) -> list[Piece]:
    """The ``sectors`` decomposition of ``mesh`` (watertight, object frame: base at z = 0,
    centred on z) as pieces whose union contains the solid. Deterministic."""
    return expand(decompose(mesh, "sectors", config))


# ---------------------------------------------------------------------------------------------
# Convex hulls


def convex_piece(points: np.ndarray) -> Piece | None:
    """Convex hull of ``points`` (n, 3) float: (hull vertices (k, 3) float64, outward faces
    (m, 3) int32), or None when the points span no volume (flat or fewer than 4 points)."""
    h = _hull(points)
    return None if h is None else _piece_from_hull(h)


def hull_piece(mesh, config: SettleConfig | None = None) -> Piece | None:
    """The convex hull of a mesh as one piece. Lathe bodies enter it as their 2-D profile hull
    revolved on a circumscribed polygon (a superset of the body, at most ``hull_bulge`` larger,
    with far fewer vertices than the 64 meridians); other bodies with their vertices."""
    config = config or SettleConfig()
    pts = []
    for body, prof in _bodies(mesh):
        if prof is None:
            pts.append(np.asarray(body.vertices, dtype=np.float64))
            continue
        ring, ang = prof
        qv = simplify_convex(_convex_ring(ring), config.hull_bulge)
        pts.append(revolve_points(qv, *_full_turn(float(qv[:, 0].max()), ang, config)))
    return convex_piece(np.vstack(pts))


def _convex_ring(ring: np.ndarray) -> np.ndarray:
    import shapely

    return np.asarray(shapely.Polygon(ring).convex_hull.exterior.coords)[:-1]


def _hull(points: np.ndarray):
    """scipy ConvexHull of ``points``, or None if they span less than 1 mm^3 (a sliver on a cut
    plane: nothing to collide with, and MuJoCo rejects flat meshes)."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 4:
        return None
    try:
        h = ConvexHull(pts)
    except (QhullError, ValueError):
        return None
    return h if h.volume >= 1e-9 else None


def _piece_from_hull(hull) -> Piece | None:
    idx = hull.vertices
    remap = -np.ones(len(hull.points), dtype=np.int64)
    remap[idx] = np.arange(len(idx))
    faces = remap[hull.simplices]
    verts = hull.points[idx]
    # Orient every triangle outward: its normal must point away from the centroid.
    c = verts.mean(axis=0)
    tri = verts[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", n, tri[:, 0] - c) < 0
    faces[flip] = faces[flip][:, ::-1]
    return np.ascontiguousarray(verts), np.ascontiguousarray(faces, dtype=np.int32)


# ---------------------------------------------------------------------------------------------
# Bodies and lathe profiles


def _bodies(mesh) -> list:
    """[(body mesh, revolved_profile(body) or None)]: the mesh itself when it is one lathe
    body, else its connected bodies (a mug's cup and handle, a jar and its lid)."""
    prof = revolved_profile(mesh)
    if prof is not None:
        return [(mesh, prof)]
    return [(b, revolved_profile(b)) for b in split_bodies(mesh)]


def split_bodies(mesh) -> list:
    """The connected bodies of a mesh (shared vertices), as new trimeshes, in order of their
    first face (deterministic). Much faster than ``trimesh.Trimesh.split`` on lathe meshes."""
    import trimesh
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(mesh.faces, dtype=np.int64)
    n = len(mesh.vertices)
    e = f[:, [0, 1, 1, 2]].reshape(-1, 2)
    g = coo_matrix((np.ones(len(e), dtype=np.int8), (e[:, 0], e[:, 1])), shape=(n, n))
    n_comp, label = connected_components(g, directed=False)
    if n_comp <= 1:
        return [mesh]
    face_label = label[f[:, 0]]
    order = np.unique(face_label, return_index=True)[1]
    out = []
    for lab in face_label[np.sort(order)]:
        sub = f[face_label == lab]
        used, inv = np.unique(sub, return_inverse=True)
        out.append(
            trimesh.Trimesh(np.asarray(mesh.vertices)[used], inv.reshape(-1, 3), process=False)
        )
    return out


def revolved_profile(mesh) -> tuple[np.ndarray, np.ndarray] | None:
    """Recognise a polygonal surface of revolution about the z axis.

    Returns (profile (n, 2) float64 closed (r, z) ring, without the repeated first point;
    column angles (S,) float64 radians, increasing) when every vertex lies on one of S equally
    spaced meridians or on the axis, all meridians carry the same profile points, and every face
    joins neighbouring meridians and neighbouring profile points (what a lathe makes); else None.
    Then the solid is exactly the union over k of {(rho * w, z) : (rho, z) in profile,
    w on the chord from meridian k to k + 1}.
    """
    import shapely

    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if len(v) < 24 or len(f) < 16:
        return None
    r = np.hypot(v[:, 0], v[:, 1])
    pole = r < 1e-7
    th = np.mod(np.arctan2(v[~pole, 1], v[~pole, 0]), 2 * np.pi)
    ang = np.unique(np.round(th, 6))
    if len(ang) > 1 and ang[-1] > 2 * np.pi - 1e-5:  # 2*pi is the same meridian as 0
        ang = ang[:-1]
    n_col = len(ang)
    if n_col < 8:
        return None
    step = 2 * np.pi / n_col
    if np.abs(np.diff(np.r_[ang, ang[0] + 2 * np.pi]) - step).max() > 1e-5:
        return None
    col = np.zeros(len(v), dtype=np.int64)
    col[~pole] = np.mod(np.round((th - ang[0]) / step), n_col).astype(np.int64)
    # Profile points: the (r, z) of each vertex (1 nm grid); each must appear once per meridian.
    rq = np.where(pole, 0, np.round(r / 1e-9)).astype(np.int64)
    zq = np.round((v[:, 2] - v[:, 2].min()) / 1e-9).astype(np.int64)
    if rq.max() >= 2**31 or zq.max() >= 2**31:
        return None
    uniq, group, counts = np.unique(rq * 2**31 + zq, return_inverse=True, return_counts=True)
    group = group.ravel()
    on_axis = uniq < 2**31
    if not (counts[~on_axis] == n_col).all():
        return None
    if len(np.unique(group[~pole] * n_col + col[~pole])) != int((~pole).sum()):
        return None
    # Order the profile by walking the edges of meridian 0 (and the poles).
    on0 = pole | (col == 0)
    e = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    e = e[on0[e[:, 0]] & on0[e[:, 1]]]
    ge = np.sort(group[e], axis=1)
    ge = ge[ge[:, 0] != ge[:, 1]]
    n_groups = len(uniq)
    ge = np.unique(ge[:, 0] * n_groups + ge[:, 1])
    adj: dict[int, list[int]] = {}
    for a, b in zip((ge // n_groups).tolist(), (ge % n_groups).tolist()):
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    if len(adj) != n_groups or any(len(n) > 2 for n in adj.values()):
        return None
    ends = sorted(g for g, n in adj.items() if len(n) == 1)
    if ends and (len(ends) != 2 or not all(on_axis[g] for g in ends)):
        return None
    order = [ends[0] if ends else 0]
    prev = -1
    while True:
        nxt = [g for g in adj[order[-1]] if g != prev]
        if not nxt or (not ends and nxt[0] == order[0]):
            break
        prev = order[-1]
        order.append(nxt[0])
        if len(order) > n_groups:
            return None
    if len(order) != n_groups:
        return None
    pos = np.empty(n_groups, dtype=np.int64)
    pos[np.asarray(order)] = np.arange(n_groups)
    # Every face must join neighbouring meridians and neighbouring profile points.
    fc, fp, fpole = col[f], pos[group[f]], pole[f]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        both = ~(fpole[:, i] | fpole[:, j])
        dc = np.mod(fc[:, i] - fc[:, j], n_col)
        dp = np.abs(fp[:, i] - fp[:, j])
        if not ends:
            dp = np.minimum(dp, n_groups - dp)
        if (both & (dc > 1) & (dc < n_col - 1)).any() or (dp > 1).any():
            return None
    prof = np.column_stack([r, v[:, 2]])
    first = np.zeros(n_groups, dtype=np.int64)
    first[group] = np.arange(len(v))
    ring = prof[first[np.asarray(order)]]
    ring[on_axis[np.asarray(order)], 0] = 0.0
    poly = shapely.Polygon(ring)
    if not poly.is_valid or poly.area <= 0:
        return None
    return ring, np.mod(ang[0] + step * np.arange(n_col), 2 * np.pi)


def _lathe_pieces(mesh, profile, config: SettleConfig) -> list[Template]:
    """Pieces of a surface of revolution from its 2-D profile.

    The profile polygon P is cut into z-strips; each strip's part is replaced by its 2-D convex
    hull Q (containing it), vertically adjacent hulls are merged while the merged hull stays
    within ``merge_fill`` of the true profile (Hausdorff distance), and each Q becomes 3-D
    pieces: the hull of Q's vertices on the meridians of a sector. For Q = conv of (rho_v, z_v)
    and the meridians u_k of a sector, hull{(rho_v u_k, z_v)} contains
    {(rho w, z) : (rho, z) in Q, w on a chord between neighbouring u_k} (a convex set; write
    both factors as convex combinations), i.e. the true mesh in that wedge and strip. Q touching
    the axis (a solid slab, a base) is revolved over all meridians as one piece; others are
    split into K sectors (K divides S, the fill of the chord across the cavity
    r (1 - cos(pi / K)) <= ``sector_fill``).
    """
    import shapely

    ring, ang = profile
    poly = shapely.Polygon(ring)
    n_col = len(ang)
    v = np.asarray(mesh.vertices)
    zmin, zmax = float(v[:, 2].min()), float(v[:, 2].max())
    rmax = float(ring[:, 0].max())
    cuts = _slab_cuts(mesh, zmin, zmax, config.slab_height)

    chains: list[dict] = []  # {"solid", "hull", "last", "strip"}
    for si, (z0, z1) in enumerate(zip(cuts[:-1], cuts[1:])):
        part = poly.intersection(shapely.box(-1.0, z0, rmax + 1.0, z1))
        polys = [
            g for g in getattr(part, "geoms", [part]) if g.geom_type == "Polygon" and g.area > 1e-12
        ]
        for g in sorted(polys, key=lambda g: g.bounds):
            q = g.convex_hull
            solid = q.bounds[0] < 1e-9
            prev = next(
                (
                    c
                    for c in chains
                    if c["strip"] == si - 1 and c["solid"] == solid and c["last"].intersects(g)
                ),
                None,
            )
            if prev is not None:
                true = shapely.union(prev["true"], g)
                joint = shapely.union(prev["hull"], q).convex_hull
                # How far the merged hull stands off the true profile (a gap others would see).
                if shapely.hausdorff_distance(joint, true, densify=0.05) <= config.merge_fill:
                    prev.update(hull=joint, true=true, last=g, strip=si)
                    continue
                prev["strip"] = -2  # closed: the next strip's piece starts a new chain
            chains.append({"solid": solid, "hull": q, "true": g, "last": g, "strip": si})

    k = _sector_count(rmax, config, n_col)
    per = n_col // k
    cos_a, sin_a = np.cos(ang), np.sin(ang)
    out: list[Template] = []
    for c in chains:
        qv = simplify_convex(np.asarray(c["hull"].exterior.coords)[:-1], config.hull_bulge)
        if c["solid"]:
            piece = convex_piece(
                revolve_points(qv, *_full_turn(float(qv[:, 0].max()), ang, config))
            )
            if piece is not None:
                out.append((piece[0], piece[1], (0.0,)))
            continue
        # One sector's hull, turned about z for the others (the meridians are equally spaced).
        cols = np.arange(per + 1)
        piece = convex_piece(revolve_points(qv, cos_a[cols], sin_a[cols]))
        if piece is not None:
            out.append(
                (piece[0], piece[1], tuple(float(j * per * 2 * np.pi / n_col) for j in range(k)))
            )
    return out


_LOOKAHEAD = 24  # most edges one kept line may swallow (bounds the work per kept line)


def simplify_convex(poly: np.ndarray, tol: float) -> np.ndarray:
    """Fewer vertices for a convex polygon, never smaller.

    A convex polygon is the intersection of the half-planes of its edges; the intersection of
    a subset of them contains it. Walking the edges from the longest, each kept edge's line is
    extended over the following edges as long as it meets the next candidate's line within
    ``tol`` m of the polygon. poly : (n, 2) float, either orientation, no repeated closing
    point. Returns (m, 2), m <= n: the vertices of the kept lines' intersection, convex,
    containing ``poly``; no vertex is moved to r < 0 (the axis side of a profile)."""
    p0 = np.asarray(poly, dtype=np.float64)
    n = len(p0)
    if n <= 4 or tol <= 0:
        return p0.copy()
    e0 = np.roll(p0, -1, axis=0) - p0  # edge i: p[i] -> p[i + 1]
    start = int(np.argmax(np.hypot(e0[:, 0], e0[:, 1])))
    p, e = np.roll(p0, -start, axis=0), np.roll(e0, -start, axis=0)
    # Lines and vertices twice over, so a chain may wrap past the start.
    P, E = np.vstack([p, p]), np.vstack([e, e])
    kept = [0]
    while True:
        i = kept[-1]
        ks = np.arange(i + 2, min(i + 2 + _LOOKAHEAD, n + 1))  # candidates (n: the first line)
        if not len(ks):
            break
        x, t = _meets(P[i], E[i], P[ks], E[ks])
        # Gap: distance from the meeting point to the skipped boundary, vertices i+1 .. k.
        seg_a, seg_b = P[i + 1 : ks[-1]], P[i + 2 : ks[-1] + 1]
        d = _point_segment_dist(x[:, None, :], seg_a[None], seg_b[None])  # (k, segment)
        upto = np.arange(len(seg_a))[None, :] < (ks - i - 1)[:, None]
        gap = np.where(upto, d, np.inf).min(axis=1)
        ok = np.isfinite(t) & (t >= 1.0) & (x[:, 0] >= -1e-12) & (gap <= tol)
        bad = np.flatnonzero(~ok)
        k = int(ks[bad[0]] - 1) if len(bad) else int(ks[-1])
        k = max(k, i + 1)
        if k >= n:
            break
        kept.append(k)
    if len(kept) < 3:
        return p0.copy()
    out = []
    for a_, b_ in zip(kept, kept[1:] + kept[:1]):
        x, t = _meets(P[a_], E[a_], P[b_][None], E[b_][None])
        if not np.isfinite(t[0]):
            return p0.copy()
        out.append(x[0])
    out = np.array(out)
    out[:, 0] = np.maximum(out[:, 0], 0.0)
    return out


def _meets(p0, d0, p1, d1):
    """Where the line p0 + t d0 meets each line p1[k] + u d1[k] (2-D): (points (k, 2), t (k,)),
    t = inf for parallel lines."""
    den = d0[0] * d1[:, 1] - d0[1] * d1[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((p1[:, 0] - p0[0]) * d1[:, 1] - (p1[:, 1] - p0[1]) * d1[:, 0]) / den
    t = np.where(np.abs(den) < 1e-18, np.inf, t)
    return p0 + np.where(np.isfinite(t), t, 0.0)[:, None] * d0, t


def _point_segment_dist(x, a, b):
    """Distances between points x (..., 2) and segments a -> b (..., 2), broadcast."""
    ab = b - a
    t = np.clip(((x - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-30), 0.0, 1.0)
    q = a + t[..., None] * ab
    return np.hypot(q[..., 0] - x[..., 0], q[..., 1] - x[..., 1])


def revolve_points(qv: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray) -> np.ndarray:
    """(n * k, 3) points (rho cos a, rho sin a, z) for profile points ``qv`` (n, 2) (rho, z) and
    directions (k,) (not necessarily unit: a circumscribed polygon's vertices), axis points
    merged."""
    pts = np.column_stack(
        [
            (qv[:, 0:1] * cos_a[None]).ravel(),
            (qv[:, 0:1] * sin_a[None]).ravel(),
            np.repeat(qv[:, 1], len(cos_a)),
        ]
    )
    return np.unique(np.round(pts, 12), axis=0)


def _full_turn(rmax: float, ang: np.ndarray, config: SettleConfig):
    """Directions (cos, sin) for revolving a piece over the full turn: the vertices of a regular
    n-gon circumscribing the unit circle (so the solid of revolution, and the lathe mesh
    inscribed in it, lie inside), n the smallest multiple of 8 whose bulge
    rmax (1 / cos(pi / n) - 1) <= ``config.hull_bulge``; the mesh's own meridians (exact, no
    bulge) when that would need as many."""
    n_col = len(ang)
    if config.hull_bulge <= 0:
        return np.cos(ang), np.sin(ang)
    need = np.pi / np.arccos(1.0 / (1.0 + config.hull_bulge / max(rmax, 1e-9)))
    n = int(8 * np.ceil(need / 8))
    if n >= n_col:
        return np.cos(ang), np.sin(ang)
    a = (np.arange(n) + 0.5) * (2 * np.pi / n)
    f = 1.0 / np.cos(np.pi / n)
    return f * np.cos(a), f * np.sin(a)


def _sector_count(rmax: float, config: SettleConfig, n_col: int | None = None) -> int:
    """Angular sectors K: the chord of a sector of angle 2 pi / K fills r (1 - cos(pi / K)) of
    a cavity of radius r, kept <= ``sector_fill`` within [min_sectors, max_sectors]; with
    ``n_col`` meridians, K is a divisor of n_col (sectors end on meridians)."""
    need = np.pi / np.arccos(max(1.0 - config.sector_fill / max(rmax, 1e-9), -1.0))
    if n_col is None:
        return int(np.clip(np.ceil(need), config.min_sectors, config.max_sectors))
    ok = [
        d
        for d in range(1, n_col + 1)
        if n_col % d == 0 and config.min_sectors <= d <= config.max_sectors
    ]
    if not ok:
        return n_col
    return next((d for d in ok if d >= need), ok[-1])


def _clip_pieces(mesh, config: SettleConfig) -> list[Piece]:
    """Pieces of any closed body by 3-D clipping: z-slabs (and K angular sectors where the
    slab's z axis runs through a cavity); each piece is the hull of the surface clipped to the
    cell plus the cell's corners inside the solid, which contains the solid's part in the cell."""
    from trimesh.intersections import slice_faces_plane

    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    zmin, zmax = float(v[:, 2].min()), float(v[:, 2].max())
    rmax = float(np.sqrt((v[:, :2] ** 2).sum(axis=1)).max())
    cuts = _slab_cuts(mesh, zmin, zmax, config.slab_height)
    k = _sector_count(rmax, config)
    lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
    around_axis = bool((lo < 0).all() and (hi > 0).all())  # a handle beside the axis: no sectors
    # Offset by half a sector: +x (a mug's handle) sits mid-sector, not on a cut.
    angles = (np.arange(k) + 0.5) * (2 * np.pi / k)

    fz = v[f][:, :, 2]
    fz_lo, fz_hi = fz.min(axis=1), fz.max(axis=1)
    axis_hits = _axis_crossings(v, f)

    columns: dict[int, list] = {}  # sector (-1: whole slab) -> [(slab index, points)]
    for si, (z0, z1) in enumerate(zip(cuts[:-1], cuts[1:])):
        near = (fz_hi >= z0) & (fz_lo <= z1)  # only faces that reach into the slab
        sv, sf = _clip(v, f[near], (0, 0, 1.0), (0, 0, z0), slice_faces_plane)
        if len(sf):
            sv, sf = _clip(sv, sf, (0, 0, -1.0), (0, 0, z1), slice_faces_plane)
        if not len(sf):
            continue
        axis = np.array(
            [[0, 0, z0], [0, 0, z1]] + [[0, 0, z0 + t * (z1 - z0)] for t in (0.25, 0.5, 0.75)]
        )
        inside = _inside_on_axis(axis_hits, axis[:, 2])
        if inside[2:].all() or not around_axis:  # no cavity around the axis: one piece
            pts = _used(sv, sf)
            columns.setdefault(-1, []).append((si, np.vstack([pts, axis[:2][inside[:2]]])))
            continue
        for j in range(k):
            a0, a1 = angles[j], angles[(j + 1) % k]
            # Wedge between the half-planes at a0 and a1: left of a0's direction, right of a1's.
            n0 = (-np.sin(a0), np.cos(a0), 0.0)
            n1 = (np.sin(a1), -np.cos(a1), 0.0)
            cv, cf = _clip(sv, sf, n0, (0, 0, 0), slice_faces_plane)
            if len(cf):
                cv, cf = _clip(cv, cf, n1, (0, 0, 0), slice_faces_plane)
            if not len(cf):
                continue
            pts = np.vstack([_used(cv, cf), axis[:2][inside[:2]]])
            columns.setdefault(j, []).append((si, pts))

    pieces = []
    for col in sorted(columns):
        hulls = [(si, _hull(pts)) for si, pts in columns[col]]
        for h in _merge_column(
            [(si, h) for si, h in hulls if h is not None], config.merge_tolerance
        ):
            piece = _piece_from_hull(h)
            if piece is not None:
                pieces.append(piece)
    return pieces


def _slab_cuts(mesh, zmin: float, zmax: float, slab_height: float) -> np.ndarray:
    """Sorted z levels from zmin to zmax: uniform cuts at most ``slab_height`` apart, plus a cut
    10 um above every upward-facing flat face (inner floors), so no slab holds both a floor and
    the wall rising from it (their hull would fill the cavity)."""
    n = np.asarray(mesh.face_normals)
    centres = np.asarray(mesh.triangles_center)
    flat = (n[:, 2] > 0.995) & (centres[:, 2] > zmin + 1e-3) & (centres[:, 2] < zmax - 1e-3)
    floors = np.unique(np.round(centres[flat, 2], 6)) + 1e-5
    n_uniform = max(int(np.ceil((zmax - zmin) / slab_height)), 1)
    uniform = np.linspace(zmin, zmax, n_uniform + 1)[1:-1]
    # Drop uniform cuts within 2 mm of a floor cut (slivers merge away anyway, but cost time).
    if len(floors):
        uniform = uniform[np.abs(uniform[:, None] - floors[None]).min(axis=1) > 2e-3]
    return np.unique(np.concatenate([[zmin], uniform, floors, [zmax]]))


def _clip(v, f, normal, origin, slice_faces_plane):
    """Keep the part of the triangle soup (v, f) on the +normal side of the plane."""
    if not len(f):
        return v, f
    out = slice_faces_plane(
        v,
        f,
        plane_normal=np.asarray(normal, dtype=np.float64),
        plane_origin=np.asarray(origin, dtype=np.float64),
    )
    return out[0], out[1]


def _used(v, f) -> np.ndarray:
    return v[np.unique(f)]


#: The "axis" ray runs a hair off the z axis so it never hits a revolved mesh's pole vertices or
#: the edges that meet there (which would count one crossing several times).
_AXIS_XY = (1.2345e-7, 2.3456e-7)


def _axis_crossings(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Sorted z (k,) where the vertical line at :data:`_AXIS_XY` crosses the surface."""
    tri = v[f]
    p = np.asarray(_AXIS_XY)
    a, b, c = tri[:, 0, :2] - p, tri[:, 1, :2] - p, tri[:, 2, :2] - p
    # Signed areas of the sub-triangles opposite each vertex: all one sign = the point is inside.
    wa = b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0]
    wb = c[:, 0] * a[:, 1] - c[:, 1] * a[:, 0]
    wc = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    hit = ((wa > 0) & (wb > 0) & (wc > 0)) | ((wa < 0) & (wb < 0) & (wc < 0))
    w = np.stack([wa[hit], wb[hit], wc[hit]], axis=1)
    w /= w.sum(axis=1, keepdims=True)
    return np.sort((w * tri[hit][:, :, 2]).sum(axis=1))


def _inside_on_axis(crossings: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(n,) bool: axis points at heights ``z`` are inside the solid (odd crossings above)."""
    above = len(crossings) - np.searchsorted(crossings, z, side="right")
    return (above % 2) == 1


def _merge_column(cells: list, tolerance: float) -> list:
    """Greedily merge vertically adjacent cells (slab index, ConvexHull) of one sector while
    ``hull(a + b).volume <= (1 + tolerance) * (a.volume + b.volume)``; returns the hulls."""
    out = []
    cur_idx, cur = cells[0]
    for idx, h in cells[1:]:
        if idx == cur_idx + 1:
            joint = _hull(np.vstack([cur.points[cur.vertices], h.points[h.vertices]]))
            if joint is not None and joint.volume <= (1.0 + tolerance) * (cur.volume + h.volume):
                cur, cur_idx = joint, idx
                continue
        out.append(cur)
        cur_idx, cur = idx, h
    out.append(cur)
    return out


# ---------------------------------------------------------------------------------------------
# CoACD


def coacd_decomposition(mesh, config: SettleConfig | None = None) -> list[Piece]:
    """CoACD approximate convex decomposition of ``mesh`` (watertight meshes skip CoACD's voxel
    remesh, which would move the surface by up to 1/50 of the object). Every piece is re-hulled
    so it is a clean convex (vertices, faces). Costs seconds per shape."""
    import coacd

    config = config or SettleConfig()
    coacd.set_log_level("error")
    cm = coacd.Mesh(
        np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32)
    )
    with _lock:
        _stats["coacd_calls"] += 1
    parts = coacd.run_coacd(
        cm,
        threshold=config.coacd_threshold,
        max_convex_hull=config.coacd_max_hulls,
        preprocess_mode="off" if mesh.is_watertight else "auto",
        seed=config.coacd_seed,
    )
    pieces = [convex_piece(np.asarray(pv)) for pv, _ in parts]
    return [p for p in pieces if p is not None]


# ---------------------------------------------------------------------------------------------
# Disk cache: one npz per decomposition, all templates concatenated.


def _read_npz(path: Path) -> list[Template] | None:
    if not path.is_file():
        return None
    try:
        with np.load(path) as z:
            v, f = np.array(z["vertices"], dtype=np.float64), np.array(z["faces"], dtype=np.int32)
            vo, fo, ao = z["vertex_offsets"], z["face_offsets"], z["angle_offsets"]
            ang = np.array(z["angles"], dtype=np.float64)
    except Exception:  # a corrupt cache file is recomputed, never trusted
        return None
    return [
        (
            v[vo[i] : vo[i + 1]].copy(),
            f[fo[i] : fo[i + 1]].copy(),
            tuple(float(x) for x in ang[ao[i] : ao[i + 1]]),
        )
        for i in range(len(vo) - 1)
    ]


def _write_npz(path: Path, templates: list[Template]) -> None:

    def offsets(parts):
        return np.cumsum([0] + [len(x) for x in parts]).astype(np.int64)

    vs, fs, angs = [t[0] for t in templates], [t[1] for t in templates], [t[2] for t in templates]
    arrays = {
        "vertices": np.concatenate(vs) if vs else np.zeros((0, 3)),
        "faces": np.concatenate(fs).astype(np.int32) if fs else np.zeros((0, 3), np.int32),
        "angles": np.array([a for x in angs for a in x], dtype=np.float64),
        "vertex_offsets": offsets(vs),
        "face_offsets": offsets(fs),
        "angle_offsets": offsets(angs),
    }
    try:
        atomic_write_with(path, lambda tmp: np.savez(tmp, **arrays))
        with _lock:
            _stats["disk_writes"] += 1
    except OSError as e:  # a read-only cache must not stop generation
        warnings.warn(f"could not write collision cache {path.parent}: {e}", stacklevel=3)
