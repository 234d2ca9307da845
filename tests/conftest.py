"""Shared pytest configuration."""

import os

# Mitsuba's fast variant needs libLLVM >= 16; the project finds it itself, this only keeps
# drjit's kernel cache inside the test run's home.
os.environ.setdefault("HISS_GEN_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "hiss_gen"))


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def rig64():
    """The d415 preset at 64x36 (off-centre principal point: cx 31.14, cy 18.21)."""
    from hiss_gen.sensor import get_rig

    return get_rig("d415", resolution=(64, 36))
