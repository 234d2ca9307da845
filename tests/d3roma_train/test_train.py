"""d3roma-train end to end on tiny synthetic shards / folders (tiny preset, CPU)."""

import json

import numpy as np
import pytest
import torch

from d3roma.checkpoint import list_checkpoints, load_run, read_meta
from d3roma.conditioning import COND_MODES, num_cond_channels
from d3roma.config import SourceConfig, TrainConfig, model_preset, validate
from d3roma.synthetic import make_frames, write_folders, write_sceneflow, write_shards
from d3roma.train import main, train

torch.set_num_threads(1)  # the CI box is small and shared: one thread is the fastest


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("d3roma_data")
    rng = np.random.default_rng(0)
    train_frames = make_frames(rng, 6, 64, 48)
    write_shards(root / "shards", train_frames, "train", per_shard=3)
    write_shards(root / "shards", make_frames(rng, 2, 64, 48, split="val"), "val")
    write_folders(root / "folders", train_frames[:4], "train")
    write_sceneflow(root / "sf", train_frames[:3], "TRAIN")
    write_shards(root / "broken", train_frames[:2], "train", drop=("meta.json",))
    return root


def tiny_cfg(out, data_dir, **kw) -> TrainConfig:
    cfg = TrainConfig(out=str(out), max_steps=2, val_every=0, save_every=1000, log_every=1)
    cfg.model = model_preset("tiny")
    cfg.data.sources = [SourceConfig(path=str(data_dir))]
    cfg.data.crop = (32, 24)
    cfg.data.batch_size = 2
    cfg.data.num_workers = 0
    cfg.data.shuffle_buffer = 3
    cfg.data.max_disp = 16.0
    for k, v in kw.items():
        obj, _, name = k.rpartition("__")
        setattr(getattr(cfg, obj) if obj else cfg, name, v)
    return validate(cfg)


@pytest.mark.parametrize("mode", list(COND_MODES))
def test_each_conditioning_mode_trains_a_step_and_loads(tmp_path, data, mode):
    cfg = tiny_cfg(tmp_path / "run", data / "shards", cond=mode, max_steps=1)
    s = train(cfg, progress=False)
    assert s["step"] == 1 and np.isfinite(s["losses"][0])
    unet, sched, cfg2 = load_run(tmp_path / "run")
    assert unet.config.in_channels == 1 + num_cond_channels(mode)
    assert cfg2.cond == mode and sched.config.num_train_timesteps == 128
    assert sched.config.beta_schedule == "squaredcos_cap_v2"
    assert (tmp_path / "run" / "config.json").is_file()
    assert list((tmp_path / "run" / "logs").rglob("events.out.tfevents*"))


@pytest.mark.parametrize(
    "pred,noise,loss,norm,cond",
    [
        ("epsilon", "pyramid", "l1", "fixed", "left+right+raw"),
        ("v_prediction", "gaussian", "mse", "minmax", "left+right+raw"),
        ("sample", "gaussian", "mse", "minmax", "rgb"),  # monocular: scale-and-shift at validation
    ],
)
def test_prediction_types_noise_loss_and_norm(tmp_path, data, pred, noise, loss, norm, cond):
    cfg = tiny_cfg(
        tmp_path / "run",
        data / "folders",
        diffusion__prediction_type=pred,
        diffusion__noise=noise,
        diffusion__loss=loss,
        val_every=2,
        cond=cond,
        data__norm=norm,
        data__val_fraction=0.3,
        diffusion__val_inference_steps=2,
    )
    s = train(cfg, progress=False)
    assert len(s["losses"]) == 2 and all(np.isfinite(s["losses"]))
    assert s["val"] and np.isfinite(s["val"][0]["epe"])
    _, sched, _ = load_run(tmp_path / "run")
    assert sched.config.prediction_type == pred


def test_bf16_mixed_precision_step(tmp_path, data):
    cfg = tiny_cfg(tmp_path / "run", data / "shards", mixed_precision="bf16", max_steps=1)
    s = train(cfg, progress=False)
    assert np.isfinite(s["losses"][0])
    unet, _, _ = load_run(tmp_path / "run")
    assert next(unet.parameters()).dtype == torch.float32  # master weights stay fp32


def test_mixed_sources_at_batch_level(tmp_path, data):
    cfg = tiny_cfg(tmp_path / "run", data / "shards", max_steps=8)
    cfg.data.sources = [
        SourceConfig(path=str(data / "shards")),
        SourceConfig(path=str(data / "folders"), kind="hiss", weight=1.0),
        SourceConfig(path=str(data / "sf"), split="TRAIN", weight=1.0),
    ]
    s = train(validate(cfg), progress=False, record=True)
    kinds = {("frames_" in k[0]) * 2 or ("/table/" in k[0]) * 1 for k in s["keys"]}
    assert kinds == {0, 1, 2}  # shards, folders and SceneFlow batches all used
    assert all(len({("/table/" in x, "frames_" in x) for x in b}) == 1 for b in s["keys"])


def test_ema_and_grad_accum_checkpoint(tmp_path, data):
    cfg = tiny_cfg(
        tmp_path / "run",
        data / "shards",
        optim__ema=True,
        optim__ema_decay=0.5,
        optim__grad_accum=2,
        save_every=1,
    )
    s = train(cfg, progress=False, record=True)
    assert s["step"] == 2 and len(s["keys"]) == 4  # 2 micro-batches per optimiser step
    ck = list_checkpoints(tmp_path / "run")[-1]
    assert (ck / "ema").is_dir() and (ck / "state").is_dir()
    assert not list(ck.rglob("*.bin")) or all("optimizer" in p.name for p in ck.rglob("*.bin"))
    assert read_meta(ck)["step"] == 2
    unet, _, _ = load_run(ck)
    ema, _, _ = load_run(tmp_path / "run")  # final export = EMA weights
    for a, b in zip(unet.parameters(), ema.parameters()):
        torch.testing.assert_close(a, b)


@pytest.mark.parametrize("workers", [0, 2])
def test_interrupt_and_resume_continue_with_same_data_order(tmp_path, data, workers):
    kw = dict(max_steps=6, save_every=100, data__num_workers=workers)
    full = train(tiny_cfg(tmp_path / "a", data / "shards", **kw), progress=False, record=True)
    part1 = train(
        tiny_cfg(tmp_path / "b", data / "shards", **kw), progress=False, record=True, stop_after=3
    )
    assert part1["step"] == 3 and not (tmp_path / "b" / "d3roma_config.json").exists()
    ck = list_checkpoints(tmp_path / "b")[-1]
    assert json.loads((ck / "trainer_state.json").read_text())["step"] == 3
    part2 = train(
        tiny_cfg(tmp_path / "b", data / "shards", **kw),
        resume="latest",
        progress=False,
        record=True,
    )
    assert part2["step"] == 6
    assert part1["keys"] + part2["keys"] == full["keys"]
    np.testing.assert_allclose(part1["losses"] + part2["losses"], full["losses"], rtol=1e-5)
    a, _, _ = load_run(tmp_path / "a")
    b, _, _ = load_run(tmp_path / "b")
    for pa, pb in zip(a.parameters(), b.parameters()):
        torch.testing.assert_close(pa, pb, rtol=1e-5, atol=1e-6)


def test_loading_never_unpickles(tmp_path, data, monkeypatch):
    cfg = tiny_cfg(tmp_path / "run", data / "shards", save_every=1)
    train(cfg, progress=False, stop_after=1)
    real = torch.load
    calls = []

    def guarded(*a, **k):
        calls.append(k.get("weights_only"))
        assert k.get("weights_only") is True, "torch.load without weights_only=True"
        return real(*a, **k)

    monkeypatch.setattr(torch, "load", guarded)
    load_run(tmp_path / "run")
    train(cfg, resume="latest", progress=False)  # optimizer / RNG state through accelerate
    assert calls and all(calls)


def test_cli_trains_and_resumes(tmp_path, data, capsys):
    out = tmp_path / "run"
    args = [
        "--data",
        str(data / "shards"),
        "--out",
        str(out),
        "--preset",
        "tiny",
        "--crop",
        "32x24",
        "--batch-size",
        "2",
        "--num-workers",
        "0",
        "--max-steps",
        "2",
        "--val-every",
        "2",
        "--val-steps",
        "2",
        "--max-disp",
        "16",
        "--no-progress",
    ]
    assert main(args) == 0
    saved = json.loads((out / "config.json").read_text())
    assert saved["model"]["preset"] == "tiny" and saved["data"]["crop"] == [32, 24]
    assert main(["--out", str(out), "--resume", "--max-steps", "3", "--no-progress"]) == 0
    assert read_meta(out)["step"] == 3
    assert main(["--out", str(out), "--resume", "--lr", "0.5", "--no-progress"]) == 2
    assert "--lr (0.0001 -> 0.5)" in capsys.readouterr().err
    assert main(["--out", str(out), "--resume", "--split", "test", "--no-progress"]) == 2
    assert "--split of" in capsys.readouterr().err
    assert main(["--out", str(out), "--resume", "--fxb", "99.5", "--no-progress"]) == 2
    assert "--fxb of" in capsys.readouterr().err
    # the same --data again on resume keeps the saved sources' options (not parse defaults)
    assert (
        main(
            [
                "--out",
                str(out),
                "--resume",
                "--data",
                str(data / "shards"),
                "--max-steps",
                "4",
                "--no-progress",
            ]
        )
        == 0
    )
    assert read_meta(out)["step"] == 4  # refused runs trained nothing


@pytest.mark.parametrize(
    "extra,message",
    [
        (["--preset", "tinny"], "unknown model preset 'tinny' (did you mean 'tiny'?)"),
        (["--cond", "left+rigth+raw"], "did you mean 'left+right+raw'?"),
        (["--crop", "320x240"], "--crop 320x240 is larger than the 64x48 images"),
        (["--norm", "minmaxx"], "--norm: unknown value 'minmaxx' (did you mean 'minmax'?)"),
        (["--hflip", "plain"], "--hflip plain breaks the left/right geometry"),
        (["--data", "MISSING"], "no_such_dir does not exist"),
        (["--data", "BROKEN"], "lacks required member(s) meta.json"),
    ],
)
def test_bad_arguments_name_the_problem(tmp_path, data, capsys, extra, message):
    args = [
        "--out",
        str(tmp_path / "run"),
        "--crop",
        "32x24",
        "--max-steps",
        "1",
        "--num-workers",
        "0",
        "--no-progress",
        "--preset",
        "tiny",
    ]
    data_dir = {"MISSING": str(tmp_path / "no_such_dir"), "BROKEN": str(data / "broken")}
    if extra[0] == "--data":
        args += ["--data", data_dir[extra[1]]]
    else:
        args += ["--data", str(data / "shards")] + extra
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err, err


def test_overfit_fast(tmp_path, data):
    """A few dozen steps on 4 frames: the loss must drop clearly (fast variant)."""
    cfg = tiny_cfg(
        tmp_path / "run",
        data / "folders",
        max_steps=40,
        optim__lr=2e-3,
        data__crop=(64, 48),
        data__batch_size=4,
        log_every=100,
    )
    L = train(cfg, progress=False)["losses"]
    assert np.mean(L[-5:]) < np.mean(L[:5]) / 3, L


@pytest.mark.slow
def test_overfit_beats_raw_disparity(tmp_path):
    """The tiny preset overfits 4 frames: loss falls >= 5x and the validation EPE on those frames
    beats the raw (SGBM) disparity's, even measured only where the raw map has values."""
    frames = make_frames(np.random.default_rng(0), 4, 64, 48)
    write_shards(tmp_path / "shards", frames, "train", per_shard=4)
    cfg = tiny_cfg(
        tmp_path / "run",
        tmp_path / "shards",
        max_steps=300,
        optim__lr=2e-3,
        data__crop=(64, 48),
        data__batch_size=4,
        data__val_split="train",
        val_every=300,
        log_every=100,
        diffusion__val_inference_steps=10,
    )
    s = train(cfg, progress=False)
    L = s["losses"]
    first, last = np.mean(L[:20]), np.mean(L[-20:])
    print("overfit loss", [round(float(np.mean(L[i : i + 20])), 5) for i in range(0, len(L), 20)])
    print("val", s["val"][-1])
    assert last < first / 5
    v = s["val"][-1]
    assert v["epe"] < v["raw_epe"] and v["epe"] < v["raw_epe_raw_valid"], v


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


def test_latent_variant_from_local_pretrained(tmp_path, data):
    from d3roma.checkpoint import load_codec

    pre = _tiny_pretrained(tmp_path / "sd")
    cfg = tiny_cfg(
        tmp_path / "run",
        data / "shards",
        model__pretrained_dir=str(pre),
        model__latent=True,
        cond="rgb+raw",
        val_every=2,
        data__val_split="val",
        diffusion__val_inference_steps=2,
    )
    s = train(cfg, progress=False)
    assert all(np.isfinite(s["losses"])) and np.isfinite(s["val"][0]["epe"])
    unet, _, cfg2 = load_run(tmp_path / "run")
    assert unet.config.in_channels == 4 * 3 and cfg2.model.latent
    codec = load_codec(tmp_path / "run")
    z = codec.encode_disp(torch.zeros(1, 1, 24, 32))
    assert z.shape == (1, 4, 12, 16)
    assert codec.decode(z, (24, 32)).shape == (1, 1, 24, 32)


def test_pixel_pretrained_widens_conv_in(tmp_path):
    from diffusers import UNet2DModel

    from d3roma.model import build_unet

    m = model_preset("tiny")
    small = UNet2DModel(
        in_channels=2,
        out_channels=1,
        block_out_channels=m.block_out_channels,
        down_block_types=m.down_block_types,
        up_block_types=m.up_block_types,
        layers_per_block=1,
        norm_num_groups=4,
    )
    small.save_pretrained(tmp_path / "pre" / "unet")
    m.pretrained_dir = str(tmp_path / "pre")
    wide = build_unet(m, "left+right+raw")  # 1 + 3 = 4 input channels, twice the original
    assert wide.conv_in.in_channels == 4 and wide.config.in_channels == 4
    # Marigold widening: the same image on every copy gives the original response
    x = torch.randn(1, 2, 8, 8)
    torch.testing.assert_close(
        wide.conv_in(x.repeat(1, 2, 1, 1)), small.conv_in(x), rtol=1e-4, atol=1e-5
    )


def test_start_prints_seconds_per_step_and_eta(tmp_path, data, capsys):
    args = [
        "--data",
        str(data / "shards"),
        "--out",
        str(tmp_path / "run"),
        "--preset",
        "tiny",
        "--crop",
        "32x24",
        "--batch-size",
        "2",
        "--num-workers",
        "0",
        "--max-steps",
        "4",
        "--val-every",
        "0",
        "--max-disp",
        "16",
        "--no-progress",
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if "s/step" in x)
    print(line)
    assert "mean of 2 step(s) after the first" in line and "ETA for --max-steps 4" in line
    assert float(line.split("d3roma-train: ")[1].split(" s/step")[0]) > 0
    assert "sized for a GPU" not in out
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["data"]["frame_size"] == [64, 48]  # the training scale, for eval / infer


def test_gpu_sized_preset_on_cpu_is_named_with_the_presets_that_fit(tmp_path, data, capsys):
    args = [
        "--data",
        str(data / "shards"),
        "--out",
        str(tmp_path / "run"),
        "--preset",
        "small",
        "--crop",
        "32x24",
        "--batch-size",
        "1",
        "--num-workers",
        "0",
        "--max-steps",
        "1",
        "--val-every",
        "0",
        "--max-disp",
        "16",
        "--no-progress",
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "preset 'small' is sized for a GPU and this run is on the CPU" in out, out
    assert "presets that fit a CPU: cpu, tiny" in out
    assert "s/step (the first step, warm-up included); ETA for --max-steps 1" in out


def test_time_budget_stops_and_exports_with_channels_last(tmp_path, data):
    cfg = tiny_cfg(
        tmp_path / "run",
        data / "shards",
        max_steps=10_000,
        time_budget=1e-6,
        channels_last=True,
        val_every=5000,
        data__val_split="val",
    )
    s = train(cfg, progress=False)
    assert s["step"] == 1 and s["val"] and s["val"][-1]["step"] == 1  # validated at the stop
    assert read_meta(tmp_path / "run")["step"] == 1  # final export at the step reached
    assert list_checkpoints(tmp_path / "run")


def test_timing_line_reads_like_the_wait():
    from d3roma.train import timing_line

    # d3roma-pixel on this CPU (44 s a step at batch 1) against the default 100,000 steps
    assert timing_line(44.4, 2, 3, 100_000).endswith(
        "ETA for --max-steps 100000: 51.4 days (99997 steps left)"
    )
    assert "ETA for --max-steps 4000: 59 min" in timing_line(0.9, 2, 3, 4000)
    assert "(the first step, warm-up included)" in timing_line(2.0, 0, 1, 1)


def test_checkpoint_pruning_keeps_exactly_keep_checkpoints(tmp_path, data):
    from d3roma.checkpoint import META
    from d3roma.train import prune_checkpoints

    for n in (3, 10, 2, 7, 1):  # numeric order, not name order of unpadded names
        (tmp_path / "r" / "checkpoints" / f"step-{n}").mkdir(parents=True)
        (tmp_path / "r" / "checkpoints" / f"step-{n}" / META).write_text("{}")
    assert prune_checkpoints(tmp_path / "r", 0) == []  # 0 keeps all
    gone = prune_checkpoints(tmp_path / "r", 2)
    assert sorted(p.name for p in gone) == ["step-1", "step-2", "step-3"]
    assert [p.name for p in list_checkpoints(tmp_path / "r")] == ["step-7", "step-10"]
    # in a run: a checkpoint every step, the newest two stay
    train(
        tiny_cfg(tmp_path / "run", data / "shards", max_steps=4, save_every=1, keep_checkpoints=2),
        progress=False,
    )
    assert [p.name for p in list_checkpoints(tmp_path / "run")] == [
        "step-00000003",
        "step-00000004",
    ]
    assert len(list((tmp_path / "run" / "checkpoints").iterdir())) == 2
