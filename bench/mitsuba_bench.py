"""Mitsuba renderer benchmark: seconds per view of each pass, kernel compile time, peak memory,
and the projector dots seen through glass (``hiss_ir`` against Mitsuba's plain ``path``).

    python bench/mitsuba_bench.py [--recipes kitchen,office] [--scenes 2] [--views 3]

Renders composed scenes (compose + MuJoCo settle, not timed) at the default settings; per view:
``gt`` (depth, normals, masks, rgb), ``color`` and ``ir`` (both IR images), plus SGBM
(``hiss_gen.sensor.raw_depth``) and, when the dataset writer is importable, writing the frame.
The first view of a scene includes Dr.Jit's kernel compilation (reported separately). The
machine is shared, so a reference render (Mitsuba's Cornell box, 640x360, 16 spp, path tracer)
is timed in the same process: ``x cbox`` columns are comparable across runs and machines.
Writes bench/results/mitsuba.json.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def _cbox_seconds(mi) -> tuple[float, float]:
    """(wall, cpu) seconds of a 640x360, 16 spp Cornell box render (best of 2, warm)."""
    d = mi.cornell_box()
    d["sensor"]["film"]["width"], d["sensor"]["film"]["height"] = 640, 360
    s = mi.load_dict(d)
    np.array(mi.render(s, spp=16, seed=0))
    best = (1e9, 1e9)
    for seed in (1, 2):
        w, c = time.perf_counter(), time.process_time()
        np.array(mi.render(s, spp=16, seed=seed))
        best = min(best, (time.perf_counter() - w, time.process_time() - c))
    return best


def _timed(fn):
    import drjit as dr

    dr.kernel_history()
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    wall, cpu = time.perf_counter() - w, time.process_time() - c
    compile_s = sum(k.get("backend_time", 0.0) for k in dr.kernel_history()) / 1000.0
    return out, wall, cpu, compile_s


def glass_dots(resolution=(640, 360), spp: int = 16) -> dict:
    """Dot density (dots per pixel) through a clear glass cup and on the bare table, with the
    real d415 pattern, for both integrators (no ambient light, no sensor noise)."""
    import cv2

    from hiss_gen.render import RenderSettings
    from hiss_gen.render.mitsuba.backend import MitsubaRenderer
    from hiss_gen.render.testscenes import clear_glass, count_dots, glass_on_table_scene
    from hiss_gen.sensor import get_rig

    out = {}
    for thin in (False, True):
        rig = get_rig("d415", resolution=resolution)
        scene, view = glass_on_table_scene(rig, glass=clear_glass(thin=thin))
        r = MitsubaRenderer()
        for integ in ("hiss_ir", "path"):
            st = RenderSettings(seed=1, ir_integrator=integ, spp_ir=spp, ir_ambient=(0.0, 0.0))
            gt = r.render(scene, view, ["gt"], st, np.random.default_rng(0))
            lin = r.render_ir_linear(scene, view, st, np.random.default_rng(1))[
                "ir_l"
            ]  # same seed: same lighting
            cup = cv2.erode(
                (gt["instance"] == 1).astype(np.uint8), np.ones((5, 5), np.uint8)
            ).astype(bool)
            up = (gt["normal"] @ np.array(view.cam_to_world)[:3, :3].T)[..., 2] > 0.9
            table = (gt["instance"] == 0) & up & (gt["depth"] > 0)
            g, t = count_dots(lin, cup, table), count_dots(lin, table, table)
            out[f"{'thin' if thin else 'solid'}_{integ}"] = {
                "glass_dots_per_px": g,
                "table_dots_per_px": t,
                "ratio": g / t if t else 0.0,
                "glass_mean": float(lin[cup].mean()),
                "table_mean": float(lin[table].mean()),
            }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--recipes", default="kitchen,office")
    ap.add_argument("--scenes", type=int, default=2, help="scenes (cycling through --recipes)")
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--resolution", default="640x360")
    ap.add_argument("--spp-rgb", type=int, default=16)
    ap.add_argument("--spp-ir", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--no-dots", action="store_true", help="skip the dots-through-glass measurement"
    )
    ap.add_argument("--json", default=str(HERE / "results" / "mitsuba.json"))
    a = ap.parse_args(argv)

    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.run.scene_job import make_scene
    from hiss_gen.sensor import get_rig, parse_resolution, raw_depth

    try:
        from hiss_gen.dataset.folder import frame_prefix, write_frame
    except ImportError:  # the writer is optional here
        write_frame = None
    rig = get_rig("d415", resolution=parse_resolution(a.resolution))
    renderer = get_renderer("mitsuba")
    from hiss_gen.render.mitsuba import load_mitsuba

    mi = load_mitsuba()
    import drjit as dr

    dr.set_flag(dr.JitFlag.KernelHistory, True)  # to report compile time
    cbox_before = _cbox_seconds(mi)
    settings = RenderSettings(spp_rgb=a.spp_rgb, spp_ir=a.spp_ir)
    recipes = a.recipes.split(",")
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="mitsuba_bench_"))
    for si in range(a.scenes):
        recipe = recipes[si % len(recipes)]
        scene, _ = make_scene(recipe, a.seed + si, rig, a.views)
        for view in scene.views:
            st = settings.model_copy(update={"seed": 1000 * si + view.index})
            rng = np.random.default_rng(st.seed)
            row = {"scene": si, "recipe": recipe, "view": view.index, "objects": len(scene.objects)}
            frame = {}
            for p in ("gt", "color", "ir"):
                out, wall, cpu, comp = _timed(
                    lambda p=p: renderer.render(scene, view, [p], st, rng)
                )
                frame.update(out)
                row[p] = {"wall": wall, "cpu": cpu, "compile": comp}
            t0 = time.perf_counter()
            frame["raw_disp"], frame["raw_depth"] = raw_depth(frame["ir_l"], frame["ir_r"], rig)
            row["sgbm"] = time.perf_counter() - t0
            if write_frame is not None:
                depth = frame["depth"]
                frame["disp"] = np.where(depth > 0, rig.fxb / np.maximum(depth, 1e-12), 0).astype(
                    np.float32
                )
                t0 = time.perf_counter()
                try:
                    write_frame(
                        frame_prefix(tmp, "bench", scene.scene_id, view.support, view.index),
                        frame,
                        {"scene_id": scene.scene_id, "view": view.index},
                    )
                    row["write"] = time.perf_counter() - t0
                except Exception as e:  # the writer's meta contract may need more keys
                    row["write_error"] = repr(e)[:200]
            row["total_wall"] = (
                sum(row[p]["wall"] for p in ("gt", "color", "ir"))
                + row["sgbm"]
                + row.get("write", 0.0)
            )
            rows.append(row)
            print(
                f"scene {si} ({recipe}) view {view.index}: "
                + ", ".join(
                    f"{p} {row[p]['wall']:.2f}s (cpu {row[p]['cpu']:.2f}, jit {row[p]['compile']:.2f})"
                    for p in ("gt", "color", "ir")
                )
                + f", sgbm {row['sgbm']:.3f}s, write {row.get('write', 0):.3f}s",
                flush=True,
            )
    cbox_after = _cbox_seconds(mi)
    cbox = (min(cbox_before[0], cbox_after[0]), min(cbox_before[1], cbox_after[1]))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    def stats(sel):
        sel = list(sel)
        if not sel:
            return {}
        d = {
            p: {k: float(np.mean([r[p][k] for r in sel])) for k in ("wall", "cpu", "compile")}
            for p in ("gt", "color", "ir")
        }
        d["sgbm"] = float(np.mean([r["sgbm"] for r in sel]))
        d["write"] = float(np.mean([r.get("write", 0.0) for r in sel]))
        d["total_wall"] = float(np.mean([r["total_wall"] for r in sel]))
        return d

    first = stats(r for r in rows if r["view"] == 0)
    later = stats(r for r in rows if r["view"] > 0)
    result = {
        "variant": renderer.variant,
        "mitsuba": renderer.version,
        "resolution": a.resolution,
        "settings": settings.model_dump(mode="json"),
        "cbox_wall_cpu": cbox,
        "peak_rss_mb": peak_mb,
        "first_view": first,
        "later_views": later,
        "all_views": stats(rows),
        "views": rows,
    }
    if not a.no_dots:
        result["glass_dots"] = glass_dots(parse_resolution(a.resolution), a.spp_ir)
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(result, indent=1))

    print(
        f"\nvariant {renderer.variant}, {a.resolution}, spp rgb/ir {a.spp_rgb}/{a.spp_ir}, "
        f"bounces {settings.bounces}/{settings.ir_bounces}; peak RSS {peak_mb:.0f} MB; "
        f"reference Cornell box {cbox[0]:.2f} s wall, {cbox[1]:.2f} s cpu"
    )
    print(
        "\n| views | pass | wall s | cpu s | x cbox (cpu) | of which JIT compile s |\n|---|---|---|---|---|---|"
    )
    for name, d in (("first of a scene", first), ("later", later)):
        for p in ("gt", "color", "ir"):
            if d:
                print(
                    f"| {name} | {p} | {d[p]['wall']:.2f} | {d[p]['cpu']:.2f} | {d[p]['cpu'] / cbox[1]:.2f} | "
                    f"{d[p]['compile']:.2f} |"
                )
        if d:
            print(f"| {name} | sgbm + write | {d['sgbm'] + d['write']:.2f} | | | |")
            print(f"| {name} | **frame** | **{d['total_wall']:.2f}** | | | |")
    if "glass_dots" in result:
        print(
            "\n| glass | integrator | dots/px through glass | on bare table | ratio |\n|---|---|---|---|---|"
        )
        for k, v in result["glass_dots"].items():
            kind, integ = k.split("_", 1)
            print(
                f"| {kind} | {integ} | {v['glass_dots_per_px']:.4f} | {v['table_dots_per_px']:.4f} | {v['ratio']:.2f} |"
            )
    print(f"\nwrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
