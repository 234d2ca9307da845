"""``hiss-gen validate``: every check of DATASET_FORMAT.md, on folder layouts and shards.

Frames are checked in worker processes (chunks of folder frames, or one shard per task) with a
bounded number of tasks in flight; each task returns only problems, per-frame statistics (a
few hundred numbers) and, for a handful of frames chosen up front, a thumbnail row, so memory
does not grow with the dataset.

Checks per frame (problem kind in brackets):

* every required / listed file exists [missing_file] and decodes [decode]
* dtypes and channel counts match the schema [dtype]; every image has the size the metadata
  gives [shape] (when all images agree with each other but not with the metadata, the metadata's
  intrinsics are wrong [intrinsics])
* intrinsics consistent with the image size: fx, fy > 0, principal point inside the image and
  near its centre [intrinsics]
* depth finite [nonfinite], non-negative and below ``max_gt_depth`` [depth_range]; raw depth
  where valid within the camera's [min_depth, max_depth] [depth_range]
* ``disp == fx*b/depth`` (0 where depth is 0) [disparity]; ``raw_disp == fx*b/raw_depth``,
  both zero together [raw_consistency]
* every instance id of ``mask.png`` is in its map (``mask.json`` / ``meta.objects``), classes are
  S, T or D, and mask.json equals meta.objects [mask_id]
* normals finite and unit length on surfaces [normal]
* registered colour (optional: datasets before it lack it): ``color_ir`` and ``color_ir_mask``
  come together, the mask is 0 / 255, 0 where there is no depth, and ``color_ir`` is 0 where
  the mask is [registration]
* sha256 of every file / shard equals the manifest's [checksum]
* photometric: the right IR sampled at (u - d, v), d = fx*b/depth, matches the left IR at (u, v)
  on diffuse (class D; optionally also background), non-occluded, non-edge pixels better than
  with a swapped, zero or doubled baseline (correlation of 1 px blurred images, robust to
  render noise), and, for clean images, well [photometric]
* metadata has the required keys [meta] and names the split it is stored in [split]

Dataset-level: a scene in two splits [split_overlap], the same frame twice [duplicate], frames
or shards on disk but not in the manifest [unlisted]; warnings (do not fail): scenes recorded
as failed [failed_scene], leftover temp files [temp_file], a blank IR image [blank_image],
raw-depth failure rates (hole, or depth more than 2 % off the GT, right of the matcher's left
band) where transparent or specular do not fail clearly more often than diffuse [hole_rate].
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hiss_gen.dataset.schema import CLASS_CODES, DTYPES, FOLDER_FILES, SHARD_MEMBERS

KINDS = {
    "missing_file": "a listed or required file is missing",
    "decode": "a file or shard does not decode (truncated, not an image)",
    "dtype": "dtype or channel count differs from the schema",
    "shape": "an image's size differs from the metadata's width x height",
    "intrinsics": "intrinsics inconsistent with the image size",
    "nonfinite": "NaN or inf in depth / disparity / normals",
    "depth_range": "depth negative, implausibly far, or raw depth outside the camera range",
    "disparity": "disparity is not fx*b/depth",
    "raw_consistency": "raw disparity and raw depth disagree (fx*b/raw_depth)",
    "mask_id": "an instance id is missing from the mask map (or a bad class)",
    "normal": "normals not unit length on surfaces",
    "registration": "registered colour (color_ir + mask) inconsistent with its mask or the depth",
    "checksum": "sha256 differs from the manifest",
    "photometric": "right IR at (u - d, v) does not match left IR at (u, v)",
    "meta": "meta.json missing required keys or not valid JSON",
    "split": "meta.json names another split than where the frame is stored",
    "split_overlap": "a scene is present in two splits",
    "duplicate": "the same frame (scene, view) is stored twice",
    "unlisted": "a frame or shard on disk is not in the manifest",
    "manifest": "manifest.json unreadable or inconsistent",
    "failed_scene": "scene recorded as failed in the manifest (warning)",
    "temp_file": "leftover temp file of an interrupted write (warning)",
    "blank_image": "an IR image is constant (warning)",
    "hole_rate": "transparent/specular raw depth (hole or > 2% off) not failing clearly more often "
                 "than diffuse (warning)",
    "incomplete": "scenes of the run are not in the manifest: a killed run, not yet resumed "
                  "(warning; error with --strict)",
    "no_manifest": "no manifest.json: checksums not verified, completeness unknown "
                   "(warning; error with --strict)",
    "unsafe_name": "a tar member name is absolute or climbs out with '..'",
}
WARNING_KINDS = {"failed_scene", "temp_file", "blank_image", "hole_rate", "incomplete", "no_manifest"}
STRICT_KINDS = {"incomplete", "no_manifest"}
"""warnings that ``strict`` turns into errors"""
REQUIRED_KEYS = ("color", "ir_l", "ir_r", "depth", "disp", "raw_depth", "raw_disp", "instance")
META_KEYS = ("scene_id", "view", "split", "seed", "camera", "poses", "objects", "config_hash")
CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy", "baseline", "min_depth", "max_depth")
DEPTH_BINS = np.linspace(0.0, 6.0, 61)  # 0.1 m bins; the last bin also takes everything beyond
_TMP_RE = re.compile(r"\.tmp")


@dataclass
class ValidateOptions:
    """Tolerances and resources of a validation run."""

    workers: int | None = None
    """worker processes (None: all cores; 1: in this process)"""
    disp_rtol: float = 1e-4
    """relative tolerance of disp == fx*b/depth (float32 EXR round-off is ~1e-7)"""
    disp_atol: float = 1e-4
    """absolute tolerance in px of the disparity checks"""
    max_gt_depth: float = 50.0
    """GT depth beyond this (m) is implausible for indoor scenes"""
    principal_tol: float = 0.25
    """|cx - (W-1)/2| must be below this fraction of W (same for cy, H)"""
    normal_tol: float = 0.05
    """| |n| - 1 | tolerance on surface pixels"""
    photometric_tol: float = 0.02
    """fail when the left IR correlates this much better with the right IR warped by -d, 0 or 2d
    (swapped images, no or doubled baseline) than by the GT disparity d (both blurred 1 px)"""
    photometric_min_ncc: float = 0.5
    """... or, for clean images (below), when the correlation at d is below this"""
    photometric_clean: float = 0.9
    """images whose noise allows a correlation of at least this count as clean"""
    photometric_min_std: float = 2.0
    """the check is skipped when the left image has less structure than this (grey levels)"""
    photometric_background: bool | None = None
    """also compare room/furniture pixels (class 0; D objects are always compared). None: when
    the image is at least ``photometric_background_min_width`` wide. Below that the dot pattern
    is sub-pixel and render noise and glossy furniture highlights dominate (measured: 64x36
    renders at 2 spp give false alarms, 320x180 at 8 spp peak sharply at the GT disparity)"""
    photometric_background_min_width: int = 160
    photometric_min_disp: float = 3.0
    """only pixels with a GT disparity of at least this (px) are compared (tiny images have too
    little: their frames are skipped, counted in the statistics)"""
    photometric_min_pixels: int = 64
    """fewer eligible pixels than this: the photometric check is skipped"""
    photometric: bool = True
    failure_rel: float = 0.02
    """raw depth off the GT by more than this fraction of it is a failure (as is a hole)"""
    failure_ratio: float = 2.0
    """[hole_rate] warns unless the T and the S failure rates are each at least this many times
    the diffuse (D) one ..."""
    failure_margin: float = 0.02
    """... and at least this much above it (absolute)"""
    failure_min_pixels: int = 1000
    """classes with fewer judged pixels than this over the dataset are not compared"""
    strict: bool = False
    """an incomplete dataset or one without manifest.json fails (``STRICT_KINDS`` are errors)"""
    thumbnails: int = 8
    """frames in the contact sheet (evenly spread over the dataset)"""
    thumb_width: int = 112
    """width in px of one contact-sheet cell"""
    chunk: int = 16
    """folder frames per worker task"""
    min_frames_per_worker: int = 100
    """fewer frames than this per reader process: use fewer processes (each costs ~1 s to start)"""


@dataclass
class Problem:
    kind: str
    where: str
    message: str
    strict: bool = False
    """``STRICT_KINDS`` count as errors (``ValidateOptions.strict``)"""

    @property
    def severity(self) -> str:
        if self.strict and self.kind in STRICT_KINDS:
            return "error"
        return "warning" if self.kind in WARNING_KINDS else "error"


@dataclass
class ValidationResult:
    root: str
    layouts: list[str]
    frames: int = 0
    """distinct frames (scene, view) found"""
    checked: int = 0
    """frame copies checked (a frame in both layouts counts twice)"""
    problems: list[Problem] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    thumbnails: list[tuple[str, np.ndarray]] = field(default_factory=list)

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]

    @property
    def ok(self) -> bool:
        return not self.errors

    def by_kind(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for p in self.problems:
            out[p.kind] = out.get(p.kind, 0) + 1
        return dict(sorted(out.items()))

    def to_json(self) -> dict:
        return {"root": self.root, "ok": self.ok, "layouts": self.layouts, "frames": self.frames,
                "checked": self.checked,
                "errors": len(self.errors), "warnings": len(self.problems) - len(self.errors),
                "problems_by_kind": self.by_kind(), "stats": self.stats,
                "problems": [asdict(p) | {"severity": p.severity} for p in self.problems]}


# =============================================================================================
# checks of one frame (pure functions of arrays + meta)
# =============================================================================================
def _camera(meta: dict) -> dict | None:
    cam = meta.get("camera")
    if not isinstance(cam, dict) or any(k not in cam for k in CAMERA_KEYS):
        return None
    return cam


def check_meta(meta: dict, where: str) -> list[Problem]:
    missing = [k for k in META_KEYS if k not in meta]
    cam = meta.get("camera")
    if isinstance(cam, dict):
        missing += [f"camera.{k}" for k in CAMERA_KEYS if k not in cam]
    return [Problem("meta", where, f"missing keys: {', '.join(missing)}")] if missing else []


def check_intrinsics(cam: dict, shape: tuple[int, int], where: str, opts: ValidateOptions,
                     what: str = "camera") -> list[Problem]:
    """fx, fy > 0; principal point inside and near the centre of an (H, W) image."""
    h, w = shape
    probs = []
    fx, fy, cx, cy = (float(cam[k]) for k in ("fx", "fy", "cx", "cy"))
    if not (fx > 0 and fy > 0):
        probs.append(f"fx, fy must be > 0, got {fx}, {fy}")
    if not (0 <= cx <= w - 1 and abs(cx - (w - 1) / 2) <= opts.principal_tol * w):
        probs.append(f"cx = {cx:.3f} does not fit width {w} (centre {(w - 1) / 2:.1f})")
    if not (0 <= cy <= h - 1 and abs(cy - (h - 1) / 2) <= opts.principal_tol * h):
        probs.append(f"cy = {cy:.3f} does not fit height {h} (centre {(h - 1) / 2:.1f})")
    return [Problem("intrinsics", where, f"{what}: {p}") for p in probs]


def check_shapes(frame: dict, meta: dict, names: dict, where: str, opts: ValidateOptions) -> tuple[list[Problem], set]:
    """dtype/channels per schema and size per metadata. Returns problems and the keys whose
    arrays are unusable for the value checks."""
    probs, bad = [], set()
    cam = _camera(meta)
    for k, a in frame.items():
        if k not in DTYPES or k == "cls":
            continue
        dt, nd = DTYPES[k]
        if a.dtype != np.dtype(dt) or a.ndim != nd or (nd == 3 and a.shape[2] != 3):
            probs.append(Problem("dtype", names.get(k, where), f"{k}: {a.dtype} {a.shape}, expected {dt} "
                                 f"{'(H, W)' if nd == 2 else '(H, W, 3)'}"))
            bad.add(k)
    if cam is None:
        return probs, bad | set(frame)
    ir_hw = (int(cam["height"]), int(cam["width"]))
    col = cam.get("color") or {}
    col_hw = (int(col.get("height", ir_hw[0])), int(col.get("width", ir_hw[1])))
    sizes = {k: a.shape[:2] for k, a in frame.items() if k not in bad and k != "cls"}
    ir_sizes = {k: s for k, s in sizes.items() if k not in ("color",)}
    distinct = set(ir_sizes.values())
    if len(distinct) == 1 and ir_hw not in distinct and len(ir_sizes) >= 3:
        (hw,) = distinct
        probs.append(Problem("intrinsics", names.get("meta", where),
                             f"metadata says {ir_hw[1]}x{ir_hw[0]} but every image is {hw[1]}x{hw[0]}"))
        return probs, bad | set(frame)
    for k, s in sizes.items():
        exp = col_hw if k == "color" else ir_hw
        if s != exp:
            probs.append(Problem("shape", names.get(k, where), f"{k} is {s[1]}x{s[0]}, metadata says {exp[1]}x{exp[0]}"))
            bad.add(k)
    probs += check_intrinsics(cam, ir_hw, names.get("meta", where), opts)
    if col:
        probs += check_intrinsics(col, col_hw, names.get("meta", where), opts, "color camera")
    return probs, bad


def occlusion_mask(xr: np.ndarray, margin: float = 0.5) -> np.ndarray:
    """(H, W) right-image x of every left pixel -> True where the left pixel is hidden in the
    right view: a pixel further right in the row lands at or left of it (order reversal)."""
    rmin = np.minimum.accumulate(xr[:, ::-1], axis=1)[:, ::-1]
    nxt = np.concatenate([rmin[:, 1:], np.full((xr.shape[0], 1), np.inf)], axis=1)
    return xr > nxt - margin


def noise_sigma(img: np.ndarray) -> float:
    """Per-pixel noise standard deviation of an image (grey levels), Immerkaer's estimator: the
    mean absolute response to a Laplacian-difference kernel that cancels smooth content."""
    import cv2

    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    r = cv2.filter2D(img.astype(np.float32), -1, k)[1:-1, 1:-1]
    return float(np.sqrt(np.pi / 2) * np.abs(r).mean() / 6.0) if r.size else 0.0


def photometric_consistency(ir_l: np.ndarray, ir_r: np.ndarray, disp: np.ndarray, eligible: np.ndarray,
                            sigma: float = 1.0, min_disp: float = 3.0) -> dict:
    """How well the right IR sampled at (u - s*d, v) matches the left IR at (u, v), for the
    ground-truth disparity d (s = 1) and for the geometric mistakes s = -1 (images swapped or
    the right camera on the wrong side), s = 0 (no baseline) and s = 2 (baseline doubled).

    Over eligible, non-occluded pixels with d >= ``min_disp`` px (so every alternative is at
    least that far from the truth) away from disparity edges and image borders, both images
    blurred by a Gaussian of ``sigma`` px (renders at low spp are noisy per pixel). Returns
    ``ncc`` the normalised cross-correlation at s = 1, ``ncc_alt`` the best at s in {-1, 0, 2},
    ``mad`` the median |left - warped right| at s = 1 (grey levels, unblurred), ``std`` the left
    image's blurred standard deviation, ``ncc_max`` the correlation perfectly aligned images
    would reach given the images' noise (signal / (signal + blurred noise) variance, noise by
    :func:`noise_sigma`), ``n`` pixels."""
    import cv2

    h, w = disp.shape
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    scales = (1.0, -1.0, 0.0, 2.0)
    # where d < min_disp the alternatives are within a pixel or two of the truth: not telling
    m = eligible & (disp >= min_disp) & ~occlusion_mask(uu - disp)
    for sc in scales:
        x = uu - sc * disp
        m &= (x >= 1) & (x <= w - 2)
    gx = np.abs(np.diff(disp, axis=1, prepend=disp[:, :1])) + np.abs(np.diff(disp, axis=1, append=disp[:, -1:]))
    gy = np.abs(np.diff(disp, axis=0, prepend=disp[:1])) + np.abs(np.diff(disp, axis=0, append=disp[-1:]))
    edge = cv2.dilate(((gx + gy) > 0.5).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    m &= ~edge
    n = int(m.sum())
    out = {"n": n, "ncc": float("nan"), "ncc_alt": float("nan"), "mad": float("nan"), "std": 0.0, "ncc_max": 0.0}
    if n < 2:
        return out
    left, right = ir_l.astype(np.float32), ir_r.astype(np.float32)
    lb, rb = cv2.GaussianBlur(left, (0, 0), sigma), cv2.GaussianBlur(right, (0, 0), sigma)
    a = lb[m] - lb[m].mean()

    def ncc(sc: float) -> float:
        b = cv2.remap(rb, uu - np.float32(sc) * disp, vv, cv2.INTER_LINEAR)[m]
        b = b - b.mean()
        den = float(np.sqrt((a * a).sum() * (b * b).sum()))
        return float((a * b).sum() / den) if den > 0 else 0.0

    out["ncc"] = ncc(1.0)
    out["ncc_alt"] = max(ncc(sc) for sc in scales[1:])
    out["mad"] = float(np.median(np.abs(left - cv2.remap(right, uu - disp, vv, cv2.INTER_LINEAR))[m]))
    out["std"] = float(lb[m].std())
    # white noise of variance s2 keeps s2 / (4 pi sigma^2) of it after a Gaussian blur of sigma
    noise_b = 0.5 * (noise_sigma(left) ** 2 + noise_sigma(right) ** 2) / (4 * np.pi * sigma**2)
    signal = max(out["std"] ** 2 - noise_b, 0.0)
    out["ncc_max"] = signal / (signal + noise_b) if signal + noise_b > 0 else 0.0
    return out


def check_values(frame: dict, meta: dict, objects: dict, names: dict, where: str, opts: ValidateOptions,
                 bad: set) -> tuple[list[Problem], dict]:
    """Value checks and statistics of a frame whose arrays passed :func:`check_shapes`."""
    from hiss_gen.dataset.reader import class_map
    from hiss_gen.sensor_stats import failure_counts, raw_stats

    probs: list[Problem] = []
    stats: dict = {}
    cam = _camera(meta)
    ok = {k: a for k, a in frame.items() if k not in bad}
    fxb = float(cam["fx"]) * float(cam["baseline"])
    lo, hi = float(cam["min_depth"]), float(cam["max_depth"])

    for k in ("depth", "disp", "raw_depth", "raw_disp", "normal"):
        if k in ok and not np.isfinite(ok[k]).all():
            n = int((~np.isfinite(ok[k])).sum())
            probs.append(Problem("nonfinite", names.get(k, where), f"{k}: {n} NaN/inf pixels"))
            ok[k] = np.nan_to_num(ok[k], nan=0.0, posinf=0.0, neginf=0.0)
            bad = bad | {k}
    depth = ok.get("depth")
    if depth is not None:
        neg = int((depth < 0).sum())
        far = int((depth > opts.max_gt_depth).sum())
        if neg or far:
            probs.append(Problem("depth_range", names["depth"], f"depth: {neg} pixels < 0, {far} pixels > {opts.max_gt_depth} m"))
        valid = depth > 0
        stats["depth_hist"] = np.histogram(np.minimum(depth[valid], DEPTH_BINS[-1] - 1e-6), DEPTH_BINS)[0].tolist()
        stats["depth_out_of_range"] = int((valid & ((depth < lo) | (depth > hi))).sum())
        stats["depth_valid"] = int(valid.sum())
    if depth is not None and "disp" in ok and "depth" not in bad and "disp" not in bad:
        disp = ok["disp"].astype(np.float64)
        z = depth.astype(np.float64)
        expect = np.where(z > 0, fxb / np.where(z > 0, z, 1.0), 0.0)
        err = np.abs(disp - expect)
        badpx = err > np.maximum(opts.disp_atol, opts.disp_rtol * np.abs(expect))
        if badpx.any():
            i = np.unravel_index(np.argmax(err), err.shape)
            probs.append(Problem("disparity", names["disp"],
                                 f"{int(badpx.sum())} pixels differ from fx*b/depth (fx*b = {fxb:.4f}); worst at "
                                 f"(v={i[0]}, u={i[1]}): {disp[i]:.4f} vs {expect[i]:.4f} px"))
    rd, rp = ok.get("raw_depth"), ok.get("raw_disp")
    if rd is not None:
        v = rd > 0
        out = int((v & ((rd < lo * (1 - 1e-4)) | (rd > hi * (1 + 1e-4)))).sum()) + int((rd < 0).sum())
        if out:
            probs.append(Problem("depth_range", names["raw_depth"], f"raw depth: {out} valid pixels outside [{lo}, {hi}] m"))
    if rd is not None and rp is not None and not ({"raw_depth", "raw_disp"} & bad):
        both = (rd > 0) != (rp > 0)
        rdz = rd.astype(np.float64)
        exp = np.where(rdz > 0, fxb / np.where(rdz > 0, rdz, 1.0), 0.0)
        mism = (rd > 0) & (np.abs(rp - exp) > np.maximum(1e-3, 1e-3 * exp))
        if both.any() or mism.any():
            probs.append(Problem("raw_consistency", names["raw_disp"],
                                 f"{int(both.sum())} pixels valid in only one of raw_disp/raw_depth, "
                                 f"{int(mism.sum())} with raw_disp != fx*b/raw_depth"))
    inst = ok.get("instance")
    cls = None
    if inst is not None:
        ids = np.unique(inst)
        ids = [int(i) for i in ids if i != 0]
        missing = [i for i in ids if str(i) not in objects]
        badcls = [k for k, o in objects.items() if not isinstance(o, dict) or o.get("cls") not in ("S", "T", "D")]
        if missing:
            probs.append(Problem("mask_id", names["instance"], f"instance ids {missing} are not in the mask map "
                                 f"(ids there: {sorted(objects, key=lambda s: int(s) if s.isdigit() else 0)})"))
        if badcls:
            probs.append(Problem("mask_id", names.get("mask_json", where), f"objects {badcls} have no class S, T or D"))
        if not missing and not badcls:
            cls = class_map(inst, objects)
            stats["class_pixels"] = np.bincount(cls.ravel(), minlength=4)[:4].tolist()
    nrm = ok.get("normal")
    if nrm is not None and depth is not None and "normal" not in bad:
        surf = depth > 0
        ln = np.linalg.norm(nrm[surf], axis=-1)
        off = int((np.abs(ln - 1) > opts.normal_tol).sum())
        if off > 0.01 * max(1, surf.sum()):
            probs.append(Problem("normal", names["normal"], f"{off} surface pixels with |n| not 1"))
    for k in ("ir_l", "ir_r"):
        if k in ok and ok[k].size and int(ok[k].max()) == int(ok[k].min()):
            probs.append(Problem("blank_image", names[k], f"{k} is constant ({int(ok[k].max())})"))
    if cls is not None and depth is not None and rp is not None and "disp" in ok and "raw_disp" not in bad:
        st = raw_stats({"depth": depth, "disp": ok["disp"], "raw_disp": rp, "cls": cls}, lo, hi)
        stats["raw"] = st
        gt_ok = (depth >= lo) & (depth <= hi)
        holes = []
        for c in range(4):
            m = gt_ok & (cls == c)
            holes.append([int(m.sum()), int((m & (rp <= 0)).sum())])
        stats["holes"] = holes
        if "raw_depth" not in bad:
            band = meta.get("sgbm", {}).get("band", 0) if isinstance(meta.get("sgbm"), dict) else 0
            stats["fail"] = failure_counts(depth, rd, cls, lo, hi, int(band or 0), opts.failure_rel)
    if (opts.photometric and cls is not None and depth is not None and not ({"ir_l", "ir_r", "depth"} & bad)
            and "ir_l" in ok and "ir_r" in ok):
        z = depth.astype(np.float64)
        d = np.where(z > 0, fxb / np.where(z > 0, z, 1.0), 0.0).astype(np.float32)
        bg = opts.photometric_background
        if bg is None:  # auto: tiny renders do not resolve the dots; glossy furniture then misleads
            bg = ok["ir_l"].shape[1] >= opts.photometric_background_min_width
        classes = (0, 3) if bg else (3,)
        pc = photometric_consistency(ok["ir_l"], ok["ir_r"], d, np.isin(cls, classes),
                                     min_disp=opts.photometric_min_disp)
        if pc["n"] >= opts.photometric_min_pixels and pc["std"] >= opts.photometric_min_std:
            stats["photometric_ncc"] = pc["ncc"]
            stats["photometric_mad"] = pc["mad"]
            why = None
            if pc["ncc"] < pc["ncc_alt"] - opts.photometric_tol:
                why = (f"the images line up better with a swapped, zero or doubled baseline "
                       f"(correlation {pc['ncc_alt']:.3f}) than with the GT disparity ({pc['ncc']:.3f})")
            elif pc["ncc_max"] >= opts.photometric_clean and pc["ncc"] < opts.photometric_min_ncc:
                why = (f"correlation {pc['ncc']:.3f} at the GT disparity although the images' noise allows "
                       f"{pc['ncc_max']:.3f} (need >= {opts.photometric_min_ncc})")
            if why:
                probs.append(Problem("photometric", names["ir_r"],
                                     f"right IR at (u - d, v) does not match left IR: {why}; {pc['n']} diffuse pixels"))
        else:
            stats["photometric_skipped"] = 1
    return probs, stats


def check_frame(frame: dict, meta: dict, objects: dict | None, names: dict, where: str,
                opts: ValidateOptions, decode_failed: Iterable[str] = ()) -> tuple[list[Problem], dict]:
    """All per-frame checks. ``names``: frame key -> file / member name used in messages;
    ``objects``: the mask map (mask.json or meta.objects). Returns (problems, statistics)."""
    probs = check_meta(meta, names.get("meta", where))
    if _camera(meta) is None:
        return probs, {}
    objects = objects if objects is not None else meta.get("objects", {})
    shp, bad = check_shapes(frame, meta, names, where, opts)
    probs += shp
    vp, stats = check_values(frame, meta, objects, names, where, opts, bad | set(decode_failed))
    return probs + vp + check_registered_color(frame, names, where, bad | set(decode_failed)), stats


def check_registered_color(frame: dict, names: dict, where: str, bad: set) -> list[Problem]:
    """``color_ir`` / ``color_ir_mask`` (the colour image warped into the left IR camera, see
    :mod:`hiss_gen.sensor.registration`): both or neither, mask 0 / 255, 0 where there is no
    depth, colour 0 where the mask is 0."""
    have = [k for k in ("color_ir", "color_ir_mask") if k in frame]
    if not have:
        return []
    if len(have) == 1:
        other = ({"color_ir", "color_ir_mask"} - set(have)).pop()
        return [Problem("registration", names.get(other, where), f"{have[0]} present but {other} missing")]
    if bad & {"color_ir", "color_ir_mask"}:
        return []
    m, c = frame["color_ir_mask"], frame["color_ir"]
    mw = names.get("color_ir_mask", where)
    probs = []
    if not np.isin(m, (0, 255)).all():
        probs.append(Problem("registration", mw, f"mask values {sorted(np.unique(m).tolist())[:6]}, expected 0 / 255"))
    if "depth" in frame and "depth" not in bad and frame["depth"].shape == m.shape:
        n = int(((m > 0) & ~(frame["depth"] > 0)).sum())
        if n:
            probs.append(Problem("registration", mw, f"{n} pixels marked valid without GT depth"))
    n = int(((m == 0) & np.any(c != 0, axis=-1)).sum())
    if n:
        probs.append(Problem("registration", names.get("color_ir", where),
                             f"{n} pixels non-zero where color_ir_mask is 0"))
    return probs


# =============================================================================================
# reading: folder frames and shard samples
# =============================================================================================
def _decode(data: bytes, name: str) -> np.ndarray:
    from hiss_gen.dataset.shards import decode_member

    return decode_member(data, name)


def _thumb(frame: dict, meta: dict, opts: ValidateOptions) -> np.ndarray | None:
    from hiss_gen.dataset.report import thumbnail_row

    try:
        return thumbnail_row(frame, meta, opts.thumb_width)
    except Exception:
        return None


def _frame_info(meta: dict, split_at: str) -> dict:
    objs = meta.get("objects", {}) if isinstance(meta.get("objects"), dict) else {}
    per = {"S": 0, "T": 0, "D": 0}
    for o in objs.values():
        if isinstance(o, dict) and o.get("cls") in per:
            per[o["cls"]] += 1
    cam = meta.get("camera", {}) if isinstance(meta.get("camera"), dict) else {}
    return {"scene_id": meta.get("scene_id"), "view": meta.get("view"), "split": split_at,
            "meta_split": meta.get("split"), "recipe": meta.get("recipe", "?"), "objects": per,
            "scene_index": meta.get("scene_index"),
            "camera": {k: cam.get(k) for k in ("name", "width", "height", "fx", "fy", "cx", "cy", "baseline")}}


def check_folder_frame(root: str, prefix_rel: str, checksums: dict[str, str] | None,
                       opts: ValidateOptions, want_thumb: bool) -> dict:
    """Check one folder-layout frame ``{root}/{prefix_rel}_*``. Returns a result dict with
    ``problems``, ``stats``, ``info`` and optionally ``thumb``."""
    from hiss_gen.dataset.codecs import CodecError

    rootp = Path(root)
    prefix = rootp / prefix_rel
    probs: list[Problem] = []
    names = {k: f"{prefix_rel}_{s}" for k, s in FOLDER_FILES.items()}
    names["meta"], names["mask_json"] = f"{prefix_rel}_meta.json", f"{prefix_rel}_mask.json"
    split_at = Path(prefix_rel).parts[0]
    listed = set(checksums or {})
    present = {p.name: p for p in prefix.parent.glob(f"{prefix.name}_*") if not _TMP_RE.search(p.name)}

    def read(rel: str) -> bytes | None:
        p = rootp / rel
        if not p.is_file():
            return None
        data = p.read_bytes()
        if checksums is not None and rel in checksums and hashlib.sha256(data).hexdigest() != checksums[rel]:
            probs.append(Problem("checksum", rel, "sha256 differs from manifest.json"))
        return data

    meta_b = read(names["meta"])
    meta: dict = {}
    if meta_b is None:
        probs.append(Problem("missing_file", names["meta"], "meta.json missing"))
    else:
        try:
            meta = json.loads(meta_b)
        except ValueError as e:
            probs.append(Problem("meta", names["meta"], f"not valid JSON: {e}"))
    mask_b = read(names["mask_json"])
    objects = None
    if mask_b is None:
        probs.append(Problem("missing_file", names["mask_json"], "mask.json missing"))
    else:
        try:
            objects = json.loads(mask_b)
            if meta and objects != meta.get("objects"):
                probs.append(Problem("mask_id", names["mask_json"], "mask.json differs from meta.json objects"))
        except ValueError as e:
            probs.append(Problem("decode", names["mask_json"], f"not valid JSON: {e}"))
    frame, failed = {}, []
    for k, suffix in FOLDER_FILES.items():
        rel = names[k]
        data = read(rel)
        if data is None:
            if k in REQUIRED_KEYS or rel in listed:
                probs.append(Problem("missing_file", rel, f"{k} missing"))
            continue
        if k == "normal_png":
            continue
        try:
            frame[k] = _decode(data, rel)
        except CodecError as e:
            probs.append(Problem("decode", rel, str(e)))
            failed.append(k)
    for rel in sorted(listed):
        if Path(rel).name not in present:
            if not any(p.where == rel for p in probs):
                probs.append(Problem("missing_file", rel, "listed in manifest.json but missing"))
    stats: dict = {}
    if meta:
        p2, stats = check_frame(frame, meta, objects, names, prefix_rel, opts, failed)
        probs += p2
        if meta.get("split") != split_at:
            probs.append(Problem("split", names["meta"], f"meta split {meta.get('split')!r} but stored under {split_at!r}/"))
    res = {"where": prefix_rel, "problems": probs, "stats": stats, "info": _frame_info(meta, split_at), "layout": "hiss"}
    if want_thumb and meta and not failed:
        res["thumb"] = _thumb(frame, meta, opts)
    return res


class _HashReader:
    """Read-through sha256 of a file streamed by tarfile."""

    def __init__(self, f):
        self.f, self.h = f, hashlib.sha256()

    def read(self, n=-1):
        b = self.f.read(n)
        self.h.update(b)
        return b

    def finish(self) -> str:
        while b := self.f.read(1 << 20):
            self.h.update(b)
        return self.h.hexdigest()


def check_shard(root: str, shard_rel: str, sha256: str | None, opts: ValidateOptions, thumb_keys: set) -> dict:
    """Check every sample of a shard (and its sha256). Returns {"frames": [frame results],
    "problems": [shard-level problems]}."""
    import tarfile

    from webdataset.tariterators import base_plus_ext

    from hiss_gen.dataset.codecs import CodecError
    from hiss_gen.dataset.shards import META_MEMBER, MEMBER_KEYS, SHARD_RE

    path = Path(root) / shard_rel
    m = SHARD_RE.match(path.name)
    split_at = m["split"] if m else "?"
    shard_probs: list[Problem] = []
    results = []

    def finish_sample(key: str, members: dict[str, bytes]) -> None:
        where = f"{shard_rel}:{key}"
        names = {k: f"{where}.{mem}" for k, mem in SHARD_MEMBERS.items()}
        names["meta"] = f"{where}.{META_MEMBER}"
        probs = []
        meta = {}
        if META_MEMBER not in members:
            probs.append(Problem("missing_file", names["meta"], "meta.json missing"))
        else:
            try:
                meta = json.loads(members[META_MEMBER])
            except ValueError as e:
                probs.append(Problem("meta", names["meta"], f"not valid JSON: {e}"))
        frame, failed = {}, []
        for k in REQUIRED_KEYS:
            if SHARD_MEMBERS[k] not in members:
                probs.append(Problem("missing_file", names[k], f"{k} missing"))
        for mem, data in members.items():
            k = MEMBER_KEYS.get(mem)
            if k is None:
                continue
            try:
                frame[k] = _decode(data, names[k])
            except CodecError as e:
                probs.append(Problem("decode", names[k], str(e)))
                failed.append(k)
        stats = {}
        if meta:
            p2, stats = check_frame(frame, meta, None, names, where, opts, failed)
            probs += p2
            if meta.get("split") != split_at:
                probs.append(Problem("split", names["meta"], f"meta split {meta.get('split')!r} but stored in a {split_at!r} shard"))
            sid = meta.get("scene_id")
            if sid is not None and f"{sid}/{int(meta.get('view', -1)):03d}" != key:
                probs.append(Problem("meta", names["meta"], f"key {key!r} does not match scene_id/view {sid}/{meta.get('view')}"))
        res = {"where": where, "problems": probs, "stats": stats, "info": _frame_info(meta, split_at), "layout": "shards"}
        if key in thumb_keys and meta and not failed:
            res["thumb"] = _thumb(frame, meta, opts)
        results.append(res)

    if not path.is_file():
        return {"frames": [], "problems": [Problem("missing_file", shard_rel, "shard missing")]}
    with open(path, "rb") as f:
        hr = _HashReader(f)
        cur_key, cur = None, {}
        try:
            with tarfile.open(fileobj=hr, mode="r|") as tar:
                for ti in tar:
                    if ti.name.startswith("/") or ".." in ti.name.replace("\\", "/").split("/"):
                        shard_probs.append(Problem("unsafe_name", f"{shard_rel}:{ti.name}",
                                                   "unsafe member name (absolute or with '..'): extracting "
                                                   "it would write outside the target folder"))
                        continue
                    if not ti.isfile():
                        continue
                    key, ext = base_plus_ext(ti.name)
                    data = tar.extractfile(ti).read()
                    if len(data) != ti.size:
                        raise tarfile.ReadError(f"member {ti.name} truncated")
                    if key != cur_key:
                        if cur_key is not None:
                            finish_sample(cur_key, cur)
                        cur_key, cur = key, {}
                    cur[ext.lower()] = data
            if cur_key is not None:
                finish_sample(cur_key, cur)
        except (tarfile.TarError, EOFError, OSError) as e:
            shard_probs.append(Problem("decode", shard_rel, f"broken tar after {len(results)} samples: {e}"))
        digest = hr.finish()
    if sha256 is not None and digest != sha256:
        shard_probs.append(Problem("checksum", shard_rel, "sha256 differs from manifest.json"))
    return {"frames": results, "problems": shard_probs}


def _folder_task(root, items, opts):
    return [check_folder_frame(root, rel, sums, opts, thumb) for rel, sums, thumb in items]


def _shard_task(root, rel, sha, opts, thumb_keys):
    return check_shard(root, rel, sha, opts, thumb_keys)


# =============================================================================================
# the dataset
# =============================================================================================
def _find_folder_frames(root: Path) -> list[str]:
    out = []
    for split_dir in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")
                            and p.name not in ("shards", "logs")):
        for mp in split_dir.rglob("*_meta.json"):
            if not _TMP_RE.search(mp.name):
                out.append(mp.relative_to(root).as_posix()[: -len("_meta.json")])
    return sorted(out)


def _bounded_map(pool, tasks: Iterator[tuple], limit: int) -> Iterator:
    """Submit ``(fn, *args)`` tasks with at most ``limit`` in flight; yield results as done."""
    pending = set()
    for t in tasks:
        pending.add(pool.submit(*t))
        if len(pending) >= limit:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
    while pending:
        done, pending = wait(pending, return_when=FIRST_COMPLETED)
        for fut in done:
            yield fut.result()


class _Stats:
    """Streaming accumulator of the per-frame statistics."""

    def __init__(self):
        self.depth_hist = np.zeros(len(DEPTH_BINS) - 1, np.int64)
        self.class_pixels = np.zeros(4, np.int64)
        self.holes = np.zeros((4, 2), np.int64)
        self.fail = np.zeros((4, 3), np.int64)
        self.raw: dict = {}
        self.recipes: dict[str, int] = {}
        self.splits: dict[str, dict] = {}
        self.classes = {c: {"objects": 0, "frames": 0} for c in ("S", "T", "D")}
        self.mad: list[float] = []
        self.ncc: list[float] = []
        self.photo_skipped = 0
        self.depth_oor = self.depth_valid = 0
        self.cameras: dict[str, dict] = {}
        self.scene_splits: dict[str, set] = {}
        self.frame_keys: dict[tuple, list[str]] = {}
        self.scenes_counted: set = set()
        self.seen: set = set()

    def add(self, r: dict) -> bool:
        """Record a checked frame; statistics count each (scene, view) once even when both
        layouts hold it. Returns True when the frame was new."""
        from hiss_gen.sensor_stats import accumulate

        s, info = r["stats"], r["info"]
        sid = info.get("scene_id")
        if sid is not None:
            self.frame_keys.setdefault((r["layout"], sid, info.get("view")), []).append(r["where"])
            self.scene_splits.setdefault(sid, set()).add(info["split"])
            if (sid, info.get("view")) in self.seen:
                return False
            self.seen.add((sid, info.get("view")))
        if "depth_hist" in s:
            self.depth_hist += np.asarray(s["depth_hist"], np.int64)
            self.depth_oor += s["depth_out_of_range"]
            self.depth_valid += s["depth_valid"]
        if "class_pixels" in s:
            self.class_pixels += np.asarray(s["class_pixels"], np.int64)
        if "holes" in s:
            self.holes += np.asarray(s["holes"], np.int64)
        if "fail" in s:
            self.fail += np.asarray(s["fail"], np.int64)
        if "raw" in s:
            accumulate(self.raw, s["raw"])
        if "photometric_mad" in s:
            self.mad.append(float(s["photometric_mad"]))
            self.ncc.append(float(s["photometric_ncc"]))
        self.photo_skipped += int(s.get("photometric_skipped", 0))
        if sid is None:
            return True
        self.recipes[info["recipe"]] = self.recipes.get(info["recipe"], 0) + 1
        sp = self.splits.setdefault(info["split"], {"frames": 0, "scenes": set()})
        sp["frames"] += 1
        sp["scenes"].add(sid)
        for c, n in info["objects"].items():
            self.classes[c]["frames"] += int(n > 0)
            if sid not in self.scenes_counted:
                self.classes[c]["objects"] += n
        self.scenes_counted.add(sid)
        cam = info.get("camera") or {}
        ck = json.dumps(cam, sort_keys=True)
        if ck not in self.cameras:
            self.cameras[ck] = {**cam, "frames": 0}
        self.cameras[ck]["frames"] += 1
        return True

    def to_json(self) -> dict:
        from hiss_gen.sensor_stats import failure_rates, summarise

        names = ("background", "S", "T", "D")
        tot = max(1, int(self.class_pixels.sum()))
        return {
            "depth_hist": {"edges_m": DEPTH_BINS.tolist(), "counts": self.depth_hist.tolist()},
            "depth_outside_camera_range_frac": self.depth_oor / self.depth_valid if self.depth_valid else 0.0,
            "class_pixel_frac": {n: int(self.class_pixels[i]) / tot for i, n in enumerate(names)},
            "raw_hole_rate": {n: (int(self.holes[i, 1]) / int(self.holes[i, 0]) if self.holes[i, 0] else None)
                              for i, n in enumerate(names)},
            # hole, or raw depth off the GT by more than failure_rel of it, right of the left band
            "raw_failure_rate": failure_rates(self.fail.tolist()),
            "raw_failure_pixels": {n: int(self.fail[i, 0]) for i, n in enumerate(names)},
            "raw": {k: {kk: (None if isinstance(vv, float) and np.isnan(vv) else vv) for kk, vv in v.items()}
                    for k, v in summarise(self.raw).items()},
            "recipes": dict(sorted(self.recipes.items())),
            "splits": {k: {"frames": v["frames"], "scenes": len(v["scenes"])} for k, v in sorted(self.splits.items())},
            "classes": self.classes,
            "photometric_mad": {"median": float(np.median(self.mad)) if self.mad else None,
                                "max": float(np.max(self.mad)) if self.mad else None, "frames": len(self.mad)},
            "photometric_ncc": {"median": float(np.median(self.ncc)) if self.ncc else None,
                                "min": float(np.min(self.ncc)) if self.ncc else None, "frames": len(self.ncc),
                                "skipped": self.photo_skipped},
            "cameras": list(self.cameras.values()),
        }


def failure_rate_problems(rates: dict, pixels, opts: ValidateOptions) -> list[Problem]:
    """[hole_rate] warnings: T or S raw depth not failing clearly more often than D (failure =
    hole or more than ``opts.failure_rel`` off; ``rates`` per class name, ``pixels`` judged per
    class code). On a real D415 at tabletop range glass and metal fail several times as often as
    diffuse surfaces."""
    d = rates.get("D")
    if d is None or pixels[CLASS_CODES["D"]] < opts.failure_min_pixels:
        return []
    need = max(opts.failure_ratio * d, d + opts.failure_margin)
    out = []
    for c, name in (("T", "transparent"), ("S", "specular")):
        r = rates.get(c)
        if r is not None and pixels[CLASS_CODES[c]] >= opts.failure_min_pixels and r < need:
            out.append(Problem("hole_rate", c, f"raw-depth failure rate (hole or > {opts.failure_rel:.0%} off) of "
                               f"{name} ({r:.3f}) is not clearly above diffuse ({d:.3f}; want >= {need:.3f}, "
                               f"{opts.failure_ratio:g}x); views too far for see-through/mirror errors to "
                               f"exceed {opts.failure_rel:.0%}? (try --view-profile tabletop)"))
    return out


def validate(root, opts: ValidateOptions | None = None, progress: bool = False) -> ValidationResult:
    """Validate the dataset at ``root`` (folder layout, shards, or both, with or without a
    manifest). Returns a :class:`ValidationResult`; ``result.ok`` is True when there are no errors."""
    from hiss_gen.dataset import manifest as mf
    from hiss_gen.dataset.shards import list_shards

    opts = opts or ValidateOptions()
    root = Path(root)
    if not root.is_dir():
        from hiss_gen.errors import HissError

        raise HissError(f"{root}: not a folder")
    problems: list[Problem] = []
    man = None
    try:
        man = mf.load(root)
    except mf.ManifestError as e:
        problems.append(Problem("manifest", str(root / mf.MANIFEST), str(e)))
    shards_dir = root / "shards" if (root / "shards").is_dir() else root
    shard_files = [p.relative_to(root).as_posix() for p in list_shards(shards_dir)]
    folder_frames = _find_folder_frames(root) if shards_dir != root or not shard_files else []
    layouts = (["hiss"] if folder_frames else []) + (["shards"] if shard_files else [])
    res = ValidationResult(str(root), layouts)

    # what the manifest promises
    frame_sums: dict[str, dict[str, str]] = {}
    failed_idx: set = set()
    shard_sums: dict[str, str] = {}
    if man is not None:
        layout = man.data.get("layout", "hiss")
        for s in man.failed_scenes():
            failed_idx.add(s["index"])
            problems.append(Problem("failed_scene", f"scene {s['index']}",
                                    f"{s.get('recipe')} seed {s.get('seed')}: {s.get('error')}"))
        if layout in ("hiss", "both"):
            for _, f in man.frames():
                for rel, sha in f.get("files", {}).items():
                    pre = rel.rsplit("/", 1)
                    frame_sums.setdefault(f"{pre[0]}/{pre[1].split('_', 1)[0]}", {})[rel] = sha
        for sh in man.data.get("shards", []):
            shard_sums[sh["path"]] = sh["sha256"]
        for rel in sorted(set(frame_sums) - set(folder_frames)):
            missing = sorted(r for r in frame_sums[rel] if not (root / r).is_file())
            if missing:
                problems.append(Problem("missing_file", f"{rel}_meta.json" if f"{rel}_meta.json" in missing else missing[0],
                                        f"frame listed in manifest.json is missing {len(missing)} files: "
                                        + ", ".join(Path(m).name for m in missing[:4])))
        for rel in sorted(set(shard_sums) - set(shard_files)):
            problems.append(Problem("missing_file", rel, "shard listed in manifest.json is missing"))
        for rel in shard_files:
            if rel not in shard_sums:
                problems.append(Problem("unlisted", rel, "shard not in manifest.json"))
        planned = int(man.data.get("planned_scenes") or 0)
        expected = max(planned, 1 + max(man.scenes, default=-1))
        missing_scenes = [i for i in range(expected) if i not in man.scenes]
        if missing_scenes:
            problems.append(Problem("incomplete", str(root / mf.MANIFEST),
                                    f"incomplete: {len(missing_scenes)} scenes missing of {expected} "
                                    f"(e.g. index {missing_scenes[0]}); resume the run with the same command",
                                    strict=opts.strict))
    elif (folder_frames or shard_files) and not any(p.kind == "manifest" for p in problems):
        problems.append(Problem("no_manifest", str(root / mf.MANIFEST),
                                "no manifest: checksums not verified (and whether scenes are missing is "
                                "unknown)", strict=opts.strict))
    for p in sorted(root.rglob("*")):
        if p.is_file() and _TMP_RE.search(p.name):
            problems.append(Problem("temp_file", p.relative_to(root).as_posix(), "leftover of an interrupted write"))

    n_items = len(folder_frames) + len(shard_files)
    thumbs_at = set(np.linspace(0, len(folder_frames) - 1, min(opts.thumbnails, len(folder_frames))).astype(int).tolist()) \
        if folder_frames else set()
    shard_thumb_keys = {}
    if not folder_frames and shard_files and man is not None:
        keys = [k for sh in man.data.get("shards", []) for k in sh.get("keys", [])]
        pick = set(np.linspace(0, len(keys) - 1, min(opts.thumbnails, len(keys))).astype(int).tolist()) if keys else set()
        for sh in man.data.get("shards", []):
            shard_thumb_keys[sh["path"]] = {k for k in sh.get("keys", []) if keys.index(k) in pick}
    elif not folder_frames and shard_files:
        shard_thumb_keys = {rel: None for rel in shard_files[: opts.thumbnails]}

    def tasks():
        items = []
        for i, rel in enumerate(folder_frames):
            sums = frame_sums.get(rel) if man is not None and frame_sums else None
            items.append((rel, sums, i in thumbs_at))
            if len(items) >= opts.chunk:
                yield (_folder_task, str(root), items, opts)
                items = []
        if items:
            yield (_folder_task, str(root), items, opts)
        for rel in shard_files:
            tk = shard_thumb_keys.get(rel, set())
            yield (_shard_task, str(root), rel, shard_sums.get(rel), opts, tk if tk is not None else _FirstKey())

    stats = _Stats()
    thumbs: list[tuple[str, np.ndarray]] = []
    unlisted_frames = set(folder_frames) - set(frame_sums) if man is not None and man.data.get("layout") in ("hiss", "both") else set()

    def consume(out):
        frames = out if isinstance(out, list) else out["frames"]
        if isinstance(out, dict):
            problems.extend(out["problems"])
        for r in frames:
            si = r["info"].get("scene_index")
            if si in failed_idx and r["layout"] == "hiss":
                continue  # partial frames of a failed scene: reported as failed_scene
            problems.extend(r["problems"])
            if r["where"] in unlisted_frames:
                problems.append(Problem("unlisted", f"{r['where']}_meta.json", "frame not in manifest.json"))
            res.frames += int(stats.add(r))
            res.checked += 1
            if r.get("thumb") is not None and len(thumbs) < opts.thumbnails:
                thumbs.append((r["where"], r["thumb"]))

    workers = opts.workers or os.cpu_count() or 1
    # a reader process costs ~1 s to start: only worth it for ~100 frames (or a few shards) each
    workers = max(1, min(workers, (len(folder_frames) + 50 * len(shard_files)) // opts.min_frames_per_worker))
    bar = None
    if progress:
        from rich.progress import Progress

        bar = Progress(transient=True)
        bar.start()
        task = bar.add_task("validating", total=n_items)
    try:
        if workers <= 1 or n_items <= 2:
            for t in tasks():
                out = t[0](*t[1:])
                consume(out)
                if bar:
                    bar.advance(task, len(out) if isinstance(out, list) else 1)
        else:
            import multiprocessing as mp

            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
                for out in _bounded_map(pool, tasks(), 2 * workers):
                    consume(out)
                    if bar:
                        bar.advance(task, len(out) if isinstance(out, list) else 1)
    finally:
        if bar:
            bar.stop()

    # dataset-level checks
    for sid, splits in sorted(stats.scene_splits.items()):
        if len(splits) > 1:
            problems.append(Problem("split_overlap", sid, f"scene {sid} is in splits {sorted(splits)}"))
    for (layout, sid, view), wheres in sorted(stats.frame_keys.items(), key=lambda kv: str(kv[0])):
        if len(wheres) > 1:
            problems.append(Problem("duplicate", wheres[1], f"frame {sid}/{view} stored {len(wheres)} times: {', '.join(wheres[:3])}"))
    st = stats.to_json()
    problems += failure_rate_problems(st["raw_failure_rate"], stats.fail[:, 0], opts)
    if not folder_frames and not shard_files:
        problems.append(Problem("missing_file", str(root), "no frames (*_meta.json) and no shards found"))
    res.problems = sorted(problems, key=lambda p: (p.severity != "error", p.kind, p.where))
    res.stats = st
    res.thumbnails = sorted(thumbs)
    if man is not None:
        res.stats["manifest"] = {"layout": man.data.get("layout"), "counts": man.recount(),
                                 "config_hash": man.data.get("config_hash")}
    return res


class _FirstKey:
    """Thumbnail selector for shards without a manifest: the first sample of the shard."""

    def __init__(self):
        self.used = False

    def __contains__(self, key) -> bool:
        if self.used:
            return False
        self.used = True
        return True
