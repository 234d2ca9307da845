"""Automatic support surfaces of a scene mesh (an external room, a user's HSSD scene, ...).

Upward-facing triangles are clustered by height, merged in xy into connected regions (shapely
union), and each region large enough gets the largest inscribed rectangle, oriented along the
region's minimum-area bounding rectangle. That rectangle (not the bounding box) keeps objects
off holes (a sink) and out of the notch of an L-shaped counter.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.affinity import rotate
from shapely.geometry import Polygon
from shapely.ops import unary_union

from hiss_gen.spec import SupportSurface
from hiss_gen.compose.sampling import rect_corners

_MAX_CELLS = 250_000


def detect_supports(
    mesh,
    *,
    min_area: float = 0.05,
    normal_tol_deg: float = 10.0,
    height_tol: float = 0.01,
    min_height: float = 0.3,
    max_height: float = 2.0,
    margin: float = 0.02,
    grid: float = 0.01,
    max_per_region: int = 3,
    prefix: str = "surface",
) -> list[SupportSurface]:
    """Horizontal support rectangles of ``mesh`` (a ``trimesh.Trimesh`` in metres, +z up).

    * faces whose normal is within ``normal_tol_deg`` of +z and whose centroid height lies in
      [``min_height``, ``max_height``] m (the floor is excluded by ``min_height``);
    * clustered by height: sorted heights split where consecutive faces differ by more than
      ``height_tol`` m;
    * within a cluster, faces are united in xy into connected regions; regions under
      ``min_area`` m^2 are ignored;
    * each region's largest inscribed rectangle (rasterised at ``grid`` m) becomes a
      :class:`SupportSurface` with ``center`` z = the region's area-weighted height, ``yaw``
      along the region's minimum-area rectangle, and ``margin`` m kept free at its edges; up to
      ``max_per_region`` rectangles per region (the largest, then the largest of the rest) of at
      least ``min_area`` each.

    Returns surfaces sorted by (height, x, y), named ``{prefix}00``, ``{prefix}01``, ...
    """
    normals = np.asarray(mesh.face_normals)
    tri = np.asarray(mesh.triangles)
    areas = np.asarray(mesh.area_faces)
    cz = tri[:, :, 2].mean(axis=1)
    up = (
        (normals[:, 2] >= math.cos(math.radians(normal_tol_deg)))
        & (cz >= min_height)
        & (cz <= max_height)
        & (areas > 1e-12)
    )
    idx = np.nonzero(up)[0]
    if len(idx) == 0:
        return []
    idx = idx[np.argsort(cz[idx], kind="stable")]
    breaks = np.nonzero(np.diff(cz[idx]) > height_tol)[0] + 1
    found = []
    for cluster in np.split(idx, breaks):
        if areas[cluster].sum() < min_area:
            continue
        polys = [Polygon(t[:, :2]) for t in tri[cluster]]
        # Snapping to a micrometre grid joins triangles that only touch along edges (meshes
        # with split vertices) without bending any edge.
        polys = [p for p in polys if p.is_valid and p.area > 0]
        region = shapely.set_precision(unary_union(shapely.set_precision(polys, 1e-6)), 1e-6)
        parts = getattr(region, "geoms", [region])
        centroids = shapely.points(tri[cluster][:, :, :2].mean(axis=1))
        for part in parts:
            if part.area < min_area:
                continue
            inside = shapely.contains(part, centroids)
            w = areas[cluster][inside]
            height = (
                float((cz[cluster][inside] * w).sum() / w.sum())
                if w.sum() > 0
                else float(cz[cluster].mean())
            )
            # An L-shaped counter gives its largest rectangle, then the largest one left over.
            rest = part
            for _ in range(max_per_region):
                rect = inscribed_rectangle(rest, grid)
                if rect is None:
                    break
                (x, y), (sx, sy), yaw = rect
                if sx * sy < min_area:
                    break
                found.append((height, x, y, sx, sy, yaw))
                rest = rest.difference(_rect_polygon(rect).buffer(1e-6, join_style=2))
                if rest.is_empty or rest.area < min_area:
                    break
    found.sort(key=lambda f: (round(f[0], 6), round(f[1], 6), round(f[2], 6)))
    return [
        SupportSurface(
            name=f"{prefix}{i:02d}",
            center=(float(x), float(y), float(h)),
            size=(float(sx), float(sy)),
            yaw=float(yaw),
            margin=margin,
        )
        for i, (h, x, y, sx, sy, yaw) in enumerate(found)
    ]


def floor_height(
    mesh, *, normal_tol_deg: float = 10.0, height_tol: float = 0.01, search: float = 0.5
) -> float:
    """Height (m) of the floor of a scene mesh: the upward-facing height cluster with the most
    area within ``search`` m of the mesh's lowest point (a floor slab's top, not its underside).
    Falls back to the lowest point if nothing faces up there."""
    normals = np.asarray(mesh.face_normals)
    cz = np.asarray(mesh.triangles)[:, :, 2].mean(axis=1)
    areas = np.asarray(mesh.area_faces)
    z0 = float(mesh.bounds[0, 2])
    up = (normals[:, 2] >= math.cos(math.radians(normal_tol_deg))) & (cz <= z0 + search)
    idx = np.nonzero(up)[0]
    if len(idx) == 0:
        return z0
    idx = idx[np.argsort(cz[idx], kind="stable")]
    clusters = np.split(idx, np.nonzero(np.diff(cz[idx]) > height_tol)[0] + 1)
    best = max(clusters, key=lambda c: float(areas[c].sum()))
    return float((cz[best] * areas[best]).sum() / max(float(areas[best].sum()), 1e-12))


def _rect_polygon(rect) -> Polygon:
    (x, y), (sx, sy), yaw = rect

    return Polygon(rect_corners((x, y), (sx, sy), yaw))


def _principal_yaw(poly) -> float:
    """Yaw (radians, in (-pi/2, pi/2]) of the longest edge of the minimum-area rectangle."""
    mrr = poly.minimum_rotated_rectangle
    c = np.asarray(mrr.exterior.coords)[:4]
    e = np.diff(np.vstack([c, c[:1]]), axis=0)
    k = int(np.argmax(np.hypot(e[:, 0], e[:, 1])))
    yaw = math.atan2(e[k, 1], e[k, 0])
    if yaw <= -math.pi / 2:
        yaw += math.pi
    elif yaw > math.pi / 2:
        yaw -= math.pi
    return yaw


def inscribed_rectangle(poly, grid: float = 0.01):
    """The largest rectangle inside ``poly`` (shapely Polygon, metres) aligned with its
    minimum-area rectangle: ((cx, cy), (sx, sy), yaw) or None. Found on a raster of ``grid`` m
    cells (coarsened for huge regions) with the maximal-rectangle-in-histogram algorithm, so it
    is exact to one cell."""
    yaw = _principal_yaw(poly)
    p = rotate(poly, -yaw, origin=(0, 0), use_radians=True)
    x0, y0, x1, y1 = p.bounds
    g = max(grid, math.sqrt((x1 - x0) * (y1 - y0) / _MAX_CELLS))
    nx, ny = max(1, int(math.floor((x1 - x0) / g))), max(1, int(math.floor((y1 - y0) / g)))
    xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    gx, gy = (x1 - x0) / nx, (y1 - y0) / ny
    # A cell counts when its centre and its four corners are inside.
    tol = p.buffer(1e-5, join_style=2)  # 10 um: rounding of the yaw and the grid
    xx, yy = np.meshgrid(xs, ys)
    occ = shapely.contains_xy(tol, xx, yy)  # (ny, nx) bool
    for dx in (-gx / 2, gx / 2):
        for dy in (-gy / 2, gy / 2):
            occ &= shapely.contains_xy(tol, xx + dx, yy + dy)
    best = _max_rectangle(occ)
    if best is None:
        return None
    r0, r1, c0, c1 = best  # inclusive row / column ranges
    lx0, lx1 = x0 + c0 * gx, x0 + (c1 + 1) * gx
    ly0, ly1 = y0 + r0 * gy, y0 + (r1 + 1) * gy
    cx, cy = (lx0 + lx1) / 2, (ly0 + ly1) / 2
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * cx - s * cy, s * cx + c * cy), (lx1 - lx0, ly1 - ly0), yaw


def _max_rectangle(occ: np.ndarray):
    """Largest all-True axis-aligned rectangle of a (rows, cols) bool array:
    (r0, r1, c0, c1) inclusive, or None if there is no True cell."""
    rows, cols = occ.shape
    heights = np.zeros(cols, dtype=np.int64)
    best, best_area = None, 0
    for r in range(rows):
        heights = np.where(occ[r], heights + 1, 0)
        stack: list[int] = []
        for c in range(cols + 1):
            h = int(heights[c]) if c < cols else 0
            while stack and heights[stack[-1]] >= h:
                ht = int(heights[stack.pop()])
                left = stack[-1] + 1 if stack else 0
                if ht * (c - left) > best_area:
                    best_area, best = ht * (c - left), (r - ht + 1, r, left, c - 1)
            if c < cols:
                stack.append(c)
    return best
