"""The household families (foil, cutlery, PET bottle, food clamshell, pot, glass with liquid):
watertight parts with real thickness, real-world sizes, and the part structure the mask uses."""

import numpy as np
import pytest

from hiss_gen.assets import (
    FAMILY_PARTS,
    OBJECT_FAMILIES,
    build_mesh,
    build_parts,
    is_hollow,
    sample_object_params,
)
from hiss_gen.assets.household import (
    HOUSEHOLD_RANGES,
    LABEL_GAP,
    LIQUID_GAP,
    grid_slab,
    sample_liquid,
)
from hiss_gen.errors import AssetError

NEW = tuple(HOUSEHOLD_RANGES)
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def built():
    out = {}
    for fam in NEW:
        for seed in SEEDS:
            p = sample_object_params(fam, np.random.default_rng(seed))
            out[(fam, seed)] = (p, build_parts(fam, p), build_mesh(fam, p))
    return out


def test_new_families_are_registered():
    assert set(NEW) <= set(OBJECT_FAMILIES)
    assert set(NEW) == {
        "foil",
        "knife",
        "fork",
        "spoon",
        "pet_bottle",
        "food_container",
        "pot",
        "glass_liquid",
    }


@pytest.mark.parametrize("fam", NEW)
def test_every_part_is_a_watertight_solid_on_the_floor(built, fam):
    for seed in SEEDS:
        p, parts, whole = built[(fam, seed)]
        assert tuple(parts) == FAMILY_PARTS.get(fam, (fam,))
        for name, m in parts.items():
            assert m.is_watertight and m.is_winding_consistent and m.volume > 0, (fam, seed, name)
        assert whole.is_watertight and abs(whole.bounds[0, 2]) < 1e-12
        assert min(m.bounds[0, 2] for m in parts.values()) == pytest.approx(0.0, abs=1e-12)
        # The whole mesh is the parts side by side, in the same frame.
        assert len(whole.faces) == sum(len(m.faces) for m in parts.values())
        np.testing.assert_allclose(
            whole.bounds,
            np.array(
                [
                    [min(m.bounds[0, k] for m in parts.values()) for k in range(3)],
                    [max(m.bounds[1, k] for m in parts.values()) for k in range(3)],
                ]
            ),
            atol=1e-12,
        )


@pytest.mark.parametrize("fam", ["foil", "knife", "fork", "spoon"])
def test_thin_things_lie_flat_with_their_length_and_thickness(built, fam):
    for seed in SEEDS:
        p, _, m = built[(fam, seed)]
        ext = m.extents
        if fam == "foil":
            assert ext[0] <= p["sx"] + 1e-9 and ext[1] <= p["sy"] + 1e-9
            assert ext[2] == pytest.approx(p["crumple"] + p["thickness"], rel=1e-6)
        else:
            assert ext[0] == pytest.approx(p["length"], rel=1e-6)
            width = max(
                p.get("blade_width", p.get("head_width", p.get("bowl_width"))), p["handle_width"]
            )
            assert 0.8 * width <= ext[1] <= width + 1e-9
            assert ext[2] < 0.025  # a piece of cutlery lying on a table
        # Real thickness: a vertical ray through the middle of the sheet crosses it twice, the
        # thickness apart.
        c = m.bounds.mean(axis=0)
        locs, _, _ = m.ray.intersects_location(
            [[c[0] - 0.3 * ext[0] * (fam != "foil"), c[1], 1.0]], [[0, 0, -1.0]], multiple_hits=True
        )
        zs = np.sort(locs[:, 2])
        assert len(zs) == 2 and zs[1] - zs[0] == pytest.approx(p["thickness"], rel=1e-3), (
            fam,
            seed,
            zs,
        )


def test_fork_has_four_tines(built):
    p, _, m = built[("fork", 0)]
    x = m.bounds[1, 0] - 0.01  # across the tines near their tips
    z = float(m.vertices[m.vertices[:, 0] > x - 0.002, 2].mean())
    locs, _, _ = m.ray.intersects_location([[x, -0.05, z]], [[0, 1.0, 0]], multiple_hits=True)
    assert len(locs) == 8  # in and out of each of 4 tines


def test_pet_bottle_parts(built):
    for seed in SEEDS:
        p, parts, m = built[("pet_bottle", seed)]
        body, label, cap = parts["body"], parts["label"], parts["cap"]
        assert m.extents[2] == pytest.approx(p["height"], abs=1e-6)
        assert cap.bounds[1, 2] == pytest.approx(p["height"], abs=1e-6)
        assert cap.extents[2] == pytest.approx(p["cap_height"], abs=1e-6)
        # The cap encloses the neck's mouth (the body's top is inside the cap).
        assert body.bounds[1, 2] < cap.bounds[1, 2] and body.bounds[1, 2] > cap.bounds[0, 2]
        # The label band stands LABEL_GAP off the wall and never touches it.
        r_label = np.linalg.norm(label.vertices[:, :2], axis=1).min()
        assert r_label >= p["radius"] + 0.9 * LABEL_GAP
        assert not body.contains(label.vertices).any()
        # A thin PET wall: the body is hollow at mid-height.
        assert not body.contains([[0, 0, 0.4 * p["height"]]])[0]


@pytest.mark.slow
def test_glass_liquid_inset_and_fill(built):
    for seed in SEEDS:
        p, parts, _ = built[("glass_liquid", seed)]
        glass, liquid = parts["glass"], parts["liquid"]
        # The liquid never touches the glass: every liquid vertex is outside the glass, about
        # LIQUID_GAP from its nearest glass surface or more.
        assert not glass.contains(liquid.vertices).any()
        from trimesh.proximity import closest_point

        _, d, _ = closest_point(glass, liquid.vertices[::7])
        assert d.min() >= 0.8 * LIQUID_GAP, d.min()
        assert liquid.bounds[0, 2] == pytest.approx(p["base"] + LIQUID_GAP, abs=2e-5)
        fill = p["base"] + p["fill_frac"] * (p["height"] - p["base"])
        assert liquid.bounds[1, 2] == pytest.approx(fill - LIQUID_GAP, abs=2e-5)
        assert liquid.volume > 0.5 * np.pi * (p["radius"] * p["base_ratio"] - p["wall"]) ** 2 * (
            fill - p["base"]
        )


def test_food_container_is_a_closed_thin_shell(built):
    for seed in SEEDS:
        p, _, m = built[("food_container", seed)]
        np.testing.assert_allclose(m.extents, [p["sx"], p["sy"], p["height"]], rtol=0.01)
        assert not m.contains([[0, 0, p["height"] / 2]])[0]  # the cavity
        locs, _, _ = m.ray.intersects_location([[0, 0, 1.0]], [[0, 0, -1.0]], multiple_hits=True)
        zs = np.sort(locs[:, 2])
        assert len(zs) == 4  # lid in/out, floor in/out
        assert zs[1] - zs[0] == pytest.approx(p["wall"], rel=0.02)


def test_pot_handle_sticks_out(built):
    for seed in SEEDS:
        p, _, m = built[("pot", seed)]
        assert m.body_count == 2
        assert m.bounds[1, 0] > p["radius"] + 0.9 * p["handle_length"] * np.cos(p["handle_rise"])
        assert m.extents[2] == pytest.approx(p["height"], abs=1e-6) or m.bounds[1, 2] > p["height"]
        assert not m.contains([[0, 0, p["height"] / 2]])[0]


def test_hollow_flags_and_parts_errors():
    assert is_hollow("pot") and is_hollow("glass_liquid")
    assert not any(
        is_hollow(f) for f in ("foil", "knife", "fork", "spoon", "pet_bottle", "food_container")
    )
    with pytest.raises(AssetError, match="did you mean 'label'"):
        build_mesh("pet_bottle/lable", {})
    with pytest.raises(AssetError, match="did you mean 'foil'"):
        build_mesh("foill", {})


def test_deterministic_and_seeded():
    p = sample_object_params("foil", np.random.default_rng(3))
    a, b = build_mesh("foil", p), build_mesh("foil", dict(p))
    assert a.vertices.tobytes() == b.vertices.tobytes()
    c = build_mesh("foil", {**p, "shape_seed": p["shape_seed"] + 1})
    assert c.vertices.tobytes() != a.vertices.tobytes()


def test_liquid_material_is_a_dielectric():
    m = sample_liquid(np.random.default_rng(0))
    assert m.cls == "T" and m.bsdf == "dielectric" and 1.33 <= m.ior <= 1.36
    assert m.preset.startswith("liquid_")


def test_grid_slab_with_a_hole_is_closed():
    x, y = np.meshgrid(np.linspace(0, 0.1, 6), np.linspace(0, 0.05, 4), indexing="ij")
    keep = np.ones((5, 3), bool)
    keep[2, 1] = False  # a hole in the middle
    m = grid_slab(x, y, np.zeros_like(x), 0.002, keep)
    assert m.is_watertight and m.volume == pytest.approx(0.1 * 0.05 * 0.002 * 14 / 15, rel=1e-9)
