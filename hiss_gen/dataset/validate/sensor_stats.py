"""Sensor-realism statistics of rendered frames: raw-disparity error and valid fraction per
material class, and the raw-depth failure rate (hole, or depth more than 2 % off), the figures
a real RealSense shows (diffuse good, glass and metal poor)."""

from __future__ import annotations

import numpy as np

from hiss_gen.format.schema import CLASS_CODES

GROUPS = {"background": (0,), "D": (3,), "T": (2,), "S": (1,), "diffuse (bg + D)": (0, 3)}


def raw_stats(
    frame: dict[str, np.ndarray], min_depth: float = 0.2, max_depth: float = 5.0, band: int = 0
) -> dict:
    """Per class group: ``n`` GT-valid pixels, ``valid`` raw-valid count, ``abs_err`` sum of
    |raw_disp - disp| over pixels valid in both, ``bad1`` count of errors > 1 px; ``n_in`` and
    ``valid_in`` the same counts outside the matcher's invalid left band of ``band`` columns
    (no match is possible there, on a real D415 too).

    Accumulate these sums over frames, then EPE = abs_err / valid, valid fraction = valid / n."""
    depth, disp, raw, cls = frame["depth"], frame["disp"], frame["raw_disp"], frame["cls"]
    gt_ok = (depth >= min_depth) & (depth <= max_depth)
    raw_ok = raw > 0
    inside = np.zeros_like(gt_ok)
    inside[:, band:] = True
    out = {}
    for name, codes in GROUPS.items():
        m = gt_ok & np.isin(cls, codes)
        both = m & raw_ok
        err = np.abs(raw[both] - disp[both])
        out[name] = {
            "n": int(m.sum()),
            "valid": int(both.sum()),
            "abs_err": float(err.sum()),
            "bad1": int((err > 1).sum()),
            "n_in": int((m & inside).sum()),
            "valid_in": int((both & inside).sum()),
        }
    return out


#: Raw depth off the GT depth by more than this fraction of it counts as a failure (with holes).
FAIL_REL = 0.02


def failure_counts(
    depth: np.ndarray,
    raw_depth: np.ndarray,
    cls: np.ndarray,
    min_depth: float = 0.2,
    max_depth: float = 5.0,
    band: int = 0,
    rel: float = FAIL_REL,
) -> list[list[int]]:
    """Per class code 0..3 (background, S, T, D): ``[n, fail, holes]`` over the pixels whose GT
    depth lies in the camera's [min_depth, max_depth] right of the matcher's invalid left band
    (``band`` columns, where no match is possible): ``n`` such pixels, ``fail`` those where the
    raw depth is a hole (<= 0) or off by more than ``rel`` of the GT depth
    (``|raw - gt| / gt > rel``), ``holes`` the holes alone.

    Sum over frames; failure rate = fail / n. A see-through read of glass (the table behind it)
    or a mirror read of metal is a valid but wrong depth: holes alone miss it."""
    depth = np.asarray(depth, np.float64)
    raw = np.asarray(raw_depth, np.float64)
    m = (depth >= min_depth) & (depth <= max_depth)
    m[:, :band] = False
    hole = ~(raw > 0)
    off = np.abs(raw - depth) > rel * depth
    fail = hole | off
    out = []
    for c in range(4):
        mc = m & (cls == c)
        out.append([int(mc.sum()), int((mc & fail).sum()), int((mc & hole).sum())])
    return out


def failure_rates(counts) -> dict[str, float | None]:
    """Summed :func:`failure_counts` -> {class name: fail / n} (None without pixels)."""
    names = ("background", "S", "T", "D")
    return {
        n: (int(counts[i][1]) / int(counts[i][0]) if counts[i][0] else None)
        for i, n in enumerate(names)
    }


def summarise(acc: dict) -> dict:
    """Accumulated raw_stats sums -> {group: {epe_px, valid_frac, bad1_frac, pixels}}."""
    res = {}
    for name, s in acc.items():
        res[name] = {
            "pixels": s["n"],
            "valid_frac": s["valid"] / s["n"] if s["n"] else float("nan"),
            "valid_frac_outside_band": s["valid_in"] / s["n_in"] if s["n_in"] else float("nan"),
            "epe_px": s["abs_err"] / s["valid"] if s["valid"] else float("nan"),
            "bad1_frac": s["bad1"] / s["valid"] if s["valid"] else float("nan"),
        }
    return res


def accumulate(acc: dict, stats: dict) -> dict:
    for name, s in stats.items():
        a = acc.setdefault(
            name, {"n": 0, "valid": 0, "abs_err": 0.0, "bad1": 0, "n_in": 0, "valid_in": 0}
        )
        for k in a:
            a[k] += s[k]
    return acc


__all__ = [
    "GROUPS",
    "CLASS_CODES",
    "FAIL_REL",
    "raw_stats",
    "failure_counts",
    "failure_rates",
    "summarise",
    "accumulate",
]
