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

# D415-like: a hexagonal lattice of ring cells (pattern pixels; see d415_dots).
D415 = dict(
    seed=415,
    cell=55.4,
    lattice_deg=2.5,
    ring_step=12.0,
    rings=2,
    arc=8.0,
    dot_d=4.0,
    dot_d_jitter=0.5,
    pos_jitter=0.2,
    angle_jitter=0.2,
    centre_jitter=0.3,
    level=(0.6, 1.0),
)
# D435-like: sparser blue-noise dots (jittered hexagonal grid with dropout).
D435 = dict(
    seed=435, spacing=15.0, jitter=0.28, dropout=0.2, dot_d=5.0, dot_d_jitter=0.5, level=(0.6, 1.0)
)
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


def lattice_centres(cell: float, angle_deg: float, margin: float) -> np.ndarray:
    """(N, 2) x, y points of a hexagonal lattice (neighbour distance ``cell``) through the pattern
    centre, rotated by ``angle_deg``, covering W x H plus ``margin`` on every side."""
    a = math.radians(angle_deg)
    e1 = cell * np.array([math.cos(a), math.sin(a)])
    e2 = cell * np.array([math.cos(a + math.pi / 3), math.sin(a + math.pi / 3)])
    n = int(math.hypot(W, H) / cell) + 2
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    pts = i.reshape(-1, 1) * e1 + j.reshape(-1, 1) * e2 + (W / 2, H / 2)
    inside = (
        (pts[:, 0] > -margin)
        & (pts[:, 0] < W + margin)
        & (pts[:, 1] > -margin)
        & (pts[:, 1] < H + margin)
    )
    return pts[inside]


def d415_dots(p=D415) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dot centres (N, 2), diameters (N,), levels (N,) of the D415-like pattern.

    Design: one rigid hexagonal lattice of ring cells (centre spacing ``cell`` = 55.4 px,
    rotated by 2.5 deg, each centre jittered by +-0.3 px). Every cell holds a centre dot and
    ``rings`` = 2 concentric circles of radius k * ``ring_step`` (12 and 24 px) with dots about
    ``arc`` = 8 px apart along them (9 and 19 dots; 29 per cell, none dropped). Every ring of
    every cell gets its own random rotation, every dot an angular jitter of +-20 % of its
    spacing and a radial one of +-0.2 px, so no two cells (and no two matching windows along
    an image row) are alike, while the ring radii and the lattice stay exact. That coherence is
    what makes the real sensor's spectral ring: the rings put the power near 1 / ring_step and
    the lattice concentrates it on its reciprocal-lattice points; the 12 of the shell at
    sqrt(19) * 2 / (sqrt(3) * cell) fall at 1 / (5.6 camera px) at the d415 preset's scale, so
    the peak is sharp and anisotropic (6 strong directions) like the real one.

    Measured with hiss_gen.sensor.ir_stats (ring_spectrum, dot_stats) at the d415 preset's scale
    (85.2 deg: 0.510 camera px per pattern px at 640x360; cells 28.3 camera px, rings 6.1 px
    apart). Real D415: ring 0.178 cycles/px, sharpness 25 / 62, anisotropy 5.3 / 7.9 (left /
    right); 28.9 dots per 1000 px, median dot area 3 px, median nearest-dot spacing 4.1 px.

    * the PNG imaged onto a fronto-parallel plane (exact pinhole warp, blur sigma 0.69 px,
      background 70 grey, Gaussian noise): ring 0.1775 cycles/px, sharpness 30, anisotropy 5.8
      (over 5 pattern offsets x 4 exposure / noise / blur settings: 0.1775 every time,
      sharpness 15-42, anisotropy 4.8-6.0); 38 dots per 1000 px, area 4 px, spacing 3.8 px;
    * rendered (Mitsuba, d415 preset) on a fronto-parallel diffuse plane at 0.45 m: 0.1775,
      41 / 41, 6.1 / 5.9 (left / right); 37.5 dots per 1000 px, area 4 px, spacing 3.9 px;
    * rendered in the bundled kitchen and office (2 scenes x 2 views, seed 3): ring 0.1775
      in 6 of the 8 IR images (0.1625 and 0.1225 in two left images whose textured, slanted
      surfaces dominate the spectrum), pooled 27.1 dots per 1000 px, area 3 px, spacing 3.9 px;
      with the auto-exposed IR model: 0.1775 in all 8, sharpness 6-34, anisotropy 3.8-5.8,
      pooled 30.5 dots per 1000 px, area 4 px, spacing 3.9 px (the previous pattern: 35.1).

    The previous design (every ring randomly rotated on a 1.5 px-jittered 58 px lattice, rings
    8.6 px apart, 10 % of the dots dropped) imaged as a uniform scatter: ring 0.233-0.238,
    sharpness 10.5-11.5, anisotropy 2.0-2.8. Row-wise self-similarity (best ZNCC of a 7 x 7
    window against the same row shifted 3..128 px, median over the image) is lower than the
    previous pattern's (0.68 against 0.73), and SGBM's raw depth on diffuse planes is as valid
    and as accurate."""
    rng = np.random.default_rng(p["seed"])
    centres = lattice_centres(p["cell"], p["lattice_deg"], p["cell"])
    centres = centres + rng.uniform(-p["centre_jitter"], p["centre_jitter"], centres.shape)
    aj, pj = p["angle_jitter"], p["pos_jitter"]
    xy = [centres]
    for k in range(1, p["rings"] + 1):
        r0 = k * p["ring_step"]
        n = int(round(2 * math.pi * r0 / p["arc"]))
        m = len(centres)
        a = rng.uniform(0, 2 * math.pi, (m, 1)) + (np.arange(n) + rng.uniform(-aj, aj, (m, n))) * (
            2 * math.pi / n
        )
        r = r0 + rng.uniform(-pj, pj, (m, n))
        xy.append(
            (centres[:, None, :] + np.stack([r * np.cos(a), r * np.sin(a)], -1)).reshape(-1, 2)
        )
    xy = np.concatenate(xy)
    pad = p["dot_d"]
    xy = xy[(xy[:, 0] > -pad) & (xy[:, 0] < W + pad) & (xy[:, 1] > -pad) & (xy[:, 1] < H + pad)]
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

    n, _, st, cen = cv2.connectedComponentsWithStats(
        (u8 >= thresh).astype(np.uint8), connectivity=8
    )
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
        atomic_write_with(
            a.out / f"{name}.png",
            lambda t, u8=u8: cv2.imwrite(t, u8) or (_ for _ in ()).throw(OSError(t)),
        )
        stats[name] = dot_stats(u8)
        print(f"wrote {a.out / (name + '.png')}  {u8.shape[1]}x{u8.shape[0]}")
    if a.stats:
        print(json.dumps(stats, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
