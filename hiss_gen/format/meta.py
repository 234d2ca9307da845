"""The per-frame metadata (``{frame:04d}_meta.json`` / the shard member ``meta.json``).

One builder for the renderer's frames and the synthetic ones, so both carry the same keys
(:data:`hiss_gen.format.schema.META_KEYS` at least). Units: pixels for intrinsics, metres for
the baseline, depth range and poses; poses are camera -> world (4, 4), OpenCV camera axes.

=====================  ======================================================================
key                    content
=====================  ======================================================================
``scene_id``, ``view``  the sample key ``{scene_id}/{view:03d}`` of the shards
``split``              the split the frame is stored in
``seed``               the frame's seed (``SeedSequence([base, scene, view])``); ``scene_seed``,
                       ``scene_index`` the scene's
``recipe``, ``surface``  the recipe name and the support surface the view looks at
``camera``             :func:`camera_meta`: left IR intrinsics, baseline, depth range, colour
                       camera, projector
``poses``              :func:`poses_meta`: ``ir_left``, ``ir_right``, ``color``, ``projector``
``objects``            :func:`objects_meta`: instance id -> name, family, material, class
``renderer``           name, version, variant, samples per pixel, IR sampler (``ir_sampler``:
                       Mitsuba's, ``cycles`` for Blender), IR integrator, colour denoiser
                       (``denoise``, and its ``denoise_quality`` when not ``none``;
                       ``ir_room_denoise``, the IR room-light denoiser)
``config_hash``        hash of every setting that changes the frame's pixels
=====================  ======================================================================
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

import hiss_gen
from hiss_gen.spec import CameraIntrinsics, StereoRig


def camera_meta(rig: StereoRig) -> dict:
    """``meta["camera"]``: the left IR intrinsics (px), baseline and depth range (m), the colour
    camera's intrinsics and x offset (m), the projector's x offset and pattern."""
    return {
        "name": rig.name,
        "width": rig.ir.width,
        "height": rig.ir.height,
        "fx": rig.ir.fx,
        "fy": rig.ir.fy,
        "cx": rig.ir.cx,
        "cy": rig.ir.cy,
        "baseline": rig.baseline,
        "min_depth": rig.min_depth,
        "max_depth": rig.max_depth,
        "color": rig.color.model_dump(),
        "color_x": rig.color_x,
        "projector_x": rig.projector.x,
        "projector_pattern": rig.projector.pattern,
    }


def poses_meta(poses: dict) -> dict[str, list]:
    """``meta["poses"]``: the (4, 4) camera -> world pose of every device
    (:func:`hiss_gen.sensor.rig_poses`) as nested lists."""
    return {k: np.asarray(v).tolist() for k, v in poses.items()}


def object_meta(name: str, family: str, material: str, cls: str) -> dict:
    """One entry of ``meta["objects"]`` (and of ``mask.json``); ``cls`` is S, T or D."""
    return {"name": name, "family": family, "material": material, "cls": cls}


def objects_meta(objects: Iterable) -> dict[str, dict]:
    """``meta["objects"]`` of scene objects (:class:`hiss_gen.spec.scene.ObjectInstance`): instance id
    (as a string, JSON keys) -> :func:`object_meta`. A multi-material object's further parts
    (``parts`` with an id of their own) are entries ``name/part`` with their own class; the
    main body shares the object's id and material."""
    out = {}
    for o in objects:
        out[str(o.id)] = object_meta(o.name, o.family, o.material.preset, o.material.cls)
        for p in o.parts:
            if p.id != o.id:
                out[str(p.id)] = object_meta(
                    f"{o.name}/{p.name}", o.family, p.material.preset, p.material.cls
                )
    return out


def frame_meta(
    rig: StereoRig,
    poses: dict,
    *,
    scene_id: str,
    view: int,
    split: str,
    seed: int,
    scene_seed: int,
    scene_index: int,
    recipe: str,
    surface: str,
    objects: dict,
    renderer: dict,
    config_hash: str,
    **extra,
) -> dict:
    """The whole ``meta.json`` of one frame; ``poses`` as :func:`hiss_gen.sensor.rig_poses` gives
    them; ``extra`` keys (``sgbm``, ``view_distribution``, ...) are added as given."""
    return {
        "scene_id": scene_id,
        "view": view,
        "split": split,
        "seed": seed,
        "scene_seed": scene_seed,
        "scene_index": scene_index,
        "recipe": recipe,
        "surface": surface,
        "camera": camera_meta(rig),
        "poses": poses_meta(poses),
        "objects": objects,
        "renderer": renderer,
        "config_hash": config_hash,
        "hiss_gen_version": hiss_gen.__version__,
        **extra,
    }


def intrinsics_tuple(d) -> tuple[float, float, float, float, int, int]:
    """(fx, fy, cx, cy, width, height) of a :class:`CameraIntrinsics` or a meta ``camera`` dict."""
    if isinstance(d, CameraIntrinsics):
        return d.fx, d.fy, d.cx, d.cy, d.width, d.height
    return (
        float(d["fx"]),
        float(d["fy"]),
        float(d["cx"]),
        float(d["cy"]),
        int(d["width"]),
        int(d["height"]),
    )


def color_is_left_ir(ir, color, color_x: float, tol: float = 1e-6) -> bool:
    """True when the colour camera coincides with the left IR camera (no offset, same size and
    intrinsics), so the colour image is already registered. ``ir`` / ``color``:
    :class:`CameraIntrinsics` or the ``camera`` / ``camera.color`` dicts of a frame's meta.json."""
    a, b = intrinsics_tuple(ir), intrinsics_tuple(color)
    return (
        abs(float(color_x)) <= tol
        and a[4:] == b[4:]
        and all(abs(x - y) <= tol * max(1.0, abs(x)) for x, y in zip(a[:4], b[:4]))
    )
