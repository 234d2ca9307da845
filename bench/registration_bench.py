"""Registered colour (issue 14 part 4): how well `_color_ir.png` lines up with the left IR camera.

    .venv/bin/python bench/registration_bench.py [--size 160x90] [--spp 4]

Scene: `stereo_scene` (checker wall, noise-textured box, ball at 0.8-1.2 m) with the d415 rig's
geometry (`ideal_rig`): colour camera 15 mm left of the left IR, 69.4 deg against 71.6 deg HFOV.
Reference: the colour pass rendered from the left IR camera itself. Figures: the share of edge
pixels (Canny) of the registered colour within 1 px of a reference edge, the mean distance of
matched (<= 3 px) edges, the mean colour difference, the valid share of the mask; the same for
the colour image merely resized to the IR size (what RGB modes read before). Prints the table and
writes bench/results/registration.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hiss_gen.render import RenderSettings, get_renderer  # noqa: E402
from hiss_gen.render.testscenes import ideal_rig, stereo_scene  # noqa: E402
from hiss_gen.sensor import parse_resolution, register_rig_color  # noqa: E402


def _edges(img):
    g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    return cv2.Canny(cv2.GaussianBlur(g, (5, 5), 1.0), 30, 90) > 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="160x90")
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument(
        "--out",
        default="bench/results/registration.json",
        help="JSON to write (relative to the repo)",
    )
    a = ap.parse_args()
    w, h = parse_resolution(a.size)
    rig = ideal_rig("d415", resolution=(w, h))
    scene, view = stereo_scene(rig)
    r = get_renderer("mitsuba")
    st = RenderSettings(seed=3, spp_rgb=a.spp, spp_ir=16)
    depth = r.render(scene, view, ["gt"], st, np.random.default_rng(0))["depth"]
    color = r.render(scene, view, ["color"], st, np.random.default_rng(0))["color"]
    at_left = rig.model_copy(update={"color": rig.ir, "color_x": 0.0})
    ref = r.render(
        scene.model_copy(update={"rig": at_left}), view, ["color"], st, np.random.default_rng(0)
    )["color"]
    reg, mask = register_rig_color(color, depth, rig)
    inner = cv2.erode(mask, np.ones((7, 7), np.uint8)) > 0
    dist = cv2.distanceTransform((~_edges(ref)).astype(np.uint8), cv2.DIST_L2, 5)
    rows = {}
    for name, img in (
        ("registered", reg),
        ("resized", cv2.resize(color, (w, h), interpolation=cv2.INTER_AREA)),
    ):
        d = dist[_edges(img) & inner]
        rows[name] = {
            "edges_within_1px": float((d <= 1).mean()),
            "matched_mean_px": float(d[d <= 3].mean()),
            "p95_px": float(np.percentile(d[d <= 3], 95)),
            "edge_pixels": int(len(d)),
            "colour_diff": float(np.abs(img.astype(int) - ref.astype(int))[inner].mean()),
        }
    print(f"{a.size}, colour spp {a.spp}; mask valid {float((mask > 0).mean()):.3f}")
    print(f"{'':<12}{'edges <= 1 px':>15}{'mean px':>10}{'p95 px':>8}{'colour diff':>13}")
    for name, v in rows.items():
        print(
            f"{name:<12}{v['edges_within_1px']:>15.3f}{v['matched_mean_px']:>10.2f}{v['p95_px']:>8.2f}"
            f"{v['colour_diff']:>13.1f}"
        )
    out = Path(a.out) if Path(a.out).is_absolute() else ROOT / a.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps({"args": vars(a), "mask_valid": float((mask > 0).mean()), **rows}, indent=1)
        + "\n"
    )
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
