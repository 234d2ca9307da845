"""`hiss-gen calibrate` on captures of a known (hidden) sensor: what it recovers, its scores and
how long it takes (issue 11).

    .venv/bin/python bench/calibrate_bench.py [--captures 5] [--resolution 640x360] [--spp 16]

The hidden sensor is the d415 preset with a pattern scale of 0.8 (the projector's tan(fov / 2)
x 0.8), ambient 0.3, no lens blur, a 64 px left band and uniqueness 15 (the values of
tests/calib). Captures: glass cups and a glass sphere on a table at 0.42-0.7 m (Mitsuba, spp
16), the hidden matcher's depth as "the sensor's depth", written as the D3RoMa authors'
real-capture folder. Then `hiss-gen calibrate DIR --out rig.yaml --json-out calib.json` from
`d415`, timed as a whole process (wall, peak RSS). Prints the table and writes
bench/results/calibrate.json.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hiss_gen.format.capture import write_capture  # noqa: E402
from hiss_gen.format.realsense import StereoIntrinsics  # noqa: E402
from hiss_gen.render import get_renderer  # noqa: E402
from hiss_gen.render.settings import RenderSettings  # noqa: E402
from hiss_gen.render.testscenes import glass_on_table_scene, glass_sphere_on_table_scene  # noqa: E402
from hiss_gen.sensor import get_rig, parse_resolution, raw_depth  # noqa: E402

HIDDEN = {
    "pattern_scale": 0.8,
    "ambient": 0.3,
    "blur_sigma": 0.0,
    "left_band": 64,
    "uniqueness_ratio": 15,
}


def hidden_rig(resolution):
    rig = get_rig("d415", resolution=resolution)
    fov = 2 * math.atan(HIDDEN["pattern_scale"] * math.tan(rig.projector.fov / 2))
    return rig.model_copy(
        update={
            "projector": rig.projector.model_copy(update={"fov": fov}),
            "ir_model": rig.ir_model.model_copy(
                update={"ambient": (HIDDEN["ambient"],) * 2, "blur_sigma": HIDDEN["blur_sigma"]}
            ),
            "matcher": rig.matcher.model_copy(
                update={
                    "left_band": HIDDEN["left_band"],
                    "uniqueness_ratio": HIDDEN["uniqueness_ratio"],
                }
            ),
        }
    )


def make_captures(folder: Path, n: int, resolution, spp: int) -> None:
    rig = hidden_rig(resolution)
    k = rig.ir
    intr = StereoIntrinsics(
        width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy, baseline=rig.baseline
    )
    r = get_renderer("mitsuba")
    dists = np.linspace(0.42, 0.7, max(1, n - 1))
    for i in range(n):
        scene, view = (
            glass_on_table_scene(rig, camera_distance=float(dists[i]))
            if i < n - 1
            else glass_sphere_on_table_scene(rig)
        )
        o = r.render(
            scene, view, ["ir"], RenderSettings(seed=10 + i, spp_ir=spp), np.random.default_rng(i)
        )
        _, z = raw_depth(o["ir_l"], o["ir_r"], rig)
        write_capture(folder, f"{i:04d}", o["ir_l"], o["ir_r"], z, intr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--captures", type=int, default=5)
    ap.add_argument("--resolution", default="640x360")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument(
        "--out", default="bench/results/calibrate.json", help="JSON to write (relative to the repo)"
    )
    a = ap.parse_args()
    res = parse_resolution(a.resolution)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        make_captures(tmp / "caps", a.captures, res, a.spp)
        t0 = time.perf_counter()
        cmd = [
            sys.executable,
            "-m",
            "hiss_gen.cli.main",
            "calibrate",
            str(tmp / "caps"),
            "--out",
            str(tmp / "rig.yaml"),
            "--json-out",
            str(tmp / "calib.json"),
            "--spp",
            str(a.spp),
            "--quiet",
        ]
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            sys.exit(f"calibrate failed: {p.stderr}")
        rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        rec = json.loads((tmp / "calib.json").read_text())
        rig = get_rig(str(tmp / "rig.yaml"))
    start = get_rig("d415", resolution=res)
    got = {
        "pattern_scale": math.tan(rig.projector.fov / 2) / math.tan(start.projector.fov / 2),
        "ambient": float(np.mean(rig.ir_model.ambient)),
        "blur_sigma": rig.ir_model.blur_sigma,
        "left_band": rig.matcher.left_band,
        "uniqueness_ratio": rig.matcher.uniqueness_ratio,
    }
    m, ir = rec["matcher"], rec["ir"]
    print(
        f"{a.captures} captures at {a.resolution}, spp {a.spp}: {wall:.0f} s wall, peak RSS {rss_mb:.0f} MB"
    )
    print(f"{'value':<18}{'hidden':>10}{'recovered':>12}")
    for k in HIDDEN:
        print(f"{k:<18}{HIDDEN[k]:>10.3g}{got[k]:>12.3g}")
    for name in ("plain_sgbm", "before", "after"):
        print(
            f"matcher {name:<11} agree 1 px {m[name]['agree_1px']:.3f}  hole IoU {m[name]['hole_iou']:.3f}"
        )
    within = ir["within_20pct_after"]
    print(
        "IR figures within 20 % after:",
        ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in within.items()),
    )
    out = Path(a.out) if Path(a.out).is_absolute() else ROOT / a.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "args": vars(a),
                "wall_s": wall,
                "peak_rss_mb": rss_mb,
                "hidden": HIDDEN,
                "recovered": got,
                "matcher": {k: m[k] for k in ("plain_sgbm", "before", "after")},
                "ir": {k: ir[k] for k in ("real", "before", "verify", "within_20pct_after")},
            },
            indent=1,
            default=float,
        )
        + "\n"
    )
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
