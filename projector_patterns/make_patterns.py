"""Generate the projector dot patterns (deterministic: fixed seeds, same bytes every run).

    .venv/bin/python projector_patterns/make_patterns.py [--out DIR] [--stats]

Writes ``d415.png``, ``d435.png`` and ``random.png`` (8-bit grey, 1600x1000) and prints the dot
statistics quoted in README.md. Geometry is in *pattern pixels*; at the design FOV (d415 and
random: 80 deg, d435: 90 deg, horizontal) one pattern pixel images to about 0.466 (d415) / 0.422
(d435) camera pixels of the matching preset at 640x360 (tan-space: 2 tan(fov/2) / 1600 vs 1 / fx).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

W, H = 1600, 1000
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a source checkout

# D415-like: hexagonal cells, each with concentric rings of dots (pattern pixels).
D415 = dict(seed=415, cell=58.0, ring_step=8.6, rings=3, dot_d=4.0, dot_d_jitter=0.5,
            pos_jitter=0.4, angle_jitter=0.1, dropout=0.1, centre_jitter=1.5, level=(0.6, 1.0))
# D435-like: sparser blue-noise dots (jittered hexagonal grid with dropout).
D435 = dict(seed=435, spacing=15.0, jitter=0.28, dropout=0.2, dot_d=5.0, dot_d_jitter=0.5,
            level=(0.6, 1.0))
# Uniform random: 4x4-pixel cells lit with probability 0.15 (ablation baseline).
RANDOM = dict(seed=1, block=4, density=0.15)


def hex_centres(rng, cell: float, jitter: float) -> np.ndarray:
    """(N, 2) x, y centres of a hexagonal lattice (neighbour distance ``cell``) covering W x H."""
    dy = cell * math.sqrt(3) / 2
    pts = []
    for j in range(-1, int(H / dy) + 2):
        off = (j % 2) * cell / 2
        for i in range(-1, int(W / cell) + 2):
            pts.append((i * cell + off, j * dy))
    pts = np.asarray(pts, dtype=np.float64)
    return pts + rng.uniform(-jitter, jitter, pts.shape)


def d415_dots(p=D415) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dot centres (N, 2), diameters (N,), levels (N,) of the D415-like pattern.

    Each hexagonal cell holds a centre dot and rings k = 1..rings at radius k * ring_step with
    6k dots each (a hexagonal-number layout, nearest spacing ~ring_step); every ring gets its
    own random rotation, every dot an angular and radial jitter, and some dots are dropped, so no
    two cells (and no two windows along an image row) look alike."""
    rng = np.random.default_rng(p["seed"])
    xy = []
    for c in hex_centres(rng, p["cell"], p["centre_jitter"]):
        xy.append(c)
        for k in range(1, p["rings"] + 1):
            n = 6 * k
            a = rng.uniform(0, 2 * math.pi) + (np.arange(n) + rng.uniform(-p["angle_jitter"], p["angle_jitter"], n)) * (2 * math.pi / n)
            r = k * p["ring_step"] + rng.uniform(-p["pos_jitter"], p["pos_jitter"], n)
            xy.extend(np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)], 1))
    xy = np.asarray(xy)
    keep = rng.random(len(xy)) >= p["dropout"]
    xy = xy[keep]
    d = p["dot_d"] + rng.uniform(-p["dot_d_jitter"], p["dot_d_jitter"], len(xy))
    lv = rng.uniform(*p["level"], len(xy))
    return xy, d, lv


def d435_dots(p=D435):
    rng = np.random.default_rng(p["seed"])
    xy = hex_centres(rng, p["spacing"], p["jitter"] * p["spacing"])
    xy = xy[rng.random(len(xy)) >= p["dropout"]]
    d = p["dot_d"] + rng.uniform(-p["dot_d_jitter"], p["dot_d_jitter"], len(xy))
    lv = rng.uniform(*p["level"], len(xy))
    return xy, d, lv


def splat(xy, d, lv):
    from hiss_gen.sensor.patterns import splat_dots

    return splat_dots(xy, d, lv, (H, W), ss=4)


def random_pattern(p=RANDOM) -> np.ndarray:
    rng = np.random.default_rng(p["seed"])
    b = p["block"]
    lit = rng.random((H // b, W // b)) < p["density"]
    return np.kron(lit, np.ones((b, b))).astype(np.float64)


def to_u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8)


def dot_stats(u8: np.ndarray, thresh: int = 64) -> dict:
    """Connected components of ``u8 >= thresh``: count, density per 1000 px^2, mean area and
    equivalent diameter (pattern pixels), median nearest-neighbour centre distance."""
    import cv2
    from scipy.spatial import cKDTree

    n, _, st, cen = cv2.connectedComponentsWithStats((u8 >= thresh).astype(np.uint8), connectivity=8)
    area = st[1:, cv2.CC_STAT_AREA].astype(np.float64)
    cen = cen[1:]
    nn = cKDTree(cen).query(cen, k=2)[0][:, 1] if len(cen) > 1 else np.array([0.0])
    return {
        "dots": int(n - 1),
        "per_1000px2": 1000.0 * (n - 1) / u8.size,
        "mean_area_px2": float(area.mean()),
        "equiv_diameter_px": float(2 * math.sqrt(area.mean() / math.pi)),
        "median_nn_px": float(np.median(nn)),
        "fill_fraction": float((u8 >= thresh).mean()),
    }


def build_all() -> dict[str, np.ndarray]:
    """name -> (H, W) uint8 pattern image."""
    return {
        "d415": to_u8(splat(*d415_dots())),
        "d435": to_u8(splat(*d435_dots())),
        "random": to_u8(random_pattern()),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--stats", action="store_true", help="print dot statistics as JSON")
    a = ap.parse_args(argv)
    import cv2

    from hiss_gen.io import atomic_write_with

    stats = {}
    for name, u8 in build_all().items():
        atomic_write_with(a.out / f"{name}.png", lambda t, u8=u8: cv2.imwrite(t, u8) or (_ for _ in ()).throw(OSError(t)))
        stats[name] = dot_stats(u8)
        print(f"wrote {a.out / (name + '.png')}  {u8.shape[1]}x{u8.shape[0]}")
    if a.stats:
        print(json.dumps(stats, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
