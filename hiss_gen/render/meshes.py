"""Scene meshes as render-ready arrays, shared by every backend (no renderer imported).

A :class:`hiss_gen.spec.MeshRef` is resolved by ``hiss_gen.assets.load_mesh``, split at creases
(30 degrees) so that boxes stay flat-shaded while revolved glassware is smooth, and cached per
``mesh_key`` in a small LRU (:class:`MeshCache`). Placing a mesh in the world (scale in the body
frame, then the pose) and texture coordinates (in surface metres / texture period, planar along
each face's dominant axis) are cheap numpy steps done per shape.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from hiss_gen.assets import load_mesh, mesh_key
from hiss_gen.assets.meshes import load_textured_mesh

CREASE_ANGLE = math.radians(30.0)


@dataclass(frozen=True)
class MeshArrays:
    """A triangle mesh in its body frame: ``vertices`` (N, 3) float64 m, ``normals`` (N, 3)
    float64 unit vertex normals, ``faces`` (M, 3) uint32 (counter-clockwise = outward), and for
    an imported part its own texture coordinates ``uv`` (N, 2) float64 (else None)."""

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None


#: trimesh's facet test (``tol.facet_threshold`` = 5000 on (radius / span)^2, radius = span /
#: (2 sin angle)): adjacent faces closer to parallel than this are one flat facet
FACET_ANGLE = float(np.arcsin(0.5 / np.sqrt(5000.0)))


def _face_components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) component label of each of ``n`` faces joined by the pairs ``a[i]``-``b[i]``."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    g = csr_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(n, n))
    return connected_components(g, directed=False)[1]


def crease_split(
    vertices: np.ndarray,
    faces: np.ndarray,
    angle: float = CREASE_ANGLE,
    facet_minarea: float | None = 10.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a mesh at its creases for smooth shading: the numpy equivalent of
    ``trimesh.graph.smooth_shade(mesh, angle)`` (same vertices, faces and corner normals, tested
    on the asset families), about 3x faster; it was a quarter of a new scene's render set-up.

    ``vertices`` (N, 3) float m, ``faces`` (M, 3) int. Faces sharing an edge (of exactly two
    faces) at a dihedral angle below ``angle`` (radians) join one smooth group; a coplanar facet
    larger than 1 / ``facet_minarea`` of the total area (a box side, a plate's bottom) is a group
    of its own; each group gets its own copy of its vertices. Returns ``(vertices (N', 3)
    float64, normals (N', 3) float64 unit, angle-weighted over the group's faces, faces (M, 3)
    uint32)`` with the faces in their original order."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    m, nv = len(f), max(len(v), 1)
    tri = v[f]  # (M, 3 corners, 3)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    dbl = np.linalg.norm(cross, axis=1)  # twice the face area
    fn = cross / np.where(dbl > 0, dbl, 1.0)[:, None]
    # edges shared by exactly two faces (as trimesh's face_adjacency)
    e = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    key = e[:, 0] * nv + e[:, 1]
    order = np.argsort(key)
    ks = key[order]
    starts = (
        np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]]) if len(ks) else np.zeros(0, dtype=np.int64)
    )
    two = starts[np.diff(np.r_[starts, len(ks)]) == 2]
    fa, fb = order[two] // 3, order[two + 1] // 3
    dihedral = np.arccos(np.clip(np.einsum("ij,ij->i", fn[fa], fn[fb]), -1.0, 1.0))
    join = dihedral < angle
    if facet_minarea is not None and len(fa):
        flat = dihedral < FACET_ANGLE
        facet = _face_components(m, fa[flat], fb[flat])
        size = np.bincount(facet)
        big = (size >= 2) & (np.bincount(facet, weights=dbl) > dbl.sum() / facet_minarea)
        in_big = big[facet]
        # a big facet is one flat group: its coplanar pairs join, nothing joins it to its neighbours
        join = (join & ~in_big[fa] & ~in_big[fb]) | (flat & in_big[fa] & (facet[fa] == facet[fb]))
    group = _face_components(m, fa[join], fb[join])
    uniq, inv = np.unique((group[:, None] * nv + f).ravel(), return_inverse=True)
    new_faces = inv.reshape(m, 3)
    # corner angles weight the face normals (as trimesh's vertex normals); degenerate faces: 0
    edges = [tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]]
    lens = [np.linalg.norm(d, axis=1) for d in edges]
    w = np.empty((m, 3))
    for k in range(3):  # corner k between edge k (leaving it) and edge k-1 (arriving)
        c = -np.einsum("ij,ij->i", edges[k], edges[k - 1]) / np.maximum(
            lens[k] * lens[k - 1], 1e-300
        )
        w[:, k] = np.arccos(np.clip(c, -1.0, 1.0))
    w[dbl <= 0] = 0.0
    wn = (w[:, :, None] * fn[:, None, :]).reshape(-1, 3)
    idx = new_faces.ravel()
    acc = np.stack(
        [np.bincount(idx, weights=wn[:, k], minlength=len(uniq)) for k in range(3)], axis=1
    )
    ln = np.linalg.norm(acc, axis=1, keepdims=True)
    return v[uniq % nv], acc / np.where(ln > 0, ln, 1.0), new_faces.astype(np.uint32)


def prepare_mesh(mesh) -> MeshArrays:
    """trimesh.Trimesh -> :class:`MeshArrays`, split at creases sharper than 30 degrees
    (:func:`crease_split`)."""
    v, n, f = crease_split(mesh.vertices, mesh.faces, CREASE_ANGLE)
    for a in (v, n, f):
        a.setflags(write=False)
    return MeshArrays(v, n, f)


def prepare_textured_mesh(mesh) -> MeshArrays:
    """A mesh read with :func:`hiss_gen.assets.meshes.load_textured_mesh` -> :class:`MeshArrays`
    with its UVs; its vertices and normals are the file's (already split at UV seams and hard
    edges by the exporter), so no crease splitting."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    n = np.asarray(mesh.vertex_normals, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.uint32)
    uv = getattr(mesh.visual, "uv", None)
    uv = (
        np.zeros((len(v), 2))
        if uv is None or len(uv) != len(v)
        else np.asarray(uv, dtype=np.float64)
    )
    for a in (v, n, f, uv):
        a.setflags(write=False)
    return MeshArrays(v, n, f, uv)


class MeshCache:
    """LRU of :class:`MeshArrays` keyed by ``hiss_gen.assets.mesh_key`` (thread-safe)."""

    def __init__(self, max_entries: int = 256):
        self.max_entries = max_entries
        self._items: OrderedDict[str, MeshArrays] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, ref) -> MeshArrays:
        """Arrays of ``ref`` (a MeshRef), built on first use."""

        key = mesh_key(ref)
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        if ref.source == "file" and ref.params.get("uv", 0.0) == 1.0:
            arrays = prepare_textured_mesh(load_textured_mesh(ref))
        else:
            arrays = prepare_mesh(load_mesh(ref))
        with self._lock:
            self._items[key] = arrays
            while len(self._items) > self.max_entries:
                self._items.popitem(last=False)
        return arrays

    def __len__(self) -> int:
        return len(self._items)


def place(arrays: MeshArrays, to_world: np.ndarray, scale=(1.0, 1.0, 1.0)):
    """World-space copy: ``p_world = to_world @ diag(scale) @ p``.

    Returns ``(vertices (N, 3) float64, normals (N, 3) float64 unit, local (N, 3) float64 scaled
    body-frame positions, faces (M, 3) uint32)``; a mirroring transform reverses the winding so
    faces stay outward."""
    s = np.asarray(scale, dtype=np.float64)
    local = arrays.vertices * s
    r = np.asarray(to_world, dtype=np.float64)[:3, :3]
    t = np.asarray(to_world, dtype=np.float64)[:3, 3]
    v = local @ r.T + t
    n = (arrays.normals / s) @ r.T  # inverse-transpose of r @ diag(s), r orthonormal
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    faces = arrays.faces
    if np.prod(s) * np.linalg.det(r) < 0:
        faces = np.ascontiguousarray(faces[:, ::-1])
    return v, n, local, faces


def planar_uv(local: np.ndarray, faces: np.ndarray, period: float):
    """Per-face planar texture coordinates (surface metres / ``period``).

    Each face is projected along the dominant axis of its normal, so vertices are unshared.
    Returns ``(index (3M,) int64 into the original vertices, uv (3M, 2) float64, faces (M, 3)
    uint32 into the unshared vertices)``."""
    tri = local[faces]  # (M, 3, 3)
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    axis = np.argmax(np.abs(fn), axis=1)  # 0: x, 1: y, 2: z
    uv_axes = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # (M, 2)
    m = len(faces)
    coords = np.take_along_axis(tri, uv_axes[:, None, :].repeat(3, axis=1), axis=2)  # (M, 3, 2)
    uv = coords.reshape(-1, 2) / period
    index = faces.reshape(-1).astype(np.int64)
    new_faces = np.arange(3 * m, dtype=np.uint32).reshape(m, 3)
    return index, uv, new_faces
