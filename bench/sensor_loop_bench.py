"""The sensor fidelity loop, measured: calibrate -> render -> realism against a hidden sensor.

    .venv/bin/python bench/sensor_loop_bench.py [--resolution 640x360] [--fit 3] [--held 2]
        [--scenes 5] [--views 2] [--spp 8] [--json bench/results/sensor_loop.json]

1. A hidden sensor that no preset has (:data:`HIDDEN`): its own projector pattern (a lattice of
   ring cells drawn here, not a bundled one), projector fall-off, lens vignetting, auto-exposure
   setpoint, blur, shot noise, ambient ratio and matcher.
2. Captures of it: tabletop geometries (glass cups and a glass sphere on a table at 0.42-0.75 m,
   Mitsuba), the hidden matcher's depth as "the sensor's depth", written in the D3RoMa authors'
   real-capture layout; ``--fit`` of them to calibrate on, ``--held`` held out.
3. ``hiss-gen calibrate`` on the fit captures from the ``d415`` preset (``--renders`` too).
4. ``hiss-gen render`` of the bundled recipes with the fitted rig, and with the hidden rig
   itself (the reference: what a perfect fit would show in those rooms).
5. ``hiss-gen realism`` of both datasets against the held-out captures.

Prints every figure of the held-out captures beside the fitted rig's and the hidden rig's in
the rooms (within 15 % is the issue's target), the calibration's pixel agreement (left, and
the held-out right camera), the recovered pattern's NCC with the hidden one where seen (when
the fitted rig carries a recovered pattern), and the wall time of each step; writes the JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import _options  # noqa: E402

from hiss_gen.format.capture import write_capture  # noqa: E402
from hiss_gen.format.codecs import write_png  # noqa: E402
from hiss_gen.format.realsense import StereoIntrinsics  # noqa: E402
from hiss_gen.render import get_renderer  # noqa: E402
from hiss_gen.render.settings import RenderSettings  # noqa: E402
from hiss_gen.render.testscenes import glass_on_table_scene, glass_sphere_on_table_scene  # noqa: E402
from hiss_gen.sensor import get_rig, raw_depth, splat_dots  # noqa: E402
from hiss_gen.sensor.cameras import rig_to_dict  # noqa: E402
from hiss_gen.sensor.ir_stats import ALL_KEYS, STAT_LABELS, compare  # noqa: E402

#: The hidden sensor (values no preset has).
HIDDEN = {
    "pattern_fov_deg": 78.0,
    "falloff": 2.0,
    "vignetting": 3.0,
    "ae_setpoint": 0.33,
    "blur_sigma": 0.55,
    "full_scale_e": 2500.0,
    "ambient": 0.9,
    "left_band": 48,
    "uniqueness_ratio": 12,
}
TARGET = 0.15


def hidden_pattern(path: Path, seed: int = 7, size=(1200, 750)) -> Path:
    """A ring-cell pattern of our own: hexagonal cells 36 px apart, each a centre dot and two
    rings (6 and 12 dots, radius 7 and 14 px) with its own rotation and 10 % dropout; dots 3.6 px,
    levels 0.6-1. Written as an 8-bit PNG."""
    rng = np.random.default_rng(seed)
    w, h = size
    cell = 36.0
    dy = cell * math.sqrt(3) / 2
    xy = []
    for j in range(-1, int(h / dy) + 2):
        for i in range(-1, int(w / cell) + 2):
            c = np.array([i * cell + (j % 2) * cell / 2, j * dy]) + rng.uniform(-1, 1, 2)
            xy.append(c)
            for k, n in ((1, 6), (2, 12)):
                a = rng.uniform(0, 2 * math.pi) + np.arange(n) * 2 * math.pi / n
                xy.extend(np.stack([c[0] + 7 * k * np.cos(a), c[1] + 7 * k * np.sin(a)], 1))
    xy = np.asarray(xy)
    xy = xy[rng.random(len(xy)) >= 0.1]
    img = splat_dots(xy, 3.6, rng.uniform(0.6, 1.0, len(xy)), (h, w))
    write_png(path, np.clip(np.round(img * 255), 0, 255).astype(np.uint8))
    return path


def hidden_rig(resolution, pattern: Path):
    rig = get_rig("d415", resolution=resolution)
    return rig.model_copy(
        update={
            "name": "hidden",
            "projector": rig.projector.model_copy(
                update={
                    "pattern": str(pattern),
                    "fov": math.radians(HIDDEN["pattern_fov_deg"]),
                    "falloff": HIDDEN["falloff"],
                }
            ),
            "ir_model": rig.ir_model.model_copy(
                update={
                    "exposure": "auto",
                    "ae_setpoint": HIDDEN["ae_setpoint"],
                    "vignetting": HIDDEN["vignetting"],
                    "blur_sigma": HIDDEN["blur_sigma"] * resolution[0] / 640,
                    "full_scale_e": HIDDEN["full_scale_e"],
                    "ambient": (HIDDEN["ambient"], HIDDEN["ambient"]),
                }
            ),
            "matcher": rig.matcher.model_copy(
                update={
                    "left_band": int(round(HIDDEN["left_band"] * resolution[0] / 640)),
                    "uniqueness_ratio": HIDDEN["uniqueness_ratio"],
                }
            ),
        }
    )


def make_captures(rig, folders: list[Path], counts: list[int], spp: int) -> None:
    k = rig.ir
    intr = StereoIntrinsics(
        width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy, baseline=rig.baseline
    )
    r = get_renderer("mitsuba")
    n = sum(counts)
    dists = np.linspace(0.42, 0.75, max(1, n - 1))
    i = 0
    for folder, cnt in zip(folders, counts):
        for _ in range(cnt):
            scene, view = (
                glass_on_table_scene(rig, camera_distance=float(dists[i]))
                if i < n - 1
                else glass_sphere_on_table_scene(rig)
            )
            o = r.render(
                scene,
                view,
                ["ir"],
                RenderSettings(seed=10 + i, spp_ir=spp),
                np.random.default_rng(i),
            )
            _, z = raw_depth(o["ir_l"], o["ir_r"], rig)
            write_capture(folder, f"{i:04d}", o["ir_l"], o["ir_r"], z, intr)
            i += 1


def _run(cmd: list[str], what: str) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{what} failed (exit {p.returncode}):\n{p.stderr[-3000:]}")
    return p, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--resolution", default="640x360", help="capture and render size WxH (640x360)")
    ap.add_argument("--fit", default="3", help="captures to calibrate on (3)")
    ap.add_argument("--held", default="2", help="held-out captures (2)")
    ap.add_argument(
        "--scenes",
        default="5",
        help="bundled-recipe scenes rendered with each rig (5: one per recipe)",
    )
    ap.add_argument("--views", default="2", help="views per scene (2)")
    ap.add_argument(
        "--spp", default="8", help="IR samples per pixel of captures and calibration (8)"
    )
    ap.add_argument(
        "--json",
        default="bench/results/sensor_loop.json",
        help="JSON to write (relative to the repo)",
    )
    a = ap.parse_args()
    res = _options.resolution(ap, a.resolution, "--resolution")
    for opt in ("fit", "held", "scenes", "views", "spp"):
        v = getattr(a, opt)
        if not v.isdigit() or int(v) < 1:
            ap.error(f"--{opt} must be a whole number >= 1, got {v!r}")
        setattr(a, opt, int(v))
    out = _options.json_target(ap, a.json)
    py = [sys.executable, "-m", "hiss_gen.cli.main"]
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        pat = hidden_pattern(tmp / "hidden_pattern.png")
        rig = hidden_rig(res, pat)
        t0 = time.perf_counter()
        make_captures(rig, [tmp / "fit", tmp / "held"], [a.fit, a.held], a.spp)
        times["captures_s"] = time.perf_counter() - t0
        import yaml

        hidden_yaml = tmp / "hidden.yaml"
        hidden_yaml.write_text(yaml.safe_dump(rig_to_dict(rig), sort_keys=False))
        _, times["calibrate_s"] = _run(
            [
                *py,
                "calibrate",
                str(tmp / "fit"),
                "--out",
                str(tmp / "fitted.yaml"),
                "--json-out",
                str(tmp / "calib.json"),
                "--spp",
                str(a.spp),
                "--quiet",
                "--renders",
                str(tmp / "renders"),
            ],
            "calibrate",
        )
        cal = json.loads((tmp / "calib.json").read_text())
        fitted = get_rig(str(tmp / "fitted.yaml"))
        real = {}
        sims = {}
        for name, rig_file in (("fitted", tmp / "fitted.yaml"), ("hidden", hidden_yaml)):
            ds = tmp / f"ds_{name}"
            _, times[f"render_{name}_s"] = _run(
                [
                    *py,
                    "render",
                    "--scenes",
                    str(a.scenes),
                    "--views-per-scene",
                    str(a.views),
                    "--camera",
                    str(rig_file),
                    "--resolution",
                    f"{res[0]}x{res[1]}",
                    "--out",
                    str(ds),
                    "--seed",
                    "5",
                    "--spp-ir",
                    str(a.spp),
                ],
                f"render ({name} rig)",
            )
            p, _ = _run(
                [*py, "realism", str(ds), "--real", str(tmp / "held"), "--json"],
                f"realism ({name} rig)",
            )
            rr = json.loads(p.stdout)
            sims[name] = rr["sim"]
            real = rr["real"]
        pattern_ncc = None
        seen_png = Path(fitted.projector.pattern.replace("_pattern.png", "_pattern_seen.png"))
        if seen_png.is_file():
            # the recovered pattern against the hidden one on the recovered grid, where it was seen
            from hiss_gen.calib.pattern_recovery import pattern_ncc as ncc_of, resample_pattern
            from hiss_gen.sensor import load_pattern

            got = load_pattern(fitted.projector.pattern)
            seen = load_pattern(str(seen_png)) > 0.5
            want = resample_pattern(
                load_pattern(str(pat)), rig.projector.fov, got.shape, fitted.projector.fov
            )
            pattern_ncc = ncc_of(got, want, seen)
    rows = []
    print(
        f"hidden sensor at {res[0]}x{res[1]}: {a.fit} captures fitted, {a.held} held out; bundled recipes "
        f"{a.scenes} scenes x {a.views} views per rig"
    )
    print(
        f"{'figure':<40}{'held-out':>10}{'fitted':>10}{'ratio':>8}{'hidden':>10}{'ratio':>8}  fitted within 15%"
    )
    # the project's own comparison (hiss-gen realism's): saturation by an absolute margin, the
    # ring's frequency and anisotropy only where the held-out images show a ring
    verdict = compare(sims["fitted"], real, tol=TARGET)
    for k in (*ALL_KEYS, "left_band", "valid_right_of_band"):
        r, f, h = real.get(k), sims["fitted"].get(k), sims["hidden"].get(k)

        def ratio(x):
            return x / r if (r and x is not None and np.isfinite(x) and np.isfinite(r)) else None

        fr, hr = ratio(f), ratio(h)
        if k in verdict:
            ok = verdict[k]["within"]
        else:
            ok = None if fr is None else abs(fr - 1) <= TARGET
        rows.append(
            {
                "figure": k,
                "held_out": r,
                "fitted": f,
                "hidden": h,
                "fitted_ratio": fr,
                "hidden_ratio": hr,
                "within": ok,
            }
        )
        fmt = lambda v: "-" if v is None or not np.isfinite(v) else f"{v:.4g}"  # noqa: E731
        label = STAT_LABELS.get(k, k.replace("_", " "))
        print(
            f"{label:<40}{fmt(r):>10}{fmt(f):>10}{fmt(fr):>8}{fmt(h):>10}{fmt(hr):>8}  "
            f"{'-' if ok is None else 'yes' if ok else 'NO'}"
        )
    ncc = cal["ir"].get("ncc", {})
    print(
        f"calibration pixel agreement (high-passed NCC, valid depth): left {ncc.get('left', float('nan')):.3f}, "
        f"held-out right {ncc.get('right_held_out', float('nan')):.3f} (target >= 0.6)"
    )
    print(
        "recovered pattern NCC with the hidden one where seen: "
        + (
            "n/a (the fitted rig keeps the start pattern)"
            if pattern_ncc is None
            else f"{pattern_ncc:.3f} (target >= 0.9)"
        )
    )
    print(
        "worse than the start rig: "
        + (", ".join(cal["ir"].get("worse_than_start") or []) or "none")
    )
    print("times: " + ", ".join(f"{k[:-2]} {v:.0f} s" for k, v in times.items()))
    recovered = {
        "pattern_fov_deg": math.degrees(fitted.projector.fov),
        "falloff": fitted.projector.falloff,
        "vignetting": fitted.ir_model.vignetting,
        "ae_setpoint": fitted.ir_model.ae_setpoint,
        "blur_sigma": fitted.ir_model.blur_sigma,
        "full_scale_e": fitted.ir_model.full_scale_e,
        "ambient": float(np.mean(fitted.ir_model.ambient)),
        "left_band": fitted.matcher.left_band,
        "uniqueness_ratio": fitted.matcher.uniqueness_ratio,
    }
    print(f"{'value':<20}{'hidden':>10}{'fitted':>10}")
    for k, v in HIDDEN.items():
        print(f"{k:<20}{v:>10.4g}{recovered[k]:>10.4g}")
    _options.write_json(
        out,
        {
            "args": {k: v for k, v in vars(a).items()},
            "hidden": HIDDEN,
            "recovered": recovered,
            "figures": rows,
            "calibration_ncc": ncc,
            "pattern_ncc": pattern_ncc,
            "worse_than_start": cal["ir"].get("worse_than_start"),
            "times": times,
        },
    )
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
