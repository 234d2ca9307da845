"""Synthetic but self-consistent frames (no renderer): a slanted background plane and one
rectangular object at constant depth, with the right IR built from the left by the exact
disparity (:func:`hiss_gen.sensor.synthetic.synthetic_pair`), so every check of
``hiss-gen validate`` passes on them. They exercise the dataset machinery (writers, shards,
manifest, executors, validate) at scale in tests and benchmarks.

``synthetic_scene_job(job)`` is a job function for :func:`hiss_gen.run.dataset_run.run_dataset`
with the same contract as the render job: it writes one scene's frames into the folder layout
and returns the scene record.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hiss_gen.dataset.folder import frame_prefix, is_complete, write_frame
from hiss_gen.dataset.manifest import frame_record, objects_per_class
from hiss_gen.format.meta import frame_meta, object_meta
from hiss_gen.format.schema import OBJECT_CLASS_CODES, OBJECT_CLASSES
from hiss_gen.sensor import get_rig, rig_poses
from hiss_gen.sensor.synthetic import synthetic_pair
from hiss_gen.spec import StereoRig
from hiss_gen.run.seeds import frame_seed, view_rng

# raw-depth hole probability per class code (background, S, T, D): a real sensor fails on glass
_HOLE_P = np.array([0.03, 0.45, 0.7, 0.03])


def synthetic_frame(
    rig: StereoRig, rng: np.random.Generator, obj_cls: str = "T"
) -> dict[str, np.ndarray]:
    """One frame at the rig's IR resolution with the arrays of :mod:`hiss_gen.format.schema`.

    Background plane 0.7-1.1 m, object (instance id 1, class ``obj_cls``) at 0.35-0.5 m.
    depth (H, W) float32 m, disp = fx*b/depth px, ir_l/ir_r uint8, raw maps with class-dependent
    holes and 0.1 px (at 640 px wide, scaled with the width) of disparity noise, instance uint16,
    cls uint8, normal (0, 0, -1), color/color_ir/rgb_gt uint8 RGB (color_ir = color: made from
    the left IR, it is registered by construction), color_ir_mask uint8 255 where there is depth."""
    w, h = rig.ir.width, rig.ir.height
    fxb = rig.fxb
    z0 = rng.uniform(0.7, 1.1)
    c = fxb / z0
    a = rng.uniform(-0.3, 0.3) * c / w  # a mild slant: +-30 % of the disparity across the image
    zf = rng.uniform(0.35, 0.5)
    u0, v0 = int(rng.integers(w // 6, w // 3)), int(rng.integers(h // 6, h // 3))
    u1, v1 = u0 + w // 3, v0 + h // 3
    # dots at least ~2 px wide so the photometric check has texture to compare at tiny sizes
    scale = max(0.4656 * w / 640.0, 0.5)  # the d415 pattern's 4 px dots -> 2 px
    pair = synthetic_pair(
        w, h, rng, plane=(a, 0.0, c), foreground=(u0, v0, u1, v1, fxb / zf), scale=scale, noise=1.0
    )
    disp0 = pair["disp"].astype(np.float64)
    depth = (fxb / disp0).astype(np.float32)
    disp = (fxb / depth.astype(np.float64)).astype(np.float32)
    instance = np.zeros((h, w), np.uint16)
    instance[v0:v1, u0:u1] = 1
    cls = np.zeros((h, w), np.uint8)
    cls[v0:v1, u0:u1] = OBJECT_CLASS_CODES[obj_cls]
    hole = rng.random((h, w)) < _HOLE_P[cls]
    # matcher noise 0.1 px at 640 px wide, the same angle at any size (at 64x36 a fixed 0.1 px
    # would be ~4 % of the depth, failing every diffuse pixel by the 2 % measure of validate)
    sigma = 0.1 * w / 640.0
    raw_disp = np.where(hole | pair["occluded"], 0.0, disp + rng.normal(0, sigma, (h, w))).astype(
        np.float32
    )
    raw_depth = np.where(raw_disp > 0, fxb / np.maximum(raw_disp, 1e-6), 0.0)
    out_of_range = (raw_depth < rig.min_depth) | (raw_depth > rig.max_depth)
    raw_disp[out_of_range] = 0
    raw_depth = np.where(out_of_range, 0.0, raw_depth).astype(np.float32)
    normal = np.zeros((h, w, 3), np.float32)
    normal[..., 2] = -1.0
    tint = np.array([[0.9, 0.9, 0.9], [1.0, 0.85, 0.4], [0.5, 0.9, 1.0], [0.9, 0.4, 0.35]])[cls]
    color = np.clip(pair["ir_l"][..., None] * tint, 0, 255).astype(np.uint8)
    # made from the left IR, so registered to it by construction (whatever the rig's colour camera)
    has = depth > 0
    color_ir = np.where(has[..., None], color, 0).astype(np.uint8)
    return {
        "color": color,
        "color_ir": color_ir,
        "color_ir_mask": np.where(has, 255, 0).astype(np.uint8),
        "rgb_gt": color.copy(),
        "ir_l": pair["ir_l"],
        "ir_r": pair["ir_r"],
        "depth": depth,
        "disp": disp,
        "raw_depth": raw_depth,
        "raw_disp": raw_disp,
        "instance": instance,
        "cls": cls,
        "normal": normal,
    }


def synthetic_meta(
    rig: StereoRig,
    *,
    scene_id: str,
    view: int,
    split: str,
    seed: int,
    scene_index: int,
    scene_seed: int,
    obj_cls: str,
    config_hash: str,
) -> dict:
    """meta.json of a synthetic frame (:func:`hiss_gen.format.meta.frame_meta`, the keys of a
    rendered one): the rig at the world origin, one box of class ``obj_cls``."""
    return frame_meta(
        rig,
        rig_poses(rig, np.eye(4)),
        scene_id=scene_id,
        view=view,
        split=split,
        seed=seed,
        scene_seed=scene_seed,
        scene_index=scene_index,
        recipe="synthetic",
        surface="plane",
        objects={"1": object_meta(f"box_{obj_cls}", "box", f"synthetic_{obj_cls}", obj_cls)},
        renderer={
            "name": "synthetic",
            "version": "1",
            "variant": "numpy",
            "spp_rgb": 1,
            "spp_ir": 1,
        },
        config_hash=config_hash,
    )


def synthetic_scene_job(job: dict) -> dict:
    """Job function: write the ``job["views"]`` frames of scene ``job["index"]`` into the folder
    layout under ``job["out"]``; frames already complete are kept (only hashed). Returns the
    scene record of :mod:`hiss_gen.dataset.manifest`.

    ``job`` keys: index, seed (scene), split, views, base_seed, out, config_hash, and optional
    camera ("d415"), resolution ([w, h], default [64, 36]), scene_id."""

    rig = get_rig(job.get("camera", "d415"), resolution=tuple(job.get("resolution", (64, 36))))
    idx, base = int(job["index"]), int(job["base_seed"])
    scene_id = job.get("scene_id") or f"synthetic_{idx:06d}"
    obj_cls = OBJECT_CLASSES[idx % 3]
    out = Path(job["out"])
    frames = []
    meta = None
    for view in range(int(job["views"])):
        prefix = frame_prefix(out, job["split"], scene_id, "plane", view)
        meta = synthetic_meta(
            rig,
            scene_id=scene_id,
            view=view,
            split=job["split"],
            seed=frame_seed(base, idx, view),
            scene_index=idx,
            scene_seed=int(job["seed"]),
            obj_cls=obj_cls,
            config_hash=job["config_hash"],
        )
        cls = None
        if not is_complete(prefix, job["config_hash"]):
            frame = synthetic_frame(rig, view_rng(base, idx, view), obj_cls)
            cls = frame.pop("cls")
            write_frame(prefix, frame, meta)
        frames.append(frame_record(out, prefix, meta, cls))
    return {
        "index": idx,
        "scene_id": scene_id,
        "recipe": "synthetic",
        "seed": int(job["seed"]),
        "split": job["split"],
        "status": "done",
        "error": None,
        "objects": objects_per_class(meta["objects"]) if meta else {},
        "frames": frames,
    }
