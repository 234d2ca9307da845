"""Helpers of ``bench/proof_gpu.sh`` (issue 14, part 6): slim shards, dry-run data, latency.

    python bench/proof_gpu.py slim SRC_SHARDS DST_SHARDS      # keep only what training/eval read
    python bench/proof_gpu.py synthetic DST_SHARDS [--size 64x48]   # dry run: tiny synthetic shards
    python bench/proof_gpu.py latency --ckpt RUN --data SHARDS [--size 640x360] [--steps 10]
                                      [--device cuda] [--repeats 5] [--out latency.json]

``latency`` takes the first held-out (``test``) frame, resizes it to ``--size`` (the paper samples
real captures at 640x360), and times ``D3RoMaPipeline`` end to end (conditioning, ``--steps``
DDPM steps, denormalisation; CUDA synchronised) without and with stereo guidance, after one
warm-up call each; it prints the median and best of ``--repeats`` in ms.
"""

from __future__ import annotations

import argparse
import json
import sys
import tarfile
import time
from pathlib import Path

#: Shard members d3roma-train / d3roma-eval read for left+right+raw models (GT disparity is
#: derived from depth.exr; colour, normals, raw depth and the disparity copy are dropped).
KEEP = ("ir_l.png", "ir_r.png", "depth.exr", "raw_disp.exr", "mask.png", "meta.json")


def slim(src: Path, dst: Path) -> None:
    """Copy every ``*.tar`` shard of ``src`` to ``dst`` with only the :data:`KEEP` members."""
    dst.mkdir(parents=True, exist_ok=True)
    shards = sorted(src.glob("*.tar"))
    if not shards:
        sys.exit(f"proof_gpu.py slim: no .tar shards in {src}")
    before = after = 0
    for sh in shards:
        before += sh.stat().st_size
        with tarfile.open(sh) as tin, tarfile.open(dst / sh.name, "w") as tout:
            for m in tin:
                if m.isfile() and m.name.split(".", 1)[-1] in KEEP:
                    tout.addfile(m, tin.extractfile(m))
        after += (dst / sh.name).stat().st_size
    print(
        f"slim: {len(shards)} shards, {before / 2**20:.1f} MiB -> {after / 2**20:.1f} MiB in {dst}"
    )


def synthetic(dst: Path, size: tuple[int, int]) -> None:
    """Tiny train / val / test shards from ``d3roma.synthetic`` (scenes with S, T, D objects)."""
    import numpy as np

    from d3roma.synthetic import make_frames, write_shards

    rng = np.random.default_rng(0)
    w, h = size
    for split, n in (("train", 4), ("val", 2), ("test", 2)):
        write_shards(dst, make_frames(rng, n, w, h, split=split), split, per_shard=4)
    print(f"synthetic: train 4, val 2, test 2 frames at {w}x{h} in {dst}")


def latency(args) -> dict:
    """Time the pipeline on one held-out frame at ``args.size``; returns the result dict."""
    import numpy as np
    import torch

    from d3roma.data import open_source
    from d3roma.evaluate import _resize, iter_eval_frames
    from d3roma.pipeline import D3RoMaPipeline

    dev = torch.device(args.device)
    pipe = D3RoMaPipeline.from_run(args.ckpt, device=dev)
    fr = next(iter_eval_frames(open_source(args.data, "auto", args.split)))
    fr = _resize(fr, args.size)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    rows = {}
    for g in ("none", "stereo"):

        def call(g=g):
            gen = torch.Generator(device=dev).manual_seed(0)
            return pipe(
                left=fr["left"],
                right=fr["right"],
                raw=fr["raw"],
                num_inference_steps=args.steps,
                guidance=g,
                generator=gen,
            )

        call()  # warm-up (kernels, allocator)
        times = []
        for _ in range(args.repeats):
            sync()
            t0 = time.perf_counter()
            out = call()
            sync()
            times.append(time.perf_counter() - t0)
        assert torch.isfinite(out.disparity).all()
        rows[g] = {"median_ms": 1e3 * float(np.median(times)), "best_ms": 1e3 * min(times)}
    w, h = args.size
    name = torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu"
    print(f"\n## inference latency ({w}x{h}, {args.steps} DDPM steps, batch 1, {name})\n")
    print("| guidance | median ms | best ms |\n|---|---|---|")
    for g, r in rows.items():
        print(f"| {g} | {r['median_ms']:.1f} | {r['best_ms']:.1f} |")
    res = {
        "size": [w, h],
        "steps": args.steps,
        "device": name,
        "repeats": args.repeats,
        "rows": rows,
    }
    if args.out:
        Path(args.out).write_text(json.dumps(res, indent=2) + "\n")
    return res


def main(argv=None) -> int:
    from d3roma.infer import _size

    p = argparse.ArgumentParser(prog="proof_gpu.py", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("slim")
    s.add_argument("src", type=Path)
    s.add_argument("dst", type=Path)
    s = sub.add_parser("synthetic")
    s.add_argument("dst", type=Path)
    s.add_argument("--size", type=_size, default=(64, 48))
    s = sub.add_parser("latency")
    s.add_argument("--ckpt", required=True)
    s.add_argument("--data", required=True)
    s.add_argument("--split", default="test")
    s.add_argument("--size", type=_size, default=(640, 360))
    s.add_argument("--steps", type=int, default=10)
    s.add_argument("--device", default="cuda")
    s.add_argument("--repeats", type=int, default=5)
    s.add_argument("--out", default=None)
    a = p.parse_args(argv)
    if a.cmd == "slim":
        slim(a.src, a.dst)
    elif a.cmd == "synthetic":
        synthetic(a.dst, a.size)
    else:
        latency(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
