"""Diffusion targets beside the paper's direct disparity (issue 14 part 8): residual (the
correction to the raw disparity) and blend (a learned confidence mix with the raw), on tiny
4-channel UNets: each trains, validates, evaluates and infers; the checkpoint knows its target;
a zero residual returns the raw disparity exactly."""

import json

import numpy as np
import pytest
import torch
from diffusers import DDPMScheduler, UNet2DModel

from d3roma import synthetic
from d3roma.config import (
    DiffusionConfig,
    SourceConfig,
    TrainConfig,
    from_dict,
    model_preset,
    to_dict,
    validate,
)
from d3roma.pipeline import D3RoMaPipeline
from d3roma.train import train
from hiss_gen.errors import ConfigError

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("targets")
    rng = np.random.default_rng(0)
    synthetic.write_shards(
        root / "shards", synthetic.make_frames(rng, 4, 48, 32), "train", per_shard=2
    )
    val = synthetic.make_frames(rng, 2, 48, 32, split="val")
    synthetic.write_shards(root / "shards", val, "val")
    return root / "shards", val


def cfg_for(out, data, target) -> TrainConfig:
    cfg = TrainConfig(out=str(out), max_steps=2, val_every=2, save_every=1000, log_every=1, seed=3)
    cfg.model = model_preset("tiny")
    cfg.data.sources = [SourceConfig(path=str(data))]
    cfg.data.crop = (48, 32)
    cfg.data.batch_size = 2
    cfg.data.num_workers = 0
    cfg.data.shuffle_buffer = 2
    cfg.data.max_disp = 16.0
    cfg.diffusion.val_inference_steps = 2
    cfg.diffusion.target = target
    return validate(cfg)


@pytest.mark.parametrize("target", ["residual", "blend"])
def test_target_trains_evaluates_and_infers(tmp_path, shards, rs_text, target):
    from hiss_gen.format import realsense as rs
    from d3roma.evaluate import main as eval_main
    from hiss_gen.format import codecs
    from d3roma.infer import main as infer_main

    data, val_frames = shards
    run = tmp_path / "run"
    s = train(cfg_for(run, data, target), progress=False)
    assert s["step"] == 2 and all(np.isfinite(s["losses"])) and np.isfinite(s["val"][-1]["epe"])
    assert json.loads((run / "config.json").read_text())["diffusion"]["target"] == target
    pipe = D3RoMaPipeline.from_run(run)
    assert pipe.target == target
    assert pipe.unet.config.out_channels == (2 if target == "blend" else 1)

    # d3roma-eval reads the target from the checkpoint: the validation numbers again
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
                "2",
                "--seed",
                "3",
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
            ]
        )
        == 0
    )
    depth = codecs.decode_exr_single(out / "depth.exr")
    assert depth.shape == (32, 48) and np.isfinite(depth).all() and (depth > 0).any()


def _pipe(target, *, logit=None, seed=0):
    """A tiny 4-channel UNet (left, right, raw + the sample) whose last conv is zero: output 0
    everywhere (blend: channel 1 = ``logit``)."""
    torch.manual_seed(seed)
    out_ch = 2 if target == "blend" else 1
    unet = UNet2DModel(
        in_channels=4,
        out_channels=out_ch,
        block_out_channels=(8, 16),
        down_block_types=("DownBlock2D",) * 2,
        up_block_types=("UpBlock2D",) * 2,
        layers_per_block=1,
        norm_num_groups=4,
        add_attention=False,
    ).eval()
    torch.nn.init.zeros_(unet.conv_out.weight)
    torch.nn.init.zeros_(unet.conv_out.bias)
    if logit is not None:
        unet.conv_out.bias.data[1] = logit
    sch = DDPMScheduler(
        num_train_timesteps=128, beta_schedule="squaredcos_cap_v2", prediction_type="sample"
    )
    return D3RoMaPipeline(unet, sch, max_disp=64.0, diffusion_cfg=DiffusionConfig(), target=target)


def _inputs(h=20, w=30):
    g = torch.Generator().manual_seed(1)
    left = torch.rand(1, 1, h, w, generator=g)
    right = torch.rand(1, 1, h, w, generator=g)
    raw = torch.rand(1, 1, h, w, generator=g) * 50 + 5  # px, inside [0, max_disp]
    raw[..., :4, :6] = 0.0  # a hole
    return left, right, raw


@pytest.mark.parametrize("sampler", ["ddpm", "ddim", "euler"])
def test_residual_with_zero_output_returns_the_raw_disparity_exactly(sampler):
    left, right, raw = _inputs()
    out = _pipe("residual")(
        left=left,
        right=right,
        raw=raw,
        num_inference_steps=10,
        scheduler=sampler,
        generator=torch.Generator().manual_seed(0),
    )
    d = out.disparity
    ok = raw > 0
    assert torch.equal(d[ok], raw[ok])
    # holes: the mean of the valid raw values (the fill the correction starts from)
    assert d[~ok] == pytest.approx(float(raw[ok].mean()), rel=1e-5)
    # the direct target with the same network gives mid-range (0 in network space), not raw
    direct = _pipe("direct")(
        left=left,
        right=right,
        raw=raw,
        num_inference_steps=10,
        generator=torch.Generator().manual_seed(0),
    ).disparity
    assert torch.allclose(direct, torch.full_like(direct, 32.0))


def test_blend_follows_its_confidence():
    left, right, raw = _inputs()
    ok = raw > 0
    keep = _pipe("blend", logit=30.0)(
        left=left,
        right=right,
        raw=raw,
        num_inference_steps=10,
        generator=torch.Generator().manual_seed(0),
    ).disparity
    assert torch.allclose(keep[ok], raw[ok], atol=1e-4)  # c = 1: the raw value
    assert torch.allclose(keep[~ok], torch.full_like(keep[~ok], 32.0), atol=1e-4)  # holes: p
    drop = _pipe("blend", logit=-30.0)(
        left=left,
        right=right,
        raw=raw,
        num_inference_steps=10,
        generator=torch.Generator().manual_seed(0),
    ).disparity
    assert torch.allclose(drop, torch.full_like(drop, 32.0), atol=1e-4)  # c = 0: the prediction


def test_old_configs_read_as_direct_and_pipeline_refuses_mismatches():
    d = to_dict(TrainConfig())
    del d["diffusion"]["target"]  # a checkpoint written before the field
    assert from_dict(d).diffusion.target == "direct"
    unet = _pipe("blend").unet
    sch = DDPMScheduler(num_train_timesteps=128, prediction_type="sample")
    with pytest.raises(ConfigError, match="outputs 2 channels.*target 'direct' outputs 1"):
        D3RoMaPipeline(unet, sch)
    with pytest.raises(ConfigError, match="allowed: direct, residual, blend"):
        D3RoMaPipeline(unet, sch, target="resid")


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["--target", "resid"], "--target.*residual"),
        (["--target", "residual", "--cond", "left+right"], "--target residual: needs the raw"),
        (
            ["--target", "blend", "--prediction-type", "epsilon"],
            "--target blend: needs --prediction-type sample",
        ),
    ],
)
def test_bad_target_exits_2_naming_the_option_and_leaves_nothing(tmp_path, capsys, argv, msg):
    import re

    from d3roma.train import main

    out = tmp_path / "run"
    assert (
        main(["--data", str(tmp_path / "none"), "--out", str(out), "--preset", "tiny", *argv]) == 2
    )
    assert re.search(msg, capsys.readouterr().err)
    assert not out.exists()
