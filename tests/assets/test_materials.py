"""Material presets: every YAML loads and samples inside its ranges; malformed ones teach."""

import numpy as np
import pytest

from hiss_gen.assets import (
    MITSUBA_CONDUCTORS,
    diffuse_material,
    list_presets,
    load_preset,
    sample_material,
)
from hiss_gen.assets.materials import materials_dir
from hiss_gen.errors import ConfigError
from hiss_gen.spec import Material, Texture

ALL = list_presets()


def test_enough_presets_in_every_class():
    assert len(ALL) >= 15
    t, s, d = list_presets("T"), list_presets("S"), list_presets("D")
    assert sorted(t + s + d) == ALL
    assert {
        "clear_glass",
        "thin_glass",
        "frosted_glass",
        "tinted_glass",
        "clear_plastic",
        "acrylic",
    } <= set(t)
    assert {
        "polished_steel",
        "brushed_aluminium",
        "chrome",
        "copper",
        "gold",
        "glazed_ceramic",
    } <= set(s)
    assert {
        "plastic_matte",
        "wood",
        "cardboard",
        "fabric",
        "matte_ceramic",
        "rubber",
        "diffuse_furniture",
    } <= set(d)
    with pytest.raises(ConfigError, match="material class 'X'"):
        list_presets("X")


def _in(x, rng_):
    lo, hi = rng_
    return lo - 1e-12 <= x <= hi + 1e-12


@pytest.mark.parametrize("name", ALL)
def test_preset_samples_within_ranges(name):
    p = load_preset(name)
    assert p.name == name and p.description
    rng = np.random.default_rng(0)
    for _ in range(25):
        m = sample_material(name, rng)
        assert isinstance(m, Material)
        assert (m.preset, m.cls, m.bsdf, m.thin) == (name, p.cls, p.bsdf, p.thin)
        assert _in(m.ior, p.ior) and _in(m.roughness, p.roughness) and _in(m.ir_albedo, p.ir_albedo)
        assert (
            p.albedo.contains(m.albedo)
            and p.tint.contains(m.tint)
            and p.specular.contains(m.specular)
        )
        assert m.conductor in p.conductor and m.conductor in MITSUBA_CONDUCTORS
        for c in (m.albedo, m.tint, m.specular):
            assert all(0.0 <= x <= 1.0 for x in c)
        if m.texture is not None:
            assert p.texture is not None and m.texture.color_a == m.albedo
    # Same rng seed, same material.
    assert sample_material(name, np.random.default_rng(5)) == sample_material(
        name, np.random.default_rng(5)
    )


def test_physical_sanity_of_key_presets():
    rng = np.random.default_rng(1)
    glass = sample_material("clear_glass", rng)
    assert (
        glass.cls == "T"
        and glass.bsdf == "dielectric"
        and 1.45 <= glass.ior <= 1.55
        and glass.roughness == 0
    )
    assert sample_material("thin_glass", rng).thin
    assert 0.1 <= sample_material("frosted_glass", rng).roughness <= 0.3
    assert sample_material("clear_plastic", rng).ior == pytest.approx(1.575, abs=0.02)
    assert sample_material("acrylic", rng).ior == pytest.approx(1.49, abs=0.01)
    steel = sample_material("polished_steel", rng)
    assert steel.conductor == "none" and 0.55 <= steel.specular[0] <= 0.62
    assert sample_material("copper", rng).conductor == "Cu"
    assert sample_material("gold", rng).conductor == "Au"
    assert sample_material("brushed_aluminium", rng).roughness >= 0.1
    ceramic = sample_material("glazed_ceramic", rng)
    assert ceramic.cls == "S" and ceramic.bsdf == "plastic"
    tinted = sample_material("tinted_glass", np.random.default_rng(3))
    assert max(tinted.tint) - min(tinted.tint) > 0.01  # coloured
    wood = sample_material("wood", rng)
    assert wood.texture is not None and wood.texture.kind == "wood"


def test_conductor_names_match_mitsuba_data():
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec("mitsuba")
    if spec is None:
        pytest.skip("mitsuba not installed")
    ior = Path(spec.origin).parent / "data" / "ior"
    names = {f.name.split(".")[0] for f in ior.glob("*.spd")}
    assert set(MITSUBA_CONDUCTORS) - {"none"} == names


def test_unknown_preset_suggests_closest():
    with pytest.raises(
        ConfigError, match="unknown material preset 'clear_glas'.*did you mean 'clear_glass'"
    ):
        sample_material("clear_glas", np.random.default_rng(0))


GOOD = """name: x
cls: T
bsdf: dielectric
description: test
ior: [1.5, 1.52]
"""


@pytest.mark.parametrize(
    "extra,match",
    [
        ("colour: [1, 1, 1]\n", r"field 'colour': unknown field.*allowed: albedo, bsdf"),
        ("roughnes: 0.1\n", r"field 'roughnes': unknown field \(did you mean 'roughness'\?\)"),
        ("tint: {gray: [0.9, 1]}\n", r"field 'tint.gray': unknown field \(did you mean 'grey'\?\)"),
        ("roughness: [0.3, 0.1]\n", r"field 'roughness'.*lo <= hi.*\[0.3, 0.1\]"),
        ("ior: [0.5, 1.2]\n", r"field 'ior'.*\[1, 3\]"),
        ("conductor: Cuu\n", r"did you mean 'Cu'"),
    ],
)
def test_malformed_preset_names_file_and_field(tmp_path, extra, match):
    f = tmp_path / "bad.yaml"
    body = GOOD if not extra.startswith("ior") else GOOD.replace("ior: [1.5, 1.52]\n", "")
    f.write_text(body + extra)
    with pytest.raises(ConfigError, match="bad.yaml: invalid material preset") as e:
        load_preset(f)
    import re

    assert re.search(match, str(e.value)), str(e.value)


def test_bad_class_and_bsdf(tmp_path):
    f = tmp_path / "cls.yaml"
    f.write_text(GOOD.replace("cls: T", "cls: Q"))
    with pytest.raises(
        ConfigError, match=r"cls.yaml.*field 'cls'.*unknown value 'Q'; allowed: S, T, D"
    ):
        load_preset(f)
    f.write_text(GOOD.replace("cls: T", "cls: D"))
    with pytest.raises(
        ConfigError, match=r"field.*cls.*does not fit bsdf 'dielectric'; allowed: T"
    ):
        load_preset(f)
    f.write_text(GOOD.replace("bsdf: dielectric", "bsdf: glass"))
    with pytest.raises(
        ConfigError,
        match=r"field 'bsdf'.*unknown value 'glass'.*allowed: diffuse, plastic, dielectric, conductor",
    ):
        load_preset(f)
    f.write_text(GOOD.replace("cls: T", "cls: D").replace("dielectric", "diffuse") + "thin: true\n")
    with pytest.raises(ConfigError, match=r"field 'thin': only a dielectric can be thin"):
        load_preset(f)
    f.write_text(GOOD.replace("description: test\n", ""))
    with pytest.raises(ConfigError, match=r"field 'description': required field is missing"):
        load_preset(f)
    f.write_text("- just\n- a list\n")
    with pytest.raises(ConfigError, match="must be a YAML mapping"):
        load_preset(f)
    f.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match="cls.yaml: not valid YAML"):
        load_preset(f)


def test_colour_forms(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text(
        "name: c\ncls: D\nbsdf: diffuse\ndescription: d\n"
        "albedo: [[0.1, 0.2, 0.3], [0.2, 0.3, 0.4]]\nir_albedo: 0.4\n"
    )
    p = load_preset(f)
    for _ in range(10):
        m = sample_material(str(f), np.random.default_rng(_))
        assert 0.1 <= m.albedo[0] <= 0.2 and 0.3 <= m.albedo[2] <= 0.4 and m.ir_albedo == 0.4
    assert p.albedo.rgb == ((0.1, 0.2), (0.2, 0.3), (0.3, 0.4))
    f.write_text(
        f.read_text().replace("albedo: [[0.1, 0.2, 0.3], [0.2, 0.3, 0.4]]", "albedo: {hue: [0, 1]}")
    )
    with pytest.raises(ConfigError, match="field 'albedo'.*hue, saturation and value"):
        load_preset(f)


def test_builtin_name_must_match_file():
    for f in materials_dir().glob("*.yaml"):
        assert load_preset(f).name == f.stem


def test_diffuse_material():
    m = diffuse_material(None)
    assert (m.cls, m.bsdf, m.preset, m.texture) == ("D", "diffuse", "diffuse_furniture", None)
    assert diffuse_material(None) == m  # no rng: deterministic mid-range values
    tex = Texture(kind="checker", color_a=(0.1, 0.1, 0.1), color_b=(0.9, 0.9, 0.9))
    m2 = diffuse_material(np.random.default_rng(0), albedo=(0.2, 0.3, 0.4), texture=tex)
    assert m2.albedo == (0.2, 0.3, 0.4) and m2.texture == tex
    assert (
        diffuse_material(np.random.default_rng(0), preset="painted_wall").preset == "painted_wall"
    )
    with pytest.raises(ConfigError, match="needs 'diffuse'"):
        diffuse_material(None, preset="clear_glass")
