"""Renderer registry and protocol."""

import pytest

from hiss_gen.errors import HissError
from hiss_gen.render import Renderer, get_renderer, list_renderers


def test_list_and_unknown():
    assert {"mitsuba", "blender"} <= set(list_renderers())
    with pytest.raises(HissError, match="did you mean 'mitsuba'"):
        get_renderer("mitsba")


def test_blender_is_a_clear_error():
    with pytest.raises(HissError, match="blender.*(pip install|not implemented)"):
        get_renderer("blender")


def test_mitsuba_satisfies_protocol(renderer):
    assert isinstance(renderer, Renderer)
    assert renderer.name == "mitsuba"
    assert renderer.version.count(".") >= 1
    assert renderer.variant in ("llvm_ad_rgb", "scalar_rgb")
