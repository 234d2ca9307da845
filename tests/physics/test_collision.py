"""Collision pieces: they must contain the true mesh (so nothing sinks into a true surface),
keep cavities open, stay convex, and be cached."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from hiss_gen.assets import OBJECT_FAMILIES, build_mesh, is_hollow, sample_object_params
from hiss_gen.physics import SettleConfig, collision_parts
from hiss_gen.physics import collision as C
from hiss_gen.spec import MeshRef

HOLLOW = [f for f in OBJECT_FAMILIES if is_hollow(f)]
SOLID = [f for f in OBJECT_FAMILIES if not is_hollow(f)]


def _outside(points: np.ndarray, pieces) -> np.ndarray:
    """(n,) how far (m) each point lies outside the union of convex pieces (<= 0: inside)."""
    best = np.full(len(points), np.inf)
    for v, f in pieces:
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        d = points @ n.T - np.einsum("fk,fk->f", tri[:, 0], n)[None]
        best = np.minimum(best, d.max(axis=1))
    return best


def _surface_points(mesh, n=4000, seed=0):
    from hiss_gen.physics.measure import sample_surface

    return np.vstack([mesh.vertices, sample_surface(mesh, n, np.random.default_rng(seed))])


@pytest.mark.parametrize("family", HOLLOW)
def test_sector_pieces_contain_mesh_and_keep_cavity(family):
    params = sample_object_params(family, np.random.default_rng(3))
    mesh = build_mesh(family, params)
    pieces = C.sector_decomposition(mesh)
    assert 1 < len(pieces) < 120
    # Every true surface point is inside the union of the pieces (to rounding).
    assert _outside(_surface_points(mesh), pieces).max() < 1e-9
    # The cavity stays open: a point on the axis above the inner floor is in no piece.
    floor = params.get("base", params.get("wall"))
    if family == "wine_glass":
        floor = params["height"] * (1 - params["bowl_frac"]) + params["base"]
    if family == "glass_liquid":  # the liquid is solid to other objects: the cavity is above it
        floor += params["fill_frac"] * (params["height"] - floor)
    cavity = np.array([[0.0, 0.0, floor + 0.4 * (params["height"] - floor)]])
    assert _outside(cavity, pieces)[0] > 0.002
    # Much tighter than the convex hull (a cup's hull is a solid cylinder).
    vol = sum(C._hull(v).volume for v, _ in pieces)
    assert vol < (0.8 if family != "glass_liquid" else 0.97) * mesh.convex_hull.volume
    assert vol >= mesh.volume * (1 - 1e-9)


def test_pieces_are_closed_convex_and_outward():
    mesh = build_mesh("mug", {})
    for v, f in C.sector_decomposition(mesh):
        assert v.dtype == np.float64 and f.dtype == np.int32 and v.shape[1] == 3
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        # Outward: every vertex lies behind every face plane (convex, normals out).
        d = v @ n.T - np.einsum("fk,fk->f", tri[:, 0], n)[None]
        assert d.max() <= 1e-12 * max(1.0, np.abs(n).max())
        import trimesh

        assert trimesh.Trimesh(v, f, process=False).volume > 0


@pytest.mark.parametrize("family", SOLID)
def test_hull_piece_contains_mesh_and_is_tight(family):
    mesh = build_mesh(family, sample_object_params(family, np.random.default_rng(5)))
    cfg = SettleConfig()
    piece = C.hull_piece(mesh, cfg)
    assert _outside(_surface_points(mesh), [piece]).max() < 1e-9
    hull_vol = mesh.convex_hull.volume
    assert C._hull(piece[0]).volume <= hull_vol * 1.03
    # Lathe bodies are hulled on a circumscribed polygon: far fewer vertices than the mesh hull.
    if family in ("bottle", "can"):
        assert len(piece[0]) < len(mesh.convex_hull.vertices) / 2


def test_revolved_profile_recognises_lathe_meshes_only():
    ring, ang = C.revolved_profile(build_mesh("cup", {}))
    assert len(ang) == 64 and np.allclose(np.diff(ang), 2 * np.pi / 64)
    assert ring[:, 0].min() == 0.0 and shapely.Polygon(ring).is_valid
    assert C.revolved_profile(build_mesh("mug", {})) is None  # cup + handle
    assert C.revolved_profile(build_mesh("box_object", {})) is None
    bodies = C.split_bodies(build_mesh("mug", {}))
    assert len(bodies) == 2 and C.revolved_profile(bodies[0]) is not None


def test_simplify_convex_never_shrinks():
    rng = np.random.default_rng(1)
    for n in (5, 13, 60, 300):
        a = np.sort(rng.uniform(0, 2 * np.pi, n))
        poly = np.c_[0.05 + 0.03 * np.cos(a), 0.06 + 0.02 * np.sin(a)]
        q = C.simplify_convex(poly, 0.00025)
        p_, q_ = shapely.Polygon(poly), shapely.Polygon(q)
        assert q_.is_valid and q_.buffer(1e-12).contains(p_)
        assert shapely.hausdorff_distance(p_, q_, densify=0.01) <= 0.00025 + 1e-12
        if n >= 60:
            assert len(q) < n / 2


def test_cache_memory_then_disk(tmp_path):
    cfg = SettleConfig(cache_dir=str(tmp_path), disk_cache_min_s=0.0)
    ref = MeshRef(source="procedural", family="bowl", params={"radius": 0.08, "height": 0.05})
    C.clear_memory_cache()
    a = collision_parts(ref, True, cfg)
    assert C.cache_info()["computed"] == 1 and C.cache_info()["disk_writes"] == 1
    path = C.cache_path(ref, True, cfg)
    assert path.is_file()
    b = collision_parts(ref, True, cfg)
    assert C.cache_info()["memory_hits"] == 1 and C.cache_info()["computed"] == 1
    C.clear_memory_cache()
    c = collision_parts(ref, True, cfg)
    info = C.cache_info()
    assert info["disk_hits"] == 1 and info["computed"] == 0
    for (va, fa), (vb, fb), (vc, fc) in zip(a, b, c):
        assert np.array_equal(va, vc) and np.array_equal(fa, fc) and np.array_equal(va, vb)
    # Other settings are another cache entry; a fast decomposition is not written by default.
    cfg2 = SettleConfig(cache_dir=str(tmp_path), sector_fill=0.003)
    assert C.cache_path(ref, True, cfg2) != path
    collision_parts(ref, True, cfg2)
    assert not C.cache_path(ref, True, cfg2).is_file()


def test_corrupt_cache_file_is_recomputed(tmp_path):
    cfg = SettleConfig(cache_dir=str(tmp_path), disk_cache_min_s=0.0)
    ref = MeshRef(source="procedural", family="cup", params={"radius": 0.04})
    C.clear_memory_cache()
    good = collision_parts(ref, True, cfg)
    C.cache_path(ref, True, cfg).write_bytes(b"not an npz")
    C.clear_memory_cache()
    again = collision_parts(ref, True, cfg)
    assert C.cache_info()["computed"] == 1
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(good, again))


def _coarse_cup_file(tmp_path):
    """A low-poly cup written as an OBJ file (16 sections), so CoACD runs in seconds."""
    from hiss_gen.assets import lathe

    p = {"height": 0.09, "radius": 0.04, "wall": 0.004, "base": 0.006}
    wall = lathe.smooth_curve([(0.033, 0.003), (0.037, 0.05), (0.04, 0.088)], 8)
    bottom = np.array([[0.0, 0.0], [0.03, 0.0], [0.033, 0.003]])
    prof = lathe.vessel_profile(bottom, wall, p["wall"], floor_z=p["base"], rim_points=3)
    mesh = lathe.revolve_profile(prof, sections=16)
    path = tmp_path / "coarse_cup.obj"
    mesh.export(path)
    from hiss_gen.assets import import_mesh_file

    return import_mesh_file(path, target_size=0.09), mesh


@pytest.mark.slow
def test_coacd_decomposition_cached_on_disk(tmp_path):
    """CoACD runs once per file shape; the second call (fresh memory) reads the npz."""
    from hiss_gen.assets import load_mesh

    ref, _ = _coarse_cup_file(tmp_path)
    cfg = SettleConfig(cache_dir=str(tmp_path / "cache"))
    assert C.resolve_method(ref, True, cfg) == "coacd"
    C.clear_memory_cache()
    pieces = collision_parts(ref, True, cfg)
    assert C.cache_info()["coacd_calls"] == 1 and len(pieces) >= 2
    path = C.cache_path(ref, True, cfg)
    mtime = path.stat().st_mtime_ns
    mesh = load_mesh(ref)
    # CoACD pieces are hulls of cut parts of the exact (watertight, not remeshed) mesh, to
    # CoACD's own rounding (micrometres).
    assert _outside(np.asarray(mesh.vertices), pieces).max() < 2e-5
    C.clear_memory_cache()
    again = collision_parts(ref, True, cfg)
    assert C.cache_info()["coacd_calls"] == 0 and C.cache_info()["disk_hits"] == 1
    assert path.stat().st_mtime_ns == mtime
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(pieces, again))
