"""Sensor realism of the camera presets against the real-capture figures of SENSORS.md
("Measured on real captures"), issue 11.

    .venv/bin/python bench/realism_bench.py [--rigs d415,d435] [--scenes 2] [--views 2] [--spp 16]
    .venv/bin/python bench/realism_bench.py --fit d415 [--scenes 2]    # how the preset was tuned

Default mode: per rig, compose and settle ``--scenes`` scenes of the bundled recipes (seeds 0..),
render ``--views`` tabletop views of each through the ordinary IR path (the preset's sensor model:
pattern, ambient, exposure, lens blur, noise), measure the left IR images with the SENSORS.md
dot measure (:func:`hiss_gen.sensor.ir_stats.dot_stats`, pooled) and run the preset's matcher
for the left band and the valid fraction right of it; then the same figures on a flat,
fronto-parallel wall at 0.45 m (the spectral ring and the falloff are stated for flat, lit
surfaces). Each room view is rendered a second time with the dot pattern replaced by uniform
light of the same mean: the noise figure of that frame is the scene's own content (textures,
edges), the floor under the room figure. Prints the tables (each figure marked within 20 % of the
real sensor's or not) and
writes bench/results/realism.json.

``--texture-sweep RIG``: the preset's matcher at texture thresholds 2, 1, 0 on the same frames
(valid fraction right of the band, diffuse pixels off by more than 2 %).

``--fit RIG``: fit the preset's IR appearance to the SENSORS.md figures of that sensor with the
calibration fit (:func:`hiss_gen.calib.appearance_fit.fit_appearance`) on the same views, and
print the values to put into :mod:`hiss_gen.sensor.cameras`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hiss_gen.calib.realism import compare_all, depth_figures  # noqa: E402
from hiss_gen.render import get_renderer  # noqa: E402
from hiss_gen.render.settings import RenderSettings  # noqa: E402
from hiss_gen.run.scene_job import make_scene  # noqa: E402
from hiss_gen.sensor import get_rig, raw_depth  # noqa: E402
from hiss_gen.sensor.ir_stats import ALL_KEYS, REAL_FIGURES, STAT_LABELS, dot_stats, pool  # noqa: E402

RECIPES = ("kitchen", "office", "dining_room", "living_room", "lab_bench", "bedroom")
#: The real D415's sensor depth (SENSORS.md): left band about 64 px, 95.3 % valid right of it.
REAL_DEPTH = {"d415": {"left_band": 64.0, "valid_right_of_band": 0.953}, "d435": {}}


def views(rig, scenes: int, n_views: int):
    out = []
    for i in range(scenes):
        scene, _ = make_scene(RECIPES[i % len(RECIPES)], i, rig, n_views)
        out += [(scene, v) for v in scene.views]
    return out


def flat_projector(rig, folder: Path):
    """``rig`` with its dot pattern replaced by uniform light of the same mean (a PNG written
    into ``folder``): its frames' noise figure is that of the scene's own content (texture,
    edges, shading), the floor below which no sensor model brings a room's figure."""
    import cv2

    from hiss_gen.sensor import load_pattern

    pat = load_pattern(rig.projector.pattern)
    path = folder / "flat.png"
    cv2.imwrite(str(path), np.full(pat.shape, round(255 * float(pat.mean())), np.uint8))
    return rig.model_copy(
        update={"projector": rig.projector.model_copy(update={"pattern": str(path)})}
    )


def measure(rig_name: str, scenes: int, n_views: int, spp: int) -> dict:
    import tempfile

    rig = get_rig(rig_name)
    r = get_renderer("mitsuba")
    t0 = time.perf_counter()
    stats, disps, content = [], [], []
    with tempfile.TemporaryDirectory(prefix="realism_") as tmp:
        flat = flat_projector(rig, Path(tmp))
        for i, (scene, view) in enumerate(views(rig, scenes, n_views)):
            s = RenderSettings(seed=100 + i, spp_ir=spp)
            out = r.render(scene, view, ["ir"], s, np.random.default_rng(i))
            stats.append(dot_stats(out["ir_l"]))
            disps.append(raw_depth(out["ir_l"], out["ir_r"], rig)[0])
            plain = r.render(
                scene.model_copy(update={"rig": flat}), view, ["ir"], s, np.random.default_rng(i)
            )
            content.append(dot_stats(plain["ir_l"]).noise)
    sim = {**pool(stats).figures(), **depth_figures(disps)}
    real = {**REAL_FIGURES[rig_name], **REAL_DEPTH.get(rig_name, {})}
    cmp = compare_all(sim, real)
    return {
        "rig": rig_name,
        "frames": len(stats),
        "seconds": round(time.perf_counter() - t0, 1),
        "sim": sim,
        "real": real,
        "compare": cmp,
        "content_noise": float(np.nanmedian(content)),
        "content_noise_range": [float(np.nanmin(content)), float(np.nanmax(content))],
    }


def measure_plane(rig_name: str, spp: int, distance: float = 0.45) -> dict:
    """The preset on a flat, fronto-parallel, evenly lit wall ``distance`` m away (2 seeds): the
    figures SENSORS.md states for flat, lit surfaces (the spectral ring, the falloff)."""
    from hiss_gen.render.testscenes import plane_scene

    rig = get_rig(rig_name)
    scene, view, _, _ = plane_scene(rig, distance=distance, tilt=0.0)
    r = get_renderer("mitsuba")
    t0 = time.perf_counter()
    stats, disps = [], []
    for seed in (1, 2):
        out = r.render(
            scene, view, ["ir"], RenderSettings(seed=seed, spp_ir=spp), np.random.default_rng(seed)
        )
        stats.append(dot_stats(out["ir_l"]))
        disps.append(raw_depth(out["ir_l"], out["ir_r"], rig)[0])
    sim = {**pool(stats).figures(), **depth_figures(disps)}
    real = {**REAL_FIGURES[rig_name], **REAL_DEPTH.get(rig_name, {})}
    return {
        "rig": rig_name,
        "what": f"flat wall at {distance} m",
        "frames": len(stats),
        "seconds": round(time.perf_counter() - t0, 1),
        "sim": sim,
        "real": real,
        "compare": compare_all(sim, real),
    }


def fit(rig_name: str, scenes: int, n_views: int, spp: int) -> dict:
    from hiss_gen.calib.appearance_fit import fit_appearance

    rig = get_rig(rig_name)
    # the falloff is the lens's (the preset's cos^n): a room's views measure their content, not it
    real = {k: v for k, v in REAL_FIGURES[rig_name].items() if k != "falloff"}
    f = fit_appearance(
        views(rig, scenes, n_views),
        real,
        rig,
        get_renderer("mitsuba"),
        settings=RenderSettings(spp_ir=spp),
        progress=print,
    )
    return {
        "rig": rig_name,
        "fov_deg": math.degrees(f.fov),
        "ir_model": f.ir_model.model_dump(),
        "before": f.before,
        "after": f.after,
        "real": real,
    }


def texture_sweep(
    rig_name: str, scenes: int, n_views: int, spp: int, thresholds=(2.0, 1.0, 0.0)
) -> list[dict]:
    """The preset's matcher at other texture thresholds on the same frames: valid fraction right
    of its band, and the share of valid diffuse (D and background) pixels more than 2 % off the
    GT depth."""
    rig = get_rig(rig_name)
    r = get_renderer("mitsuba")
    frames = [
        r.render(
            scene,
            view,
            ["gt", "ir"],
            RenderSettings(seed=100 + i, spp_ir=spp),
            np.random.default_rng(i),
        )
        for i, (scene, view) in enumerate(views(rig, scenes, n_views))
    ]
    band = rig.matcher.left_band or 0
    rows = []
    for t in thresholds:
        m = rig.matcher.model_copy(update={"texture_threshold": t})
        valid, bad = [], []
        for o in frames:
            d, z = raw_depth(o["ir_l"], o["ir_r"], rig, m)
            valid.append((d[:, band:] > 0).ravel())
            ok = (z > 0) & (o["depth"] > 0) & np.isin(o["cls"], (0, 3))
            bad.append(np.abs(z[ok] - o["depth"][ok]) / o["depth"][ok] > 0.02)
        rows.append(
            {
                "texture_threshold": t,
                "valid_right_of_band": float(np.concatenate(valid).mean()),
                "diffuse_off_2pct": float(np.concatenate(bad).mean()),
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rigs", default="d415,d435")
    ap.add_argument("--scenes", type=int, default=2)
    ap.add_argument("--views", type=int, default=2)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--fit", default=None, help="fit this preset's IR appearance instead")
    ap.add_argument(
        "--texture-sweep",
        default=None,
        metavar="RIG",
        help="the preset's matcher at texture thresholds 2, 1, 0 on the same frames instead",
    )
    ap.add_argument(
        "--out", default="bench/results/realism.json", help="JSON to write (relative to the repo)"
    )
    a = ap.parse_args()
    if a.fit:
        res = fit(a.fit, a.scenes, a.views, a.spp)
        print(json.dumps(res, indent=1, default=float))
        return
    if a.texture_sweep:
        print(f"{'texture threshold':>18}{'valid right of band':>22}{'diffuse > 2 % off':>20}")
        for row in texture_sweep(a.texture_sweep, a.scenes, a.views, a.spp):
            print(
                f"{row['texture_threshold']:>18g}{row['valid_right_of_band']:>22.3f}{row['diffuse_off_2pct']:>20.3f}"
            )
        return
    results = [measure(n, a.scenes, a.views, a.spp) for n in a.rigs.split(",")]
    results += [measure_plane(n, a.spp) for n in a.rigs.split(",")]
    labels = {
        **STAT_LABELS,
        "left_band": "left band (px)",
        "valid_right_of_band": "valid right of band",
    }
    for res in results:
        print(
            f"\n{res['rig']}: {res['frames']} frames ({res['seconds']} s)"
            + (f", {res['what']}" if "what" in res else "")
        )
        print(f"{'figure':<42}{'preset':>10}{'real':>10}  within 20%")
        for k in (*ALL_KEYS, "left_band", "valid_right_of_band"):
            c = res["compare"][k]
            f = lambda v: "-" if v is None or not np.isfinite(v) else f"{v:.3g}"  # noqa: E731
            w = "-" if c["within"] is None else ("yes" if c["within"] else "NO")
            print(f"{labels[k]:<42}{f(c['sim']):>10}{f(c['real']):>10}  {w}")
        if "content_noise" in res:
            lo, hi = res["content_noise_range"]
            print(
                f"{'  noise of the scene alone (uniform light)':<42}{res['content_noise']:>10.3g}"
                f"{'-':>10}  (median; per view {lo:.3g}-{hi:.3g}; SENSORS.md has no real figure)"
            )
    out = Path(a.out) if Path(a.out).is_absolute() else ROOT / a.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps({"args": vars(a), "results": results}, indent=1, default=float) + "\n"
    )
    print(f"\nwrote {a.out}")


if __name__ == "__main__":
    main()
