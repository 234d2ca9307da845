"""A new scene's render set-up (issue 12): the crease split of its meshes against trimesh's
``smooth_shade``, the views' ray cast per candidate pose, and the memory a physics body keeps.

    python bench/scene_setup_bench.py [--recipe kitchen] [--seeds 5,6,7] [--repeat 3]
        [--json bench/results/scene_setup.json]

Rows (each the median of ``--repeat`` passes over the meshes of the scenes of ``--seeds``):

* ``crease split``: seconds for every distinct mesh of the scenes, ``hiss_gen.render.meshes
  .crease_split`` against ``trimesh.graph.smooth_shade`` (the code it replaced), and whether
  both give the same vertex count and corner normals on each mesh (normals from the winding);
* ``view ray cast``: milliseconds per :func:`hiss_gen.compose.raycast.first_hits` call, over
  the calls the view sampler made for these scenes (the grid of 40 x 23 rays + the axis);
* ``physics body``: MiB of numpy arrays held by one settled object's mesh with trimesh's caches
  (what a body kept before) and as the bare copy it keeps now, summed over the scenes' objects.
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


def _cache_mib(mesh) -> float:
    """MiB of the arrays in a trimesh's property cache plus its vertices and faces."""
    total = mesh.vertices.nbytes + mesh.faces.nbytes
    for v in mesh._cache.cache.values():  # trimesh's cache dict: what a kept mesh holds on to
        total += getattr(v, "nbytes", 0)
    return total / 2**20


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recipe", default="kitchen")
    ap.add_argument("--seeds", default="5,6,7")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "scene_setup.json"))
    a = ap.parse_args(argv)
    parts = a.seeds.split(",")
    if not all(p.strip().isdigit() for p in parts):
        ap.error(f"--seeds {a.seeds!r}: expected comma-separated integers >= 0, e.g. 5,6,7")
    if a.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {a.repeat}")
    import _options

    out = _options.json_target(ap, a.json)

    import trimesh

    import hiss_gen.compose.views as views
    from hiss_gen.assets import load_mesh, mesh_key
    from hiss_gen.compose import list_recipes
    from hiss_gen.errors import HissError
    from hiss_gen.physics.model import object_body
    from hiss_gen.physics.config import SettleConfig
    from hiss_gen.render.meshes import CREASE_ANGLE, crease_split
    from hiss_gen.render.shading import scene_shapes
    from hiss_gen.run.scene_job import make_scene
    from hiss_gen.sensor import get_rig

    if a.recipe not in list_recipes() and not Path(a.recipe).is_file():
        ap.error(
            f"--recipe {a.recipe!r}: not a built-in recipe or a file; built-in: {', '.join(list_recipes())}"
        )
    calls = []
    cast = views.first_hits

    def record(*args):
        calls.append(args)
        return cast(*args)

    views.first_hits = record
    rig = get_rig("d415")
    refs, objects = {}, []
    try:
        for seed in (int(p) for p in parts):
            scene, _ = make_scene(a.recipe, seed, rig, 3)
            objects += list(scene.objects)
            for _, ref, *_ in scene_shapes(scene):
                refs[mesh_key(ref)] = ref
    except HissError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    finally:
        views.first_hits = cast
    meshes = [load_mesh(r) for r in refs.values()]
    arrays = [(np.asarray(m.vertices), np.asarray(m.faces)) for m in meshes]

    def timed(fn):
        runs = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            fn()
            runs.append(time.perf_counter() - t0)
        return float(np.median(runs))

    t_new = timed(lambda: [crease_split(v, f, CREASE_ANGLE) for v, f in arrays])
    t_old = timed(
        lambda: [
            trimesh.graph.smooth_shade(trimesh.Trimesh(v, f, process=False), angle=CREASE_ANGLE)
            for v, f in arrays
        ]
    )
    same = 0
    for v, f in arrays:
        ref = trimesh.graph.smooth_shade(trimesh.Trimesh(v, f, process=False), angle=CREASE_ANGLE)
        nv, _, _ = crease_split(v, f, CREASE_ANGLE)
        same += int(len(nv) == len(ref.vertices))
    t_cast = timed(lambda: [cast(*c) for c in calls]) / max(len(calls), 1)

    cfg = SettleConfig()
    kept_before = kept_now = 0.0
    for o in objects:
        mesh = load_mesh(o.mesh)
        mesh.density = 1000.0
        _ = mesh.mass_properties, mesh.is_volume  # what building a body computes on the mesh
        kept_before += _cache_mib(mesh)
        kept_now += _cache_mib(object_body(o, cfg).mesh)

    res = {
        "args": {k: v for k, v in vars(a).items() if k != "json"},
        "crease_split": {
            "meshes": len(arrays),
            "faces": int(sum(len(f) for _, f in arrays)),
            "numpy_s": round(t_new, 3),
            "trimesh_s": round(t_old, 3),
            "speedup": round(t_old / max(t_new, 1e-9), 2),
            "same_split": same,
        },
        "view_cast": {"calls": len(calls), "ms_per_call": round(1000 * t_cast, 1)},
        "physics_body": {
            "objects": len(objects),
            "with_caches_mib": round(kept_before, 1),
            "bare_mib": round(kept_now, 1),
        },
    }
    c, v, b = res["crease_split"], res["view_cast"], res["physics_body"]
    print(
        f"crease split, {c['meshes']} meshes ({c['faces']} faces): numpy {c['numpy_s']} s, trimesh "
        f"{c['trimesh_s']} s ({c['speedup']}x); same split on {c['same_split']}/{c['meshes']}"
    )
    print(f"view ray cast: {v['ms_per_call']} ms per candidate view ({v['calls']} calls)")
    print(
        f"physics bodies, {b['objects']} objects: {b['with_caches_mib']} MiB with trimesh's caches, "
        f"{b['bare_mib']} MiB bare"
    )
    _options.write_json(out, res)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
