"""Where the IR images' noise comes from, and what the room-light smoothing (``ir_room_denoise``,
issue 22) does to it, beside the real D415's figures (SENSORS.md).

    .venv/bin/python bench/ir_noise_bench.py [--spp 4] [--scenes 2] [--views 2] [--job-runs 3]
        [--json bench/results/ir_noise.json]

Sections (each a table on stdout, all of them in the JSON):

1. ``parts``: the d415 preset on a flat, fronto-parallel wall at 0.45 m (640x360, seed 1), its
   noise figure (:func:`hiss_gen.sensor.ir_stats.dot_stats`: rms of the image above its sigma-4
   blur, between the detected dots) rendered at 4, 16 and 64 spp, with and without the sensor's
   shot and read noise, all without the room-light smoothing: what the figure is made of.
2. ``modes``: ``ir_room_denoise`` none / smooth / oidn at ``--spp``: on the wall (seeds 1, 2,
   pooled) the noise figure, ring sharpness and anisotropy; in the bundled rooms (``--scenes`` x
   ``--views`` tabletop views, as ``bench/realism_bench.py``) the noise figure and the valid raw
   depth right of the matcher's band; the seconds of the smoothing itself per frame (both
   cameras); the real D415's figures beside them.
3. ``sweep`` (``--sweep``, default the rows of bench/RESULTS.md): the d415 preset with other
   room-light ratios and lens blurs, on the wall (noise figure, its offset: the mean of the
   top-hat it is measured on, density, area, contrast, ring sharpness) and in the rooms (dot
   figures, noise), beside the real D415's figures.
4. ``job`` (``--job-runs N`` > 0): ``hiss-gen render --scenes 1 --views-per-scene 4 --recipes
   kitchen --workers 1`` with the default (auto = smooth) and with ``--ir-room-denoise none``,
   N runs each, interleaved: wall seconds of the whole process, their median ratio, and the
   job's own IR-pair seconds and peak RSS from the run log.
"""

from __future__ import annotations

import argparse
import glob
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import _options  # noqa: E402
from hiss_gen.render import get_renderer  # noqa: E402
from hiss_gen.render.settings import RenderSettings  # noqa: E402
from hiss_gen.render.testscenes import plane_scene  # noqa: E402
from hiss_gen.sensor import get_rig, raw_depth  # noqa: E402
from hiss_gen.sensor.ir_stats import REAL_FIGURES, dot_stats, pool  # noqa: E402
from realism_bench import REAL_DEPTH, views  # noqa: E402

MODES = ("none", "smooth", "oidn")


def parts(r, rig) -> list[dict]:
    scene, view, _, _ = plane_scene(rig, distance=0.45, tilt=0.0)
    rows = []
    for spp, noise in ((4, True), (16, True), (16, False), (64, False)):
        s = RenderSettings(seed=1, spp_ir=spp, ir_noise=noise, ir_room_denoise="none")
        st = dot_stats(r.render(scene, view, ["ir"], s, np.random.default_rng(1))["ir_l"])
        rows.append(
            {"spp": spp, "sensor_noise": noise, "noise": st.noise, "noise_offset": st.noise_offset}
        )
    return rows


def modes(r, rig, spp: int, scenes: int, n_views: int) -> list[dict]:
    scene, view, _, _ = plane_scene(rig, distance=0.45, tilt=0.0)
    room_views = views(rig, scenes, n_views)
    band = rig.matcher.left_band or 0
    rows = []
    for mode in MODES:
        wall = [
            dot_stats(
                r.render(
                    scene,
                    view,
                    ["ir"],
                    RenderSettings(seed=s, spp_ir=spp, ir_room_denoise=mode),
                    np.random.default_rng(s),
                )["ir_l"]
            )
            for s in (1, 2)
        ]
        stats, valid, secs = [], [], []
        for i, (sc, vw) in enumerate(room_views):
            out = r.render(
                sc,
                vw,
                ["ir"],
                RenderSettings(seed=100 + i, spp_ir=spp, ir_room_denoise=mode),
                np.random.default_rng(i),
            )
            secs.append((r.last_ir_denoise_s or 0.0) if mode != "none" else 0.0)
            stats.append(dot_stats(out["ir_l"]))
            valid.append(float((raw_depth(out["ir_l"], out["ir_r"], rig)[0][:, band:] > 0).mean()))
        w, g = pool(wall).figures(), pool(stats).figures()
        rows.append(
            {
                "mode": mode,
                "wall_noise": w["noise"],
                "wall_ring_sharpness": w["ring_sharpness"],
                "wall_ring_anisotropy": w["ring_anisotropy"],
                "rooms_noise": g["noise"],
                "rooms_valid_right_of_band": float(np.mean(valid)),
                "denoise_s": float(np.median(secs)),
                "wall_frames": len(wall),
                "room_frames": len(stats),
            }
        )
    return rows


#: the sweep's default rows: room light / projector (lo-hi) and lens blur (px) of the d415 preset
#: (the first: the preset before its noise recalibration; "8-10:0.45": the preset now)
SWEEP = "4.1-5.6:0.69;4.1-5.6:0.35;7-9:0.69;7-9:0.5;8-10:0.45;9-11:0.45"


def parse_sweep(ap, text: str) -> list[tuple[tuple[float, float], float]]:
    """``"7-9:0.5;8-10:0.45"`` -> [((7, 9), 0.5), ...]; ``none`` -> []; ap.error otherwise."""
    if text.strip() == "none":
        return []
    rows = []
    for part in (p.strip() for p in text.split(";") if p.strip()):
        try:
            amb, blur = part.split(":")
            lo, hi = (float(x) for x in amb.split("-"))
            b = float(blur)
        except ValueError:
            ap.error(
                f"--sweep {part!r}: expected LO-HI:BLUR (room light / projector, lens blur px), "
                "e.g. 8-10:0.45; rows separated by ';'"
            )
        if not (0 < lo <= hi <= 100 and 0 <= b <= 10):
            ap.error(f"--sweep {part!r}: need 0 < LO <= HI <= 100 and 0 <= BLUR <= 10")
        rows.append(((lo, hi), b))
    if not rows:
        ap.error("--sweep: no rows; give LO-HI:BLUR;... or none")
    return rows


def sweep(r, base, rows, spp: int, scenes: int, n_views: int) -> list[dict]:
    """Per (ambient, blur) row: the d415 preset with them on the flat wall (seeds 1, 2: noise
    figure, its offset, density, area, contrast, ring sharpness) and in the bundled rooms (dot
    figures and noise), at ``spp`` with the default room-light smoothing."""
    room_views = views(base, scenes, n_views)
    out = []
    for amb, blur in rows:
        rig = base.model_copy(
            update={
                "ir_model": base.ir_model.model_copy(update={"ambient": amb, "blur_sigma": blur})
            }
        )
        scene, view, _, _ = plane_scene(rig, distance=0.45, tilt=0.0)
        wall = pool(
            [
                dot_stats(
                    r.render(
                        scene,
                        view,
                        ["ir"],
                        RenderSettings(seed=s, spp_ir=spp),
                        np.random.default_rng(s),
                    )["ir_l"]
                )
                for s in (1, 2)
            ]
        )
        rooms = pool(
            [
                dot_stats(
                    r.render(
                        sc.model_copy(update={"rig": rig}),
                        vw,
                        ["ir"],
                        RenderSettings(seed=100 + i, spp_ir=spp),
                        np.random.default_rng(i),
                    )["ir_l"]
                )
                for i, (sc, vw) in enumerate(room_views)
            ]
        )
        w, g = wall.figures(), rooms.figures()
        out.append(
            {
                "ambient": list(amb),
                "blur_sigma": blur,
                "wall": {
                    **{k: w[k] for k in ("noise", "density", "area", "contrast", "ring_sharpness")},
                    "noise_offset": wall.noise_offset,
                },
                "rooms": {k: g[k] for k in ("density", "area", "contrast", "spacing", "noise")},
            }
        )
    return out


def job(runs: int) -> dict:
    """The whole CLI job with the default and with --ir-room-denoise none, interleaved."""
    cmd = [
        sys.executable,
        "-m",
        "hiss_gen.cli.main",
        "render",
        "--scenes",
        "1",
        "--views-per-scene",
        "4",
        "--recipes",
        "kitchen",
        "--workers",
        "1",
    ]
    out: dict[str, list] = {"smooth": [], "none": []}
    logs: dict[str, dict] = {}
    tmp = Path(tempfile.mkdtemp(prefix="ir_noise_job_"))
    try:
        for _ in range(runs):
            for mode in ("smooth", "none"):
                d = tmp / mode
                shutil.rmtree(d, ignore_errors=True)
                extra = ["--ir-room-denoise", "none"] if mode == "none" else []
                t0 = time.perf_counter()
                subprocess.run(
                    [*cmd, "--out", str(d), *extra], check=True, capture_output=True, cwd=ROOT
                )
                out[mode].append(time.perf_counter() - t0)
                j = json.loads(Path(sorted(glob.glob(str(d / "logs" / "*.json")))[-1]).read_text())[
                    "jobs"
                ][0]
                logs.setdefault(mode, {"ir_pair_s": [], "rss_peak_mb": []})
                logs[mode]["ir_pair_s"].append(j["timings"]["ir_pair"])
                logs[mode]["rss_peak_mb"].append(j["rss_peak_mb"])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    ratios = [a / b for a, b in zip(out["smooth"], out["none"])]
    return {
        "wall_s": out,
        "ratio_median": statistics.median(ratios),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
        "log": logs,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--spp", type=int, default=4, help="IR spp of the modes section (4: the render default)"
    )
    ap.add_argument(
        "--scenes", type=int, default=2, help="bundled-recipe scenes of the modes section"
    )
    ap.add_argument("--views", type=int, default=2, help="views per scene")
    ap.add_argument(
        "--job-runs", type=int, default=3, help="runs of each CLI job (0: skip the job section)"
    )
    ap.add_argument(
        "--sweep",
        default=SWEEP,
        help="rows LO-HI:BLUR;... of the ambient / blur sweep "
        "(room light over projector, lens blur px; 'none' to skip; default: the RESULTS rows)",
    )
    ap.add_argument("--json", default="bench/results/ir_noise.json", help="JSON to write")
    a = ap.parse_args(argv)
    _options.at_least(ap, a, spp=1, scenes=1, views=1, job_runs=0)
    for name, hi in (("spp", 4096), ("scenes", 64), ("views", 16), ("job_runs", 20)):
        if getattr(a, name) > hi:  # minutes a unit: a bench, not a dataset
            ap.error(f"--{name.replace('_', '-')} must be <= {hi}, got {getattr(a, name)}")
    sweep_rows = parse_sweep(ap, a.sweep)
    target = _options.json_target(ap, a.json)
    rig = get_rig("d415")
    r = get_renderer("mitsuba")
    real, real_depth = REAL_FIGURES["d415"], REAL_DEPTH["d415"]

    doc = {"args": vars(a), "real": {**real, **real_depth}, "parts": parts(r, rig)}
    print(
        f"flat wall at 0.45 m, 640x360, no room-light smoothing: noise figure (real D415 {real['noise']:g}), "
        "and the mean of the top-hat it is measured on"
    )
    print(f"{'spp':>5}{'sensor noise':>14}{'noise (grey rms)':>18}{'offset (grey)':>15}")
    for row in doc["parts"]:
        print(
            f"{row['spp']:>5}{'on' if row['sensor_noise'] else 'off':>14}{row['noise']:>18.2f}"
            f"{row['noise_offset']:>15.2f}"
        )

    if sweep_rows:
        doc["sweep"] = sweep(r, rig, sweep_rows, a.spp, a.scenes, a.views)
        print(
            f"\nroom light / projector and lens blur at {a.spp} spp (wall: 2 frames; rooms: {a.scenes} x "
            f"{a.views} views); real D415: noise {real['noise']:g}, density {real['density']:g}, area "
            f"{real['area']:g}, contrast {real['contrast']:g}, spacing {real['spacing']:g}, ring sharpness "
            f"{real['ring_sharpness']:g}"
        )
        print(
            f"{'ambient':>10}{'blur':>6} | {'wall noise':>10}{'offset':>8}{'dens.':>7}{'area':>5}{'contr.':>7}"
            f"{'ring':>6} | {'rooms dens.':>11}{'area':>5}{'contr.':>7}{'spac.':>6}{'noise':>7}"
        )
        for row in doc["sweep"]:
            w, g = row["wall"], row["rooms"]
            print(
                f"{row['ambient'][0]:g}-{row['ambient'][1]:g}".rjust(10)
                + f"{row['blur_sigma']:>6g} | "
                f"{w['noise']:>10.2f}{w['noise_offset']:>8.2f}{w['density']:>7.1f}{w['area']:>5g}"
                f"{w['contrast']:>7.2f}{w['ring_sharpness']:>6.1f} | {g['density']:>11.1f}{g['area']:>5g}"
                f"{g['contrast']:>7.2f}{g['spacing']:>6.2f}{g['noise']:>7.2f}"
            )

    doc["modes"] = modes(r, rig, a.spp, a.scenes, a.views)
    print(f"\nir_room_denoise at {a.spp} spp (wall: 2 frames; rooms: {a.scenes} x {a.views} views)")
    head = (
        "mode",
        "wall noise",
        "wall ring sharp.",
        "wall ring aniso.",
        "rooms noise",
        "rooms valid",
        "s / frame",
    )
    print("".join(f"{h:>17}" for h in head))
    print(
        "".join(
            f"{v:>17}"
            for v in (
                "real D415",
                f"{real['noise']:g}",
                f"{real['ring_sharpness']:g}",
                f"{real['ring_anisotropy']:g}",
                f"{real['noise']:g}",
                f"{real_depth['valid_right_of_band']:g}",
                "-",
            )
        )
    )
    for row in doc["modes"]:
        print(
            "".join(
                f"{v:>17}"
                for v in (
                    row["mode"],
                    f"{row['wall_noise']:.2f}",
                    f"{row['wall_ring_sharpness']:.1f}",
                    f"{row['wall_ring_anisotropy']:.2f}",
                    f"{row['rooms_noise']:.2f}",
                    f"{row['rooms_valid_right_of_band']:.3f}",
                    f"{row['denoise_s']:.3f}",
                )
            )
        )
    if a.job_runs:
        doc["job"] = job(a.job_runs)
        jb = doc["job"]
        print(f"\nhiss-gen render, 1 kitchen scene x 4 views, {a.job_runs} runs each, interleaved")
        for mode in ("smooth", "none"):
            print(
                f"  {mode:>6}: wall median {statistics.median(jb['wall_s'][mode]):.2f} s, IR pair "
                f"{statistics.median(jb['log'][mode]['ir_pair_s']):.2f} s, peak RSS "
                f"{max(jb['log'][mode]['rss_peak_mb']):.0f} MiB"
            )
        print(
            f"  wall ratio smooth / none: median {jb['ratio_median']:.3f} "
            f"({jb['ratio_min']:.3f}-{jb['ratio_max']:.3f})"
        )
    _options.write_json(target, doc)
    print(f"\nwrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
