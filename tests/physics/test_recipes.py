"""Every recipe composes and settles: kept objects rest on a support (true meshes), no pair
interpenetrates, drops are recorded."""

from __future__ import annotations

import numpy as np
import pytest

compose_mod = pytest.importorskip("hiss_gen.compose")
from hiss_gen.physics import SettleConfig, penetration_depths, resting_check, settle  # noqa: E402


def _rig():
    from hiss_gen.sensor.cameras import get_rig

    return get_rig("d415")


def _check(recipe: str, seed: int, cache: str) -> None:
    scene = compose_mod.compose(recipe, np.random.default_rng(seed), _rig(), seed)
    out, report = settle(scene, np.random.default_rng(seed), SettleConfig(cache_dir=cache))
    assert out.settled
    assert {o.name for o in out.objects} | {d.name for d in report.dropped} == {
        o.name for o in scene.objects
    }
    assert len(out.dropped) == len(scene.dropped) + len(report.dropped)
    assert len(out.objects) >= 1
    supports = {s.name for s in out.supports}
    for o in out.objects:
        assert o.support in supports
    for name, gap in resting_check(out).items():
        assert -0.0005 <= gap <= 0.002, (recipe, seed, name, gap)
    for name, (lin, ang) in report.speeds.items():
        assert lin <= 0.01 and ang <= 0.2, (recipe, seed, name, lin, ang)
    pen = penetration_depths(out)
    assert max(pen.values(), default=0.0) < 0.001, (recipe, seed, pen)


def test_one_recipe_composes_and_settles(physics_cache):
    _check("kitchen", 0, physics_cache)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("recipe", compose_mod.list_recipes())
def test_every_recipe_composes_and_settles(recipe, seed, physics_cache):
    _check(recipe, seed, physics_cache)
