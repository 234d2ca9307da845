"""Depth and disparity metrics of the D3RoMa paper (appendix C), with masks and holes.

Metrics (pred vs ground truth, over the pixels of a region):

- disparity (pixels): ``epe`` mean |d - d_gt|; ``bad1`` / ``bad3`` % of pixels with |d - d_gt| > 1 / 3
- depth (metres): ``rmse`` sqrt(mean (z - z_gt)^2); ``mae`` mean |z - z_gt|; ``rel`` mean |z - z_gt| / z_gt;
  ``d105`` / ``d110`` / ``d125`` % of pixels with max(z / z_gt, z_gt / z) < 1.05 / 1.10 / 1.25
- ``density`` % of evaluated pixels where the prediction has a value (not a hole)

Policies (stated in every table :mod:`d3roma.evaluate` writes):

- Evaluated pixels: ground-truth depth finite and within [min_depth, max_depth] (SENSORS.md), and
  inside the region (all, object pixels, or one material class).
- Holes: a prediction of 0 (or non-finite, or non-positive disparity) is a hole, as in raw sensor
  depth. Holes are **excluded** from the error metrics (epe, rmse, mae, rel: mean over predicted
  pixels only) and **counted as failures** in the rate metrics (bad1, bad3 count them as bad;
  d105/d110/d125 count them as misses), whose denominator is all evaluated pixels.
- Pooling: sums are accumulated over all pixels of all frames, then divided (pixel-pooled means).

All functions take numpy arrays of the same (H, W) shape; depth in metres, disparity in pixels.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from hiss_gen.format.schema import (
    OBJECT_CLASS_CODES as CLASS_CODES,
)  # codes of the cls map: S, T, D -> 1, 2, 3

#: metric keys in table order, with their units/direction for table headers
METRICS: dict[str, str] = {
    "epe": "EPE px ↓",
    "bad1": "bad-1 % ↓",
    "bad3": "bad-3 % ↓",
    "rmse": "RMSE m ↓",
    "rel": "REL ↓",
    "mae": "MAE m ↓",
    "d105": "δ1.05 % ↑",
    "d110": "δ1.10 % ↑",
    "d125": "δ1.25 % ↑",
    "density": "density % ↑",
}
DELTAS = (1.05, 1.10, 1.25)
REGIONS = ("all", "obj", "S", "T", "D")

HOLE_POLICY = (
    "holes (prediction 0) are excluded from EPE/RMSE/MAE/REL and counted as failures "
    "in bad-1/bad-3/δ; density = % of evaluated pixels with a prediction"
)

_SUM_KEYS = (
    "n",
    "n_pred",
    "abs_disp",
    "bad1",
    "bad3",
    "abs_depth",
    "sq_depth",
    "rel",
    "d105",
    "d110",
    "d125",
)


def disparity_to_depth(disp: np.ndarray, fxb: float) -> np.ndarray:
    """z = fx * b / d (metres) for d > 0, else 0 (hole). disp (H, W) px; fxb in px*m."""
    disp = np.asarray(disp, dtype=np.float64)
    out = np.zeros_like(disp)
    ok = np.isfinite(disp) & (disp > 0)
    out[ok] = fxb / disp[ok]
    return out


def depth_to_disparity(depth: np.ndarray, fxb: float) -> np.ndarray:
    """d = fx * b / z (pixels) for z > 0, else 0. depth (H, W) m; fxb in px*m."""
    return disparity_to_depth(depth, fxb)  # the same reciprocal map


def valid_mask(
    gt_depth: np.ndarray, min_depth: float = 0.0, max_depth: float = np.inf
) -> np.ndarray:
    """(H, W) bool: ground truth finite, > 0 and within [min_depth, max_depth] metres."""
    z = np.asarray(gt_depth, dtype=np.float64)
    return np.isfinite(z) & (z > 0) & (z >= min_depth) & (z <= max_depth)


def region_masks(valid: np.ndarray, cls: np.ndarray | None) -> dict[str, np.ndarray]:
    """Masks per region: "all" = valid; "obj" = valid & cls > 0; "S"/"T"/"D" = valid & cls == code.

    valid (H, W) bool; cls (H, W) uint8 class map or None (then only "all").
    """
    out = {"all": valid}
    if cls is not None:
        cls = np.asarray(cls)
        out["obj"] = valid & (cls > 0)
        for name, code in CLASS_CODES.items():
            out[name] = valid & (cls == code)
    return out


def frame_sums(
    pred_disp: np.ndarray,
    gt_disp: np.ndarray,
    pred_depth: np.ndarray,
    gt_depth: np.ndarray,
    mask: np.ndarray,
) -> dict[str, float]:
    """Per-frame sums for pooled metrics over ``mask`` (H, W) bool.

    pred_disp/gt_disp in pixels, pred_depth/gt_depth in metres, all (H, W); a prediction is a
    hole where pred_depth or pred_disp is 0, non-finite or negative.
    """
    m = np.asarray(mask, dtype=bool)
    pd, gd = np.asarray(pred_disp, np.float64)[m], np.asarray(gt_disp, np.float64)[m]
    pz, gz = np.asarray(pred_depth, np.float64)[m], np.asarray(gt_depth, np.float64)[m]
    has = np.isfinite(pd) & (pd > 0) & np.isfinite(pz) & (pz > 0)
    pd, gd, pz, gz = pd[has], gd[has], pz[has], gz[has]
    ed = np.abs(pd - gd)
    ez = pz - gz
    ratio = np.maximum(pz / gz, gz / pz)
    n = int(m.sum())
    holes = n - int(has.sum())
    return {
        "n": n,
        "n_pred": int(has.sum()),
        "abs_disp": float(ed.sum()),
        "bad1": float((ed > 1.0).sum() + holes),
        "bad3": float((ed > 3.0).sum() + holes),
        "abs_depth": float(np.abs(ez).sum()),
        "sq_depth": float((ez**2).sum()),
        "rel": float((np.abs(ez) / gz).sum()),
        "d105": float((ratio < 1.05).sum()),
        "d110": float((ratio < 1.10).sum()),
        "d125": float((ratio < 1.25).sum()),
    }


def add_sums(a: Mapping[str, float] | None, b: Mapping[str, float]) -> dict[str, float]:
    """Element-wise sum of two :func:`frame_sums` dicts (``a`` may be None)."""
    return {k: (a[k] if a else 0) + b[k] for k in _SUM_KEYS}


def finalize(s: Mapping[str, float]) -> dict[str, float | int | None]:
    """Metrics from pooled sums; None where no pixel (or no predicted pixel) was evaluated."""
    n, npred = s["n"], s["n_pred"]
    out: dict[str, float | int | None] = {"pixels": int(n)}
    err = lambda k: s[k] / npred if npred else None  # noqa: E731  (holes excluded)
    rate = lambda k: 100.0 * s[k] / n if n else None  # noqa: E731  (holes are failures)
    out["epe"] = err("abs_disp")
    out["bad1"], out["bad3"] = rate("bad1"), rate("bad3")
    out["rmse"] = float(np.sqrt(s["sq_depth"] / npred)) if npred else None
    out["rel"], out["mae"] = err("rel"), err("abs_depth")
    out["d105"], out["d110"], out["d125"] = rate("d105"), rate("d110"), rate("d125")
    out["density"] = 100.0 * npred / n if n else None
    return out


def compute_metrics(
    pred_disp: np.ndarray,
    gt_disp: np.ndarray,
    pred_depth: np.ndarray,
    gt_depth: np.ndarray,
    mask: np.ndarray,
) -> dict[str, float | int | None]:
    """All metrics of one frame over ``mask`` (see the module docstring for the hole policy)."""
    return finalize(frame_sums(pred_disp, gt_disp, pred_depth, gt_depth, mask))


def align_scale_shift(
    pred: np.ndarray, gt: np.ndarray, mask: np.ndarray
) -> tuple[np.ndarray, float, float]:
    """Least-squares scale and shift: argmin_{a,b} sum_mask (a * pred + b - gt)^2.

    pred, gt (H, W) float; mask (H, W) bool (at least 2 pixels with distinct pred).
    Returns (a * pred + b (H, W) float64, a, b). Used for the monocular (rgb-only) variant,
    whose output has no metric scale; evaluate.py aligns in disparity space.
    """
    m = np.asarray(mask, bool) & np.isfinite(pred) & np.isfinite(gt)
    p, g = np.asarray(pred, np.float64)[m], np.asarray(gt, np.float64)[m]
    if p.size < 2:
        raise ValueError(f"align_scale_shift: need >= 2 masked pixels, got {p.size}")
    A = np.stack([p, np.ones_like(p)], axis=1)
    (a, b), *_ = np.linalg.lstsq(A, g, rcond=None)
    return np.asarray(pred, np.float64) * a + b, float(a), float(b)


class MetricTable:
    """Pooled metrics per (row, region): ``add(row, pred_disp, pred_depth, gt, ...)`` per frame.

    Rows are method names ("raw (SGBM)", "d3roma", "d3roma + guidance", ...); regions are
    :data:`REGIONS` keys present in the data.
    """

    def __init__(self) -> None:
        self.sums: dict[str, dict[str, dict[str, float]]] = {}
        self.frames: dict[
            str, dict[str, list[dict[str, float]]]
        ] = {}  # per-frame sums, in add order

    def add(
        self,
        row: str,
        pred_disp: np.ndarray,
        pred_depth: np.ndarray,
        gt_disp: np.ndarray,
        gt_depth: np.ndarray,
        regions: Mapping[str, np.ndarray],
    ) -> None:
        r = self.sums.setdefault(row, {})
        f = self.frames.setdefault(row, {})
        for name, mask in regions.items():
            s = frame_sums(pred_disp, gt_disp, pred_depth, gt_depth, mask)
            r[name] = add_sums(r.get(name), s)
            f.setdefault(name, []).append(s)

    def result(self) -> dict[str, dict[str, dict[str, float | int | None]]]:
        """{row: {region: metrics}}."""
        return {
            row: {reg: finalize(s) for reg, s in regs.items()} for row, regs in self.sums.items()
        }


#: the metrics of the "against the raw sensor" tables
VERSUS_METRICS = ("epe", "mae", "d105")


def format_versus_markdown(
    versus: Mapping[str, Mapping[str, Mapping]],
    baseline: str,
    frames: int,
    regions: Iterable[str] = REGIONS,
    metrics: Iterable[str] = VERSUS_METRICS,
) -> str:
    """Markdown: per region, each method's difference to ``baseline`` with its 95 % paired
    bootstrap interval over ``frames`` frames and the verdict (better / worse / not decided)."""
    metrics = tuple(metrics)
    region_names = {
        "all": "all valid pixels",
        "obj": "object pixels",
        "S": "specular (S)",
        "T": "transparent (T)",
        "D": "diffuse (D)",
    }
    lines = [
        f"# Against {baseline}: difference [95 % interval] over {frames} frames (bootstrap, paired)",
        "",
    ]
    for reg in regions:
        rows = [(name, regs[reg]) for name, regs in versus.items() if reg in regs]
        if not rows:
            continue
        lines += [
            f"## {region_names.get(reg, reg)}",
            "",
            "| method | " + " | ".join(f"Δ {METRICS[k]}" for k in metrics) + " |",
            "|---" * (len(metrics) + 1) + "|",
        ]
        for name, d in rows:
            cells = []
            for k in metrics:
                v = d.get(k)
                fmt = "{:+.2f}" if k.startswith(("d1", "bad", "density")) else "{:+.4f}"
                cells.append(
                    "–"
                    if v is None
                    else f"{fmt.format(v['diff'])} [{fmt.format(v['lo'])}, {fmt.format(v['hi'])}] {v['verdict']}"
                )
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def format_markdown(
    result: Mapping[str, Mapping[str, Mapping]],
    regions: Iterable[str] = REGIONS,
    title: str = "",
    notes: Iterable[str] = (),
) -> str:
    """Markdown: one table per region (rows = methods, columns = :data:`METRICS`)."""
    lines = [f"# {title}", ""] if title else []
    lines += [f"- {n}" for n in notes] + ([""] if notes else [])
    region_names = {
        "all": "all valid pixels",
        "obj": "object pixels",
        "S": "specular (S)",
        "T": "transparent (T)",
        "D": "diffuse (D)",
    }
    for reg in regions:
        rows = [(name, regs[reg]) for name, regs in result.items() if reg in regs]
        if not rows:
            continue
        npx = max(int(m.get("pixels") or 0) for _, m in rows)
        if npx == 0:
            lines += [f"## {region_names.get(reg, reg)}: no evaluated pixels", ""]
            continue
        lines += [
            f"## {region_names.get(reg, reg)} ({npx} px)",
            "",
            "| method | " + " | ".join(METRICS.values()) + " |",
            "|---" * (len(METRICS) + 1) + "|",
        ]
        for name, m in rows:
            cells = []
            for k in METRICS:
                v = m.get(k)
                cells.append(
                    "–"
                    if v is None
                    else (
                        f"{v:.2f}"
                        if k in ("bad1", "bad3", "d105", "d110", "d125", "density")
                        else f"{v:.4f}"
                    )
                )
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)
