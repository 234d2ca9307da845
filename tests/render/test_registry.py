"""Renderer registry and protocol."""

import pytest

from hiss_gen.errors import HissError
from hiss_gen.render import Renderer, get_renderer, list_renderers


def test_list_and_unknown():
    assert {"mitsuba", "blender"} <= set(list_renderers())
    with pytest.raises(HissError, match="did you mean 'mitsuba'"):
        get_renderer("mitsba")


def test_blender_without_bpy_is_an_install_hint(monkeypatch):
    """Without the optional extra, asking for Blender says how to install it."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "bpy" else real(name, *a)
    )
    with pytest.raises(HissError, match=r"blender.*pip install 'hiss-gen\[blender\]'"):
        get_renderer("blender")


def test_import_never_loads_bpy():
    """``import hiss_gen`` and the Mitsuba path never import Blender (a fresh interpreter)."""
    import subprocess
    import sys

    code = (
        "import sys, hiss_gen, hiss_gen.render, hiss_gen.render.blender, hiss_gen.run.render; "
        "from hiss_gen.render import get_renderer; get_renderer('mitsuba'); "
        "assert sys.modules.get('bpy') is None, 'bpy imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_mitsuba_satisfies_protocol(renderer):
    assert isinstance(renderer, Renderer)
    assert renderer.name == "mitsuba"
    assert renderer.version.count(".") >= 1
    assert renderer.variant in ("llvm_ad_rgb", "scalar_rgb")
