"""Blender draws multi-material objects part by part, like Mitsuba: the same ids and classes."""

import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import ideal_rig

pytestmark = pytest.mark.blender


def test_parts_masks_match_mitsuba(blender, mitsuba):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "render"))
    from test_object_parts import _expected, parts_scene

    rig = ideal_rig("d415", resolution=(96, 54))
    scene, view, objs = parts_scene(rig)
    st = RenderSettings(seed=0, threads=2)
    b = blender.render(scene, view, ["gt"], st, np.random.default_rng(0))
    m = mitsuba.render(scene, view, ["gt"], st, np.random.default_rng(0))
    want = _expected(objs)
    ids = set(np.unique(b["instance"]).tolist()) - {0}
    assert {1, 2, 3, 5} <= ids <= set(want)
    for i in ids:
        assert set(np.unique(b["cls"][b["instance"] == i]).tolist()) == {want[i]}, i
    obj = (b["instance"] > 0) | (m["instance"] > 0)
    assert np.mean((b["instance"] == m["instance"])[obj]) > 0.97
