"""Procedural STD objects and primitives: watertight solids with real-world dimensions."""

import numpy as np
import pytest
import trimesh

from hiss_gen.assets import (
    OBJECT_FAMILIES,
    OBJECT_PARAM_RANGES,
    PRIMITIVE_FAMILIES,
    build_mesh,
    is_hollow,
    sample_object_params,
)
from hiss_gen.assets.household import HOUSEHOLD_RANGES
from hiss_gen.errors import AssetError, HissError

# The lathe families; the household ones (foil, cutlery, ...) are tested in test_household.py.
LATHE_FAMILIES = tuple(f for f in OBJECT_FAMILIES if f not in HOUSEHOLD_RANGES)

SEEDS = (0, 1, 2, 3, 4)
# Families whose revolved body is open or closed-but-empty inside: a point on the axis at
# mid-height (of the body) lies outside the solid.
GEOMETRICALLY_HOLLOW = {
    "cup",
    "mug",
    "tumbler",
    "wine_glass",
    "bottle",
    "jar",
    "bowl",
    "vase",
    "plate",
}


def _meshes():
    for fam in LATHE_FAMILIES:
        for seed in SEEDS:
            p = sample_object_params(fam, np.random.default_rng(seed))
            yield fam, seed, p


CASES = list(_meshes())


@pytest.fixture(scope="module")
def built():
    return {(f, s): (p, build_mesh(f, p)) for f, s, p in CASES}


@pytest.mark.parametrize("fam,seed", [(f, s) for f, s, _ in CASES])
def test_object_is_a_valid_solid(built, fam, seed):
    p, m = built[(fam, seed)]
    assert m.is_watertight
    assert m.is_winding_consistent
    assert m.volume > 0
    # Outward normals: every body has positive volume on its own.
    for body in m.split(only_watertight=False):
        assert body.is_watertight and body.volume > 0
    assert abs(m.bounds[0, 2]) < 1e-9  # base on z = 0
    centre_xy = m.bounds.mean(axis=0)[:2]
    if fam != "mug":  # the handle makes the mug's bbox asymmetric in x
        assert np.abs(centre_xy).max() < 1e-6


@pytest.mark.parametrize("fam", LATHE_FAMILIES)
def test_dimensions_match_params_and_ranges(built, fam):
    ranges = OBJECT_PARAM_RANGES[fam]
    for seed in SEEDS:
        p, m = built[(fam, seed)]
        assert set(p) == set(ranges)
        for k, v in p.items():
            lo, hi = ranges[k]
            assert lo <= v <= hi, (fam, k, v)
        ext = m.extents
        assert ext[2] == pytest.approx(p["height"], abs=1e-6), (fam, ext, p["height"])
        if fam == "box_object":
            assert ext[0] == pytest.approx(p["sx"], abs=1e-4)
            assert ext[1] == pytest.approx(p["sy"], abs=1e-4)
        else:
            # Largest radius = radius param; a sloped rounded rim may stand out by < a wall.
            r_max = np.linalg.norm(m.vertices[:, :2], axis=1).max() if fam != "mug" else ext[1] / 2
            tol = p.get("wall", 0.0) + 2e-4
            assert p["radius"] - 2e-4 <= r_max <= p["radius"] + tol, (fam, r_max, p["radius"])


def test_real_world_sizes():
    # A few fixed sanity anchors (metres).
    r = OBJECT_PARAM_RANGES
    assert r["cup"]["height"] == (0.08, 0.11) and r["cup"]["radius"] == (0.035, 0.045)
    assert r["cup"]["wall"] == (0.002, 0.004)
    assert r["wine_glass"]["height"] == (0.18, 0.24)
    assert r["bottle"]["height"] == (0.2, 0.32)


@pytest.mark.parametrize("fam", sorted(GEOMETRICALLY_HOLLOW))
def test_hollow_families_are_hollow(built, fam):
    for seed in SEEDS:
        p, m = built[(fam, seed)]
        top = p["height"] - p.get("lid_thickness", 0.0)
        floor = p.get("base", p.get("wall"))
        if fam == "wine_glass":
            floor += p["height"] * (1 - p["bowl_frac"])
        z = (floor + top) / 2
        assert not m.contains([[0.0, 0.0, z]])[0], (fam, seed)
        # ...while the floor itself is solid material.
        assert m.contains([[0.0, 0.0, floor / 2 if fam != "wine_glass" else floor - 0.002]])[0]


@pytest.mark.parametrize("fam", ["can", "box_object"])
def test_closed_families_are_solid(built, fam):
    for seed in SEEDS:
        p, m = built[(fam, seed)]
        assert m.contains([[0.0, 0.0, p["height"] / 2]])[0]


def test_is_hollow_flags():
    assert all(
        is_hollow(f) for f in ("cup", "mug", "tumbler", "wine_glass", "bowl", "vase", "plate")
    )
    assert not any(is_hollow(f) for f in ("bottle", "jar", "can", "box_object"))
    assert not any(is_hollow(f) for f in PRIMITIVE_FAMILIES)
    with pytest.raises(AssetError, match="did you mean 'bowl'"):
        is_hollow("bowll")


def test_mug_has_a_handle(built):
    for seed in SEEDS:
        p, m = built[("mug", seed)]
        assert m.extents[0] > 2 * p["radius"] + p["handle_reach"] * 0.9
        assert m.body_count == 2
        # The handle is a tube: a point in the middle of its loop (outside the wall) is empty.
        x = p["radius"] + p["handle_reach"] / 2
        z = 0.55 * p["height"]
        assert not m.contains([[x, 0.0, z]])[0]
        # The handle's ends stay inside the wall: the cavity just inside it is empty there.
        span = p["handle_frac"] * p["height"]
        for zz in (z - span / 2, z + span / 2):
            for dz in (-0.5, 0.0, 0.5):
                zq = zz + dz * p["handle_thickness"]
                r_in = _horizontal_hits(m, zq)[0]  # first crossing from the axis towards +x
                # ...is the inner wall, as on the handle-free -x side (not a cap in the cavity).
                assert r_in == pytest.approx(_horizontal_hits(m, zq, (-1.0, 0.0, 0.0))[0], abs=1e-4)
                pt = [r_in - 0.0003, 0.0, zq]
                assert not m.contains([pt])[0], (seed, pt)
        # ...while the handle tube itself is solid.
        assert m.contains([[p["radius"] + 0.001, 0.0, z - span / 2]])[0]


def test_jar_has_a_lid_resting_on_the_rim(built):
    for seed in SEEDS:
        p, m = built[("jar", seed)]
        bodies = sorted(m.split(only_watertight=True), key=lambda b: b.bounds[0, 2])
        assert len(bodies) == 2
        body, lid = bodies
        assert lid.bounds[0, 2] == pytest.approx(body.bounds[1, 2], abs=1e-9)
        assert lid.extents[2] == pytest.approx(p["lid_thickness"], abs=1e-9)


def _horizontal_hits(m, z, direction=(1.0, 0.0, 0.0)):
    """Sorted distances from the axis point (0, 0, z) to every surface crossing along direction."""
    d = np.asarray(direction, dtype=np.float64)
    locs, _, _ = m.ray.intersects_location([[0.0, 0.0, z]], [d], multiple_hits=True)
    return np.sort((locs - [0.0, 0.0, z]) @ d)


@pytest.mark.parametrize("fam", ["cup", "tumbler", "mug", "vase", "bottle", "jar", "wine_glass"])
def test_wall_thickness_matches_param(built, fam):
    for seed in SEEDS:
        p, m = built[(fam, seed)]
        z = 0.45 * (p["height"] - p.get("lid_thickness", 0.0))
        if fam == "wine_glass":  # the widest point of the bowl, where its wall is vertical
            z = p["height"] * (1 - p["bowl_frac"] * 0.55)
        hits = _horizontal_hits(m, z, (0.0, 1.0, 0.0) if fam == "mug" else (1.0, 0.0, 0.0))
        assert len(hits) == 2, (fam, seed, hits)
        horizontal = hits[1] - hits[0]
        # Horizontal thickness = wall / cos(slope); the walls here are within ~30 deg of vertical.
        assert p["wall"] * 0.97 <= horizontal <= p["wall"] / np.cos(np.radians(35)), (
            fam,
            horizontal,
            p["wall"],
        )


def test_plate_and_bowl_floor_thickness(built):
    for fam in ("plate", "bowl"):
        for seed in SEEDS:
            p, m = built[(fam, seed)]
            locs, _, _ = m.ray.intersects_location(
                [[0.0, 0.0, 1.0]], [[0.0, 0.0, -1.0]], multiple_hits=True
            )
            zs = np.sort(locs[:, 2])
            assert zs[0] == pytest.approx(0.0, abs=1e-9)
            assert zs[-1] == pytest.approx(p.get("base", p["wall"]), rel=1e-4)


def test_determinism():
    for fam in OBJECT_FAMILIES:
        p1 = sample_object_params(fam, np.random.default_rng(7))
        p2 = sample_object_params(fam, np.random.default_rng(7))
        assert p1 == p2
        a, b = build_mesh(fam, p1), build_mesh(fam, dict(reversed(list(p1.items()))))
        assert a.vertices.tobytes() == b.vertices.tobytes()
        assert a.faces.tobytes() == b.faces.tobytes()
    assert sample_object_params("cup", np.random.default_rng(1)) != sample_object_params(
        "cup", np.random.default_rng(2)
    )


def test_missing_params_default_to_mid_range():
    m = build_mesh("cup", {})
    lo, hi = OBJECT_PARAM_RANGES["cup"]["height"]
    assert m.extents[2] == pytest.approx((lo + hi) / 2, abs=1e-6)


def test_bad_params_and_families():
    with pytest.raises(AssetError, match="did you mean 'cup'"):
        sample_object_params("cupp", np.random.default_rng(0))
    with pytest.raises(AssetError, match="did you mean 'wine_glass'"):
        build_mesh("wineglass", {})
    with pytest.raises(AssetError, match="unknown parameter 'hieght'.*did you mean 'height'"):
        build_mesh("cup", {"hieght": 0.1})
    with pytest.raises(AssetError, match="'wall' must be > 0"):
        build_mesh("cup", {"wall": -0.001})
    with pytest.raises(HissError, match="too thick|self-intersects"):
        build_mesh("cup", {"radius": 0.04, "wall": 0.05})


# ---------------------------------------------------------------------------------------------
# Primitives


@pytest.mark.parametrize(
    "fam,params,extents",
    [
        ("box", {"sx": 0.3, "sy": 0.2, "sz": 0.1}, (0.3, 0.2, 0.1)),
        ("cylinder", {"radius": 0.1, "height": 0.4}, (0.2, 0.2, 0.4)),
        ("sphere", {"radius": 0.05}, (0.1, 0.1, 0.1)),
        ("wall", {"sx": 4.0, "sz": 2.5, "thickness": 0.1}, (4.0, 0.1, 2.5)),
        (
            "wall",
            {
                "sx": 4.0,
                "sz": 2.5,
                "thickness": 0.1,
                "window_w": 1.2,
                "window_h": 1.0,
                "window_x": 0.5,
                "window_z": 0.3,
            },
            (4.0, 0.1, 2.5),
        ),
    ],
)
def test_solid_primitives(fam, params, extents):
    m = build_mesh(fam, params)
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    np.testing.assert_allclose(m.extents, extents, atol=2e-3 if fam == "sphere" else 1e-9)
    np.testing.assert_allclose(m.bounds.mean(axis=0), 0.0, atol=1e-9)


def test_wall_window_is_a_hole():
    p = {
        "sx": 4.0,
        "sz": 2.5,
        "thickness": 0.1,
        "window_w": 1.2,
        "window_h": 1.0,
        "window_x": 0.5,
        "window_z": 0.3,
    }
    m = build_mesh("wall", p)
    assert m.euler_number == 0  # genus 1: a slab with one through-hole
    assert m.volume == pytest.approx((4.0 * 2.5 - 1.2 * 1.0) * 0.1, rel=1e-9)
    assert not m.contains([[0.5, 0.0, 0.3]])[0]  # window centre: empty
    assert m.contains([[-1.5, 0.0, 0.0]])[0]  # beside the window: solid
    with pytest.raises(AssetError, match="does not fit"):
        build_mesh("wall", {**p, "window_w": 3.5})


def test_quad_is_one_sided_up():
    m = build_mesh("quad", {"sx": 2.0, "sy": 1.0})
    assert len(m.faces) == 2 and np.allclose(m.vertices[:, 2], 0.0)
    assert np.allclose(m.face_normals, [0, 0, 1])
    assert m.area == pytest.approx(2.0)


def test_primitive_params_checked():
    with pytest.raises(AssetError, match="missing parameter.*sz"):
        build_mesh("box", {"sx": 1, "sy": 1})
    with pytest.raises(AssetError, match="unknown parameter 'radus'.*did you mean 'radius'"):
        build_mesh("sphere", {"radus": 1})
    with pytest.raises(AssetError, match="'radius' must be > 0"):
        build_mesh("cylinder", {"radius": 0, "height": 1})


def test_tube_helper_is_closed():
    from hiss_gen.assets.lathe import tube

    s = np.linspace(0, np.pi, 20)
    m = tube(np.column_stack([np.cos(s), np.zeros_like(s), np.sin(s)]) * 0.05, 0.005)
    assert m.is_watertight and m.volume > 0
    # Half-torus volume: pi r^2 * (pi R)
    assert m.volume == pytest.approx(np.pi * 0.005**2 * np.pi * 0.05, rel=0.05)
    assert isinstance(m, trimesh.Trimesh)
