"""Tiny synthetic stereo frames in the real HISS formats, for tests and benchmarks.

A frame is a slanted, textured background plane plus a few textured boxes (constant-disparity
rectangles) seen by a rectified IR pair. The right image is rendered exactly from the left-view
geometry (per-layer textures sampled at ``u_r + d``), the raw disparity is OpenCV SGBM on the pair
(noise, occlusion and border holes as a real matcher has), and boxes flagged transparent /
specular additionally lose their raw disparity, as on a real active-stereo sensor.

Writers produce the exact on-disk layouts read by :mod:`d3roma.data`: webdataset shards
(member names of :mod:`hiss_gen.format.schema`), our folder layout, and a SceneFlow-format tree
(PFM disparity).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hiss_gen.format import codecs
from d3roma.data.frames import HISS_BASELINE, HISS_FX
from d3roma.data.raw import sgbm_disparity


def _texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Projector-like IR texture (speckle dots over smooth noise), float32 [0, 255]."""
    import cv2

    base = cv2.GaussianBlur(rng.random((h, w), dtype=np.float32), (0, 0), 2.0)
    base = (base - base.min()) / max(1e-6, float(np.ptp(base)))
    dots = (rng.random((h, w)) < 0.12).astype(np.float32)
    dots = cv2.GaussianBlur(dots, (0, 0), 0.7)
    img = 60 + 90 * base + 160 * dots / max(1e-6, dots.max())
    return np.clip(img, 0, 255).astype(np.float32)


def make_frame(
    rng: np.random.Generator,
    width: int = 96,
    height: int = 64,
    *,
    n_objects: int = 2,
    scene_id: str = "synth",
    view: int = 0,
    split: str = "train",
    min_depth: float = 0.2,
    max_depth: float = 5.0,
) -> dict:
    """One frame as the renderer + sensor would produce it (:mod:`hiss_gen.format.schema` names):
    ``ir_l, ir_r`` uint8 (H, W); ``color`` uint8 (H, W, 3); ``depth, disp, raw_disp, raw_depth``
    float32 (H, W); ``mask`` uint16; ``cls`` uint8; ``normal`` float32 (H, W, 3); ``meta`` dict.
    The camera is the HISS camera scaled to ``width`` (fx = 446.31 * width / 640, b = 0.055 m).
    """
    import cv2

    h, w = height, width
    fx = HISS_FX * w / 640.0
    fxb = fx * HISS_BASELINE
    # layers: (disparity(v) function as (H, 1) array, mask in left coords, texture)
    z_far = rng.uniform(0.9, 1.6)
    d_top, d_bot = fxb / z_far, fxb / (z_far * rng.uniform(0.75, 0.95))
    layers = [
        (
            np.linspace(d_top, d_bot, h, dtype=np.float32)[:, None] * np.ones((1, w), np.float32),
            np.ones((h, w), bool),
            _texture(rng, h, w),
            0,
            3,
        )
    ]
    mask = np.zeros((h, w), np.uint16)
    cls_map = np.zeros((h, w), np.uint8)
    objects = {}
    for i in range(n_objects):
        bw, bh = int(rng.integers(w // 5, w // 2)), int(rng.integers(h // 4, h // 2))
        x0, y0 = int(rng.integers(w // 8, w - bw)), int(rng.integers(0, h - bh))
        m = np.zeros((h, w), bool)
        m[y0 : y0 + bh, x0 : x0 + bw] = True
        d = np.full((h, w), fxb / rng.uniform(0.3, 0.7), np.float32)
        cls = int(rng.choice([1, 2, 3]))  # S, T, D
        layers.append((d, m, _texture(rng, h, w), i + 1, cls))
        objects[str(i + 1)] = {
            "name": f"box{i + 1}",
            "family": "box",
            "material": "synthetic",
            "cls": "STD"[cls - 1],
        }
    layers.sort(key=lambda L: float(L[0].mean()))  # far -> near
    left = np.zeros((h, w), np.float32)
    disp = np.zeros((h, w), np.float32)
    for d, m, tex, oid, cls in layers:  # painter's order, left view
        left[m] = tex[m]
        disp[m] = d[m]
        mask[m] = oid
        cls_map[m] = cls if oid else 0
    # right view: nearest layer whose left footprint covers u_r + d
    right = np.zeros((h, w), np.float32)
    filled = np.zeros((h, w), bool)
    ur = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    vv = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    for d, m, tex, oid, cls in layers[::-1]:  # near -> far
        ul = ur + d  # d is constant along rows for every layer
        cover = (ul >= 0) & (ul <= w - 1)
        ui = np.clip(np.rint(ul).astype(int), 0, w - 1)
        cover &= m[vv.astype(int), ui] & ~filled
        samp = cv2.remap(tex, ul, vv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        right[cover] = samp[cover]
        filled |= cover
    noise = lambda: rng.normal(0, 2.0, (h, w)).astype(np.float32)  # noqa: E731
    ir_l = np.clip(left + noise(), 0, 255).astype(np.uint8)
    ir_r = np.clip(right + noise(), 0, 255).astype(np.uint8)
    raw = sgbm_disparity(ir_l, ir_r, num_disp=16 if w <= 64 else 32, block=5)
    raw[(cls_map == 1) | (cls_map == 2)] *= rng.random() < 0.5  # sensor fails on S/T sometimes
    raw[np.abs(raw - disp) > 0.5 * disp + 2] = 0  # SGBM gross outliers become holes
    raw_depth = np.where(raw > 0, fxb / np.maximum(raw, 1e-6), 0).astype(np.float32)
    depth = (fxb / disp).astype(np.float32)
    tint = rng.uniform(0.6, 1.0, 3).astype(np.float32)
    color = np.clip(left[..., None] * tint, 0, 255).astype(np.uint8)
    normal = np.zeros((h, w, 3), np.float32)
    normal[..., 2] = -1.0
    cam = {
        "name": "synthetic-hiss",
        "width": w,
        "height": h,
        "fx": fx,
        "fy": fx,
        "cx": (w - 1) / 2,
        "cy": (h - 1) / 2,
        "baseline": HISS_BASELINE,
        "min_depth": min_depth,
        "max_depth": max_depth,
        "color": {
            "width": w,
            "height": h,
            "fx": fx,
            "fy": fx,
            "cx": (w - 1) / 2,
            "cy": (h - 1) / 2,
        },
        "color_x": 0.0,
        "projector_x": 0.041,
    }
    eye = np.eye(4).tolist()
    meta = {
        "scene_id": scene_id,
        "view": view,
        "split": split,
        "seed": 0,
        "recipe": "synthetic",
        "surface": "table",
        "camera": cam,
        "poses": {"ir_left": eye, "ir_right": eye, "color": eye, "projector": eye},
        "objects": objects,
        "renderer": {
            "name": "d3roma.synthetic",
            "version": "1",
            "variant": "numpy",
            "spp_rgb": 1,
            "spp_ir": 1,
        },
        "config_hash": "synthetic",
        "hiss_gen_version": "0",
    }
    return {
        "ir_l": ir_l,
        "ir_r": ir_r,
        "color": color,
        "depth": depth,
        "disp": disp,
        "raw_disp": raw,
        "raw_depth": raw_depth,
        "mask": mask,
        "cls": cls_map,
        "normal": normal,
        "meta": meta,
    }


def make_frames(
    rng: np.random.Generator,
    n: int,
    width: int = 96,
    height: int = 64,
    *,
    split: str = "train",
    **kw,
) -> list[dict]:
    """``n`` frames with scene ids ``{split}{i:03d}`` (view 0)."""
    return [
        make_frame(rng, width, height, scene_id=f"{split}{i:03d}", view=0, split=split, **kw)
        for i in range(n)
    ]


def shard_members(fr: dict, *, drop: tuple[str, ...] = ()) -> dict:
    """The webdataset sample of a frame: ``{"__key__": "{scene_id}/{view:03d}", member: bytes}``."""
    m = fr["meta"]
    s = {
        "__key__": f"{m['scene_id']}/{m['view']:03d}",
        "color.png": codecs.encode_png(fr["color"], level=None),
        "ir_l.png": codecs.encode_png(fr["ir_l"], level=None),
        "ir_r.png": codecs.encode_png(fr["ir_r"], level=None),
        "depth.exr": codecs.encode_exr(fr["depth"]),
        "disp.exr": codecs.encode_exr(fr["disp"]),
        "raw_depth.exr": codecs.encode_exr(fr["raw_depth"]),
        "raw_disp.exr": codecs.encode_exr(fr["raw_disp"]),
        "mask.png": codecs.encode_png(fr["mask"], level=None),
        "normal.exr": codecs.encode_exr(fr["normal"]),
        "meta.json": json.dumps(m).encode(),
    }
    for k in drop:
        s.pop(k, None)
    return s


def write_shards(
    out, frames: list[dict], split: str = "train", *, per_shard: int = 4, drop: tuple[str, ...] = ()
) -> list[Path]:
    """Write ``{out}/{split}-{index:06d}.tar`` with webdataset.TarWriter; returns the paths.
    ``drop`` removes members (to build broken shards for tests)."""
    import webdataset as wds

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for si in range(0, len(frames), per_shard):
        p = out / f"{split}-{si // per_shard:06d}.tar"
        tmp = p.with_suffix(".tar.tmp")
        with wds.TarWriter(str(tmp), encoder=False) as tw:
            for fr in frames[si : si + per_shard]:
                tw.write(shard_members(fr, drop=drop))
        tmp.replace(p)
        paths.append(p)
    return paths


def write_folders(
    out, frames: list[dict], split: str = "train", *, hiss_only: bool = False
) -> list[Path]:
    """Our folder layout ``{out}/{split}/{scene_id}/{surface}/{view:04d}_{name}``; with
    ``hiss_only`` just the published HISS files (no meta.json / disp / rawDisp: readers fall back
    to the HISS camera and simDepthImage.exr). Returns the frame prefixes."""
    out = Path(out)
    prefixes = []
    for fr in frames:
        m = fr["meta"]
        pre = out / split / m["scene_id"] / m["surface"] / f"{m['view']:04d}_"
        pre.parent.mkdir(parents=True, exist_ok=True)
        codecs.write_png(str(pre) + "color.png", fr["color"], level=None)
        codecs.write_png(str(pre) + "ir_l.png", fr["ir_l"], level=None)
        codecs.write_png(str(pre) + "ir_r.png", fr["ir_r"], level=None)
        codecs.write_exr(str(pre) + "depth.exr", fr["depth"])
        codecs.write_exr(str(pre) + "simDepthImage.exr", fr["raw_depth"])
        if not hiss_only:
            codecs.write_exr(str(pre) + "disp.exr", fr["disp"])
            codecs.write_exr(str(pre) + "rawDisp.exr", fr["raw_disp"])
            codecs.write_png(str(pre) + "mask.png", fr["mask"], level=None)
            Path(str(pre) + "meta.json").write_text(json.dumps(m))
        prefixes.append(pre)
    return prefixes


def write_sceneflow(
    out, frames: list[dict], split: str = "TRAIN", *, with_raw: bool = False
) -> Path:
    """SceneFlow tree: ``frames_cleanpass/{split}/A/0000/{left,right}/NNNN.png`` (colour) and
    ``disparity/{split}/A/0000/left/NNNN.pfm``; with ``with_raw`` also ``raw/...`` PFMs of the
    raw disparity (pass ``raw_dir=out/raw``)."""
    out = Path(out)
    for i, fr in enumerate(frames):
        rel = Path(split) / "A" / "0000"
        name = f"{i + 6:04d}"
        right_rgb = np.repeat(fr["ir_r"][..., None], 3, -1)
        codecs.write_png(
            out / "frames_cleanpass" / rel / "left" / f"{name}.png", fr["color"], level=None
        )
        codecs.write_png(
            out / "frames_cleanpass" / rel / "right" / f"{name}.png", right_rgb, level=None
        )
        codecs.write_pfm(out / "disparity" / rel / "left" / f"{name}.pfm", fr["disp"])
        if with_raw:
            codecs.write_pfm(out / "raw" / rel / "left" / f"{name}.pfm", fr["raw_disp"])
    return out
