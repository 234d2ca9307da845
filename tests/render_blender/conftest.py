"""Fixtures for the Blender backend tests: skipped, with the reason printed in the summary, when
the optional ``bpy`` wheel is absent (``make setup-blender`` installs it; CI does)."""

import importlib.util

import pytest

if importlib.util.find_spec("bpy") is None:
    pytest.skip("bpy (Blender as a module, the optional 'blender' extra) is not installed: "
                "the Blender backend is NOT tested; run 'make setup-blender'", allow_module_level=True)


@pytest.fixture(scope="session")
def rig64():
    """The d415 preset at 64x36 (off-centre principal point: cx 31.14, cy 18.21)."""
    from hiss_gen.sensor import get_rig

    return get_rig("d415", resolution=(64, 36))


@pytest.fixture(scope="session")
def blender():
    from hiss_gen.render import get_renderer

    return get_renderer("blender")


@pytest.fixture(scope="session")
def mitsuba():
    from hiss_gen.render import get_renderer

    return get_renderer("mitsuba")
