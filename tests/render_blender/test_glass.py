"""IR pass through glass in Cycles: the projector's dots show through a clear glass cup (the same
density test as the Mitsuba backend's), and not without the glass model."""

import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import (
    clear_glass,
    dot_pattern_png,
    glass_dot_stats,
    glass_on_table_scene,
    ideal_rig,
)

pytestmark = pytest.mark.blender


def _with_pattern(rig, pattern):
    return rig.model_copy(
        update={"projector": rig.projector.model_copy(update={"pattern": pattern})}
    )


@pytest.fixture(scope="module")
def glass_dots(blender, tmp_path_factory):
    """Dot densities through the cup and on the bare table with each IR glass model (Fresnel
    straight-through shadow rays "hiss_ir", MNEE, plain "path"), at 160x90 with a coarse pattern
    whose dots are resolved there."""

    pattern = dot_pattern_png(tmp_path_factory.mktemp("pat") / "coarse.png", spacing=40, radius=7)
    rig = _with_pattern(ideal_rig("d415", resolution=(160, 90)), pattern)
    scene, view = glass_on_table_scene(rig, glass=clear_glass())
    out = {}
    for integ in ("hiss_ir", "path", "mnee"):
        st = RenderSettings(
            seed=1, ir_integrator=integ, spp_ir=16, ir_ambient=(0.0, 0.0), threads=2
        )
        d = glass_dot_stats(blender, scene, view, st)
        out[integ] = {
            "glass": d["dots_glass"],
            "table": d["dots_table"],
            "glass_mean": d["mean_glass"],
        }
    return out


def test_dots_visible_through_glass(glass_dots):
    d = glass_dots["hiss_ir"]
    print(glass_dots)
    assert d["table"] > 0.02  # the table shows the pattern
    assert d["glass"] >= 0.5 * d["table"]


def test_plain_path_tracer_shows_no_dots_through_glass(glass_dots):
    """The failure the glass models fix: a plain path tracer shows no dots behind the glass."""
    p, h = glass_dots["path"], glass_dots["hiss_ir"]
    assert abs(p["table"] - h["table"]) < 0.15 * h["table"]
    assert p["glass"] < 0.15 * p["table"]
    assert glass_dots["mnee"]["glass_mean"] > p["glass_mean"]  # MNEE lets some light through


def test_mnee_refracts_dots_through_solid_glass(blender, tmp_path):
    """Cycles' shadow caustics are on for ``mnee``: behind a solid glass sphere (2 interfaces)
    the IR is several times the plain path tracer's."""
    from hiss_gen.render.testscenes import glass_sphere_on_table_scene

    pattern = dot_pattern_png(tmp_path / "coarse.png", spacing=40, radius=7)
    rig = _with_pattern(ideal_rig("d415", resolution=(160, 90)), pattern)
    scene, view = glass_sphere_on_table_scene(rig)
    mean = {
        integ: glass_dot_stats(
            blender,
            scene,
            view,
            RenderSettings(
                seed=1, ir_integrator=integ, spp_ir=16, ir_ambient=(0.0, 0.0), threads=2
            ),
        )["mean_glass"]
        for integ in ("mnee", "path")
    }
    assert mean["mnee"] > 3 * mean["path"], mean
