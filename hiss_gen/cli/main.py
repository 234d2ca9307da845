"""``hiss-gen`` command line. Each subcommand parses and validates its arguments, then calls one
function of the pipeline. User errors (:class:`hiss_gen.errors.HissError`) print one clear
message and exit 2; nothing partial is left behind (all writes are atomic)."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from hiss_gen.assets import list_presets, load_preset
from hiss_gen.assets.library import load_library
from hiss_gen.cli import calib_cmds
from hiss_gen.cli.dataset_cmds import register
from hiss_gen.cli.render_args import (
    add_render_args,
    add_scene_args,
    render_config_from_args,
    run_options_from_args,
    scene_config_from_args,
)
from hiss_gen.compose import list_recipes, load_recipe, recipe_from_dict
from hiss_gen.options import add_options, bounded, parse_command_line
from hiss_gen.errors import ConfigError, HissError
from hiss_gen.export.preview import write_preview
from hiss_gen.export.usd import write_usd
from hiss_gen.io import check_out_file, check_outputs_apart, quiet_closed_pipes, silence_stdout
from hiss_gen.run.render import MAX_VIEWS
from hiss_gen.run.render_job import render_dataset
from hiss_gen.run.scene_job import make_scene
from hiss_gen.sensor import get_rig, list_rigs, parse_resolution


def _cmd_scenes(args) -> int:

    for name in list_recipes():
        r = load_recipe(name)
        desc = getattr(r, "description", "") or ""
        print(f"{name:16s} {desc}")
    return 0


def _cmd_materials(args) -> int:

    names = list_presets(cls=args.cls)
    for name in names:
        p = load_preset(name)
        print(f"{name:22s} {p.cls}  {p.bsdf:11s} {getattr(p, 'description', '') or ''}")
    return 0


def _cmd_cameras(args) -> int:

    for name in list_rigs():
        r = get_rig(name)
        print(
            f"{name:6s} {r.ir.width}x{r.ir.height} fx={r.ir.fx:.3f} fy={r.ir.fy:.3f} "
            f"cx={r.ir.cx:.3f} cy={r.ir.cy:.3f} baseline={r.baseline:.4f} m "
            f"projector={r.projector.pattern}@{r.projector.x:+.3f} m"
        )
    return 0


def _scene_recipe(args):
    """The recipe of ``hiss-gen scene``: ``--recipe``, with its room replaced by ``--scene-file``
    when given (a recipe of its own: slug ``imported``, 6 objects, when there is no --recipe)."""

    if args.recipe is None and args.scene_file is None:
        raise ConfigError(
            "give --recipe (a recipe name or YAML file) or --scene-file (a scene mesh)"
        )
    if args.scene_file is None:
        for opt in ("up_axis", "scale"):
            if getattr(args, opt) is not None:
                raise ConfigError(f"--{opt.replace('_', '-')} applies to --scene-file only")
        return load_recipe(args.recipe)
    f = Path(args.scene_file).expanduser().resolve()
    if not f.is_file():
        raise ConfigError(f"--scene-file: file not found: {args.scene_file}")
    data: dict = {"slug": "imported", "objects": {"count": 6}}
    source = "<dict>"
    if args.recipe is not None:
        base = load_recipe(args.recipe)
        data = base.model_dump(exclude_unset=True, exclude={"room", "furniture"})
        source = base.file or "<dict>"
    data["external_mesh"] = str(f)
    if args.up_axis is not None:
        data["up_axis"] = args.up_axis
    elif f.suffix.lower() in (".glb", ".gltf"):
        data["up_axis"] = "y"  # glTF 2.0: +y is up
    if args.scale is not None:
        data["scale"] = args.scale
    return recipe_from_dict(data, source=source)


def _cmd_scene(args) -> int:

    cfg = scene_config_from_args(args)
    views = cfg.view_overrides()
    # every output path is checked before the (long) compose and settle
    check_out_file(args.out, "--out")
    for opt in ("usd", "preview"):
        if getattr(args, opt):
            check_out_file(getattr(args, opt), f"--{opt}")
    check_outputs_apart(
        [("--out", args.out), ("--usd", args.usd), ("--preview", args.preview)],
        [
            ("--recipe", _as_file(args.recipe)),
            ("--scene-file", args.scene_file),
            ("--camera", _as_file(cfg.camera)),
            ("--objects-from", cfg.objects_from),
        ],
    )
    recipe = _scene_recipe(args)
    rig = get_rig(
        cfg.camera, resolution=parse_resolution(cfg.resolution) if cfg.resolution else None
    )
    if cfg.objects_from is not None:  # checked (and every mesh read) before compose
        load_library(cfg.objects_from)
    scene, t = make_scene(
        recipe, cfg.seed, rig, args.views, view_override=views, objects_from=cfg.objects_from
    )
    out = Path(args.out)
    # Derived outputs first, the scene JSON last; on any failure remove what this run wrote.
    written: list[Path] = []
    try:
        if args.usd:
            write_usd(scene, args.usd)
            written.append(Path(args.usd))
        if args.preview:
            write_preview(scene, args.preview)
            written.append(Path(args.preview))
        scene.save(out)
    except BaseException:
        for p in written:
            p.unlink(missing_ok=True)
        raise
    print(
        f"{out}: recipe {recipe.name}, seed {cfg.seed}, {len(scene.furniture)} furniture, "
        f"{len(scene.objects)} objects kept, {len(scene.dropped)} dropped, {len(scene.views)} views "
        f"({_views_text(scene.view_distribution)}) (compose {t.compose:.2f} s, physics "
        f"{t.physics:.2f} s, views {t.views:.2f} s)"
    )
    return 0


def _as_file(name):
    """``name`` when it names an existing file (a recipe or rig given as a path), else None (a
    bundled name such as ``kitchen`` or ``d415``)."""
    return name if name is not None and Path(name).expanduser().is_file() else None


def _views_text(d) -> str:
    if d is None:
        return "no views"
    return (
        f"distance {d.distance[0]:g}-{d.distance[1]:g} m, elevation {d.elevation_deg[0]:g}-"
        f"{d.elevation_deg[1]:g} deg"
    )


def _cmd_render(args) -> int:

    cfg = render_config_from_args(args)
    summary = render_dataset(cfg, opts=run_options_from_args(args))
    return summary.exit_code


@dataclass
class SceneOptions:
    """The ``hiss-gen scene`` options of its own (``--out`` is required; ``--camera``,
    ``--resolution``, ``--seed``, ``--objects-from`` and ``--view-*`` are the render config's)."""

    recipe: str | None = None
    """Recipe name (see `hiss-gen scenes`) or YAML path (required unless --scene-file)."""
    scene_file: str | None = None
    """A whole scene mesh (GLB/glTF/OBJ keep their materials; PLY/STL/OFF; USD) used as the room
    instead of the recipe's: its supports are detected and the recipe's objects (default recipe:
    6 objects) dropped onto them."""
    up_axis: Literal["z", "y"] | None = None
    """--scene-file's up axis (default: y for .glb/.gltf, as glTF says, else the recipe's, else z;
    USD stages declare theirs)."""
    scale: float | None = bounded(None, gt=0, le=1e6)
    """--scene-file units -> metres (default: 1)."""
    views: int = bounded(3, ge=1, le=MAX_VIEWS)
    """Camera views to sample."""
    usd: str | None = None
    """Also write the scene as USD (.usda/.usdc)."""
    preview: str | None = None
    """Also write a top-down + oblique preview PNG."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hiss-gen",
        description="Generate HISS-style active-stereo data (IR pair, raw and GT depth) of "
        "specular, transparent and diffuse objects.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("scenes", help="list the bundled scene recipes")
    s.set_defaults(func=_cmd_scenes)

    s = sub.add_parser("materials", help="list the material presets")
    s.add_argument("--cls", choices=["S", "T", "D"], help="only this class")
    s.set_defaults(func=_cmd_materials)

    s = sub.add_parser("cameras", help="list the camera presets")
    s.set_defaults(func=_cmd_cameras)

    s = sub.add_parser("scene", help="compose and settle one scene, write it as JSON")
    s.add_argument("--out", required=True, help="scene JSON to write")
    add_options(s, SceneOptions)
    add_scene_args(s)  # --camera, --resolution, --seed, --objects-from, --view-*: render's fields
    s.set_defaults(func=_cmd_scene)

    s = sub.add_parser("render", help="compose, settle and render N scenes into a dataset")

    add_render_args(s)
    s.set_defaults(func=_cmd_render)

    register(sub)  # validate, info, pack

    calib_cmds.register(sub)  # calibrate, realism
    return p


def main(argv: list[str] | None = None) -> int:

    quiet_closed_pipes()  # `hiss-gen render ... | head -1`: the job still finishes
    parser = build_parser()
    args, code = parse_command_line(parser, argv)
    if args is None:
        return code
    try:
        return int(args.func(args) or 0)
    except HissError as e:
        print(f"hiss-gen {args.command}: error: {e}", file=sys.stderr)
        return e.exit_code
    except BrokenPipeError:  # `hiss-gen materials | head -3`: the reader has all it wants
        silence_stdout()
        return 0
    except KeyboardInterrupt:
        print("interrupted; re-run the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
