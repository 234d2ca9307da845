"""The options of ``hiss-gen render`` and the camera-distribution options of ``hiss-gen scene``,
generated from :class:`hiss_gen.run.render.RenderJobConfig` (what to render) and
:class:`hiss_gen.run.dataset_run.RunOptions` (how to run) by :mod:`hiss_gen.cli.options`, so
each option's name, default, help and check exist once, in the config models."""

from __future__ import annotations

import argparse

from hiss_gen.cli.options import add_model_options, build, options_given
from hiss_gen.run.dataset_run import RunOptions
from hiss_gen.run.render import RenderJobConfig
from hiss_gen.spec.views import ViewOverrides

#: RenderJobConfig fields that are the camera-distribution options (``--view-*``)
VIEW_FIELDS = ("view_profile", "view_distance", "view_elevation")


def add_view_args(p: argparse.ArgumentParser) -> None:
    """Add ``--view-profile``, ``--view-distance``, ``--view-elevation``."""
    add_model_options(p, RenderJobConfig, only=VIEW_FIELDS)


def view_overrides_from_args(args: argparse.Namespace) -> ViewOverrides | None:
    """The ``--view-*`` options of ``args`` (None: none given); ConfigError (exit 2) naming the
    option and what it allows for a bad value."""
    cfg = build(RenderJobConfig, options_given(RenderJobConfig, args, VIEW_FIELDS))
    return cfg.view_overrides()


def add_render_args(p: argparse.ArgumentParser) -> None:
    """Add every ``hiss-gen render`` option: the render config's, then the run options
    (``--layout``, ``--workers``, ``--executor``, ...) in their own group."""
    add_model_options(p, RenderJobConfig)
    add_model_options(p, RunOptions)


def render_config_from_args(args: argparse.Namespace) -> RenderJobConfig:
    """The render config of the options in ``args``; ConfigError (exit 2) for a bad value."""
    return build(RenderJobConfig, options_given(RenderJobConfig, args))


def run_options_from_args(args: argparse.Namespace) -> RunOptions:
    """The run options in ``args``; ConfigError (exit 2) for a bad value."""
    return build(RunOptions, options_given(RunOptions, args))
