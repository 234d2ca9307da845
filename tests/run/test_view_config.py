"""The camera distribution in a render run's config: CLI < recipe < default precedence, and the
frame hash (a resume with other views is refused; the 'room' profile keeps earlier hashes)."""

import argparse

import pytest

from hiss_gen.errors import ConfigError
from hiss_gen.cli.render_args import add_render_args, render_config_from_args
from hiss_gen.run.render import RenderJobConfig
from hiss_gen.spec import VIEW_PROFILES


def _args(*argv):
    p = argparse.ArgumentParser()
    add_render_args(p)
    return p.parse_args(["--scenes", "1", "--out", "o", *argv])


def _recipe(tmp_path, views: str | None):
    text = (
        "slug: test_room\nroom:\n  size: [[3, 4], [3, 4], [2.5, 2.7]]\nfurniture:\n"
        "  - kind: table\n"
    )
    p = tmp_path / "r.yaml"
    p.write_text(text + (f"views: {views}\n" if views else ""))
    return str(p)


def test_default_views_enter_the_hash_room_keeps_the_old_one():
    tab = RenderJobConfig(recipes=["office"])
    assert tab.hashed_fields()["views"] == VIEW_PROFILES["tabletop"].model_dump(mode="json")
    room = RenderJobConfig(recipes=["office"], view_profile="room")
    assert "views" not in room.hashed_fields()  # the views of releases before profiles
    other = RenderJobConfig(recipes=["office"], view_distance=(0.6, 0.8))
    assert len({tab.frame_hash(), room.frame_hash(), other.frame_hash()}) == 3
    # a job's config dict (what workers rebuild) gives the same hash
    assert RenderJobConfig(**other.model_dump(mode="json")).frame_hash() == other.frame_hash()


def test_cli_overrides_recipe_overrides_default(tmp_path):
    r = _recipe(tmp_path, "{profile: room, distance: [0.3, 0.6]}")
    cfg = render_config_from_args(_args("--recipes", f"office,{r}"))
    d = cfg.view_distributions()
    assert d["office"] == VIEW_PROFILES["tabletop"]
    assert d[r].distance == (0.3, 0.6) and d[r].elevation_deg == (25.0, 85.0)
    # recipes differ: the hash holds one distribution per recipe
    assert set(cfg.hashed_fields()["views"]) == {"office", r}
    cfg = render_config_from_args(_args("--recipes", f"office,{r}", "--view-elevation", "40,60"))
    d = cfg.view_distributions()
    assert d[r].distance == (0.3, 0.6) and d[r].elevation_deg == (40.0, 60.0)
    assert d["office"].distance == (0.5, 0.95) and d["office"].elevation_deg == (40.0, 60.0)
    cfg = render_config_from_args(
        _args("--recipes", f"office,{r}", "--view-profile", "room", "--view-distance", "0.35,1.0")
    )
    d = cfg.view_distributions()
    assert d[r] == d["office"] == VIEW_PROFILES["room"].model_copy(update={"distance": (0.35, 1.0)})
    assert cfg.hashed_fields()["views"]["distance"] == [0.35, 1.0]  # one for all


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--view-distance", "0.05,0.5"], "(0.1, 10) m"),
        (["--view-distance", "12,13"], "(0.1, 10) m"),
        (["--view-distance", "1.0,0.5"], "min > max"),
        (["--view-distance", "abc"], "two numbers"),
        (["--view-distance", "0.5"], "two numbers"),
        (["--view-elevation=-5,30"], "[0, 90]"),
        (["--view-profile", "rooms"], "did you mean 'room'"),
    ],
)
def test_bad_view_options_name_the_option(argv, needle):
    with pytest.raises(ConfigError) as e:
        render_config_from_args(_args(*argv))
    msg = str(e.value)
    assert msg.startswith(argv[0].split("=")[0]) and needle in msg and "allowed:" in msg
