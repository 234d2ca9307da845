"""Fixtures for the physics tests; the hand-built scenes live in :mod:`hiss_gen.physics.demo`."""

from __future__ import annotations

import numpy as np
import pytest

from hiss_gen.physics.demo import make_scene, tabletop_objects


@pytest.fixture(scope="session")
def physics_cache(tmp_path_factory):
    """A private collision cache folder for the session (tests never touch the user's)."""
    return str(tmp_path_factory.mktemp("collision_cache"))


@pytest.fixture(scope="session")
def tabletop_settled(physics_cache):
    """(input scene, settled scene, report) of :func:`tabletop_objects`, settled once."""
    from hiss_gen.physics import SettleConfig, settle

    scene = make_scene(tabletop_objects())
    out, report = settle(scene, np.random.default_rng(0), SettleConfig(cache_dir=physics_cache))
    return scene, out, report
