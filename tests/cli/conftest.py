"""Inputs shared by the command-line tests: a tiny synthetic dataset, tiny d3roma shards, a tiny
d3roma run and a capture (module-scoped; the tests never write them)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """The shared inputs (see this file's docstring); returns their paths by name."""
    from hiss_gen.run.synthetic_job import synthetic_scene_job
    from hiss_gen.run.dataset_run import RunOptions, run_dataset
    from hiss_gen.run.seeds import frame_seed, scene_seed

    root = tmp_path_factory.mktemp("bad_inputs")
    ds = root / "ds"
    jobs = [
        {
            "index": i,
            "recipe": "synthetic",
            "seed": scene_seed(0, i),
            "split": "train",
            "views": 1,
            "base_seed": 0,
            "frame_seeds": [frame_seed(0, i, 0)],
            "config_hash": "cfg1",
        }
        for i in range(3)
    ]
    run_dataset(
        ds,
        jobs,
        synthetic_scene_job,
        config={"synthetic": True, "views": 1},
        config_hash="cfg1",
        base_seed=0,
        opts=RunOptions(executor="inline", progress=False),
        log=lambda s: None,
    )

    import torch

    from d3roma import synthetic
    from d3roma.checkpoint import save_run
    from d3roma.config import TrainConfig, model_preset
    from d3roma.diffusion import make_scheduler
    from hiss_gen.format import codecs
    from d3roma.model import build_unet
    from hiss_gen.format import realsense as rs

    rng = np.random.default_rng(0)
    frames = synthetic.make_frames(rng, 2, 64, 48)
    synthetic.write_shards(root / "shards", frames, "train")
    synthetic.write_shards(
        root / "shards", synthetic.make_frames(rng, 1, 64, 48, split="test"), "test"
    )
    run = root / "run"
    cfg = TrainConfig(out=str(run))
    cfg.model = model_preset("tiny")
    torch.manual_seed(0)
    save_run(run, build_unet(cfg.model, cfg.cond), make_scheduler(cfg.diffusion), cfg, step=0)
    cap = root / "cap"
    cap.mkdir()
    fr = frames[0]
    codecs.write_png(cap / "ir_l.png", fr["ir_l"], level=None)
    codecs.write_png(cap / "ir_r.png", fr["ir_r"], level=None)
    rs.write_depth_png(cap / "depth.png", fr["raw_depth"])
    cam = fr["meta"]["camera"]
    good = {k: cam[k] for k in ("width", "height", "fx", "fy", "cx", "cy", "baseline")}
    (cap / "cam.json").write_text(json.dumps(good))
    calcap = root / "calcap"  # the same frame as a `hiss-gen calibrate` / `realism` capture folder
    calcap.mkdir()
    for a, b in (
        ("ir_l.png", "c_ir_l.png"),
        ("ir_r.png", "c_ir_r.png"),
        ("depth.png", "c_depth.png"),
        ("cam.json", "cam.json"),
    ):
        shutil.copy(cap / a, calcap / b)
    return {
        "root": root,
        "ds": ds,
        "shards": root / "shards",
        "run": run,
        "cap": cap,
        "cam": good,
        "calcap": calcap,
    }
