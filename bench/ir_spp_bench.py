"""IR samples per pixel (and the sampler) against what SGBM and the dot statistics see (issue
12: "IR at the spp where SGBM stops improving"), as a *paired* comparison.

    python bench/ir_spp_bench.py [--recipes kitchen,living_room,dining_room,office,bedroom]
        [--scenes 2] [--views 3] [--size 640x360] [--spp 4,6,8,16] [--base 8] [--seed 5]
        [--threads 1] [--json bench/results/ir_spp.json]

A rung of ``--spp`` (and ``--base``) is ``N`` (the default sampler, ``ir_sampler="auto"``:
stratified when N is a square, else independent) or ``SAMPLER:N`` with a Mitsuba sampler
(``multijitter:6``, ``ldsampler:4``; ``hiss_gen.render.settings.IR_SAMPLERS``).

Every view of every scene is rendered once per rung with the same render seed and the same
sensor-noise draw (shot + read noise, as ``hiss-gen render`` applies it), plus once more at the
``--base`` rung with another render seed: the *noise floor*, how far two equally good renders
differ. For each view and rung it computes

* ``epe_d``: SGBM end-point error (px) on the diffuse pixels (ground truth present, class D or
  the room), the issue's quality figure; ``epe_all``: the same on every pixel with ground truth
  (glass and metal included); ``valid``: the matched fraction of the diffuse pixels;
* the dot statistics of the left IR image (:func:`hiss_gen.sensor.ir_stats.dot_stats`, the
  measure SENSORS.md gives for real D415 captures): dots per 1000 px, median contrast and the
  top-hat noise;
* the IR pair's render seconds (one process, ``--threads``).

and prints, per rung, the mean of each figure and its *paired* difference from the base rung
(mean over views of rung - base, with the standard error of that mean). Views differ by far more
than the spp changes them (the EPE's spread over views is ~0.3 px), so only the paired
difference, set against the noise floor's, says whether fewer samples are worse.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))  # _options, also when loaded as a module

FIGS = ("epe_d", "epe_all", "valid", "density", "contrast", "noise", "ir_s")


def frame_figures(gt: dict, ir: dict, rig) -> dict:
    """EPE (px) on diffuse / all ground-truth pixels, the diffuse valid fraction and the left
    image's dot statistics of one frame (``gt``: depth, cls; ``ir``: ir_l, ir_r uint8)."""
    from hiss_gen.sensor import raw_depth
    from hiss_gen.sensor.ir_stats import dot_stats

    disp, _ = raw_depth(ir["ir_l"], ir["ir_r"], rig)
    depth = gt["depth"]
    has = depth > 0
    true = np.where(has, rig.fxb / np.maximum(depth, 1e-12), 0.0)
    diffuse = has & np.isin(gt["cls"], (0, 3))
    out = {}
    for key, m in (("epe_d", diffuse), ("epe_all", has)):
        ok = m & (disp > 0)
        out[key] = float(np.abs(disp[ok] - true[ok]).mean()) if ok.any() else float("nan")
    out["valid"] = float((diffuse & (disp > 0)).sum() / max(int(diffuse.sum()), 1))
    st = dot_stats(ir["ir_l"])
    out.update(density=st.density, contrast=st.contrast, noise=st.noise)
    return out


def parse_rung(text: str) -> tuple[str, int]:
    """``"8"`` -> ("auto", 8); ``"multijitter:6"`` -> ("multijitter", 6); ValueError otherwise."""
    from hiss_gen.render.settings import IR_SAMPLERS, check_sampler_spp

    sampler, _, n = text.strip().rpartition(":")
    sampler = sampler or "auto"
    if sampler not in IR_SAMPLERS or not n.isdigit() or int(n) < 1:
        raise ValueError(
            f"{text!r}: expected N or SAMPLER:N with N >= 1 and SAMPLER one of {', '.join(IR_SAMPLERS)}"
        )
    check_sampler_spp(sampler, int(n), "rung count", "sampler")  # no silently rounded rung
    return sampler, int(n)


def rung_label(sampler: str, spp: int) -> str:
    return str(spp) if sampler == "auto" else f"{sampler}:{spp}"


def paired(
    rows: list[dict], rung: str, floor: bool, base: str, key: str
) -> tuple[float, float, int]:
    """Mean and standard error over views of ``key`` at ``rung`` (the floor's rows when
    ``floor``) minus at ``base``; nan for the base rows themselves."""
    by = {(r["scene"], r["view"]): r for r in rows if r["rung"] == base and not r["floor"]}
    d = np.array(
        [
            r[key] - by[(r["scene"], r["view"])][key]
            for r in rows
            if r["rung"] == rung and r["floor"] == floor and (r["scene"], r["view"]) in by
        ]
    )
    d = d[np.isfinite(d)]
    if d.size == 0 or (rung == base and not floor):
        return float("nan"), float("nan"), 0
    se = float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan")
    return float(d.mean()), se, int(d.size)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recipes", default="kitchen,living_room,dining_room,office,bedroom")
    ap.add_argument("--scenes", type=int, default=2, help="scenes per recipe")
    ap.add_argument("--views", type=int, default=3, help="views per scene")
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--spp", default="4,6,8,16", help="IR rungs, comma-separated: N or SAMPLER:N")
    ap.add_argument("--base", default="8", help="the rung the others are paired against")
    ap.add_argument("--seed", type=int, default=5, help="seed of the first scene")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "ir_spp.json"))
    a = ap.parse_args(argv)

    import _options

    from hiss_gen.sensor import get_rig

    res = _options.resolution(ap, a.size)
    recipes = _options.recipes(ap, a.recipes)
    out = _options.json_target(ap, a.json)
    _options.at_least(ap, a, scenes=1, views=1, threads=1, seed=0)
    try:
        base = parse_rung(a.base)
        rungs = sorted(
            {parse_rung(p) for p in a.spp.split(",")} | {base},
            key=lambda r: (r[0] != "auto", r[0], r[1]),
        )
    except ValueError as e:
        ap.error(f"--spp {a.spp!r} / --base {a.base!r}: {e}")
    base_label = rung_label(*base)

    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.render.lighting import frame_lighting
    from hiss_gen.render.post import ir_sensor
    from hiss_gen.run.scene_job import make_scene

    rig = get_rig("d415", resolution=res)
    r = get_renderer("mitsuba")
    rows = []
    for ri, recipe in enumerate(recipes):
        for si in range(a.scenes):
            seed = a.seed + si
            scene, _ = make_scene(recipe, seed, rig, a.views)
            name = f"{recipe}/{seed}"
            for view in scene.views:
                if view.index == scene.views[0].index:  # untimed: the scene's IR load and kernels
                    st = RenderSettings(threads=a.threads)
                    for sampler, spp in rungs:
                        r.render_ir_linear(
                            scene,
                            view,
                            st.model_copy(update={"spp_ir": spp, "ir_sampler": sampler}),
                            np.random.default_rng(0),
                            frame_lighting(scene, view, st, np.random.default_rng(0)),
                        )
                st = RenderSettings(seed=1000 * seed + view.index, threads=a.threads)
                lighting = frame_lighting(scene, view, st, np.random.default_rng(0))
                gt = r.render(scene, view, ["gt"], st, np.random.default_rng(0), lighting)
                # (rung, floor): the ladder with one seed, then the base rung with another
                for (sampler, spp), floor in [(g, False) for g in rungs] + [(base, True)]:
                    s2 = st.model_copy(update={"spp_ir": spp, "ir_sampler": sampler})
                    t0 = time.perf_counter()
                    # the render seed drawn from rng(1), rng(2) for the floor; then the same
                    # sensor-noise draw for every row, as the pipeline applies it
                    lin = r.render_ir_linear(
                        scene, view, s2, np.random.default_rng(2 if floor else 1), lighting
                    )
                    dt = time.perf_counter() - t0
                    ir = ir_sensor(lin, s2, np.random.default_rng(3), scene.rig.ir_model)
                    row = {
                        "scene": name,
                        "view": view.index,
                        "rung": rung_label(sampler, spp),
                        "sampler": sampler,
                        "spp": spp,
                        "floor": floor,
                        **frame_figures(gt, ir, rig),
                        "ir_s": dt,
                    }
                    rows.append(
                        {k: (round(v, 5) if isinstance(v, float) else v) for k, v in row.items()}
                    )
            r.release()
            print(f"  {name}: {a.views} views done", file=sys.stderr, flush=True)

    n_views = len({(x["scene"], x["view"]) for x in rows})
    summary = {}
    for (sampler, spp), floor in [(g, False) for g in rungs] + [(base, True)]:
        rung = rung_label(sampler, spp)
        sel = [x for x in rows if x["rung"] == rung and x["floor"] == floor]
        label = f"{rung} (other seed)" if floor else rung
        summary[label] = {
            "sampler": sampler,
            "spp": spp,
            "floor": floor,
            **{k: float(np.nanmean([x[k] for x in sel])) for k in FIGS},
            **{
                f"d_{k}": paired(rows, rung, floor, base_label, k)[:2]
                for k in ("epe_d", "epe_all", "valid")
            },
        }
    print(
        f"\nIR spp, {n_views} views ({len(recipes)} recipes x {a.scenes} scenes x {a.views}) at {a.size}, "
        f"{a.threads} thread(s); d = paired difference from {base_label} (mean +- standard error)"
    )
    head = [
        "rung",
        "EPE diffuse",
        "d EPE diffuse",
        "EPE all",
        "d EPE all",
        "valid",
        "d valid",
        "dots/1000px",
        "contrast",
        "noise",
        "ir pair s",
    ]
    lines = [head]
    for label, s in summary.items():
        pm = lambda v: "" if not np.isfinite(v[0]) else f"{v[0]:+.4f} +- {v[1]:.4f}"  # noqa: E731
        lines.append(
            [
                label,
                f"{s['epe_d']:.4f}",
                pm(s["d_epe_d"]),
                f"{s['epe_all']:.4f}",
                pm(s["d_epe_all"]),
                f"{s['valid']:.4f}",
                pm(s["d_valid"]),
                f"{s['density']:.2f}",
                f"{s['contrast']:.3f}",
                f"{s['noise']:.3f}",
                f"{s['ir_s']:.3f}",
            ]
        )
    w = [max(len(row[i]) for row in lines) for i in range(len(head))]
    for i, row in enumerate(lines):
        print("  ".join(c.ljust(w[j]) for j, c in enumerate(row)))
        if i == 0:
            print("  ".join("-" * x for x in w))
    _options.write_json(
        out,
        {
            "args": {k: v for k, v in vars(a).items() if k != "json"},
            "views": n_views,
            "summary": summary,
            "rows": rows,
        },
    )
    print(f"\nwrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
