"""Scene benchmark: compose + settle time per scene for every recipe, objects kept/dropped.

    .venv/bin/python bench/scene_bench.py [--seeds 5] [--recipes kitchen office] [--coacd]

For each recipe and seed (0 .. seeds-1): compose the scene (D415 rig), then settle it twice:
*cold* (its object instances are new, so their collision decompositions are computed, as in
a real run: procedural instances are all different) and *warm* (the same scene again,
decompositions from the in-memory cache: the simulation, model build and judging alone).
Figures are medians over seeds of CPU seconds (``time.process_time``; this machine is shared,
so wall time is also given). ``--coacd`` also times one CoACD decomposition of an imported
(file) mesh, the one-off cost per imported shape before its disk cache is warm.

Uses a temporary cache folder. Prints a table and writes bench/results/scene_bench.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _median(xs):
    return float(statistics.median(xs)) if xs else float("nan")


def bench_recipe(recipe: str, seeds: int, rig, config) -> dict:
    from hiss_gen.compose import compose
    from hiss_gen.physics import collision, settle

    rows = []
    for seed in range(seeds):
        t_wall, t_cpu = time.perf_counter(), time.process_time()
        scene = compose(recipe, np.random.default_rng(seed), rig, seed)
        compose_cpu, compose_wall = time.process_time() - t_cpu, time.perf_counter() - t_wall
        collision.clear_memory_cache()
        _, cold = settle(scene, np.random.default_rng(seed), config)
        _, warm = settle(scene, np.random.default_rng(seed), config)
        rows.append(
            {
                "seed": seed,
                "objects": len(scene.objects),
                "kept": len(cold.kept),
                "dropped": len(cold.dropped),
                "drop_reasons": [d.reason for d in cold.dropped],
                "compose_cpu_s": compose_cpu,
                "compose_wall_s": compose_wall,
                "settle_cold_cpu_s": cold.cpu_s,
                "settle_cold_wall_s": cold.wall_s,
                "collision_cold_cpu_s": cold.collision_s,
                "settle_warm_cpu_s": warm.cpu_s,
                "settle_warm_wall_s": warm.wall_s,
                "sim_cpu_s": warm.sim_s,
                "sim_time_s": warm.sim_time,
                "passes": warm.passes,
                "geoms": warm.geoms,
                "asleep": warm.asleep,
            }
        )
    med = {
        k: _median([r[k] for r in rows])
        for k in rows[0]
        if k.endswith("_s") or k in ("objects", "geoms")
    }
    per15 = _median([r["settle_warm_cpu_s"] / max(r["objects"], 1) * 15 for r in rows])
    return {
        "recipe": recipe,
        "seeds": seeds,
        "median": med,
        "settle_warm_cpu_s_per_15_objects": per15,
        "settle_cold_cpu_s_per_15_objects": _median(
            [r["settle_cold_cpu_s"] / max(r["objects"], 1) * 15 for r in rows]
        ),
        "kept_total": sum(r["kept"] for r in rows),
        "dropped_total": sum(r["dropped"] for r in rows),
        "objects_total": sum(r["objects"] for r in rows),
        "runs": rows,
    }


def bench_coacd(tmp: Path, config) -> dict:
    """One CoACD decomposition of a procedural mug exported as an OBJ file (so ``auto`` picks
    CoACD), then the same call again from the disk cache in a fresh memory cache."""
    from hiss_gen.assets import build_mesh, import_mesh_file
    from hiss_gen.physics import collision

    path = tmp / "mug.obj"
    build_mesh("mug", {}).export(path)
    ref = import_mesh_file(path, target_size=0.12)
    collision.clear_memory_cache()
    t = time.process_time()
    pieces = collision.collision_parts(ref, True, config)
    cold = time.process_time() - t
    collision.clear_memory_cache()
    t = time.process_time()
    collision.collision_parts(ref, True, config)
    disk = time.process_time() - t
    return {
        "mesh": "mug (file, 6k faces)",
        "pieces": len(pieces),
        "cold_cpu_s": cold,
        "disk_cpu_s": disk,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--recipes", nargs="*", default=None, help="default: every recipe")
    ap.add_argument("--coacd", action="store_true", help="also time one CoACD decomposition")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "scene_bench.json"))
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="hiss_scene_bench_"))
    os.environ["HISS_GEN_CACHE"] = str(tmp)

    import coacd
    import mujoco
    import trimesh

    from hiss_gen.compose import list_recipes
    from hiss_gen.physics import SettleConfig, settle
    from hiss_gen.physics.demo import make_scene, tabletop_objects
    from hiss_gen.sensor.cameras import get_rig

    config = SettleConfig(cache_dir=str(tmp / "collision"))
    rig = get_rig("d415")
    recipes = args.recipes or list_recipes()
    settle(
        make_scene(tabletop_objects()[:3]), np.random.default_rng(0), config
    )  # imports, JIT-free warm-up

    results = [bench_recipe(r, args.seeds, rig, config) for r in recipes]
    out = {
        "bench": "scene",
        "seeds": args.seeds,
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
        "versions": {
            "mujoco": mujoco.__version__,
            "trimesh": trimesh.__version__,
            "coacd": getattr(coacd, "__version__", "?"),
        },
        "config_digest": config.digest(),
        "recipes": results,
    }
    if args.coacd:
        out["coacd"] = bench_coacd(tmp, config)

    head = (
        f"{'recipe':12s} {'objs':>5s} {'kept':>5s} {'drop':>5s} {'compose':>8s} {'cold':>7s} "
        f"{'(decomp)':>8s} {'warm':>7s} {'sim':>6s} {'warm/15':>8s} {'wall warm':>9s} {'geoms':>6s}"
    )
    print(
        f"median over {args.seeds} seeds; CPU seconds per scene (cold: new instances' "
        "decompositions included; warm: cached)"
    )
    print(head)
    print("-" * len(head))
    for r in results:
        m = r["median"]
        print(
            f"{r['recipe']:12s} {m['objects']:5.0f} {r['kept_total']:5d} {r['dropped_total']:5d} "
            f"{m['compose_cpu_s']:8.3f} {m['settle_cold_cpu_s']:7.3f} {m['collision_cold_cpu_s']:8.3f} "
            f"{m['settle_warm_cpu_s']:7.3f} {m['sim_cpu_s']:6.3f} "
            f"{r['settle_warm_cpu_s_per_15_objects']:8.3f} {m['settle_warm_wall_s']:9.3f} {m['geoms']:6.0f}"
        )
    if "coacd" in out:
        c = out["coacd"]
        print(
            f"CoACD, {c['mesh']}: {c['pieces']} pieces, cold {c['cold_cpu_s']:.2f} s CPU, "
            f"from disk cache {c['disk_cpu_s'] * 1000:.1f} ms"
        )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    from hiss_gen.io import atomic_write_text

    atomic_write_text(args.out, json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
