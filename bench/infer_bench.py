"""Inference speed of the D3RoMa pipeline on CPU: seconds per frame and peak memory.

    python bench/infer_bench.py                      # tiny + small presets, 640x360 and 320x180
    python bench/infer_bench.py --presets d3roma-pixel --sizes 320x180 --steps 1 5 10

For every (preset, size, steps, guidance) a fresh subprocess builds a randomly initialised
UNet of the preset (weights do not change the cost), samples one synthetic frame
(``d3roma.synthetic``) with DDPM, and reports the best of ``--repeats`` timings after a
1-step warm-up, plus the process's peak resident memory (ru_maxrss, includes the ~0.4 GB of
the torch import). Prints a table and writes ``bench/results/infer.json`` (``--append`` merges).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one(
    preset: str, w: int, h: int, steps: int, guidance: str, repeats: int, threads: int = 0
) -> dict:
    """Run one configuration in this process; returns the measurement dict."""
    import numpy as np
    import torch

    if threads > 0:
        torch.set_num_threads(threads)

    from d3roma import synthetic
    from d3roma.config import DiffusionConfig, model_preset
    from d3roma.diffusion import make_scheduler
    from d3roma.model import build_unet, count_parameters
    from d3roma.pipeline import D3RoMaPipeline

    torch.manual_seed(0)
    unet = build_unet(model_preset(preset), "left+right+raw").eval()
    pipe = D3RoMaPipeline(unet, make_scheduler(DiffusionConfig()))
    fr = synthetic.make_frame(np.random.default_rng(0), w, h)
    kw = dict(left=fr["ir_l"], right=fr["ir_r"], raw=fr["raw_disp"], guidance=guidance)
    pipe(**kw, num_inference_steps=1, generator=torch.Generator().manual_seed(0))  # warm-up
    best = float("inf")
    for r in range(repeats):
        t0 = time.perf_counter()
        pipe(**kw, num_inference_steps=steps, generator=torch.Generator().manual_seed(r))
        best = min(best, time.perf_counter() - t0)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {
        "preset": preset,
        "params_m": count_parameters(unet) / 1e6,
        "width": w,
        "height": h,
        "steps": steps,
        "guidance": guidance,
        "seconds_per_frame": best,
        "peak_rss_mb": peak_mb,
        "threads": torch.get_num_threads(),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--presets", nargs="+", default=["tiny", "small"])
    p.add_argument("--sizes", nargs="+", default=["640x360", "320x180"])
    p.add_argument("--steps", nargs="+", type=int, default=[1, 5, 10])
    p.add_argument("--guidance", nargs="+", default=["none", "stereo"])
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch default)")
    p.add_argument(
        "--append",
        action="store_true",
        help="merge into an existing --out file (rows of the same config replaced)",
    )
    p.add_argument("--out", default=str(ROOT / "bench" / "results" / "infer.json"))
    p.add_argument(
        "--child",
        nargs=5,
        metavar=("PRESET", "W", "H", "STEPS", "GUIDANCE"),
        help=argparse.SUPPRESS,
    )
    args = p.parse_args(argv)
    if args.child:
        pr, w, h, s, g = args.child
        print(json.dumps(one(pr, int(w), int(h), int(s), g, args.repeats, args.threads)))
        return 0
    rows = []
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    print(f"{'preset':<13} {'size':>8} {'steps':>5} {'guidance':>8} {'s/frame':>9} {'peak MB':>8}")
    for preset in args.presets:
        for size in args.sizes:
            w, h = (int(v) for v in size.lower().split("x"))
            for steps in args.steps:
                for g in args.guidance:
                    cmd = [
                        sys.executable,
                        __file__,
                        "--repeats",
                        str(args.repeats),
                        "--threads",
                        str(args.threads),
                        "--child",
                        preset,
                        str(w),
                        str(h),
                        str(steps),
                        g,
                    ]
                    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
                    if res.returncode != 0:
                        print(res.stderr[-2000:], file=sys.stderr)
                        return 1
                    row = json.loads(res.stdout.strip().splitlines()[-1])
                    rows.append(row)
                    print(
                        f"{preset:<13} {size:>8} {steps:>5} {g:>8} "
                        f"{row['seconds_per_frame']:>9.3f} {row['peak_rss_mb']:>8.0f}",
                        flush=True,
                    )
    out = Path(args.out)
    from hiss_gen.io import atomic_write_text

    if args.append and out.is_file():
        key = lambda r: (r["preset"], r["width"], r["height"], r["steps"], r["guidance"])  # noqa: E731
        new = {key(r) for r in rows}
        rows = [r for r in json.loads(out.read_text())["rows"] if key(r) not in new] + rows
    meta = {
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "sampler": "ddpm",
        "repeats": args.repeats,
    }
    atomic_write_text(out, json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
