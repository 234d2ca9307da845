"""The frame schema: every key a frame holds, with shape, dtype and unit.

==================  ===============  ========  ==========================================
key                 shape            dtype     meaning
==================  ===============  ========  ==========================================
``color``           (Hc, Wc, 3)      uint8     colour camera, true materials, sRGB
``color_ir``        (H, W, 3)        uint8     ``color`` warped into the left IR camera with
                                               the GT depth, 0 where ``color_ir_mask`` is 0
``color_ir_mask``   (H, W)           uint8     255 = registered colour valid; 0 = no depth,
                                               outside the colour image or occluded there
``rgb_gt``          (H, W, 3)        uint8     diffuse-shaded colour of pass one (left cam)
``ir_l``, ``ir_r``  (H, W)           uint8     left / right IR, projector on
``depth``           (H, W)           float32   GT planar z, metres, left IR frame, 0 = none
``disp``            (H, W)           float32   GT disparity fx*b/depth, px, 0 where no depth
``raw_depth``       (H, W)           float32   SGBM depth, metres, 0 = invalid (hole)
``raw_disp``        (H, W)           float32   SGBM disparity, px, 0 = invalid
``instance``        (H, W)           uint16    object id (>= 1), 0 = room/furniture
``cls``             (H, W)           uint8     0 background, 1 S, 2 T, 3 D (:data:`CLASS_CODES`)
``normal``          (H, W, 3)        float32   unit normal, left IR camera frame (OpenCV)
==================  ===============  ========  ==========================================

Folder layout ``hiss`` (D3RoMa-compatible) file names per key are in :data:`FOLDER_FILES`;
the shard member names in :data:`SHARD_MEMBERS`. ``cls`` is never stored: readers derive it from
``instance`` and the mask map (:func:`class_map`).
"""

from __future__ import annotations

import numpy as np

#: material classes of objects: specular, transparent, diffuse (in this order everywhere)
OBJECT_CLASSES: tuple[str, ...] = ("S", "T", "D")
#: class name -> code of the ``cls`` map; 0 is the room and furniture
CLASS_CODES: dict[str, int] = {"background": 0, "S": 1, "T": 2, "D": 3}
#: the object classes' codes only (S, T, D order)
OBJECT_CLASS_CODES: dict[str, int] = {c: CLASS_CODES[c] for c in OBJECT_CLASSES}
CLASS_NAMES: dict[int, str] = {v: k for k, v in CLASS_CODES.items()}

#: frame key -> file suffix in the folder layout (``{frame:04d}_{suffix}``)
FOLDER_FILES = {
    "color": "color.png",
    "color_ir": "color_ir.png",
    "color_ir_mask": "color_ir_mask.png",
    "ir_l": "ir_l.png",
    "ir_r": "ir_r.png",
    "depth": "depth.exr",
    "disp": "disp.exr",
    "raw_depth": "simDepthImage.exr",
    "raw_disp": "rawDisp.exr",
    "instance": "mask.png",
    "normal": "normal.exr",
    "normal_png": "normal.png",
    "rgb_gt": "rgbGT.png",
}
#: folder-layout suffixes of the two JSON files beside every frame (``meta.json`` written last)
META_FILE, MASK_JSON_FILE = "meta.json", "mask.json"

#: frame key -> member name in a WebDataset shard sample
SHARD_MEMBERS = {
    "color": "color.png",
    "color_ir": "color_ir.png",
    "color_ir_mask": "color_ir_mask.png",
    "ir_l": "ir_l.png",
    "ir_r": "ir_r.png",
    "depth": "depth.exr",
    "disp": "disp.exr",
    "raw_depth": "raw_depth.exr",
    "raw_disp": "raw_disp.exr",
    "instance": "mask.png",
    "normal": "normal.exr",
}
#: the shard member holding the frame's metadata
META_MEMBER = "meta.json"
#: shard member -> frame key (inverse of SHARD_MEMBERS)
MEMBER_KEYS = {v: k for k, v in SHARD_MEMBERS.items()}
#: folder-layout file suffix -> shard member name (files copied byte for byte by ``pack``)
FOLDER_TO_MEMBER = {FOLDER_FILES[k]: m for k, m in SHARD_MEMBERS.items()} | {META_FILE: META_MEMBER}

#: frame key -> (dtype, ndim); ndim 3 means 3 channels
DTYPES = {
    "color": ("uint8", 3),
    "color_ir": ("uint8", 3),
    "color_ir_mask": ("uint8", 2),
    "rgb_gt": ("uint8", 3),
    "ir_l": ("uint8", 2),
    "ir_r": ("uint8", 2),
    "depth": ("float32", 2),
    "disp": ("float32", 2),
    "raw_depth": ("float32", 2),
    "raw_disp": ("float32", 2),
    "instance": ("uint16", 2),
    "cls": ("uint8", 2),
    "normal": ("float32", 3),
}

#: keys every stored frame has (the optional ones: colour registration, normals, rgb_gt)
REQUIRED_KEYS = ("color", "ir_l", "ir_r", "depth", "disp", "raw_depth", "raw_disp", "instance")
#: keys every ``meta.json`` has (see :mod:`hiss_gen.format.meta`)
META_KEYS = ("scene_id", "view", "split", "seed", "camera", "poses", "objects", "config_hash")
#: keys of ``meta["camera"]``: pixels, metres
CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy", "baseline", "min_depth", "max_depth")


def class_map(instance: np.ndarray, objects: dict) -> np.ndarray:
    """(H, W) uint16 instance ids + mask map ``{id: {"cls": "S"|"T"|"D", ...}}`` -> (H, W) uint8
    class codes (:data:`CLASS_CODES`; 0 for ids not in the map)."""
    lut = np.zeros(int(instance.max(initial=0)) + 1, np.uint8)
    for k, v in objects.items():
        if int(k) < len(lut):
            lut[int(k)] = CLASS_CODES[v["cls"]]
    return lut[instance]
