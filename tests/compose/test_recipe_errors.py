"""Malformed recipes fail with ConfigErrors that name the file, the field and the fix."""

import textwrap

import pytest

from hiss_gen.compose import load_recipe, recipe_from_dict
from hiss_gen.errors import ConfigError

GOOD = """\
slug: test_room
room:
  size: [[3, 4], [3, 4], [2.5, 2.7]]
furniture:
  - kind: table
objects:
  count: [4, 6]
"""


def _write(tmp_path, text, name="r.yaml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _error(tmp_path, text) -> str:
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_recipe(str(p))
    msg = str(e.value)
    assert str(p) in msg  # always names the file
    return msg


def test_good_recipe_loads(tmp_path):
    r = load_recipe(str(_write(tmp_path, GOOD)))
    assert r.name == "r" and r.slug == "test_room" and r.furniture[0].kind == "table"
    assert r.objects.count == (4, 6)
    assert r.file == (tmp_path / "r.yaml").resolve()


def test_unknown_field_names_field_and_closest(tmp_path):
    msg = _error(tmp_path, GOOD.replace("  size:", "  sise: [1, 2]\n  size:"))
    assert "room.sise" in msg and "did you mean 'size'" in msg and "windows" in msg


def test_unknown_field_in_list_item(tmp_path):
    msg = _error(tmp_path, GOOD.replace("  - kind: table", "  - kind: table\n    cuont: 2"))
    assert "furniture[0].cuont" in msg and "did you mean 'count'" in msg


def test_range_lo_above_hi(tmp_path):
    msg = _error(
        tmp_path,
        GOOD.replace("  - kind: table", "  - kind: table\n    size: [[1.2, 0.8], 0.7, 0.75]"),
    )
    assert "furniture[0].size[0]" in msg and "lo > hi" in msg and "[1.2, 0.8]" in msg


def test_unknown_furniture_kind(tmp_path):
    msg = _error(tmp_path, GOOD.replace("kind: table", "kind: tabel"))
    assert "furniture[0].kind" in msg and "'tabel'" in msg and "did you mean 'table'" in msg
    assert "workbench" in msg  # allowed values listed


def test_unknown_material_preset_with_closest(tmp_path):
    msg = _error(tmp_path, GOOD + "  materials:\n    T: {clear_glas: 1}\n")
    assert "objects.materials.T" in msg and "'clear_glas'" in msg
    assert "did you mean 'clear_glass'" in msg and "thin_glass" in msg


def test_material_preset_of_wrong_class(tmp_path):
    msg = _error(tmp_path, GOOD + "  materials:\n    S: [clear_glass]\n")
    assert "objects.materials.S" in msg and "not of class S" in msg


def test_unknown_family_and_finish_preset(tmp_path):
    msg = _error(tmp_path, GOOD + "  families: [cup, mugg]\n")
    assert "objects.families" in msg and "did you mean 'mug'" in msg
    msg = _error(
        tmp_path, GOOD.replace("  - kind: table", "  - kind: table\n    finish: {presets: [wod]}")
    )
    assert "furniture[0].finish.presets" in msg and "did you mean 'wood'" in msg


def test_forbidden_words_in_slug_and_names(tmp_path):
    msg = _error(tmp_path, GOOD.replace("slug: test_room", "slug: bedroom"))
    assert "slug" in msg and "bed" in msg
    msg = _error(tmp_path, GOOD.replace("  - kind: table", "  - kind: table\n    name: glass_top"))
    assert "furniture[0].name" in msg


def test_near_must_name_an_earlier_line(tmp_path):
    text = GOOD.replace("  - kind: table", "  - kind: table\n  - kind: chair\n    near: tabel")
    msg = _error(tmp_path, text)
    assert "furniture[1].near" in msg and "did you mean 'table'" in msg


def test_room_and_external_mesh_exclusive(tmp_path):
    msg = _error(tmp_path, GOOD + "external_mesh: x.glb\n")
    assert "exactly one of 'room'" in msg


def test_not_a_mapping_and_bad_yaml(tmp_path):
    assert "mapping" in _error(tmp_path, "- a\n- b\n")
    assert "not valid YAML" in _error(tmp_path, "slug: [unclosed\n")


def test_unknown_recipe_name_suggests_closest():
    with pytest.raises(ConfigError) as e:
        load_recipe("kichen")
    msg = str(e.value)
    assert "unknown recipe 'kichen'" in msg and "did you mean 'kitchen'" in msg
    assert "living_room" in msg


def test_missing_recipe_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_recipe(str(tmp_path / "nope.yaml"))


def test_recipe_from_dict_names_its_source():
    with pytest.raises(ConfigError, match=r"<mine>: invalid recipe: field 'room.size"):
        recipe_from_dict(
            {"slug": "x", "room": {"size": [1, 2]}, "furniture": [{"kind": "table"}]},
            source="<mine>",
        )


def test_views_field_profile_or_fields(tmp_path):
    from hiss_gen.spec import VIEW_PROFILES

    assert load_recipe(str(_write(tmp_path, GOOD))).view_distribution() == VIEW_PROFILES["tabletop"]
    r = load_recipe(str(_write(tmp_path, GOOD + "views: room\n")))
    assert r.view_distribution() == VIEW_PROFILES["room"]
    r = load_recipe(
        str(
            _write(
                tmp_path,
                GOOD + "views:\n  profile: room\n  distance: [0.3, 0.6]\n  target_jitter: 0.02\n",
            )
        )
    )
    d = r.view_distribution()
    assert d.distance == (0.3, 0.6) and d.elevation_deg == (25.0, 85.0) and d.target_jitter == 0.02
    r = load_recipe(str(_write(tmp_path, GOOD + "views:\n  elevation_deg: [60, 90]\n")))
    assert r.view_distribution().distance == (0.5, 0.95)  # the default profile's
    assert r.view_distribution().elevation_deg == (60.0, 90.0)


@pytest.mark.parametrize(
    "views, needles",
    [
        (
            "views: tabeltop",
            ["views.profile", "did you mean 'tabletop'", "allowed: room, tabletop"],
        ),
        ("views:\n  distance: [0.05, 0.5]", ["views.distance", "(0.1, 10) m"]),
        ("views:\n  distance: [12, 13]", ["views.distance", "(0.1, 10) m"]),
        ("views:\n  distance: [1.0, 0.5]", ["views.distance", "min > max"]),
        ("views:\n  distance: abc", ["views.distance", "two numbers"]),
        ("views:\n  elevation_deg: [30, 95]", ["views.elevation_deg", "[0, 90] degrees"]),
        (
            "views:\n  distnce: [0.5, 1]",
            ["views.distnce", "did you mean 'distance'", "elevation_deg"],
        ),
        ("views: 3", ["views", "profile name (room, tabletop)"]),
    ],
)
def test_views_field_errors(tmp_path, views, needles):
    msg = _error(tmp_path, GOOD + views + "\n")
    for n in needles:
        assert n in msg, msg
