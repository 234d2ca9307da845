"""Fixtures for the renderer tests: tiny rigs and one shared Mitsuba renderer (its mesh cache and
Dr.Jit's kernel cache make the tiny renders fast after the first)."""

import pytest

pytest.importorskip("mitsuba")


@pytest.fixture(scope="session")
def renderer():
    from hiss_gen.render import get_renderer

    return get_renderer("mitsuba")


@pytest.fixture(scope="session")
def settings():
    from hiss_gen.render import RenderSettings

    return RenderSettings(seed=3, spp_rgb=4, spp_ir=16, threads=2)
