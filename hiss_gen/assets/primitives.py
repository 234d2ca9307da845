"""Primitive meshes for rooms, furniture and tests. All are centred on the origin (metres).

==========  =====================================================================================
family      params (metres unless noted)
==========  =====================================================================================
box         ``sx, sy, sz``: closed box, extents along x, y, z.
cylinder    ``radius, height`` (optional ``sections``, default 48): closed cylinder, axis +z.
sphere      ``radius`` (optional ``subdivisions``, default 3): icosphere.
quad        ``sx, sy``: ONE-SIDED rectangle in the z = 0 plane whose normal faces +z (a floor seen
            from above, a ceiling flipped with its pose). Not a volume: not watertight by design;
            use ``box`` for anything that needs a solid.
wall        ``sx, sz, thickness`` and optional ``window_w, window_h, window_x, window_z``: a slab
            in the x-z plane (thickness along y), with an optional rectangular through-hole of
            ``window_w`` x ``window_h`` whose centre is at (``window_x``, ``window_z``) relative to
            the wall centre. Watertight either way (one closed genus-1 shell with a window).
==========  =====================================================================================
"""

from __future__ import annotations

import numpy as np
import trimesh

from hiss_gen.errors import AssetError, closest

PRIMITIVE_FAMILIES: tuple[str, ...] = ("box", "cylinder", "sphere", "quad", "wall")

#: Required and optional params per primitive (optional ones with their defaults).
PRIMITIVE_PARAMS: dict[str, tuple[tuple[str, ...], dict[str, float]]] = {
    "box": (("sx", "sy", "sz"), {}),
    "cylinder": (("radius", "height"), {"sections": 48}),
    "sphere": (("radius",), {"subdivisions": 3}),
    "quad": (("sx", "sy"), {}),
    "wall": (
        ("sx", "sz", "thickness"),
        {"window_w": 0.0, "window_h": 0.0, "window_x": 0.0, "window_z": 0.0},
    ),
}


def check_params(family: str, params: dict[str, float], spec) -> dict[str, float]:
    """Fill defaults and check names/positivity: AssetError names the family, the parameter and
    the allowed names. ``spec`` is (required names, {optional: default})."""

    required, optional = spec
    allowed = set(required) | set(optional)
    for k in params:
        if k not in allowed:
            raise AssetError(
                f"{family}: unknown parameter {k!r}{closest(k, allowed)}; "
                f"allowed: {', '.join(sorted(allowed))}"
            )
    missing = [k for k in required if k not in params]
    if missing:
        raise AssetError(
            f"{family}: missing parameter(s) {', '.join(missing)}; required: {', '.join(required)}"
        )
    out = {**optional, **{k: float(v) for k, v in params.items()}}
    for k in required:
        if not np.isfinite(out[k]) or out[k] <= 0:
            raise AssetError(f"{family}: parameter {k!r} must be > 0 metres, got {out[k]!r}")
    return out


def build_primitive(family: str, params: dict[str, float]) -> trimesh.Trimesh:
    """Build a primitive mesh (see the module table). Deterministic in ``params``."""
    p = check_params(family, params, PRIMITIVE_PARAMS[family])
    if family == "box":
        return trimesh.creation.box(extents=(p["sx"], p["sy"], p["sz"]))
    if family == "cylinder":
        return trimesh.creation.cylinder(
            radius=p["radius"], height=p["height"], sections=int(p["sections"])
        )
    if family == "sphere":
        return trimesh.creation.icosphere(subdivisions=int(p["subdivisions"]), radius=p["radius"])
    if family == "quad":
        return quad(p["sx"], p["sy"])
    if family == "wall":
        return wall(
            p["sx"],
            p["sz"],
            p["thickness"],
            p["window_w"],
            p["window_h"],
            p["window_x"],
            p["window_z"],
        )
    raise AssertionError(family)


def quad(sx: float, sy: float) -> trimesh.Trimesh:
    """One-sided rectangle of ``sx`` x ``sy`` metres in z = 0, normal +z, centred."""
    hx, hy = sx / 2, sy / 2
    v = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], dtype=np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return trimesh.Trimesh(v, f, process=False)


def wall(sx, sz, thickness, window_w=0.0, window_h=0.0, window_x=0.0, window_z=0.0):
    """Slab of ``sx`` (x) by ``sz`` (z) by ``thickness`` (y) metres centred on the origin, with an
    optional rectangular window hole; returns a watertight trimesh with outward normals.

    The hole is built directly (no boolean library): each face is the ring between the outer
    rectangle and the window rectangle, split into 8 triangles, and the window's four reveals
    join the two faces.
    """
    if window_w <= 0 or window_h <= 0:
        return trimesh.creation.box(extents=(sx, thickness, sz))
    hx, hz, hy = sx / 2, sz / 2, thickness / 2
    x0, x1 = window_x - window_w / 2, window_x + window_w / 2
    z0, z1 = window_z - window_h / 2, window_z + window_h / 2
    if not (-hx < x0 < x1 < hx and -hz < z0 < z1 < hz):
        raise AssetError(
            f"wall: window {window_w:g} x {window_h:g} m at ({window_x:g}, {window_z:g}) does not "
            f"fit strictly inside the {sx:g} x {sz:g} m wall"
        )
    # 2-D ring in (x, z): outer corners 0..3 and window corners 4..7, both counter-clockwise.
    ring = np.array(
        [[-hx, -hz], [hx, -hz], [hx, hz], [-hx, hz], [x0, z0], [x1, z0], [x1, z1], [x0, z1]]
    )
    tri2 = []
    for i in range(4):
        j = (i + 1) % 4
        tri2 += [[i, j, 4 + j], [i, 4 + j, 4 + i]]
    tri2 = np.array(tri2)
    front = np.column_stack([ring[:, 0], np.full(8, -hy), ring[:, 1]])  # y = -thickness/2
    back = front.copy()
    back[:, 1] = hy
    v = np.vstack([front, back])
    faces = [tri2, tri2[:, ::-1] + 8]
    # Side strips between front and back: around the outer edge and around the window.
    for loop in ([0, 1, 2, 3], [4, 5, 6, 7]):
        for k in range(4):
            a, b = loop[k], loop[(k + 1) % 4]
            faces.append(np.array([[a, b, b + 8], [a, b + 8, a + 8]]))
    mesh = trimesh.Trimesh(v, np.vstack(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    if mesh.volume < 0:
        mesh.invert()
    return mesh
