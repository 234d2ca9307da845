"""IR pass through glass and metal in Cycles: MNEE shadow caustics carry the projector's dots
through a clear glass cup (the same density test as the Mitsuba backend's)."""

import cv2
import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import clear_glass, count_dots, dot_pattern_png, glass_on_table_scene

pytestmark = pytest.mark.blender


def _with_pattern(rig, pattern):
    return rig.model_copy(update={"projector": rig.projector.model_copy(update={"pattern": pattern})})


@pytest.fixture(scope="module")
def glass_dots(blender, tmp_path_factory):
    """Dot densities through the cup and on the bare table, with MNEE ("hiss_ir") and without
    ("path"), at 160x90 with a coarse pattern whose dots are resolved there."""
    from hiss_gen.sensor import get_rig

    pattern = dot_pattern_png(tmp_path_factory.mktemp("pat") / "coarse.png", spacing=40, radius=7)
    rig = _with_pattern(get_rig("d415", resolution=(160, 90)), pattern)
    scene, view = glass_on_table_scene(rig, glass=clear_glass())
    out = {}
    for integ in ("hiss_ir", "path", "mnee"):
        st = RenderSettings(seed=1, ir_integrator=integ, spp_ir=16, ir_ambient=(0.0, 0.0), threads=2)
        gt = blender.render(scene, view, ["gt"], st, np.random.default_rng(0))
        lin = blender.render_ir_linear(scene, view, st, np.random.default_rng(1), blender.last_lighting)
        cup = cv2.erode((gt["instance"] == 1).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        up = (gt["normal"] @ np.array(view.cam_to_world)[:3, :3].T)[..., 2] > 0.9
        table = (gt["instance"] == 0) & up & (gt["depth"] > 0)
        out[integ] = {"glass": count_dots(lin["ir_l"], cup, table), "table": count_dots(lin["ir_l"], table, table),
                      "glass_mean": float(lin["ir_l"][cup].mean()), "table_mean": float(lin["ir_l"][table].mean())}
    return out


def test_dots_visible_through_glass(glass_dots):
    d = glass_dots["hiss_ir"]
    print("mnee", d, "plain", glass_dots["path"])
    assert d["table"] > 0.02  # the table shows the pattern
    assert d["glass"] >= 0.5 * d["table"]


def test_without_mnee_glass_shadows_the_dots(glass_dots):
    """The failure MNEE fixes: a plain path tracer shows no dots behind the glass."""
    p, h = glass_dots["path"], glass_dots["hiss_ir"]
    assert abs(p["table"] - h["table"]) < 0.15 * h["table"]
    assert p["glass"] < 0.15 * p["table"]
