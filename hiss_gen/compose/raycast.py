"""First-hit ray casting of pinhole-camera pixels against a triangle soup, in numpy.

Why not ``trimesh.ray``: its pure-python backend builds one candidate list per ray from an
R-tree of triangle boxes, which for a room (long oblique rays, 10^5 faces) took over 2 minutes
for 920 rays; embree is an optional native dependency. Here triangles are binned to the pixels
their projected bounding box covers (a conservative raster), so each ray is tested only against
the few triangles that can hit it (Moller-Trumbore, float64). Deterministic: ties in depth go to
the lowest face index.
"""

from __future__ import annotations

import numpy as np

_NEAR = 1e-4  # m: triangles entirely closer than this (or behind) are culled
_CHUNK = 2_000_000  # (ray, triangle) pairs per vectorised batch


def camera_rays(K: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3) ray directions in the camera frame (OpenCV axes) with z = 1, so a hit's ray
    parameter equals its planar depth. ``u``, ``v``: (N,) pixel coordinates (centres at integers)."""
    return np.column_stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(len(u))])


def first_hits(
    tri_world: np.ndarray, cam_to_world: np.ndarray, K: np.ndarray, u: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Planar depth and face index of the first surface along each pixel ray.

    tri_world : (F, 3, 3) float triangles in world coordinates (metres).
    cam_to_world : (4, 4) camera pose (OpenCV axes: +x right, +y down, +z forward).
    K : (3, 3) intrinsics; u, v : (N,) float pixel coordinates of the rays.
    Returns ``depth`` (N,) float64 (inf where nothing is hit) and ``face`` (N,) int64 (-1).
    """
    u = np.asarray(u, dtype=np.float64).ravel()
    v = np.asarray(v, dtype=np.float64).ravel()
    n = len(u)
    depth = np.full(n, np.inf)
    face = np.full(n, -1, dtype=np.int64)
    R = np.asarray(cam_to_world, dtype=np.float64)[:3, :3]
    C = np.asarray(cam_to_world, dtype=np.float64)[:3, 3]
    tri = (np.asarray(tri_world, dtype=np.float64) - C) @ R  # (F, 3, 3) camera frame
    z = tri[:, :, 2]
    keep = _max3(z) > _NEAR
    idx = np.nonzero(keep)[0]
    tri, z = tri[idx], z[idx]
    if len(idx) == 0 or n == 0:
        return depth, face
    # Project; a triangle crossing the near plane may cover anything: give it every ray.
    front = _min3(z) > _NEAR
    zz = np.where(z > _NEAR, z, 1.0)
    pu = K[0, 0] * tri[:, :, 0] / zz + K[0, 2]
    pv = K[1, 1] * tri[:, :, 1] / zz + K[1, 2]
    umin, umax = np.where(front, _min3(pu), -np.inf), np.where(front, _max3(pu), np.inf)
    vmin, vmax = np.where(front, _min3(pv), -np.inf), np.where(front, _max3(pv), np.inf)

    # Rays sorted by u so a triangle's rays in [umin, umax] are a contiguous run; then filter v.
    order = np.argsort(u, kind="stable")
    us, vs = u[order], v[order]
    eps = 1e-6
    lo = np.searchsorted(us, umin - eps, side="left")
    hi = np.searchsorted(us, umax + eps, side="right")
    counts = hi - lo
    sel = counts > 0
    tri_i = np.repeat(np.arange(len(idx))[sel], counts[sel])
    starts = np.repeat(lo[sel], counts[sel])
    offs = np.arange(len(tri_i)) - np.repeat(np.cumsum(counts[sel]) - counts[sel], counts[sel])
    ray_s = starts + offs  # index into the sorted rays
    ok = (vs[ray_s] >= vmin[tri_i] - eps) & (vs[ray_s] <= vmax[tri_i] + eps)
    tri_i, ray_s = tri_i[ok], ray_s[ok]

    dirs = camera_rays(K, us, vs)
    hit_t, hit_ray, hit_face = [], [], []
    for a in range(0, len(tri_i), _CHUNK):
        ti, ri = tri_i[a : a + _CHUNK], ray_s[a : a + _CHUNK]
        t = _moller_trumbore(tri[ti], dirs[ri])
        m = np.isfinite(t)
        hit_t.append(t[m])
        hit_ray.append(ri[m])
        hit_face.append(idx[ti[m]])
    if not hit_t:
        return depth, face
    t, r, f = np.concatenate(hit_t), np.concatenate(hit_ray), np.concatenate(hit_face)
    if len(t) == 0:
        return depth, face
    o = np.lexsort((f, t, r))
    r, t, f = r[o], t[o], f[o]
    first = np.r_[True, r[1:] != r[:-1]]
    depth[order[r[first]]] = t[first]
    face[order[r[first]]] = f[first]
    return depth, face


def _min3(a: np.ndarray) -> np.ndarray:
    """(F, 3) -> (F,) row minimum: two elementwise minima, several times faster than
    ``a.min(axis=1)`` on 3-wide rows (a strided reduction), which was a third of a view's cast."""
    return np.minimum(np.minimum(a[:, 0], a[:, 1]), a[:, 2])


def _max3(a: np.ndarray) -> np.ndarray:
    """(F, 3) -> (F,) row maximum (see :func:`_min3`)."""
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def _moller_trumbore(tri: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Ray parameter of rays from the origin along ``d`` (M, 3) hitting triangles ``tri``
    (M, 3, 3); inf where they miss. Both faces count (rooms are seen from inside)."""
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    good = np.abs(det) > 1e-15
    inv = np.where(good, 1.0 / np.where(good, det, 1.0), 0.0)
    s = -v0
    a = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    b = np.einsum("ij,ij->i", d, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = good & (a >= 0) & (b >= 0) & (a + b <= 1) & (t > _NEAR)
    return np.where(hit, t, np.inf)


def upward_hits(tri_world: np.ndarray, points: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Distance (m) from each point straight up (+z) to the first surface above it.

    tri_world : (F, 3, 3) float triangles; points : (N, 3) float. Returns (N,) float64, inf
    where nothing is above. Vertical rays reduce to a 2-D point-in-triangle test in xy plus the
    plane height, so this is cheap even for large scene meshes."""
    tri = np.asarray(tri_world, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = tri[:, :, :2].min(axis=1), tri[:, :, :2].max(axis=1)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    out = np.full(len(pts), np.inf)
    for i, p in enumerate(pts):
        cand = np.nonzero(
            (lo[:, 0] <= p[0] + eps)
            & (hi[:, 0] >= p[0] - eps)
            & (lo[:, 1] <= p[1] + eps)
            & (hi[:, 1] >= p[1] - eps)
            & (np.abs(det) > 1e-15)
        )[0]
        if len(cand) == 0:
            continue
        A, B, C, D = a[cand], b[cand], c[cand], det[cand]
        l1 = ((p[0] - A[:, 0]) * (C[:, 1] - A[:, 1]) - (C[:, 0] - A[:, 0]) * (p[1] - A[:, 1])) / D
        l2 = ((B[:, 0] - A[:, 0]) * (p[1] - A[:, 1]) - (p[0] - A[:, 0]) * (B[:, 1] - A[:, 1])) / D
        inside = (l1 >= -eps) & (l2 >= -eps) & (l1 + l2 <= 1 + eps)
        z = A[:, 2] + l1 * (B[:, 2] - A[:, 2]) + l2 * (C[:, 2] - A[:, 2])
        above = inside & (z > p[2] + eps)
        if above.any():
            out[i] = float((z[above] - p[2]).min())
    return out
