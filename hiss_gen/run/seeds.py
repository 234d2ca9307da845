"""Seed derivation. Every random draw of a job comes from a Generator seeded by
``SeedSequence([base_seed, scene_index, ...])``, so the output does not depend on the number of
workers, the executor or the order in which jobs finish."""

from __future__ import annotations

import numpy as np

_SCENE, _VIEW, _SPLIT = 0, 1, 2


def scene_seed(base_seed: int, scene_index: int) -> int:
    """The 31-bit seed of scene ``scene_index`` (stored in the scene JSON)."""
    ss = np.random.SeedSequence([base_seed, scene_index, _SCENE])
    return int(ss.generate_state(1, np.uint32)[0] >> 1)


def view_rng(base_seed: int, scene_index: int, view_index: int) -> np.random.Generator:
    """Generator for everything random in one frame (lighting, noise, render seeds)."""
    return np.random.default_rng(
        np.random.SeedSequence([base_seed, scene_index, _VIEW, view_index])
    )


def frame_seed(base_seed: int, scene_index: int, view_index: int) -> int:
    """31-bit seed of one frame, recorded in its metadata."""
    ss = np.random.SeedSequence([base_seed, scene_index, _VIEW, view_index])
    return int(ss.generate_state(1, np.uint32)[0] >> 1)


def assign_split(base_seed: int, scene_index: int, fractions: dict[str, float]) -> str:
    """Split of a scene (whole scenes only, so no scene is in two splits), by a seeded draw that
    does not depend on how many scenes are rendered."""
    u = np.random.default_rng(np.random.SeedSequence([base_seed, scene_index, _SPLIT])).random()
    acc = 0.0
    total = sum(fractions.values())
    for name, frac in fractions.items():
        acc += frac / total
        if u < acc:
            return name
    return list(fractions)[-1]
