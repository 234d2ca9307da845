"""Colour denoising (issue 12): noisy 8-spp vs OIDN-denoised 8-spp against a 256-spp reference.

    python bench/denoise_bench.py [--recipe kitchen] [--seed 7] [--views 3] [--size 320x180]
                                  [--spp 8] [--ref-spp 256] [--renderer mitsuba]

Composes one scene of ``--recipe`` and renders the colour pass of ``--views`` of its views three
times with one frame seed: ``--spp`` samples noisy (``denoise="none"``), the same samples
denoised (``denoise="oidn"``: Intel Open Image Denoise, albedo + normal guides, on the linear HDR
image before exposure) and a ``--ref-spp`` noisy reference. All three share the reference's
exposure, so the sRGB images differ only by noise and denoising. Prints the colour MSE (8-bit
sRGB units squared) of the noisy and the denoised image against the reference per view, and the
colour pass seconds with and without the denoiser (after an untimed warm-up: kernels, OIDN's
one-off set-up); writes bench/results/denoise.json and
bench/denoise_sheet.png (rows: views; columns: noisy, denoised, reference); with
``--renderer blender``: bench/results/denoise_blender.json only (Cycles' built-in OIDN; its
denoise seconds are the colour pass difference, guides included).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def _mse(a, b) -> float:
    return float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))


def _psnr(mse: float) -> float:
    return float(10 * np.log10(255.0**2 / max(mse, 1e-12)))


def sheet(rows: list[list[np.ndarray]], labels: list[str]) -> np.ndarray:
    """The contact sheet: one row per view, a 4 px white gap, a label strip on top."""
    import cv2

    h, w = rows[0][0].shape[:2]
    gap, top = 4, 22
    out = np.full((top + len(rows) * (h + gap), len(labels) * (w + gap) - gap, 3), 255, np.uint8)
    for j, lab in enumerate(labels):
        cv2.putText(
            out,
            lab,
            (j * (w + gap) + 4, 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    for i, imgs in enumerate(rows):
        for j, img in enumerate(imgs):
            y, x = top + i * (h + gap), j * (w + gap)
            out[y : y + h, x : x + w] = img
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recipe", default="kitchen")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--size", default="320x180", help="colour (and IR) resolution")
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--ref-spp", type=int, default=256)
    ap.add_argument("--renderer", default="mitsuba")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)

    from hiss_gen.format.codecs import write_png
    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.run.scene_job import make_scene
    from hiss_gen.sensor import get_rig, parse_resolution

    rig = get_rig("d415", resolution=parse_resolution(a.size))
    scene, _ = make_scene(a.recipe, a.seed, rig, a.views)
    r = get_renderer(a.renderer)
    rows, pics = [], []
    # warm-up, untimed: the kernels of both colour integrators (plain, and wrapped in the aov
    # integrator that adds the guides) and OIDN's one-off set-up (its weights), timed apart
    warm = RenderSettings(seed=0, threads=a.threads, spp_rgb=a.spp)
    for d in ("none", "oidn"):
        r.render(
            scene,
            scene.views[0],
            ["color"],
            warm.model_copy(update={"denoise": d}),
            np.random.default_rng(0),
        )
    oidn_first_s = getattr(r, "last_denoise_s", None)
    for view in scene.views:
        base = RenderSettings(seed=a.seed * 100 + view.index, threads=a.threads, denoise="none")
        t0 = time.perf_counter()
        ref = r.render(
            scene,
            view,
            ["color"],
            base.model_copy(update={"spp_rgb": a.ref_spp}),
            np.random.default_rng(0),
        )["color"]
        t_ref = time.perf_counter() - t0
        st = base.model_copy(update={"spp_rgb": a.spp, "color_exposure": r.last_color_exposure})
        t0 = time.perf_counter()
        noisy = r.render(scene, view, ["color"], st, np.random.default_rng(0))["color"]
        t_noisy = time.perf_counter() - t0
        t0 = time.perf_counter()
        den = r.render(
            scene,
            view,
            ["color"],
            st.model_copy(update={"denoise": "oidn"}),
            np.random.default_rng(0),
        )["color"]
        t_den = time.perf_counter() - t0
        row = {
            "view": view.index,
            "mse_noisy": _mse(noisy, ref),
            "mse_denoised": _mse(den, ref),
            "colour_s_noisy": round(t_noisy, 3),
            "colour_s_denoised": round(t_den, 3),
            "denoise_s": round(getattr(r, "last_denoise_s", None) or (t_den - t_noisy), 3),
            "reference_s": round(t_ref, 2),
        }
        row["psnr_noisy"], row["psnr_denoised"] = (
            _psnr(row["mse_noisy"]),
            _psnr(row["mse_denoised"]),
        )
        rows.append(row)
        pics.append([noisy, den, ref])
        print({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
    mean = {k: float(np.mean([x[k] for x in rows])) for k in rows[0] if k != "view"}
    print(
        f"mean over {len(rows)} views: MSE noisy {mean['mse_noisy']:.1f} -> denoised {mean['mse_denoised']:.1f} "
        f"({mean['mse_noisy'] / mean['mse_denoised']:.1f}x lower; PSNR {mean['psnr_noisy']:.1f} -> "
        f"{mean['psnr_denoised']:.1f} dB), denoise {mean['denoise_s']:.3f} s per frame at {a.size}"
    )
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    info = {
        "recipe": a.recipe,
        "seed": a.seed,
        "size": a.size,
        "spp": a.spp,
        "ref_spp": a.ref_spp,
        "renderer": r.name,
        "version": r.version,
        "variant": r.variant,
        "threads": a.threads,
        "cpus": os.cpu_count(),
        "loadavg": os.getloadavg(),
        "oidn_first_call_s": oidn_first_s,
    }
    tag = "" if r.name == "mitsuba" else f"_{r.name}"  # the README's sheet is Mitsuba's
    (out / f"denoise{tag}.json").write_text(
        json.dumps({"config": info, "rows": rows, "mean": mean}, indent=1)
    )
    labels = [f"{a.spp} spp noisy", f"{a.spp} spp + OIDN", f"{a.ref_spp} spp reference"]
    if not tag:
        write_png(HERE / "denoise_sheet.png", sheet(pics, labels))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
