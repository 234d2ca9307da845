"""Fixtures for the Blender backend tests. Without the optional ``bpy`` wheel (or where it is
installed but cannot be imported) every test here is collected and skipped, with the reason in
the summary (``make setup-blender`` installs it; CI does)."""

from pathlib import Path

import pytest

try:
    import bpy  # noqa: F401

    BPY_MISSING = None
except ImportError as e:  # absent, or its X11/GL libraries are
    BPY_MISSING = (
        f"bpy (Blender as a module, the optional 'blender' extra) cannot be imported ({e}): "
        "the Blender backend is NOT tested; run 'make setup-blender'"
    )

_HERE = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config, items):
    # skip by marking (not a module-level skip, which fails a run given this folder alone)
    if BPY_MISSING is None:
        return
    for item in items:
        if _HERE in Path(str(item.fspath)).resolve().parents:
            item.add_marker(pytest.mark.skip(reason=BPY_MISSING))


@pytest.fixture(scope="session")
def blender():
    from hiss_gen.render import get_renderer

    return get_renderer("blender")


@pytest.fixture(scope="session")
def mitsuba():
    from hiss_gen.render import get_renderer

    return get_renderer("mitsuba")
