"""Asset benchmark: time to build each procedural object family (and its size in faces), load_mesh
from the in-memory and disk caches, and make_texture per kind.

    .venv/bin/python bench/assets_bench.py [--repeat 5] [--texture-size 256]

Each figure is the minimum over ``--repeat`` runs (this machine is shared and noisy). Uses a
temporary cache folder. Prints a table and writes bench/results/assets.json.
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def best(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--texture-size", type=int, default=256)
    args = ap.parse_args(argv)
    os.environ["HISS_GEN_CACHE"] = tempfile.mkdtemp(prefix="hiss_assets_bench_")

    from hiss_gen.assets import (
        OBJECT_FAMILIES, TEXTURE_KINDS, build_mesh, cache_info, clear_cache, load_mesh,
        make_texture, sample_object_params,
    )  # fmt: skip
    from hiss_gen.spec import MeshRef, Texture

    rows = []
    print(
        f"{'family':12s} {'faces':>7s} {'verts':>7s} {'build ms':>9s} {'disk ms':>8s} {'memory ms':>10s}"
    )
    for fam in OBJECT_FAMILIES:
        p = sample_object_params(fam, np.random.default_rng(0))
        ref = MeshRef(source="procedural", family=fam, params=p)
        m = build_mesh(fam, p)
        t_build = best(lambda: build_mesh(fam, p), args.repeat)
        clear_cache()
        load_mesh(ref)  # writes the npz

        def from_disk():
            clear_cache()
            load_mesh(ref)

        t_disk = best(from_disk, args.repeat)
        assert cache_info()["disk_hits"] == 1
        t_mem = best(lambda: load_mesh(ref), args.repeat)
        rows.append(
            {
                "family": fam,
                "faces": len(m.faces),
                "vertices": len(m.vertices),
                "build_s": t_build,
                "disk_cache_s": t_disk,
                "memory_cache_s": t_mem,
            }
        )
        print(
            f"{fam:12s} {len(m.faces):7d} {len(m.vertices):7d} {t_build * 1e3:9.1f} "
            f"{t_disk * 1e3:8.2f} {t_mem * 1e3:10.3f}"
        )

    tex_rows = []
    n = args.texture_size
    print(f"\n{'texture':10s} {f'{n}px ms':>10s}")
    for kind in TEXTURE_KINDS:
        tex = Texture(kind=kind, color_a=(0.7, 0.5, 0.3), color_b=(0.2, 0.1, 0.05), seed=1)
        t = best(lambda: make_texture(tex, n), args.repeat)
        tex_rows.append({"kind": kind, "size": n, "seconds": t})
        print(f"{kind:10s} {t * 1e3:10.1f}")

    out = ROOT / "bench" / "results" / "assets.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    from hiss_gen.io import atomic_write_text

    atomic_write_text(
        out,
        json.dumps({"repeat": args.repeat, "meshes": rows, "textures": tex_rows}, indent=1) + "\n",
    )
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
