"""Manipulation-range views (issue 11): raw-depth failure rates of transparent (T), specular (S)
and diffuse (D) object pixels on the default `hiss-gen render` job, per camera profile.

    .venv/bin/python bench/views_bench.py --render [--scenes 4] [--seed 0] [--root data/views]
    .venv/bin/python bench/views_bench.py --data tabletop=data/views_demo --data room=data/views_demo_room

A pixel fails when its raw depth is a hole or more than 2 % off the GT depth (the measure of
`hiss-gen validate`'s [hole_rate] check, :func:`hiss_gen.dataset.validate.sensor_stats.failure_counts`), over
pixels with GT depth in the camera's range right of the matcher's left band. ``--render`` first
runs ``hiss-gen render --scenes N --seed S --out ROOT/PROFILE --view-profile PROFILE`` for each
profile whose folder has no manifest (``tabletop`` is the default, so its frames equal the plain
command's). Also printed: holes alone, each class's share of the judged pixels, its median GT
depth, the T/S/D failure per GT-depth bin, away from object outlines (>= 3 px inside) and per
material preset, and the view distances and elevations (scene.json).
Prints a table and writes bench/results/views.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hiss_gen.dataset.reader import iter_frames  # noqa: E402
from hiss_gen.format.schema import CLASS_CODES  # noqa: E402
from hiss_gen.dataset.validate.sensor_stats import FAIL_REL, failure_counts  # noqa: E402
from hiss_gen.spec import Scene  # noqa: E402

CLASSES = {c: CLASS_CODES[c] for c in ("T", "S", "D", "background")}  # table order
DEPTH_BINS = (0.0, 0.6, 0.8, 1.0, 1.3, 10.0)


def measure(root: Path) -> dict:
    """Failure statistics of every frame of the folder-layout dataset at ``root``."""
    fail = np.zeros((4, 3), np.int64)
    by_depth = {c: np.zeros((len(DEPTH_BINS) - 1, 2), np.int64) for c in ("T", "S", "D")}
    depths: dict[str, list] = {c: [] for c in CLASSES}
    per_preset: dict[tuple, list] = {}  # (class, preset) -> [pixels, failures, holes]
    interior = {c: [0, 0] for c in ("T", "S", "D")}  # pixels >= 3 px inside an object's outline
    frames = 0
    views = None
    for _, f, meta in iter_frames(root, keys={"depth", "raw_depth", "instance"}):
        cam, band = meta["camera"], int(meta.get("sgbm", {}).get("band", 0))
        lo, hi = float(cam["min_depth"]), float(cam["max_depth"])
        fail += np.asarray(
            failure_counts(f["depth"], f["raw_depth"], f["cls"], lo, hi, band), np.int64
        )
        views = meta.get("view_distribution", views)
        z, raw, cls = f["depth"].astype(np.float64), f["raw_depth"].astype(np.float64), f["cls"]
        judged = (z >= lo) & (z <= hi)
        judged[:, :band] = False
        bad = ~(raw > 0) | (np.abs(raw - z) > FAIL_REL * z)
        hole = ~(raw > 0)
        for oid, o in meta["objects"].items():
            m = f["instance"] == int(oid)
            if not m.any():
                continue
            inner = cv2.erode(m.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
            mj, ij = m & judged, inner & judged
            pp = per_preset.setdefault((o["cls"], o["material"]), [0, 0, 0])
            pp[0] += int(mj.sum())
            pp[1] += int((mj & bad).sum())
            pp[2] += int((mj & hole).sum())
            interior[o["cls"]][0] += int(ij.sum())
            interior[o["cls"]][1] += int((ij & bad).sum())
        for c, code in CLASSES.items():
            m = judged & (cls == code)
            depths[c].append(z[m])
            if c in by_depth:
                k = np.digitize(z[m], DEPTH_BINS) - 1
                np.add.at(by_depth[c], (k, 0), 1)
                np.add.at(by_depth[c], (k, 1), bad[m].astype(np.int64))
        frames += 1
    dist, elev = [], []
    for sp in sorted(root.rglob("scene.json")):
        s = Scene.load(sp)
        for v in s.views:
            m = np.asarray(v.cam_to_world)
            d = m[:3, 3] - np.asarray(v.target)
            dist.append(float(np.linalg.norm(d)))
            elev.append(float(np.degrees(np.arcsin(np.clip(d[2] / np.linalg.norm(d), -1, 1)))))
    total = max(1, int(fail[:, 0].sum()))
    man = root / "manifest.json"
    config = json.loads(man.read_text()).get("config") if man.is_file() else None
    out = {
        "root": str(root),
        "frames": frames,
        "config": config,
        "view_distribution": views,
        "classes": {},
    }
    for c, code in CLASSES.items():
        n, nf, nh = (int(x) for x in fail[code])
        zc = np.concatenate(depths[c]) if depths[c] else np.zeros(0)
        row = {
            "pixels": n,
            "pixel_share": n / total,
            "failure_rate": nf / n if n else None,
            "hole_rate": nh / n if n else None,
            "wrong_depth_rate": (nf - nh) / n if n else None,
            "median_depth_m": float(np.median(zc)) if zc.size else None,
        }
        if c in by_depth:
            row["failure_by_depth"] = [
                {
                    "depth_m": [DEPTH_BINS[i], DEPTH_BINS[i + 1]],
                    "pixels": int(b[0]),
                    "failure_rate": float(b[1] / b[0]) if b[0] else None,
                }
                for i, b in enumerate(by_depth[c])
            ]
        if c in interior:
            ni, fi = interior[c]
            row["interior_failure_rate"] = fi / ni if ni else None
            row["presets"] = {
                p: {
                    "pixels": v[0],
                    "failure_rate": v[1] / v[0] if v[0] else None,
                    "hole_rate": v[2] / v[0] if v[0] else None,
                }
                for (k, p), v in sorted(per_preset.items())
                if k == c
            }
        out["classes"][c] = row
    d = out["classes"]["D"]["failure_rate"]
    for c in ("T", "S"):
        r = out["classes"][c]["failure_rate"]
        out[f"{c}_over_D"] = r / d if (r is not None and d) else None
    out["view_distance_m"] = (
        {"min": min(dist), "median": float(np.median(dist)), "max": max(dist)} if dist else None
    )
    out["view_elevation_deg"] = (
        {"min": min(elev), "median": float(np.median(elev)), "max": max(elev)} if elev else None
    )
    return out


def render(root: Path, profile: str, scenes: int, seed: int, threads: int | None) -> list[str]:
    cmd = [
        sys.executable,
        "-m",
        "hiss_gen.cli.main",
        "render",
        "--scenes",
        str(scenes),
        "--out",
        str(root),
        "--seed",
        str(seed),
        "--view-profile",
        profile,
    ]
    if threads:
        cmd += ["--threads", str(threads)]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT)
    print(f"rendered {root} in {time.perf_counter() - t:.1f} s", flush=True)
    return cmd


def _f(x, fmt="{:.3f}") -> str:
    return "-" if x is None else fmt.format(x)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--data",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="a rendered dataset to measure (repeatable)",
    )
    ap.add_argument("--render", action="store_true", help="render ROOT/PROFILE first where missing")
    ap.add_argument("--profiles", default="tabletop,room")
    ap.add_argument(
        "--root",
        type=Path,
        default=Path("data/views"),
        help="with --render: where to render (relative to the working directory)",
    )
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "views.json")
    a = ap.parse_args(argv)
    data = dict(d.split("=", 1) for d in a.data)
    commands = {}
    if a.render:
        for p in a.profiles.split(","):
            root = a.root / p
            if not (root / "manifest.json").is_file():
                commands[p] = " ".join(render(root, p, a.scenes, a.seed, a.threads)[1:])
            data.setdefault(p, str(root))
    if not data:
        ap.error("give --data NAME=PATH or --render")
    rows = {}
    print(
        f"{'profile':9s} {'class':10s} {'pixels':>8s} {'share':>6s} {'fail':>6s} {'holes':>6s} "
        f"{'wrong':>6s} {'x D':>5s} {'z med':>6s}"
    )
    for name, path in data.items():
        r = measure(Path(path))
        rows[name] = r
        for c in ("T", "S", "D", "background"):
            s = r["classes"][c]
            ratio = r.get(f"{c}_over_D")
            print(
                f"{name:9s} {c:10s} {s['pixels']:8d} {s['pixel_share']:6.3f} {_f(s['failure_rate']):>6s} "
                f"{_f(s['hole_rate']):>6s} {_f(s['wrong_depth_rate']):>6s} {_f(ratio, '{:.1f}'):>5s} "
                f"{_f(s['median_depth_m'], '{:.2f}'):>6s}"
            )
        vd, ve = r["view_distance_m"], r["view_elevation_deg"]
        if vd:
            print(
                f"{name:9s} {r['frames']} frames; view distance {vd['min']:.2f}-{vd['max']:.2f} m "
                f"(median {vd['median']:.2f}), elevation {ve['min']:.0f}-{ve['max']:.0f} deg"
            )
        for c in ("T", "S", "D"):
            bins = " ".join(
                f"{b['depth_m'][0]:.1f}-{b['depth_m'][1]:.1f}m:{_f(b['failure_rate'], '{:.2f}')}"
                f"({b['pixels']})"
                for b in r["classes"][c]["failure_by_depth"]
                if b["pixels"]
            )
            print(f"{name:9s} {c} failure by GT depth: {bins}")
            cr = r["classes"][c]
            pre = " ".join(
                f"{p}:{_f(v['failure_rate'], '{:.2f}')}({v['pixels']})"
                for p, v in cr["presets"].items()
                if v["pixels"]
            )
            print(
                f"{name:9s} {c} interior (>= 3 px inside outline) {_f(cr['interior_failure_rate'])}; "
                f"by preset: {pre}"
            )
    out = {
        "definition": f"hole or |raw - gt| / gt > {FAIL_REL}, GT in camera range, right of the left band",
        "commands": commands,
        "datasets": rows,
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
