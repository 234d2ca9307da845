"""Raw-disparity matcher benchmark: EPE, outliers, valid fraction and time of each OpenCV SGBM
mode on synthetic IR pairs with known disparity (hiss_gen.sensor.synthetic).

    .venv/bin/python bench/sgbm_bench.py [--repeat 3] [--sizes 640x360,1280x720]

Scenes: a slanted background plane (disparity 20..~50 px at 640x360), a nearer foreground
rectangle (60 px) that occludes part of the background in the right view, and a textureless
patch. Conditions: ``clean`` (dot contrast 0.6, noise 1 grey level) and ``dim`` (contrast 0.15,
noise 3: far or dark surfaces). Metrics over non-band, non-flat pixels away from the foreground
edges: EPE (px, valid pixels), bad1 (|err| > 1 px among valid), valid fraction; plus the valid
fraction on the textureless patch and on the occluded strip (both should be near 0).
Prints a table and writes bench/results/sgbm.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hiss_gen.sensor import get_rig, parse_resolution  # noqa: E402
from hiss_gen.sensor.patterns import pattern_scale  # noqa: E402
from hiss_gen.sensor.stereo import SGBMConfig, raw_disparity, sgbm_params  # noqa: E402
from hiss_gen.sensor.synthetic import synthetic_pair  # noqa: E402

CONDITIONS = {
    "clean": dict(ambient=0.15, dot_gain=0.6, noise=1.0),
    "dim": dict(ambient=0.10, dot_gain=0.15, noise=3.0),
}
MODES = ("sgbm", "3way", "hh", "hh4")


def scene(
    w: int, h: int, rng, cond: dict, pattern: str = "d415", scale: float | None = None
) -> tuple[dict, np.ndarray]:
    k = w / 640
    fg = (int(380 * k), int(100 * k), int(480 * k), int(250 * k), 60 * k)
    pair = synthetic_pair(
        w,
        h,
        rng,
        plane=(0.03, 0.02, 20 * k),
        foreground=fg,
        flat=(int(200 * k), int(260 * k), int(300 * k), int(340 * k)),
        pattern=pattern,
        scale=scale,
        **cond,
    )
    near_fg = np.zeros((h, w), bool)  # exclude foreground edges and the occluded strip
    near_fg[max(0, fg[1] - 3) : fg[3] + 3, max(0, fg[0] - int(45 * k) - 3) : fg[2] + 3] = True
    return pair, near_fg


def evaluate(d: np.ndarray, pair: dict, near_fg: np.ndarray, band: int) -> dict:
    em = ~pair["flat"] & ~near_fg
    em[:, :band] = False
    v = d > 0
    err = np.abs(d - pair["disp"])[em & v]
    return {
        "epe": float(err.mean()),
        "bad1": float((err > 1).mean()),
        "valid": float(v[em].mean()),
        "flat_valid": float(v[pair["flat"]].mean()),
        "occ_valid": float(v[pair["occluded"]].mean()),
        "band_zero": bool((d[:, :band] == 0).all()),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", default="640x360,1280x720")
    ap.add_argument("--rig", default="d415")
    ap.add_argument("--out", type=Path, default=None, help="default bench/results/sgbm[_RIG].json")
    a = ap.parse_args(argv)
    if a.out is None:
        a.out = (
            ROOT / "bench" / "results" / ("sgbm.json" if a.rig == "d415" else f"sgbm_{a.rig}.json")
        )
    import cv2

    rows = []
    for size in a.sizes.split(","):
        w, h = parse_resolution(size)
        rig = get_rig(a.rig, (w, h))
        for cname, cond in CONDITIONS.items():
            pair, near_fg = scene(
                w, h, np.random.default_rng(0), cond, rig.projector.pattern, pattern_scale(rig)
            )
            for mode in MODES:
                cfg = SGBMConfig(mode=mode)
                p = sgbm_params(rig, cfg)
                times = []
                for _ in range(a.repeat):
                    t = time.perf_counter()
                    d = raw_disparity(pair["ir_l"], pair["ir_r"], rig, cfg)
                    times.append(time.perf_counter() - t)
                r = {
                    "size": size,
                    "condition": cname,
                    "mode": mode,
                    "time_s": min(times),
                    "numDisparities": p["numDisparities"],
                    "blockSize": p["blockSize"],
                    **evaluate(d, pair, near_fg, p["band"]),
                }
                rows.append(r)
                print(
                    f"{size:9s} {cname:5s} {mode:5s} t={r['time_s']:.3f}s EPE={r['epe']:.3f} "
                    f"bad1={r['bad1']:.4f} valid={r['valid']:.3f} flat_valid={r['flat_valid']:.3f} "
                    f"occ_valid={r['occ_valid']:.3f} nd={r['numDisparities']} bs={r['blockSize']}",
                    flush=True,
                )
    out = {"rig": a.rig, "threads": cv2.getNumThreads(), "opencv": cv2.__version__, "rows": rows}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
