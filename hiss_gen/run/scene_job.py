"""Compose + settle + sample views: one scene, as plain data."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hiss_gen.spec import Scene, StereoRig, ViewDistribution, ViewOverrides
from hiss_gen.compose import compose, load_recipe, sample_views
from hiss_gen.physics import settle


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
    recipe,
    seed: int,
    rig: StereoRig,
    n_views: int,
    scene_id: str | None = None,
    views: ViewDistribution | None = None,
    view_override: ViewOverrides | None = None,
    objects_from: str | None = None,
) -> tuple[Scene, SceneTimings]:
    """Compose recipe ``recipe`` (a name, YAML path or Recipe) with ``seed``, settle it in MuJoCo
    and sample ``n_views`` views
    from the camera distribution ``views`` (default: the recipe's, with ``view_override``, the
    ``--view-*`` options, applied; see :meth:`hiss_gen.compose.Recipe.view_distribution`).

    One Generator seeded with ``seed`` is passed through every stage in a fixed order, so the
    same (recipe, seed, rig, n_views, distribution) gives a byte-identical scene JSON in any
    process. ``objects_from``: a library folder replacing the recipe's ``objects_from``.
    """

    r = recipe if not isinstance(recipe, (str, Path)) else load_recipe(recipe)  # a Recipe too
    if objects_from is not None:  # --objects-from: replaces the recipe's objects_from
        r = r.model_copy(update={"objects_from": str(Path(objects_from).resolve())})
    if views is None:
        views = r.view_distribution(view_override)
    rng = np.random.default_rng(seed)
    t = SceneTimings()
    t0 = time.perf_counter()
    scene = compose(r, rng, rig, seed=seed, scene_id=scene_id)
    t1 = time.perf_counter()
    scene, report = settle(scene, rng)
    t2 = time.perf_counter()
    scene = sample_views(scene, rng, n_views, views)
    t3 = time.perf_counter()
    t.compose, t.physics, t.views = t1 - t0, t2 - t1, t3 - t2
    t.kept, t.dropped = len(scene.objects), len(scene.dropped)
    return scene, t
