"""Projector dots seen through glass, per backend and IR glass model.

    python bench/glass_dots_bench.py [--size 160x90] [--spp 16]

Scenes (``hiss_gen.render.testscenes.glass_on_table_scene``): a clear glass cup (4 interfaces
between the camera and the table behind it) and the same scene with a solid glass sphere (2
interfaces) in its place, with a coarse dot pattern resolved at 160x90 and no ambient light.
For Mitsuba (``hiss_ir``, ``path``) and Blender (``hiss_ir``, ``mnee``, ``path``): the dot density
through the glass and on the bare table (``hiss_gen.render.testscenes.count_dots``), the mean IR
through the glass and on the table, and seconds per IR pair. Writes
bench/results/glass_dots.json and .md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path


HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def scenes(rig):
    """{"cup": (scene, view), "sphere": (scene, view)}: the cup, and a solid sphere (r 5 cm) in its place."""
    from hiss_gen.render.testscenes import (
        clear_glass,
        glass_on_table_scene,
        glass_sphere_on_table_scene,
    )

    return {
        "cup": glass_on_table_scene(rig, glass=clear_glass()),
        "sphere": glass_sphere_on_table_scene(rig),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="160x90")
    ap.add_argument("--spp", type=int, default=16)
    args = ap.parse_args(argv)

    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.render.testscenes import dot_pattern_png, glass_dot_stats
    from hiss_gen.sensor import get_rig, parse_resolution

    w, h = parse_resolution(args.size)
    with tempfile.TemporaryDirectory() as tmp:
        pattern = dot_pattern_png(Path(tmp) / "coarse.png", spacing=40, radius=7)
        rig = get_rig("d415", resolution=(w, h))
        rig = rig.model_copy(
            update={"projector": rig.projector.model_copy(update={"pattern": pattern})}
        )
        rows = []
        for backend, integrators in (
            ("mitsuba", ("hiss_ir", "path")),
            ("blender", ("hiss_ir", "mnee", "path")),
        ):
            r = get_renderer(backend)
            for shape, (scene, view) in scenes(rig).items():
                for integ in integrators:
                    st = RenderSettings(
                        seed=1,
                        ir_integrator=integ,
                        spp_ir=args.spp,
                        ir_ambient=(0.0, 0.0),
                        threads=2,
                    )
                    m = glass_dot_stats(r, scene, view, st)
                    rows.append(
                        {
                            "backend": backend,
                            "glass": shape,
                            "integrator": integ,
                            **m,
                            "version": r.version,
                            "variant": r.variant,
                        }
                    )
                    print(rows[-1], flush=True)
    head = (
        "| backend | glass | IR glass model | dots through glass | dots on table | mean IR through glass "
        "| mean IR on table | IR pair s |"
    )
    lines = [head, "|" + "---|" * 8]
    for r in rows:
        lines.append(
            f"| {r['backend']} | {r['glass']} | {r['integrator']} | {r['dots_glass']:.4f} "
            f"| {r['dots_table']:.4f} | {r['mean_glass']:.4f} | {r['mean_table']:.4f} | {r['ir_pair_s']} |"
        )
    table = "\n".join(lines)
    print(table)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    info = {"size": args.size, "spp": args.spp, "cpus": os.cpu_count(), "loadavg": os.getloadavg()}
    (out / "glass_dots.json").write_text(json.dumps({"config": info, "rows": rows}, indent=1))
    (out / "glass_dots.md").write_text(f"{args.size}, spp {args.spp}\n\n{table}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
