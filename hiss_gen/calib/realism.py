"""``hiss-gen realism``: a generated dataset's sensor figures beside real captures'.

Figures: the dot statistics of the left IR images and their image structure (saturation, the
spectral ring of the pattern, the falloff; :mod:`hiss_gen.sensor.ir_stats`) and two of the raw
depth: the blank left band (first column at least half valid) and the valid fraction right of
it. Real captures give the same from their IR and the sensor's own depth; each dataset figure is
marked within the tolerance (20 %) of the real one or not. Images without dots (over-exposed,
black, projector off) give a density of 0 and NaN dot figures, with a warning that says why.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hiss_gen.calib.matcher_fit import sensor_band
from hiss_gen.errors import ConfigError
from hiss_gen.sensor.ir_stats import ALL_KEYS, STAT_LABELS, compare, dot_stats, pool
from hiss_gen.dataset.reader import find_frames, read_frame
from hiss_gen.format.shards import iter_shard_samples, list_shards

DEPTH_KEYS: tuple[str, ...] = ("left_band", "valid_right_of_band")


def depth_figures(disps) -> dict[str, float]:
    """Left band (px) and valid fraction right of it, pooled over (H, W) disparity maps."""
    disps = list(disps)
    band = sensor_band(disps)
    v = np.concatenate([(np.asarray(d)[:, band:] > 0).ravel() for d in disps])
    return {
        "left_band": float(band),
        "valid_right_of_band": float(v.mean()) if v.size else float("nan"),
    }


def compare_all(sim: dict, real: dict, tol: float = 0.2) -> dict:
    """:func:`hiss_gen.sensor.ir_stats.compare` over the dot figures and :data:`DEPTH_KEYS`
    (a figure the real side lacks compares as None)."""
    cmp = compare(sim, real, tol)
    for k in DEPTH_KEYS:
        s, r = sim.get(k), real.get(k)
        ratio = s / r if r and s is not None else None
        cmp[k] = {
            "sim": s,
            "real": r,
            "ratio": ratio,
            "within": None if ratio is None else bool(abs(ratio - 1) <= tol),
        }
    return cmp


def _dataset_frames(root: Path, max_frames: int):
    """(ir_l, raw_disp) of up to ``max_frames`` frames of a folder dataset or its shards."""

    prefixes = find_frames(root)
    out = []
    if prefixes:
        step = max(1, len(prefixes) // max_frames)
        for p in prefixes[::step][:max_frames]:
            f, _ = read_frame(p, keys=("ir_l", "raw_disp"))
            if "ir_l" in f and "raw_disp" in f:
                out.append((f["ir_l"], f["raw_disp"]))
        return out
    shards = list_shards(root / "shards") or list_shards(root)
    for s in shards:
        for _, f, _ in iter_shard_samples(s, keys=("ir_l", "raw_disp")):
            if "ir_l" in f and "raw_disp" in f:
                out.append((f["ir_l"], f["raw_disp"]))
            if len(out) >= max_frames:
                return out
    return out


def realism(dataset, captures, max_frames: int = 50, tol: float = 0.2) -> dict:
    """Figures of the dataset at ``dataset`` (folder layout or shards) and of ``captures`` (loaded
    :class:`hiss_gen.format.capture.Capture` list), compared within ``tol``. Returns a JSON-ready
    dict with ``dataset``, ``real``, ``compare`` ({figure: {sim, real, ratio, within}}),
    ``frames``, ``warnings``."""
    root = Path(dataset)
    if not root.exists():
        raise ConfigError(f"{root}: dataset folder not found")
    frames = _dataset_frames(root, max_frames)
    if not frames:
        raise ConfigError(
            f"{root}: no frames with ir_l and raw_disp (neither the folder layout nor "
            "shards/*.tar); is this a hiss-gen dataset?"
        )
    sim_st = pool(dot_stats(ir) for ir, _ in frames)
    real_st = pool(dot_stats(c.ir_l) for c in captures)
    sim = {**sim_st.figures(), **depth_figures(d for _, d in frames)}
    real = {**real_st.figures(), **depth_figures(c.disparity for c in captures)}
    cmp = compare_all(sim, real, tol)
    warnings = []
    for who, st in (("the dataset's", sim_st), ("the captures'", real_st)):
        if st.why_empty:
            warnings.append(
                f"{who} IR images show no dots: {st.why_empty}; their dot figures are "
                "reported as 0 dots and no area, contrast or spacing"
            )
    sizes = {f"{ir.shape[1]}x{ir.shape[0]}" for ir, _ in frames}
    real_sizes = {f"{c.ir_l.shape[1]}x{c.ir_l.shape[0]}" for c in captures}
    if sizes != real_sizes:
        warnings.append(
            f"the dataset's frames are {', '.join(sorted(sizes))} but the captures "
            f"{', '.join(sorted(real_sizes))}: dot sizes, spacings and the band are in "
            "pixels, so compare at one resolution (hiss-gen render --resolution)"
        )
    return {
        "dataset": str(root),
        "frames": len(frames),
        "captures": [c.name for c in captures],
        "sim": sim,
        "real": real,
        "compare": cmp,
        "warnings": warnings,
        "all_within": all(v["within"] for v in cmp.values() if v["within"] is not None),
    }


def realism_table(res: dict, tol: float = 0.2) -> str:
    """The comparison as a plain-text table."""

    labels = {
        **STAT_LABELS,
        "left_band": "left band (px)",
        "valid_right_of_band": "valid right of band",
    }
    lines = [f"{'figure':<42}{'dataset':>12}{'real':>12}{'ratio':>8}  within {100 * tol:.0f}%"]
    for k in (*ALL_KEYS, *DEPTH_KEYS):
        c = res["compare"][k]
        f = lambda v: "-" if v is None or not np.isfinite(v) else f"{v:.3g}"  # noqa: E731
        w = "-" if c["within"] is None else ("yes" if c["within"] else "NO")
        lines.append(f"{labels[k]:<42}{f(c['sim']):>12}{f(c['real']):>12}{f(c['ratio']):>8}  {w}")
    return "\n".join(lines)
