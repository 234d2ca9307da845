"""The ground-truth rgb's direct light (issue 12): ``hiss_gt_rgb``'s points per light against a
many-point reference, and the gt pass's render time.

    python bench/gt_light_bench.py [--recipes kitchen,living_room,office] [--scenes 1] [--views 3]
        [--size 640x360] [--samples 1,4,16] [--ref 256] [--threads 1] [--json bench/results/gt_light.json]

For every view the ``gt_rgb`` scene is loaded once and rendered with ``hiss_gt_rgb`` at each rung
(``N`` points per light: 1 = each light's centre, else a jittered grid of N) and once at ``--ref``
points per light, the reference (soft shadows, converged). Figures, over the pixels with ground
truth:

* ``rel_rmse``: RMS difference of the direct shading (linear RGB) from the reference, divided by
  the reference's mean (noise, and the hard shadows of one point per light);
* ``mean_ratio``: the direct shading's mean over the reference's (the bias of a light's centre
  standing for the whole light; the images are auto-exposed afterwards);
* ``gt_s``: seconds of the gt pass's render (``mi.render`` and the transfer, one process,
  ``--threads``), the median of ``--repeat`` renders.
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recipes", default="kitchen,living_room,office")
    ap.add_argument("--scenes", type=int, default=1, help="scenes per recipe")
    ap.add_argument("--views", type=int, default=3, help="views per scene")
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--samples", default="1,4,16", help="points per light, comma-separated")
    ap.add_argument("--ref", type=int, default=256, help="points per light of the reference")
    ap.add_argument("--repeat", type=int, default=3, help="timed renders per rung (median)")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "gt_light.json"))
    a = ap.parse_args(argv)

    import _options

    from hiss_gen.sensor import get_rig

    res = _options.resolution(ap, a.size)
    recipes = _options.recipes(ap, a.recipes)
    rungs = sorted(set(_options.counts(ap, a.samples, "--samples")))
    out = _options.json_target(ap, a.json)
    _options.at_least(ap, a, scenes=1, views=1, threads=1, ref=1, repeat=1, seed=0)

    import drjit as dr
    import mitsuba as mi

    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.render.lighting import frame_lighting
    from hiss_gen.run.scene_job import make_scene

    rig = get_rig("d415", resolution=res)
    r = get_renderer("mitsuba")
    st = RenderSettings(threads=a.threads)
    rows = []
    for recipe in recipes:
        for si in range(a.scenes):
            seed = a.seed + si
            scene, _ = make_scene(recipe, seed, rig, a.views)
            for view in scene.views:
                lighting = frame_lighting(scene, view, st, np.random.default_rng(0))
                gt = r.render(
                    scene, view, ["gt"], st, np.random.default_rng(0), lighting
                )  # loads gt_rgb for this view
                s = r.loaded.scenes["gt_rgb"][0]
                valid = gt["depth"] > 0

                def render(n, seed_):
                    integ = mi.load_dict({"type": "hiss_gt_rgb", "light_samples": n})
                    img = np.array(
                        mi.render(s, integrator=integ, spp=1, seed=dr.opaque(mi.UInt32, seed_))
                    )
                    return img[..., :3]

                ref = render(a.ref, 99)
                mean = float(ref[valid].mean())
                for n in rungs:
                    render(n, 1)  # kernel compile, untimed
                    ts = []
                    for k in range(a.repeat):
                        t0 = time.perf_counter()
                        img = render(n, 1)
                        ts.append(time.perf_counter() - t0)
                    err = float(np.sqrt(np.mean((img[valid] - ref[valid]) ** 2)) / max(mean, 1e-12))
                    rows.append(
                        {
                            "scene": f"{recipe}/{seed}",
                            "view": view.index,
                            "samples": n,
                            "rel_rmse": round(err, 5),
                            "mean_ratio": round(float(img[valid].mean()) / max(mean, 1e-12), 4),
                            "gt_s": round(float(np.median(ts)), 4),
                        }
                    )
            r.release()
            print(f"  {recipe}/{seed}: {a.views} views done", file=sys.stderr, flush=True)

    summary = {}
    for n in rungs:
        sel = [x for x in rows if x["samples"] == n]
        summary[str(n)] = {
            "samples": n,
            **{k: float(np.mean([x[k] for x in sel])) for k in ("rel_rmse", "mean_ratio", "gt_s")},
        }
    n_views = len({(x["scene"], x["view"]) for x in rows})
    print(
        f"\nground-truth rgb, direct shading against {a.ref} points per light, {n_views} views at "
        f"{a.size}, {a.threads} thread(s)"
    )
    print(f"{'points per light':16s}  {'rel RMSE':>9s}  {'mean ratio':>10s}  {'render s':>9s}")
    for label, v in summary.items():
        print(f"{label:16s}  {v['rel_rmse']:9.4f}  {v['mean_ratio']:10.4f}  {v['gt_s']:9.3f}")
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
