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
``cls``             (H, W)           uint8     0 background, 1 S, 2 T, 3 D
``normal``          (H, W, 3)        float32   unit normal, left IR camera frame (OpenCV)
==================  ===============  ========  ==========================================

Folder layout ``hiss`` (D3RoMa-compatible) file names per key are in :data:`FOLDER_FILES`;
the shard member names in :data:`SHARD_MEMBERS`.
"""

from __future__ import annotations

CLASS_CODES = {"background": 0, "S": 1, "T": 2, "D": 3}
CLASS_NAMES = {v: k for k, v in CLASS_CODES.items()}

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
