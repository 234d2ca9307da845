"""Fixtures for the renderer tests: tiny rigs and one shared Mitsuba renderer (its mesh cache and
Dr.Jit's kernel cache make the tiny renders fast after the first)."""

import pytest

pytest.importorskip("mitsuba")


@pytest.fixture(scope="session")
def rig64():
    """The d415 preset at 64x36 (off-centre principal point: cx 31.14, cy 18.21)."""
    from hiss_gen.sensor import get_rig

    return get_rig("d415", resolution=(64, 36))


@pytest.fixture(scope="session")
def renderer():
    from hiss_gen.render import get_renderer

    return get_renderer("mitsuba")


@pytest.fixture(scope="session")
def settings():
    from hiss_gen.render import RenderSettings

    return RenderSettings(seed=3, spp_rgb=4, spp_ir=16, threads=2)
