"""Checks of one frame: pure functions of its arrays (keys of :mod:`hiss_gen.format.schema`),
its meta dict and the mask map. Each returns problems and, for the value checks, per-frame
statistics (a few hundred numbers) that :mod:`hiss_gen.dataset.validate.dataset` sums up."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from hiss_gen.dataset.validate.kinds import Problem
from hiss_gen.dataset.validate.options import ValidateOptions
from hiss_gen.dataset.validate.photometric import check_photometric
from hiss_gen.dataset.validate.sensor import IR_KEYS, ir_figures, ir_verdict
from hiss_gen.format.schema import CAMERA_KEYS, DTYPES, META_KEYS, OBJECT_CLASSES, class_map
from hiss_gen.dataset.validate.sensor_stats import failure_counts, raw_stats

DEPTH_BINS = np.linspace(0.0, 6.0, 61)  # 0.1 m bins; the last bin also takes everything beyond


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


def check_intrinsics(
    cam: dict, shape: tuple[int, int], where: str, opts: ValidateOptions, what: str = "camera"
) -> list[Problem]:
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


def check_shapes(
    frame: dict, meta: dict, names: dict, where: str, opts: ValidateOptions
) -> tuple[list[Problem], set]:
    """dtype/channels per schema and size per metadata. Returns problems and the keys whose
    arrays are unusable for the value checks."""
    probs, bad = [], set()
    cam = _camera(meta)
    for k, a in frame.items():
        if k not in DTYPES or k == "cls":
            continue
        dt, nd = DTYPES[k]
        if a.dtype != np.dtype(dt) or a.ndim != nd or (nd == 3 and a.shape[2] != 3):
            probs.append(
                Problem(
                    "dtype",
                    names.get(k, where),
                    f"{k}: {a.dtype} {a.shape}, expected {dt} "
                    f"{'(H, W)' if nd == 2 else '(H, W, 3)'}",
                )
            )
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
        probs.append(
            Problem(
                "intrinsics",
                names.get("meta", where),
                f"metadata says {ir_hw[1]}x{ir_hw[0]} but every image is {hw[1]}x{hw[0]}",
            )
        )
        return probs, bad | set(frame)
    for k, s in sizes.items():
        exp = col_hw if k == "color" else ir_hw
        if s != exp:
            probs.append(
                Problem(
                    "shape",
                    names.get(k, where),
                    f"{k} is {s[1]}x{s[0]}, metadata says {exp[1]}x{exp[0]}",
                )
            )
            bad.add(k)
    probs += check_intrinsics(cam, ir_hw, names.get("meta", where), opts)
    if col:
        probs += check_intrinsics(col, col_hw, names.get("meta", where), opts, "color camera")
    return probs, bad


def check_values(
    frame: dict, meta: dict, objects: dict, names: dict, where: str, opts: ValidateOptions, bad: set
) -> tuple[list[Problem], dict]:
    """Value checks and statistics of a frame whose arrays passed :func:`check_shapes`."""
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
            probs.append(
                Problem(
                    "depth_range",
                    names["depth"],
                    f"depth: {neg} pixels < 0, {far} pixels > {opts.max_gt_depth} m",
                )
            )
        valid = depth > 0
        stats["depth_hist"] = np.histogram(
            np.minimum(depth[valid], DEPTH_BINS[-1] - 1e-6), DEPTH_BINS
        )[0].tolist()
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
            probs.append(
                Problem(
                    "disparity",
                    names["disp"],
                    f"{int(badpx.sum())} pixels differ from fx*b/depth (fx*b = {fxb:.4f}); worst at "
                    f"(v={i[0]}, u={i[1]}): {disp[i]:.4f} vs {expect[i]:.4f} px",
                )
            )
    rd, rp = ok.get("raw_depth"), ok.get("raw_disp")
    if rd is not None:
        v = rd > 0
        out = int((v & ((rd < lo * (1 - 1e-4)) | (rd > hi * (1 + 1e-4)))).sum()) + int(
            (rd < 0).sum()
        )
        if out:
            probs.append(
                Problem(
                    "depth_range",
                    names["raw_depth"],
                    f"raw depth: {out} valid pixels outside [{lo}, {hi}] m",
                )
            )
    if rd is not None and rp is not None and not ({"raw_depth", "raw_disp"} & bad):
        both = (rd > 0) != (rp > 0)
        rdz = rd.astype(np.float64)
        exp = np.where(rdz > 0, fxb / np.where(rdz > 0, rdz, 1.0), 0.0)
        mism = (rd > 0) & (np.abs(rp - exp) > np.maximum(1e-3, 1e-3 * exp))
        if both.any() or mism.any():
            probs.append(
                Problem(
                    "raw_consistency",
                    names["raw_disp"],
                    f"{int(both.sum())} pixels valid in only one of raw_disp/raw_depth, "
                    f"{int(mism.sum())} with raw_disp != fx*b/raw_depth",
                )
            )
    inst = ok.get("instance")
    cls = None
    if inst is not None:
        ids = np.unique(inst)
        ids = [int(i) for i in ids if i != 0]
        missing = [i for i in ids if str(i) not in objects]
        badcls = [
            k
            for k, o in objects.items()
            if not isinstance(o, dict) or o.get("cls") not in OBJECT_CLASSES
        ]
        if missing:
            probs.append(
                Problem(
                    "mask_id",
                    names["instance"],
                    f"instance ids {missing} are not in the mask map "
                    f"(ids there: {sorted(objects, key=lambda s: int(s) if s.isdigit() else 0)})",
                )
            )
        if badcls:
            probs.append(
                Problem(
                    "mask_id",
                    names.get("mask_json", where),
                    f"objects {badcls} have no class S, T or D",
                )
            )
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
    ir = {k: ir_figures(ok[k]) for k in IR_KEYS if k in ok and ok[k].size}
    if ir:
        stats["ir"] = ir  # [fraction at 255, mean]: [ir_saturated] / [ir_black] over the dataset
    for k, fig in ir.items():
        # a constant 255 or 0 image is reported (as an error) by those
        if ir_verdict(fig, opts) is None and int(ok[k].max()) == int(ok[k].min()):
            probs.append(
                Problem("blank_image", names.get(k, where), f"{k} is constant ({int(ok[k].max())})")
            )
    if (
        cls is not None
        and depth is not None
        and rp is not None
        and "disp" in ok
        and "raw_disp" not in bad
    ):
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
    if (
        opts.photometric
        and cls is not None
        and depth is not None
        and not ({"ir_l", "ir_r", "depth"} & bad)
        and "ir_l" in ok
        and "ir_r" in ok
    ):
        pp, ps = check_photometric(ok["ir_l"], ok["ir_r"], depth, cls, fxb, names["ir_r"], opts)
        probs += pp
        stats.update(ps)
    return probs, stats


def check_frame(
    frame: dict,
    meta: dict,
    objects: dict | None,
    names: dict,
    where: str,
    opts: ValidateOptions,
    decode_failed: Iterable[str] = (),
) -> tuple[list[Problem], dict]:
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
        return [
            Problem(
                "registration", names.get(other, where), f"{have[0]} present but {other} missing"
            )
        ]
    if bad & {"color_ir", "color_ir_mask"}:
        return []
    m, c = frame["color_ir_mask"], frame["color_ir"]
    mw = names.get("color_ir_mask", where)
    probs = []
    if not np.isin(m, (0, 255)).all():
        probs.append(
            Problem(
                "registration",
                mw,
                f"mask values {sorted(np.unique(m).tolist())[:6]}, expected 0 / 255",
            )
        )
    if "depth" in frame and "depth" not in bad and frame["depth"].shape == m.shape:
        n = int(((m > 0) & ~(frame["depth"] > 0)).sum())
        if n:
            probs.append(Problem("registration", mw, f"{n} pixels marked valid without GT depth"))
    n = int(((m == 0) & np.any(c != 0, axis=-1)).sum())
    if n:
        probs.append(
            Problem(
                "registration",
                names.get("color_ir", where),
                f"{n} pixels non-zero where color_ir_mask is 0",
            )
        )
    return probs
