"""One sampler: training-time validation, d3roma-eval and d3roma-infer all sample through
D3RoMaPipeline; the latent variant trains, evaluates and infers end to end (tiny local VAE +
conditional UNet made here)."""

import json

import numpy as np
import pytest
import torch

from d3roma import synthetic
from d3roma.config import SourceConfig, TrainConfig, model_preset, validate
from d3roma.train import train

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("one_sampler")
    rng = np.random.default_rng(0)
    synthetic.write_shards(
        root / "shards", synthetic.make_frames(rng, 4, 64, 48), "train", per_shard=2
    )
    val = synthetic.make_frames(rng, 3, 64, 48, split="val")
    synthetic.write_shards(root / "shards", val, "val")
    return root / "shards", val


def cfg_for(out, data, **kw) -> TrainConfig:
    cfg = TrainConfig(out=str(out), max_steps=2, val_every=2, save_every=1000, log_every=1, seed=7)
    cfg.model = model_preset("tiny")
    cfg.data.sources = [SourceConfig(path=str(data))]
    cfg.data.crop = (64, 48)  # the whole frame: validation sees what d3roma-eval sees
    cfg.data.batch_size = 2
    cfg.data.num_workers = 0
    cfg.data.shuffle_buffer = 2
    cfg.data.max_disp = 16.0
    cfg.diffusion.val_inference_steps = 3
    for k, v in kw.items():
        obj, _, name = k.rpartition("__")
        setattr(getattr(cfg, obj) if obj else cfg, name, v)
    return validate(cfg)


@pytest.mark.parametrize("norm", ["fixed", "minmax"])
def test_validation_and_evaluation_give_the_same_numbers(tmp_path, shards, norm):
    from d3roma.evaluate import main

    data, _ = shards
    s = train(cfg_for(tmp_path / "run", data, data__norm=norm), progress=False)
    val = s["val"][-1]
    assert val["frames"] == 3
    # the same checkpoint, seed (the run's), steps and frames through d3roma-eval
    assert (
        main(
            [
                "--ckpt",
                str(tmp_path / "run"),
                "--data",
                str(data),
                "--split",
                "val",
                "--guidance",
                "none",
                "--steps",
                "3",
                "--seed",
                "7",
                "--quiet",
                "--out",
                str(tmp_path / "ev"),
            ]
        )
        == 0
    )
    ev = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert [f["key"] for f in ev["per_frame"]] == [f["key"] for f in val["per_frame"]]
    got = [f["none"]["epe"] for f in ev["per_frame"]]
    want = [f["epe"] for f in val["per_frame"]]
    assert got == pytest.approx(want, rel=1e-4, abs=1e-5)
    assert np.mean(got) == pytest.approx(val["epe"], rel=1e-4)
    assert len(set(np.round(got, 4))) > 1  # real, frame-dependent numbers


def _tiny_pretrained(root):
    """A local 'Stable-Diffusion-like' folder: a tiny UNet2DConditionModel and AutoencoderKL."""
    from diffusers import AutoencoderKL, UNet2DConditionModel

    torch.manual_seed(0)
    UNet2DConditionModel(
        sample_size=8,
        in_channels=4,
        out_channels=4,
        layers_per_block=1,
        block_out_channels=(8, 16),
        down_block_types=("CrossAttnDownBlock2D", "DownBlock2D"),
        up_block_types=("UpBlock2D", "CrossAttnUpBlock2D"),
        cross_attention_dim=8,
        norm_num_groups=4,
        attention_head_dim=2,
    ).save_pretrained(root / "unet")
    AutoencoderKL(
        in_channels=3,
        out_channels=3,
        latent_channels=4,
        block_out_channels=(8, 16),
        down_block_types=("DownEncoderBlock2D",) * 2,
        up_block_types=("UpDecoderBlock2D",) * 2,
        norm_num_groups=4,
        layers_per_block=1,
    ).save_pretrained(root / "vae")
    return root


def test_latent_run_trains_evaluates_and_infers(tmp_path, shards, rs_text):
    from hiss_gen.format import realsense as rs
    from d3roma.evaluate import main as eval_main
    from hiss_gen.format import codecs
    from d3roma.infer import main as infer_main
    from d3roma.pipeline import D3RoMaPipeline

    data, val_frames = shards
    pre = _tiny_pretrained(tmp_path / "sd")
    run = tmp_path / "run"
    s = train(
        cfg_for(run, data, model__pretrained_dir=str(pre), model__latent=True), progress=False
    )
    assert all(np.isfinite(s["losses"])) and np.isfinite(s["val"][-1]["epe"])
    pipe = D3RoMaPipeline.from_run(run)
    assert pipe.codec is not None and pipe.scheduler.config.clip_sample is False

    # d3roma-eval: the validation numbers again, and the stereo-guided row
    assert (
        eval_main(
            [
                "--ckpt",
                str(run),
                "--data",
                str(data),
                "--split",
                "val",
                "--steps",
                "3",
                "--seed",
                "7",
                "--guidance",
                "none,stereo",
                "--quiet",
                "--out",
                str(tmp_path / "ev"),
            ]
        )
        == 0
    )
    ev = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert [f["none"]["epe"] for f in ev["per_frame"]] == pytest.approx(
        [f["epe"] for f in s["val"][-1]["per_frame"]], rel=1e-4, abs=1e-5
    )
    assert all(np.isfinite(f["stereo"]["epe"]) for f in ev["per_frame"])
    assert any("stereo guidance" in r for r in ev["rows"])

    # d3roma-infer on a RealSense-style capture of a validation frame
    fr = val_frames[0]
    cam = fr["meta"]["camera"]
    codecs.write_png(tmp_path / "ir_l.png", fr["ir_l"], level=None)
    codecs.write_png(tmp_path / "ir_r.png", fr["ir_r"], level=None)
    rs.write_depth_png(tmp_path / "depth.png", fr["raw_depth"])
    (tmp_path / "cam.txt").write_text(
        rs_text(
            [
                (
                    "Infrared 1",
                    (cam["width"], cam["height"]),
                    (cam["cx"], cam["cy"], cam["fx"], cam["fy"]),
                )
            ],
            baseline=cam["baseline"],
        )
    )
    out = tmp_path / "out"
    assert (
        infer_main(
            [
                "--ckpt",
                str(run),
                "--left",
                str(tmp_path / "ir_l.png"),
                "--right",
                str(tmp_path / "ir_r.png"),
                "--raw",
                str(tmp_path / "depth.png"),
                "--intrinsics",
                str(tmp_path / "cam.txt"),
                "--out",
                str(out),
                "--steps",
                "2",
                "--samples",
                "2",
            ]
        )
        == 0
    )
    depth = codecs.decode_exr_single(out / "depth.exr")
    assert depth.shape == (48, 64) and np.isfinite(depth).all() and (depth > 0).any()
    info = json.loads((out / "infer.json").read_text())
    # the training scale; guidance off, the measured default (bench/guidance_bench.py)
    assert info["model_size"] == [64, 48] and info["guidance"] == "none"
    assert codecs.decode_exr_single(out / "uncertainty.exr").min() >= 0
