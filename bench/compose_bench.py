"""Scene composition speed: compose() and sample_views() per recipe (CPU, one process).

Usage: python bench/compose_bench.py [--seeds 5] [--views 4]
Prints a table and writes bench/results/compose.json. Times are means over seeds (warm mesh
cache after the first scene of each recipe); objects/supports are means per scene.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--views", type=int, default=4)
    args = ap.parse_args()

    from hiss_gen.compose import compose, list_recipes, sample_views
    from hiss_gen.sensor.cameras import get_rig

    rig = get_rig("d415")
    rows = []
    for name in list_recipes():
        t_c, t_v, n_obj, n_sup = [], [], [], []
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            s = compose(name, np.random.default_rng(seed), rig, seed)
            t1 = time.perf_counter()
            s = sample_views(s, np.random.default_rng(seed), args.views)
            t2 = time.perf_counter()
            t_c.append(t1 - t0)
            t_v.append(t2 - t1)
            n_obj.append(len(s.objects))
            n_sup.append(len(s.supports))
        rows.append(
            {
                "recipe": name,
                "compose_s": float(np.mean(t_c)),
                "views_s": float(np.mean(t_v)),
                "views": args.views,
                "objects": float(np.mean(n_obj)),
                "supports": float(np.mean(n_sup)),
            }
        )
    print(f"{'recipe':<14}{'compose s':>10}{'views s':>9}{'objects':>9}{'supports':>9}")
    for r in rows:
        print(
            f"{r['recipe']:<14}{r['compose_s']:>10.2f}{r['views_s']:>9.2f}"
            f"{r['objects']:>9.1f}{r['supports']:>9.1f}"
        )
    out = Path(__file__).resolve().parent / "results" / "compose.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    from hiss_gen.io import atomic_write_text

    atomic_write_text(
        out, json.dumps({"seeds": args.seeds, "views": args.views, "rows": rows}, indent=1) + "\n"
    )


if __name__ == "__main__":
    main()
