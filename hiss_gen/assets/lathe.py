"""Lathe (surface-of-revolution) helpers: build closed 2-D profiles and revolve them into
watertight solids.

A profile is an ``(n, 2)`` float64 array of ``(r, z)`` points in metres (r >= 0 the distance from
the +z axis) that starts and ends on the axis (r = 0). Revolving it about z gives one closed,
watertight shell; the axis end points collapse to poles. For a hollow vessel the profile runs
from the base centre out along the underside, up the outside wall, over a rounded rim, down the
inside wall and along the inner floor back to the axis, so the wall has real thickness.
"""

from __future__ import annotations

import numpy as np
import trimesh
from hiss_gen.errors import AssetError

#: Angular sections of every revolved mesh (a multiple of 4 keeps the x/y extremes on vertices).
SECTIONS = 64


def smooth_curve(points, n: int) -> np.ndarray:
    """A smooth curve through control points, resampled evenly by arc length.

    points : (k, 2) float control points (r, z), k >= 2, in order along the curve.
    n : number of output points (>= 2); the first and last equal the first and last control point.
    Returns (n, 2) float64. Uses a shape-preserving PCHIP spline in the chord-length parameter,
    so monotone control polygons give monotone curves (no overshoot through the axis).
    """
    from scipy.interpolate import PchipInterpolator

    p = np.asarray(points, dtype=np.float64)
    if len(p) == 2:
        t = np.linspace(0.0, 1.0, n)[:, None]
        return p[0] * (1 - t) + p[1] * t
    chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    spline = PchipInterpolator(chord, p, axis=0)
    # Resample by arc length of a dense evaluation so point spacing is even on steep and flat parts.
    dense_t = np.linspace(0.0, chord[-1], 16 * n)
    dense = spline(dense_t)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))]
    out = spline(np.interp(np.linspace(0.0, arc[-1], n), arc, dense_t))
    out[0], out[-1] = p[0], p[-1]
    return out


def arc(center, radius: float, a0: float, a1: float, n: int) -> np.ndarray:
    """(n, 2) points on a circular arc in the (r, z) plane from angle ``a0`` to ``a1`` (radians,
    measured from +r towards +z)."""
    a = np.linspace(a0, a1, n)
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def inward_offset(curve: np.ndarray, distance: float) -> np.ndarray:
    """Offset a wall curve (points going up the outside of a vessel) towards the axis side.

    curve : (n, 2) (r, z) points ordered base -> rim. Returns (n, 2): each point moved by
    ``distance`` metres along the local normal that points to the left of the direction of
    travel (towards the axis for a wall going up), so the wall has that thickness measured
    perpendicular to its surface.
    """
    t = np.gradient(curve, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    normal = np.column_stack([-t[:, 1], t[:, 0]])
    return curve + distance * normal


def vessel_profile(
    bottom: np.ndarray, wall: np.ndarray, thickness: float, floor_z: float, rim_points: int = 9
) -> np.ndarray:
    """Closed profile of an open vessel with a rounded rim.

    bottom : (k, 2) points from the base centre (r = 0) outwards along the underside (and, for a
        stemmed glass, up the foot and stem), ending where ``wall`` starts (the shared point is
        taken from ``wall``).
    wall : (n, 2) outside wall from its lowest point up to the rim, ordered upwards.
    thickness : wall thickness in metres (perpendicular to the wall).
    floor_z : height of the flat inner floor; the inner wall is cut there and joined to the axis.
    Returns (m, 2) profile from (0, z0) to (0, floor_z), ready for :func:`revolve_profile`.
    """
    inner = inward_offset(wall, thickness)
    # Rounded rim: a half circle over the top from the outer to the inner rim point.
    p, q = wall[-1], inner[-1]
    c, rad = (p + q) / 2.0, thickness / 2.0
    tangent = wall[-1] - wall[-2]
    tangent /= np.linalg.norm(tangent)
    a = np.linspace(0.0, np.pi, rim_points)[1:-1, None]
    rim = c + np.cos(a) * (p - c) + np.sin(a) * rad * tangent
    # Inner wall going down, cut at the floor (and wherever it would cross the axis).
    down = inner[::-1]
    keep = (down[:, 1] > floor_z) & (down[:, 0] > 1e-6)
    if not keep[0]:
        raise AssetError("vessel wall too thick for its shape: the inner wall has no height")
    cut = int(np.argmin(keep)) if not keep.all() else len(down)
    kept = down[:cut]
    if cut < len(down):
        a_pt, b_pt = down[cut - 1], down[cut]
        s = (a_pt[1] - floor_z) / max(a_pt[1] - b_pt[1], 1e-15)
        s = min(max(s, 0.0), 1.0)
        edge = a_pt + s * (b_pt - a_pt)
        edge[1] = floor_z
    else:
        edge = np.array([down[-1][0], floor_z])
    prof = np.vstack([bottom[:-1], wall, rim, q[None], kept[1:], edge[None], [[0.0, floor_z]]])
    return prof


def revolve_profile(profile: np.ndarray, sections: int = SECTIONS) -> trimesh.Trimesh:
    """Revolve a closed (r, z) profile about +z into a watertight mesh with outward normals.

    profile : (n, 2) points starting and ending on the axis. Raises AssetError if the profile is
    not a simple polygon (a self-intersecting profile would give an invalid solid).
    """
    import shapely.geometry as sg

    prof = _dedupe(np.asarray(profile, dtype=np.float64))
    if abs(prof[0, 0]) > 1e-12 or abs(prof[-1, 0]) > 1e-12:
        raise AssetError("lathe profile must start and end on the axis (r = 0)")
    if (prof[:, 0] < -1e-12).any():
        raise AssetError("lathe profile crosses the axis (r < 0)")
    poly = sg.Polygon(prof)
    if not poly.is_valid or poly.area <= 0:
        raise AssetError("lathe profile self-intersects: the shape parameters are inconsistent")
    prof[[0, -1], 0] = 0.0
    mesh = trimesh.creation.revolve(prof, sections=sections)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _dedupe(p: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Drop consecutive duplicate points (zero-length profile segments)."""
    keep = np.r_[True, np.linalg.norm(np.diff(p, axis=0), axis=1) > tol]
    return p[keep]


# --------------------------------------------------------------------------------------------
# Vessels with a flat base, and tubes (handles, stems). N_WALL points along each wall curve.
N_WALL = 40


def flat_bottom(r0: float, fillet: float) -> tuple[np.ndarray, np.ndarray]:
    """Underside from the axis to radius ``r0`` with a quarter-round edge of radius ``fillet``;
    returns (bottom points, start of the wall: the arc's top (r0, fillet))."""
    edge = arc((r0 - fillet, fillet), fillet, -np.pi / 2, 0.0, 6)
    bottom = np.vstack([[0.0, 0.0], edge])
    return bottom, edge[-1]


def open_vessel(ctrl, p, fillet=None) -> trimesh.Trimesh:
    """Vessel with a flat base: ``ctrl`` (k, 2) outside-wall control points from the base edge
    (r0, 0) up to the outer rim point; the wall starts after a small rounded base edge and ends
    in a rounded rim whose top is at ``p["height"]`` (or ``p["body_height"]``)."""
    ctrl = np.asarray(ctrl, dtype=np.float64)
    f = min(p["wall"], 0.003) if fillet is None else fillet
    bottom, start = flat_bottom(ctrl[0, 0], f)
    ctrl = np.vstack([start, ctrl[1:]])

    def profile(c):
        return vessel_profile(bottom, smooth_curve(c, N_WALL), p["wall"], floor_z=p["base"])

    top = p.get("body_height", p["height"])
    return revolve_profile(fit_top(profile, ctrl, top))


def fit_top(profile, ctrl, top):
    """Move the last control point up/down so the rim's apex lands on ``top`` (the rim bulges
    above the wall end by up to half a wall, depending on the wall's slope). Four fixed-point
    steps bring the error below a micrometre; a final z scale by (1 +- 1e-5) makes it exact."""
    c = ctrl.copy()
    prof = profile(c)
    for _ in range(4):
        c[-1, 1] += top - prof[:, 1].max()
        prof = profile(c)
    prof[:, 1] *= top / prof[:, 1].max()
    return prof


def tube(path: np.ndarray, radius: float, sections: int = 16) -> trimesh.Trimesh:
    """Watertight tube of circular cross-section swept along a polyline, with flat end caps.

    path : (n, 3) float points (metres), n >= 2, no repeated points. The ring frame is
    propagated by parallel transport (no twist). Returns a closed trimesh, outward normals.
    """
    path = np.asarray(path, dtype=np.float64)
    t = np.gradient(path, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    ref = np.array([0.0, 1.0, 0.0]) if abs(t[0, 1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(t[0], ref)
    u /= np.linalg.norm(u)
    a = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    rings = []
    for i in range(len(path)):
        u = u - np.dot(u, t[i]) * t[i]  # parallel transport: keep u perpendicular to the tangent
        u /= np.linalg.norm(u)
        v = np.cross(t[i], u)
        rings.append(path[i] + radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v))
    n = len(path)
    verts = np.vstack(rings + [path[:1], path[-1:]])
    faces = []
    for i in range(n - 1):
        for k in range(sections):
            a0, a1 = i * sections + k, i * sections + (k + 1) % sections
            b0, b1 = a0 + sections, a1 + sections
            faces += [[a0, a1, b1], [a0, b1, b0]]
    c0, c1 = n * sections, n * sections + 1
    for k in range(sections):
        faces.append([c0, (k + 1) % sections, k])
        last = (n - 1) * sections
        faces.append([c1, last + k, last + (k + 1) % sections])
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    if mesh.volume < 0:
        mesh.invert()
    return mesh
