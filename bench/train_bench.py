"""Trainer throughput on this machine (CPU): shard loader samples/s vs the training step's
consumption, training step time per sample for the ``small`` and ``d3roma-pixel`` presets at
320x240 (padded to the UNet multiple inside ``unet_forward``), and peak RSS of each measurement.

    .venv/bin/python bench/train_bench.py [--frames 24] [--pixel-steps 2] [--threads N]

Each measurement runs in its own subprocess so its peak RSS is its own. Prints a table and
writes bench/results/train_bench.json.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child_make_data(out: str, frames: int) -> dict:
    import numpy as np

    from d3roma.synthetic import make_frames, write_shards

    t = time.time()
    fr = make_frames(np.random.default_rng(0), frames, 640, 360)
    write_shards(Path(out), fr, "train", per_shard=8)
    return {"seconds": time.time() - t}


def child_loader(data: str, workers: int, batch: int, batches: int) -> dict:
    from d3roma.config import SourceConfig, TrainConfig, validate
    from d3roma.data.build import open_sources, train_batches

    cfg = TrainConfig(out="unused")  # a loader test: nothing is written
    cfg.data.sources = [SourceConfig(path=data)]
    cfg.data.batch_size, cfg.data.num_workers, cfg.data.shuffle_buffer = batch, workers, 16
    cfg.data.crop = (320, 240)
    validate(cfg)
    it = iter(train_batches(cfg, open_sources(cfg)))
    next(it)  # worker start-up + shuffle buffer fill
    t = time.time()
    for _ in range(batches):
        next(it)
    dt = time.time() - t
    return {
        "samples_per_s": batches * batch / dt,
        "workers": workers,
        "batch": batch,
        "peak_rss_mb": _rss_mb(),
    }


def child_step(preset: str, batch: int, steps: int, width: int, height: int) -> dict:
    import torch

    from d3roma.config import DiffusionConfig, model_preset
    from d3roma.diffusion import make_scheduler, masked_loss, sample_noise, training_target
    from d3roma.model import build_unet, count_parameters, size_multiple, unet_forward

    torch.manual_seed(0)
    unet = build_unet(model_preset(preset), "left+right+raw")
    dcfg = DiffusionConfig()
    sch = make_scheduler(dcfg)
    opt = torch.optim.AdamW(unet.parameters(), lr=1e-4)
    x0 = torch.rand(batch, 1, height, width) * 2 - 1
    cond = torch.rand(batch, 3, height, width) * 2 - 1
    valid = torch.ones_like(x0, dtype=torch.bool)
    times = []
    for i in range(steps + 1):  # first step is warm-up
        t0 = time.time()
        noise = sample_noise(x0.shape, dcfg)
        t = torch.randint(0, 128, (batch,))
        pred = unet_forward(unet, sch.add_noise(x0, noise, t), cond, t)
        loss = masked_loss(pred, training_target(sch, x0, noise, t), valid)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(unet.parameters(), 1.0)
        opt.step()
        opt.zero_grad(set_to_none=True)
        if i:
            times.append(time.time() - t0)
    m = size_multiple(unet)
    return {
        "preset": preset,
        "params": count_parameters(unet),
        "batch": batch,
        "input": f"{width}x{height}",
        "padded": f"{-(-width // m) * m}x{-(-height // m) * m}",
        "step_s": sum(times) / len(times),
        "step_s_per_sample": sum(times) / len(times) / batch,
        "threads": torch.get_num_threads(),
        "peak_rss_mb": _rss_mb(),
    }


def _run_child(args: list[str], threads: int | None) -> dict:
    env = dict(os.environ)
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    out = subprocess.run(
        [sys.executable, __file__, "--child", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
    )
    if out.returncode != 0:
        raise RuntimeError(f"child {args} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--child", nargs="*", help=argparse.SUPPRESS)
    ap.add_argument("--frames", type=int, default=24, help="640x360 frames in the bench shards")
    ap.add_argument("--batch", type=int, default=6, help="loader batch size (paper: 6 / GPU)")
    ap.add_argument("--loader-batches", type=int, default=6)
    ap.add_argument("--small-steps", type=int, default=3)
    ap.add_argument("--pixel-steps", type=int, default=2)
    ap.add_argument("--step-batch", type=int, default=1)
    ap.add_argument("--threads", type=int, default=None, help="OMP threads for the step children")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "train_bench.json"))
    a = ap.parse_args()
    if a.child is not None:
        kind, *rest = a.child
        fn = {
            "data": lambda: child_make_data(rest[0], int(rest[1])),
            "loader": lambda: child_loader(rest[0], int(rest[1]), int(rest[2]), int(rest[3])),
            "step": lambda: child_step(
                rest[0], int(rest[1]), int(rest[2]), int(rest[3]), int(rest[4])
            ),
        }[kind]
        print(json.dumps(fn()))
        return 0

    res: dict = {"machine": {"cpus": os.cpu_count(), "loadavg_start": os.getloadavg()}}
    with tempfile.TemporaryDirectory() as tmp:
        shards = str(Path(tmp) / "shards")
        res["make_data"] = _run_child(["data", shards, str(a.frames)], None)
        res["loader"] = [
            _run_child(["loader", shards, str(w), str(a.batch), str(a.loader_batches)], None)
            for w in (0, 2)
        ]
    res["step"] = [
        _run_child(
            ["step", "small", str(a.step_batch), str(a.small_steps), "320", "240"], a.threads
        ),
        _run_child(
            ["step", "d3roma-pixel", str(a.step_batch), str(a.pixel_steps), "320", "240"], a.threads
        ),
    ]
    res["machine"]["loadavg_end"] = os.getloadavg()
    best_loader = max(x["samples_per_s"] for x in res["loader"])
    for s in res["step"]:
        s["consumes_samples_per_s"] = 1.0 / s["step_s_per_sample"]
        s["loader_keeps_up"] = best_loader > s["consumes_samples_per_s"]

    print(f"{'measurement':38s} {'value':>14s} {'peak RSS MB':>12s}")
    for x in res["loader"]:
        print(
            f"{'loader 320x240 crops, workers=' + str(x['workers']):38s} "
            f"{x['samples_per_s']:10.1f} sm/s {x['peak_rss_mb']:12.0f}"
        )
    for s in res["step"]:
        name = f"step {s['preset']} {s['input']} (pad {s['padded']}) b{s['batch']}"
        print(f"{name:38s} {s['step_s_per_sample']:10.2f} s/sm {s['peak_rss_mb']:12.0f}")
        print(
            f"{'  consumes':38s} {s['consumes_samples_per_s']:10.2f} sm/s "
            f"{'loader keeps up' if s['loader_keeps_up'] else 'LOADER TOO SLOW':>12s}"
        )
        print(f"{'  parameters':38s} {s['params'] / 1e6:12.2f} M")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
