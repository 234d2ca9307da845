"""The options of ``hiss-gen render`` and those ``hiss-gen scene`` shares with it,
generated from :class:`hiss_gen.run.render.RenderJobConfig` (what to render) and
:class:`hiss_gen.run.dataset_run.RunOptions` (how to run) by :mod:`hiss_gen.options`, so
each option's name, default, help and check exist once, in the config models."""

from __future__ import annotations

import argparse

from hiss_gen.options import add_options, build, options_given
from hiss_gen.run.dataset_run import RunOptions
from hiss_gen.run.render import RenderJobConfig

#: RenderJobConfig fields that are the camera-distribution options (``--view-*``)
VIEW_FIELDS = ("view_profile", "view_distance", "view_elevation")
#: the options ``hiss-gen scene`` shares with ``render``: the render config's fields, so that
#: their defaults, bounds and messages are one definition (``--views`` is the scene's own count)
SCENE_FIELDS = ("camera", "resolution", "seed", "objects_from") + VIEW_FIELDS


#: where a scene differs from a render job: one scene's seed, and the rig's own resolution when
#: none is given (a scene is geometry and views; rendering it resamples the rig anyway)
_SCENE_HELP = {
    "resolution": "WxH of the IR/depth images: 640x360 | 1280x720 | WxH (default: the rig's own)",
    "seed": "scene seed: composition, physics and views derive from it (default: 0)",
}


def add_scene_args(p: argparse.ArgumentParser) -> None:
    """Add the ``SCENE_FIELDS`` options (``--camera``, ``--resolution``, ``--seed``,
    ``--objects-from``, ``--view-*``) from the render config."""
    add_options(p, RenderJobConfig, only=SCENE_FIELDS)
    for action in p._actions:
        if action.dest in _SCENE_HELP:
            action.help = _SCENE_HELP[action.dest]


def scene_config_from_args(args: argparse.Namespace) -> RenderJobConfig:
    """The render config holding the ``SCENE_FIELDS`` options of ``args`` (the rest default,
    but ``resolution``: None, the rig's own, when not given); ConfigError (exit 2) naming the
    option for a bad value."""
    return build(
        RenderJobConfig, {"resolution": None, **options_given(RenderJobConfig, args, SCENE_FIELDS)}
    )


def add_render_args(p: argparse.ArgumentParser) -> None:
    """Add every ``hiss-gen render`` option: the render config's, then the run options
    (``--layout``, ``--workers``, ``--executor``, ...) in their own group."""
    add_options(p, RenderJobConfig)
    add_options(p, RunOptions)


def render_config_from_args(args: argparse.Namespace) -> RenderJobConfig:
    """The render config of the options in ``args``; ConfigError (exit 2) for a bad value."""
    return build(RenderJobConfig, options_given(RenderJobConfig, args))


def run_options_from_args(args: argparse.Namespace) -> RunOptions:
    """The run options in ``args``; ConfigError (exit 2) for a bad value."""
    return build(RunOptions, options_given(RunOptions, args))
