"""Renderers: a small :class:`Renderer` protocol and a registry by name.

``get_renderer("mitsuba")`` gives the Mitsuba 3 backend (``hiss_gen.render.mitsuba``),
``get_renderer("blender")`` the Blender Cycles one (``hiss_gen.render.blender``, optional extra).
Importing this package imports no renderer: backends load on first use.

A renderer turns ``(scene, view, passes, settings, rng, lighting)`` into the frame arrays, under
the names of :mod:`hiss_gen.format.schema`; ``lighting`` (a :class:`FrameLighting`) is drawn
once per frame by the caller (:func:`hiss_gen.render.lighting.frame_lighting`) and is an input,
never renderer state:

* ``"gt"``: ``depth`` (H, W) float32 m (planar z in the left IR camera, 0 = no surface),
  ``normal`` (H, W, 3) float32 (left IR camera frame, OpenCV axes), ``instance`` (H, W) uint16
  (ObjectInstance.id, 0 = room/furniture/background), ``cls`` (H, W) uint8 (0 background, 1 S,
  2 T, 3 D), ``rgb_gt`` (H, W, 3) uint8 (diffuse-shaded, left camera) - all at pixel centres;
* ``"color"``: ``color`` (Hc, Wc, 3) uint8 sRGB from the colour camera (true materials);
* ``"ir"``: ``ir_l``, ``ir_r`` (H, W) uint8 (projector on, room lights dimmed, fixed exposure).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from hiss_gen.errors import HissError, unknown_name
from hiss_gen.render.lighting import FrameLighting, sample_lighting  # noqa: F401
from hiss_gen.render.settings import PASSES, RenderSettings  # noqa: F401
from hiss_gen.spec import Scene, View
from hiss_gen.render.blender.backend import BlenderRenderer
from hiss_gen.render.mitsuba.backend import MitsubaRenderer


@runtime_checkable
class Renderer(Protocol):
    """A rendering backend. ``name``/``version``/``variant`` go into every frame's metadata."""

    name: str
    version: str
    variant: str

    def render(
        self,
        scene: Scene,
        view: View,
        passes: Sequence[str],
        settings: RenderSettings,
        rng: np.random.Generator,
        lighting: FrameLighting | None = None,
    ) -> dict[str, np.ndarray]:
        """Render ``passes`` (subset of :data:`PASSES`) of ``view`` under ``lighting`` (None:
        drawn from ``settings.seed``); keys as in the module doc."""
        ...

    def ir_integrator(self, settings: RenderSettings) -> str:
        """The IR glass model the IR pass runs with ``settings`` (recorded in the frame's meta)."""
        ...

    def save_blend(
        self,
        scene: Scene,
        view: View,
        settings: RenderSettings,
        lighting: FrameLighting,
        path: str | os.PathLike,
    ) -> Path:
        """Save the frame as a .blend a person can open (``--blend-out``); a backend that cannot
        raises :class:`~hiss_gen.errors.HissError` (the render config refuses ``blend_out``
        for it before any work)."""
        ...

    def release(self) -> None:
        """Free the current scene's renderer state; a worker calls it after each scene (the
        next render loads what it needs again)."""
        ...


def _mitsuba(**options) -> Renderer:
    try:
        import mitsuba  # noqa: F401
    except ImportError:
        raise HissError(
            "the 'mitsuba' renderer needs the mitsuba package: pip install 'mitsuba>=3.5'"
        ) from None

    return MitsubaRenderer(**options)


def _blender(**options) -> Renderer:
    import importlib.util

    hint = (
        "the 'blender' renderer needs Blender as a Python module (bpy 5.0, Python 3.11): "
        "pip install 'hiss-gen[blender]' (about 820 MB), or make setup-blender"
    )
    if importlib.util.find_spec("bpy") is None:
        raise HissError(hint)
    try:
        import bpy  # noqa: F401  (the wheel links X11/GL libraries a bare image may lack)
    except ImportError as e:
        raise HissError(f"{hint}; bpy is installed but cannot be imported: {e}") from None

    return BlenderRenderer(**options)


_REGISTRY: dict[str, Callable[..., Renderer]] = {"mitsuba": _mitsuba, "blender": _blender}


def register_renderer(name: str, factory: Callable[..., Renderer]) -> None:
    """Add (or replace) a backend: ``factory(**options)`` builds it on ``get_renderer(name, ...)``."""
    _REGISTRY[name] = factory


def list_renderers() -> list[str]:
    """Registered backend names (whether or not their packages are installed)."""
    return sorted(_REGISTRY)


def get_renderer(name: str, **options) -> Renderer:
    """A new renderer by name, built with the backend's keyword ``options`` (mitsuba:
    ``variant``; blender: ``device``); unknown names and missing backends raise :class:`HissError`."""
    if name not in _REGISTRY:
        raise unknown_name("renderer", name, _REGISTRY)
    return _REGISTRY[name](**options)
