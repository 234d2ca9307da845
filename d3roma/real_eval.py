"""Judging depth on real captures without ground truth (issue 23, item 1): ``d3roma-eval --real``.

A real capture has no ground truth, but most tabletop captures share one: the support plane.
Fit it by RANSAC on the sensor's own valid depth; then for the sensor's raw depth and for each
method's prediction:

* **plane**: ``plane_kept``, the fraction of the plane's pixels (the sensor's RANSAC inliers)
  the method puts within 1 cm of the plane; ``holes_filled``, the fraction of the sensor's holes
  inside the plane's region (its inliers, closed and hole-filled) put within 2 cm of it;
  ``impossible``, the fraction of the method's valid pixels in the plane's region more than
  2 cm *below* it (seen through the table; outside its region the floor is rightly below);
* **objects**: the connected regions inside the plane's region that are not plane, with at
  least ``MIN_OBJECT_PX`` pixels the sensor measured (a region of holes only is a hole in the
  table): ``object_depth``, the fraction of their pixels the method gives a
  depth; ``object_height_ok``, the fraction of them it puts 0.5-40 cm above the plane (of
  all object pixels: one without depth is not at a plausible height either);
* **photometric**: ``ncc``, the right IR image warped into the left camera with the method's
  disparity, as the mean zero-normalised cross-correlation over 7x7 windows against the left
  image, on the pixels the sensor calls valid (the paper's guidance signal, used as a score).

The plane is fitted in disparity: for a plane, disparity is an affine function of the pixel
coordinates, ``d = a u + b v + c``, so scikit-learn's ``RANSACRegressor`` with a linear model
fits it exactly, with the residual threshold set to 1 cm of depth at the median depth.

Pure functions of (H, W) arrays: disparities in px (0 = no value), depths in m, IR uint8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from d3roma import preview
from d3roma.fuse import fuse
from d3roma.infer import guidance_config, model_size, resize_back, resize_inputs
from d3roma.pipeline import D3RoMaPipeline
from d3roma.scale import range_warning
from hiss_gen.errors import ConfigError

#: plane inlier / hole-filled / "impossible" distances (m) and plausible object heights (m)
PLANE_TOL = 0.01
FILL_TOL = 0.02
BELOW_TOL = 0.02
OBJECT_HEIGHT = (0.005, 0.40)
#: smallest object region (px at the capture's resolution) and the NCC window
MIN_OBJECT_PX = 30
NCC_WINDOW = 7
#: the figures, in report order, and how a table names them
FIGURES = ("plane_kept", "holes_filled", "impossible", "object_depth", "object_height_ok", "ncc")
LABELS = {
    "plane_kept": "plane kept ≤1 cm ↑",
    "holes_filled": "plane holes filled ≤2 cm ↑",
    "impossible": "on the plane's extent, >2 cm below ↓",
    "object_depth": "object px with depth ↑",
    "object_height_ok": "objects 0.5-40 cm up ↑",
    "ncc": "photometric NCC 7x7 ↑",
}


@dataclass(frozen=True)
class SupportPlane:
    """``n . P = 1`` in the left IR camera frame (m): ``normal`` (3,) = n (not unit);
    ``inliers`` (H, W) bool: the sensor's pixels within 1 cm; ``region`` (H, W) bool: the
    inliers closed and hole-filled (the table's extent in the image)."""

    normal: np.ndarray
    inliers: np.ndarray
    region: np.ndarray

    def signed_distance(
        self, depth: np.ndarray, fx: float, fy: float, cx: float, cy: float
    ) -> np.ndarray:
        """(H, W) distance (m) of each pixel's point from the plane: > 0 beyond it (below the
        table, away from the camera), < 0 on the camera's side (above); NaN without depth."""
        h, w = depth.shape
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        z = np.where(depth > 0, depth, np.nan).astype(np.float64)
        n = self.normal
        dot = z * (n[0] * (u - cx) / fx + n[1] * (v - cy) / fy + n[2])
        return (dot - 1.0) / float(np.linalg.norm(n))


def fit_support_plane(
    disp: np.ndarray, fx: float, fy: float, cx: float, cy: float, fxb: float, *, seed: int = 0
) -> SupportPlane | None:
    """The dominant plane of the sensor's (H, W) disparity (px, 0 = hole), or None where fewer
    than 100 pixels have a value or no plane holds a tenth of them."""
    import cv2
    from scipy.ndimage import binary_fill_holes
    from sklearn.linear_model import LinearRegression, RANSACRegressor

    ok = np.isfinite(disp) & (disp > 0)
    if ok.sum() < 100:
        return None
    v, u = np.nonzero(ok)
    d = disp[ok].astype(np.float64)
    z_med = float(np.median(fxb / d))
    # 1 cm of depth at the median depth, in disparity: |dd| = fxb dz / z^2
    thr = fxb * PLANE_TOL / (z_med * z_med)
    sub = np.random.default_rng(seed).permutation(len(d))[:20000]  # RANSAC on a sample: fast
    X = np.stack([u, v], 1).astype(np.float64)
    r = RANSACRegressor(
        LinearRegression(), residual_threshold=thr, max_trials=200, random_state=seed
    )
    try:
        r.fit(X[sub], d[sub])
    except ValueError:  # no consensus at all
        return None
    a, b = r.estimator_.coef_
    c = r.estimator_.intercept_
    # d = fxb / z = a u + b v + c  ->  1/z = (a fx u' + b fy v' + (a cx + b cy + c)) / fxb, with
    # u' = (u - cx) / fx, v' = (v - cy) / fy; a plane n . P = 1 has 1/z = n . (u', v', 1)
    n = np.array([a * fx, b * fy, a * cx + b * cy + c]) / fxb
    plane = SupportPlane(
        normal=n, inliers=np.zeros(disp.shape, bool), region=np.zeros(disp.shape, bool)
    )
    dist = plane.signed_distance(np.where(ok, fxb / np.where(ok, disp, 1.0), 0.0), fx, fy, cx, cy)
    inl = ok & (np.abs(dist) <= PLANE_TOL)
    if inl.sum() < 0.1 * ok.sum():
        return None
    k = max(3, int(round(min(disp.shape) / 24)) | 1)
    closed = cv2.morphologyEx(inl.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((k, k), np.uint8)) > 0
    return SupportPlane(normal=n, inliers=inl, region=binary_fill_holes(closed))


def object_mask(
    plane: SupportPlane, sensor_valid: np.ndarray, min_px: int = MIN_OBJECT_PX
) -> np.ndarray:
    """(H, W) bool: the connected regions inside the plane's region that are not plane and in
    which the sensor measured at least ``min_px`` pixels off the plane (the objects standing
    on it, their sensor holes included); a region the sensor has no value in at all is a hole
    in the table, not an object."""
    import cv2

    cand = (plane.region & ~plane.inliers).astype(np.uint8)
    n, lab, _, _ = cv2.connectedComponentsWithStats(cand, connectivity=8)
    measured = np.bincount(lab[sensor_valid & (cand > 0)], minlength=n)
    keep = measured >= min_px
    keep[0] = False
    return keep[lab]


def warp_ncc(
    left: np.ndarray,
    right: np.ndarray,
    disp: np.ndarray,
    mask: np.ndarray,
    window: int = NCC_WINDOW,
) -> float:
    """Mean zero-normalised cross-correlation (``window`` x ``window``) between the left IR image
    and the right one warped into the left camera by ``disp`` (px, 0 = no value), over the
    pixels of ``mask`` that have a disparity; NaN where none."""
    import cv2

    h, w = left.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    has = mask & np.isfinite(disp) & (disp > 0)
    if not has.any():
        return float("nan")
    warped = cv2.remap(
        right.astype(np.float32),
        u - np.where(has, disp, 0).astype(np.float32),
        v,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    a, b = left.astype(np.float32), warped

    def box(x):
        return cv2.boxFilter(x, -1, (window, window), normalize=True, borderType=cv2.BORDER_REFLECT)  # noqa: E731

    ma, mb = box(a), box(b)
    cov = box(a * b) - ma * mb
    va, vb = box(a * a) - ma * ma, box(b * b) - mb * mb
    ncc = cov / np.sqrt(np.maximum(va * vb, 1e-6))
    flat = (va < 1.0) | (vb < 1.0)  # featureless windows say nothing either way
    sel = has & ~flat
    return float(np.mean(ncc[sel])) if sel.any() else float("nan")


def capture_figures(
    disp: np.ndarray,
    plane: SupportPlane | None,
    objects: np.ndarray | None,
    sensor_valid: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    intr,
) -> dict:
    """The figures (``FIGURES``) of one method's (H, W) disparity (px, 0 = none) on one capture,
    with the pixel counts behind each fraction (``n_*``) so that captures pool exactly.
    ``intr``: fx, fy, cx, cy, fxb (a :class:`hiss_gen.format.realsense.StereoIntrinsics`)."""
    has = np.isfinite(disp) & (disp > 0)
    out: dict = {"ncc": warp_ncc(left, right, disp, sensor_valid)}
    if plane is None:
        return {**out, **{k: float("nan") for k in FIGURES if k != "ncc"}}
    depth = np.where(has, intr.fxb / np.where(has, disp, 1.0), 0.0)
    dist = plane.signed_distance(depth, intr.fx, intr.fy, intr.cx, intr.cy)
    holes = plane.region & ~sensor_valid & ~objects
    counts = {
        "plane_kept": (
            int((plane.inliers & has & (np.abs(dist) <= PLANE_TOL)).sum()),
            int(plane.inliers.sum()),
        ),
        "holes_filled": (int((holes & has & (np.abs(dist) <= FILL_TOL)).sum()), int(holes.sum())),
        "impossible": (
            int((plane.region & has & (dist > BELOW_TOL)).sum()),
            int((plane.region & has).sum()),
        ),
        "object_depth": (int((objects & has).sum()), int(objects.sum())),
        "object_height_ok": (
            int((objects & has & (-dist >= OBJECT_HEIGHT[0]) & (-dist <= OBJECT_HEIGHT[1])).sum()),
            int(objects.sum()),
        ),
    }
    for k, (num, den) in counts.items():
        out[k] = num / den if den else float("nan")
        out[f"n_{k}"] = [num, den]
    return out


def pool_figures(per_capture: list[dict]) -> dict:
    """The fractions pooled over captures (pixel counts summed), NCC as the mean of the captures'."""
    out: dict = {}
    for k in FIGURES:
        if k == "ncc":
            v = [f["ncc"] for f in per_capture if np.isfinite(f["ncc"])]
            out[k] = float(np.mean(v)) if v else float("nan")
            continue
        num = sum(f.get(f"n_{k}", [0, 0])[0] for f in per_capture)
        den = sum(f.get(f"n_{k}", [0, 0])[1] for f in per_capture)
        out[k] = num / den if den else float("nan")
    return out


def capture_intervals(
    per_capture: list[dict], *, n_boot: int = 1000, level: float = 0.95, seed: int = 0
) -> dict:
    """figure -> [lo, hi]: the 95 % bootstrap interval over captures of the pooled figure (None
    with fewer than 2 captures)."""
    n = len(per_capture)
    if n < 2:
        return {k: None for k in FIGURES}
    rng = np.random.default_rng(seed)
    draws = [pool_figures([per_capture[i] for i in rng.integers(0, n, n)]) for _ in range(n_boot)]
    q = ((1 - level) / 2, (1 + level) / 2)
    out = {}
    for k in FIGURES:
        v = np.array([d[k] for d in draws], np.float64)
        v = v[np.isfinite(v)]
        out[k] = [float(np.quantile(v, q[0])), float(np.quantile(v, q[1]))] if v.size else None
    return out


#: figures where lower is better (the rest: higher is better)
LOWER_BETTER = ("impossible",)


def capture_versus(
    per_capture: list[dict],
    baseline: list[dict],
    *,
    n_boot: int = 1000,
    level: float = 0.95,
    seed: int = 0,
) -> dict:
    """figure -> {diff, lo, hi, verdict}: the pooled figure of ``per_capture`` minus that of
    ``baseline`` (the same captures, another method), its paired bootstrap interval over
    captures (both resampled with the same draws), and the verdict: better / worse where the
    interval excludes 0 (by the figure's direction), else "not decided" (also with fewer than 2
    captures)."""
    n = len(per_capture)
    a, b = pool_figures(per_capture), pool_figures(baseline)
    rng = np.random.default_rng(seed)
    draws = [rng.integers(0, n, n) for _ in range(n_boot)] if n >= 2 else []
    diffs = {k: [] for k in FIGURES}
    for idx in draws:
        pa = pool_figures([per_capture[i] for i in idx])
        pb = pool_figures([baseline[i] for i in idx])
        for k in FIGURES:
            diffs[k].append(pa[k] - pb[k])
    q = ((1 - level) / 2, (1 + level) / 2)
    out = {}
    for k in FIGURES:
        d = a[k] - b[k]
        v = np.array(diffs[k], np.float64)
        v = v[np.isfinite(v)]
        if not np.isfinite(d) or v.size == 0:
            out[k] = {"diff": float(d), "lo": None, "hi": None, "verdict": "not decided"}
            continue
        lo, hi = float(np.quantile(v, q[0])), float(np.quantile(v, q[1]))
        up = lo > 0 if k not in LOWER_BETTER else hi < 0
        down = hi < 0 if k not in LOWER_BETTER else lo > 0
        out[k] = {
            "diff": float(d),
            "lo": lo,
            "hi": hi,
            "verdict": "better" if up else "worse" if down else "not decided",
        }
    return out


def panel(
    left: np.ndarray,
    sensor_depth: np.ndarray,
    pred_depth: np.ndarray,
    plane: SupportPlane | None,
    intr,
) -> np.ndarray:
    """(H, 4W, 3) uint8 RGB: left IR | sensor depth | prediction (each its own colour range,
    near = warm) | the prediction's signed distance to the plane (red above it, blue below it,
    saturating at 5 cm; green on it; black: no plane or no depth)."""
    ir = np.repeat(left[..., None], 3, axis=2)

    def depth_rgb(z):
        return preview.colorize(z, z > 0, invert=True)

    err = np.zeros((*left.shape, 3), np.uint8)
    if plane is not None:
        d = plane.signed_distance(pred_depth, intr.fx, intr.fy, intr.cx, intr.cy)
        ok = np.isfinite(d)
        t = np.clip(d / 0.05, -1, 1)
        err[..., 0] = np.where(ok & (t < 0), (-t * 255), 0).astype(np.uint8)  # above: red
        err[..., 2] = np.where(ok & (t > 0), (t * 255), 0).astype(np.uint8)  # below: blue
        err[..., 1] = np.where(ok, (1 - np.abs(t)) * 96, 0).astype(np.uint8)
    return np.concatenate([ir, depth_rgb(sensor_depth), depth_rgb(pred_depth), err], axis=1)


def format_real_markdown(res: dict) -> str:
    """Markdown: pooled table (with intervals over captures) and one table per capture."""

    def row(name, f, iv=None):
        cells = []
        for k in FIGURES:
            v = f.get(k)
            s = (
                "–"
                if v is None or not np.isfinite(v)
                else (f"{v:.3f}" if k == "ncc" else f"{100 * v:.1f} %")
            )
            if iv and iv.get(k):
                lo, hi = iv[k]
                s += (
                    f" [{lo:.3f}, {hi:.3f}]" if k == "ncc" else f" [{100 * lo:.1f}, {100 * hi:.1f}]"
                )
            cells.append(s)
        return f"| {name} | " + " | ".join(cells) + " |"

    head = (
        "| method | "
        + " | ".join(LABELS[k] for k in FIGURES)
        + " |\n"
        + "|---" * (len(FIGURES) + 1)
        + "|"
    )
    n = len(res["captures"])
    lines = [
        f"# D3RoMa on real captures ({n} capture{'s' if n != 1 else ''}, no ground truth)",
        "",
        f"## pooled over the captures (95 % bootstrap interval over captures{'' if n > 1 else ': needs 2'})",
        "",
        head,
    ]
    for name, f in res["pooled"].items():
        lines.append(row(name, f, res["intervals"].get(name)))
    lines += [
        "",
        "## against the raw sensor: difference [95 % interval over captures], verdict",
        "",
        "| method | " + " | ".join(LABELS[k] for k in FIGURES) + " |",
        "|---" * (len(FIGURES) + 1) + "|",
    ]
    for name, d in res.get("vs_raw", {}).items():
        cells = []
        for k in FIGURES:
            x = d[k]
            sc = 1.0 if k == "ncc" else 100.0
            fmt = "{:+.3f}" if k == "ncc" else "{:+.1f}"
            cells.append(
                "–"
                if not np.isfinite(x["diff"])
                else fmt.format(sc * x["diff"])
                + (
                    f" [{fmt.format(sc * x['lo'])}, {fmt.format(sc * x['hi'])}]"
                    if x["lo"] is not None
                    else ""
                )
                + f" {x['verdict']}"
            )
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for cap, methods in res["captures"].items():
        p = res["planes"][cap]
        lines += [
            "",
            f"## {cap}",
            "",
            "support plane: "
            + (
                "none found (too few valid pixels, or no plane holds a tenth of them)"
                if p is None
                else f"{p['inliers']} inlier px, {p['objects']} object px, normal {p['unit_normal']}, "
                f"{p['distance_m']:.3f} m from the camera"
            ),
            "",
            head,
        ]
        for name, f in methods.items():
            lines.append(row(name, f))
    lines += ["", *[f"- {t}" for t in res["notes"]]]
    return "\n".join(lines)


def evaluate_real(
    ckpt, captures, args, *, guidance=("none",), fuses=(("none", None),), progress=True
) -> tuple[dict, dict[str, np.ndarray]]:
    """Evaluate a run on real ``captures`` (:class:`hiss_gen.format.capture.Capture` list).

    Each capture is sampled at the run's training scale (as ``d3roma-infer``: its warnings
    too), brought back to the capture's resolution, fused as ``fuses`` asks ((mode, threshold)
    pairs, threshold in px at the sampling resolution), and judged with the sensor's raw depth
    by :func:`capture_figures`. Returns ``(result, panels)``: the JSON-ready result and one
    (H, 4W, 3) panel per capture name (the first model row)."""
    import sys
    import time

    import torch

    pipe = D3RoMaPipeline.from_run(ckpt, device=args.device)
    if "rgb" in pipe.cond_mode:
        raise ConfigError(
            f"--real: the model ({ckpt}) is conditioned on {pipe.cond_mode!r}; real captures "
            "carry no colour image registered to the left IR"
        )
    names = {
        "none": f"d3roma ({args.steps} steps, {args.scheduler})",
        "stereo": f"d3roma + stereo guidance (s={args.scale:g})",
        "raw": f"d3roma + raw-disparity guidance (alpha={args.alpha:g} px)",
    }
    per: dict[str, dict[str, dict]] = {}
    planes, panels, warnings = {}, {}, []
    t0 = time.perf_counter()
    for i, cap in enumerate(captures):
        h, w = cap.ir_l.shape
        raw = cap.disparity
        valid = raw > 0
        plane = fit_support_plane(
            raw, cap.intr.fx, cap.intr.fy, cap.intr.cx, cap.intr.cy, cap.intr.fxb, seed=args.seed
        )
        objects = object_mask(plane, valid) if plane is not None else None
        rows = {
            "raw sensor": capture_figures(raw, plane, objects, valid, cap.ir_l, cap.ir_r, cap.intr)
        }
        size = model_size(
            getattr(pipe, "train_config", None), getattr(args, "size", None), native=(w, h)
        )
        l2, r2, raw2, _ = resize_inputs(cap.ir_l, cap.ir_r, raw, size)
        warn = range_warning(raw2, getattr(pipe, "train_config", None), size)
        if warn:
            warnings.append(f"{cap.name}: {warn}")
            print(f"d3roma-eval: {cap.name}: {warn}", file=sys.stderr)  # as d3roma-infer warns
        first = None
        for g in guidance:
            gen = torch.Generator(device=args.device).manual_seed(args.seed + i)
            out = pipe(
                left=l2,
                right=r2,
                raw=raw2,
                num_inference_steps=args.steps,
                scheduler=args.scheduler,
                guidance=g,
                guidance_config=guidance_config(args, g),
                num_samples=args.samples,
                generator=gen,
                timestep_spacing=args.timestep_spacing,
            )
            pred = out.disparity[0, 0].cpu().numpy()
            for m, thr in fuses:
                fused, _ = fuse(m, pred, raw2, thr)
                d, _ = resize_back(np.asarray(fused, np.float32), None, (h, w))
                name = (
                    names[g]
                    if m == "none"
                    else f"{names[g]} + fuse {m} (raw kept within {thr:g} px)"
                )
                rows[name] = capture_figures(d, plane, objects, valid, cap.ir_l, cap.ir_r, cap.intr)
                if first is None:
                    first = d
        per[cap.name] = rows
        planes[cap.name] = (
            None
            if plane is None
            else {
                "inliers": int(plane.inliers.sum()),
                "objects": int(objects.sum()),
                "unit_normal": [
                    round(float(x), 4) for x in plane.normal / np.linalg.norm(plane.normal)
                ],
                "distance_m": float(1.0 / np.linalg.norm(plane.normal)),
            }
        )
        pred_depth = np.where(first > 0, cap.intr.fxb / np.where(first > 0, first, 1.0), 0.0)
        panels[cap.name] = panel(cap.ir_l, cap.depth, pred_depth, plane, cap.intr)
        if progress:
            print(
                f"  capture {i + 1}/{len(captures)}: {cap.name} "
                + " ".join(
                    f"{k.split(' ')[0]} plane {v['plane_kept']:.3f}"
                    for k, v in list(rows.items())[:2]
                ),
                file=sys.stderr,
            )
    methods = list(next(iter(per.values())))
    pooled = {m: pool_figures([per[c][m] for c in per]) for m in methods}
    intervals = {m: capture_intervals([per[c][m] for c in per], seed=args.seed) for m in methods}
    base = [per[c]["raw sensor"] for c in per]
    vs_raw = {
        m: capture_versus([per[c][m] for c in per], base, seed=args.seed) for m in methods[1:]
    }
    notes = [
        f"checkpoint: {ckpt}; {len(captures)} real capture(s); sampler {args.scheduler}, {args.steps} steps, "
        f"K={args.samples}, seed {args.seed}; sampled at the run's training scale",
        "support plane: RANSAC (scikit-learn) on the sensor's valid disparity, inliers within "
        f"{100 * PLANE_TOL:g} cm; objects: regions of at least {MIN_OBJECT_PX} px inside the plane's "
        "extent that are not plane; fractions pool pixel counts over captures, NCC averages them",
        "the raw sensor's plane kept is 100 % and its plane holes filled 0 % by construction (the "
        "plane is fitted to its pixels, the holes are its own): against it, those two columns say "
        "how much of the plane a method keeps and how much it adds",
        *warnings,
    ]
    res = {
        "captures": per,
        "pooled": pooled,
        "intervals": intervals,
        "vs_raw": vs_raw,
        "planes": planes,
        "notes": notes,
        "frames": len(captures),
        "seconds": time.perf_counter() - t0,
        "settings": {
            "ckpt": str(ckpt),
            "captures": [str(c.files.get("ir_l", c.name)) for c in captures],
            "steps": args.steps,
            "scheduler": args.scheduler,
            "samples": args.samples,
            "seed": args.seed,
            "guidance": list(guidance),
            "fuse": [list(f) for f in fuses],
        },
    }
    return res, panels
