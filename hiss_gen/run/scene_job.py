"""Compose + settle + sample views: one scene, as plain data."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hiss_gen.spec import Scene, StereoRig


@dataclass
class SceneTimings:
    """Wall seconds per stage of one scene."""

    compose: float = 0.0
    physics: float = 0.0
    views: float = 0.0
    kept: int = 0
    dropped: int = 0
    extra: dict = field(default_factory=dict)


def make_scene(
    recipe: str,
    seed: int,
    rig: StereoRig,
    n_views: int,
    scene_id: str | None = None,
) -> tuple[Scene, SceneTimings]:
    """Compose recipe ``recipe`` with ``seed``, settle it in MuJoCo and sample ``n_views`` views.

    One Generator seeded with ``seed`` is passed through every stage in a fixed order, so the
    same (recipe, seed, rig, n_views) gives a byte-identical scene JSON in any process.
    """
    from hiss_gen.compose import compose, sample_views
    from hiss_gen.physics import settle

    rng = np.random.default_rng(seed)
    t = SceneTimings()
    t0 = time.perf_counter()
    scene = compose(recipe, rng, rig, seed=seed, scene_id=scene_id)
    t1 = time.perf_counter()
    scene, report = settle(scene, rng)
    t2 = time.perf_counter()
    scene = sample_views(scene, rng, n_views)
    t3 = time.perf_counter()
    t.compose, t.physics, t.views = t1 - t0, t2 - t1, t3 - t2
    t.kept, t.dropped = len(scene.objects), len(scene.dropped)
    return scene, t
