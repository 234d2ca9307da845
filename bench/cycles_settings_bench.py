"""The Cycles settings the Blender backend chose, measured: each against its alternative.

    python bench/cycles_settings_bench.py [--size 640x360] [--spp 16]

1. Light tree off (the backend's choice) against on: seconds per pass (gt, colour, left IR) of a
   composed kitchen view, 2 render threads.
2. Ground-truth pixel filter: the fraction of pixels whose instance AOV is not an integer (a
   label averaged across an edge) with the 0.01 px Gaussian (the choice) and with Cycles' box
   filter at the same width, on the kitchen view.
3. MNEE and the diffuse bounce budget: mean IR behind a solid glass sphere with
   ``--ir-integrator mnee`` (one diffuse bounce allowed, the choice) against the same with
   ``diffuse_bounces = 0`` and against the plain path tracer (160x90, coarse dot pattern).

Writes bench/results/cycles_settings.json and .md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def _render(renderer, bpy, cams, cam: str, tweak=None) -> tuple[dict, float]:
    """Render camera ``cam`` of the scene currently built, after ``tweak(bpy)``; (channels, s)."""
    if tweak is not None:
        tweak(bpy)
    t0 = time.perf_counter()
    ch = renderer._render_camera(bpy, cams[cam], 1, cam)
    return ch, time.perf_counter() - t0


def light_tree(renderer, scene, view, settings, lighting) -> list[dict]:
    rows = []
    for pass_name, cam in (("gt", "ir_left"), ("color", "color"), ("ir", "ir_left")):
        row = {"pass": pass_name}
        for tree in (False, True):
            bpy, cams = renderer._build(scene, view, pass_name, settings, lighting)

            def tweak(b, tree=tree):
                b.context.scene.cycles.use_light_tree = tree

            row[f"tree_{'on' if tree else 'off'}_s"] = round(
                _render(renderer, bpy, cams, cam, tweak)[1], 2
            )
        row["on / off"] = round(row["tree_on_s"] / row["tree_off_s"], 2)
        rows.append(row)
        print(row, flush=True)
    return rows


def gt_filter(renderer, scene, view, settings, lighting) -> dict:
    out = {}
    for kind in ("GAUSSIAN", "BOX"):
        bpy, cams = renderer._build(scene, view, "gt", settings, lighting)

        def tweak(b, kind=kind):
            b.context.scene.cycles.pixel_filter_type = kind

        ch, _ = _render(renderer, bpy, cams, "ir_left", tweak)
        v = ch["inst.X"].astype(np.float64)
        out[kind.lower()] = float(np.mean(np.abs(v - np.rint(v)) > 1e-4))
    print("non-integer instance AOV pixels", out, flush=True)
    return out


def mnee_bounces(renderer, size: str, spp: int) -> dict:
    from hiss_gen.render import RenderSettings
    from hiss_gen.render.lighting import frame_lighting
    from hiss_gen.render.testscenes import dot_pattern_png, glass_sphere_on_table_scene
    from hiss_gen.sensor import get_rig, parse_resolution

    with tempfile.TemporaryDirectory() as tmp:
        rig = get_rig("d415", resolution=parse_resolution(size))
        pattern = dot_pattern_png(Path(tmp) / "coarse.png", spacing=40, radius=7)
        rig = rig.model_copy(
            update={"projector": rig.projector.model_copy(update={"pattern": pattern})}
        )
        scene, view = glass_sphere_on_table_scene(rig)
        base = RenderSettings(seed=1, spp_ir=spp, ir_ambient=(0.0, 0.0), threads=2)
        gt = renderer.render(scene, view, ["gt"], base, np.random.default_rng(0))
        ball = gt["instance"] == 1
        lighting = frame_lighting(scene, view, base, np.random.default_rng(0))
        out = {}
        for label, integ, bounces in (
            ("mnee, 1 diffuse bounce", "mnee", None),
            ("mnee, 0 diffuse bounces", "mnee", 0),
            ("path", "path", None),
        ):
            st = base.model_copy(update={"ir_integrator": integ})
            bpy, cams = renderer._build(scene, view, "ir", st, lighting)
            tweak = (
                None
                if bounces is None
                else (lambda b: setattr(b.context.scene.cycles, "diffuse_bounces", 0))
            )
            ch, _ = _render(renderer, bpy, cams, "ir_left", tweak)
            img = np.mean([ch[f"Combined.{c}"] for c in "RGB"], axis=0) * lighting.ir_exposure
            out[label] = float(img[ball].mean())
    print("mean IR behind the glass sphere", out, flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="640x360", help="kitchen view size for 1 and 2")
    ap.add_argument("--spp", type=int, default=16)
    args = ap.parse_args(argv)

    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.render.lighting import frame_lighting
    from hiss_gen.run.scene_job import make_scene
    from hiss_gen.sensor import get_rig, parse_resolution

    renderer = get_renderer("blender", device="cpu")
    rig = get_rig("d415", resolution=parse_resolution(args.size))
    scene, _ = make_scene("kitchen", 7, rig, 1)
    view = scene.views[0]
    st = RenderSettings(seed=1, spp_rgb=args.spp, spp_ir=args.spp, threads=2)
    lighting = frame_lighting(scene, view, st, np.random.default_rng(0))
    tree = light_tree(renderer, scene, view, st, lighting)
    filt = gt_filter(renderer, scene, view, st, lighting)
    mnee = mnee_bounces(renderer, "160x90", args.spp)

    lines = [
        f"Blender {renderer.version} ({renderer.variant}), kitchen view at {args.size}, spp {args.spp}, "
        f"2 threads, load average {os.getloadavg()[0]:.2f}",
        "",
        "| pass | light tree off s | light tree on s | on / off |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {r['pass']} | {r['tree_off_s']} | {r['tree_on_s']} | {r['on / off']} |" for r in tree
    ]
    lines += [
        "",
        "| ground-truth filter | pixels with a non-integer instance AOV |",
        "|---|---|",
        f"| Gaussian 0.01 px | {filt['gaussian']:.2%} |",
        f"| box 0.01 px | {filt['box']:.2%} |",
        "",
        "| IR glass model (solid sphere, 160x90) | mean IR behind the glass |",
        "|---|---|",
    ]
    lines += [f"| {k} | {v:.4f} |" for k, v in mnee.items()]
    table = "\n".join(lines)
    print(table)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "cycles_settings.json").write_text(
        json.dumps(
            {
                "size": args.size,
                "spp": args.spp,
                "light_tree": tree,
                "gt_filter": filt,
                "mnee": mnee,
            },
            indent=1,
        )
    )
    (out / "cycles_settings.md").write_text(table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
