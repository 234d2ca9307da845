"""D3RoMaPipeline: samplers, reproducibility, any resolution, guidance path, input errors."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from diffusers import DDPMScheduler, UNet2DModel

from d3roma.guidance import StereoGuidanceConfig
from d3roma.pipeline import D3RoMaPipeline, make_scheduler, scheduler_names
from hiss_gen.errors import ConfigError


def tiny_unet(in_channels=4, seed=0):
    torch.manual_seed(seed)
    return UNet2DModel(
        in_channels=in_channels,
        out_channels=1,
        block_out_channels=(8, 16),
        down_block_types=("DownBlock2D",) * 2,
        up_block_types=("UpBlock2D",) * 2,
        layers_per_block=1,
        norm_num_groups=4,
        add_attention=False,
    ).eval()


def train_scheduler(pred="sample"):
    return DDPMScheduler(
        num_train_timesteps=128,
        beta_schedule="squaredcos_cap_v2",
        prediction_type=pred,
        clip_sample=True,
    )


def inputs(h=23, w=37, seed=0):
    rng = np.random.default_rng(seed)
    left = rng.integers(0, 256, (h, w), dtype=np.uint8)
    return left, np.roll(left, -5, axis=1), np.full((h, w), 5.0, np.float32)


@pytest.mark.parametrize("sampler", ["ddpm", "ddim"])
def test_samplers_reproduce_with_fixed_seed(sampler):
    pipe = D3RoMaPipeline(tiny_unet(), train_scheduler())
    L, R, raw = inputs()

    def run(seed, g="none"):
        return pipe(
            left=L,
            right=R,
            raw=raw,
            scheduler=sampler,  # noqa: E731
            num_inference_steps=3,
            guidance=g,
            generator=torch.Generator().manual_seed(seed),
        ).disparity

    a, b, c = run(0), run(0), run(1)
    assert a.shape == (1, 1, 23, 37)  # odd size: padded to the UNet multiple, cropped back
    assert torch.equal(a, b)
    assert not torch.equal(a, c)
    assert torch.equal(run(3, "stereo"), run(3, "stereo"))
    assert float(a.min()) >= 0 and float(a.max()) <= 128


@pytest.mark.parametrize("pred", ["sample", "epsilon", "v_prediction"])
@pytest.mark.parametrize("sampler", ["euler", "dpm++", "UniPCMultistepScheduler"])
def test_other_schedulers_and_prediction_types_run(pred, sampler):
    pipe = D3RoMaPipeline(tiny_unet(), train_scheduler(pred))
    L, R, raw = inputs(16, 24)
    out = pipe(
        left=L,
        right=R,
        raw=raw,
        scheduler=sampler,
        num_inference_steps=3,
        guidance="stereo",
        generator=torch.Generator().manual_seed(0),
    )
    assert torch.isfinite(out.disparity).all()


def test_samples_give_mean_and_variance():
    pipe = D3RoMaPipeline(tiny_unet(), train_scheduler())
    L, R, raw = inputs(16, 24)
    out = pipe(
        left=L,
        right=R,
        raw=raw,
        num_samples=3,
        num_inference_steps=2,
        generator=torch.Generator().manual_seed(0),
    )
    assert out.samples.shape == (3, 1, 1, 16, 24)
    assert torch.allclose(out.disparity, out.samples.mean(0))
    assert torch.allclose(out.variance, out.samples.var(0, unbiased=False))
    assert float(out.variance.max()) > 0


def textured_pair(h=32, w=64, disp=6):
    rng = np.random.default_rng(0)
    t = torch.tensor(rng.random((1, 1, h, w + 40)))
    t = F.avg_pool2d(F.pad(t, (1, 1, 1, 1), mode="replicate"), 3, 1)
    return t[..., 10 : 10 + w].float(), t[..., 10 + disp : 10 + disp + w].float()


@pytest.mark.parametrize("form", ["score", "x0"])
def test_guided_sampling_with_zero_learned_score_corrects_disparity(form):
    """A UNet whose epsilon output is 0 (zero learned score) and deterministic DDIM keep the
    initial x0 exactly; stereo guidance must pull it toward the true 6 px shift."""
    unet = tiny_unet()
    torch.nn.init.zeros_(unet.conv_out.weight)
    torch.nn.init.zeros_(unet.conv_out.bias)
    pipe = D3RoMaPipeline(unet, train_scheduler("epsilon"))
    left, right = textured_pair()
    h, w = left.shape[-2:]
    sch = make_scheduler("ddim", pipe.scheduler.config)
    sch.set_timesteps(10)
    x_wrong = torch.full((1, 1, h, w), 4.0 / 128 * 2 - 1)  # 4 px, fixed normalisation
    lat = sch.alphas_cumprod[int(sch.timesteps[0])].sqrt() * x_wrong
    kw = dict(
        left=left,
        right=right,
        raw=torch.full((1, 1, h, w), 4.0),
        scheduler="ddim",
        latents=lat,
        num_inference_steps=10,
    )
    epe = lambda o: float((o.disparity - 6.0)[..., 12:].abs().mean())  # noqa: E731
    plain = pipe(**kw)
    guided = pipe(**kw, guidance="stereo", guidance_config=StereoGuidanceConfig(form=form))
    assert epe(plain) == pytest.approx(2.0, abs=1e-3)
    assert epe(guided) < 0.85 * epe(plain)


def test_raw_guidance_pulls_toward_raw():
    unet = tiny_unet()
    torch.nn.init.zeros_(unet.conv_out.weight)
    torch.nn.init.zeros_(unet.conv_out.bias)
    pipe = D3RoMaPipeline(unet, train_scheduler("epsilon"))
    L, R, _ = inputs(16, 24)
    raw = np.full((16, 24), 40.0, np.float32)
    sch = make_scheduler("ddim", pipe.scheduler.config)
    sch.set_timesteps(10)
    lat = sch.alphas_cumprod[int(sch.timesteps[0])].sqrt() * torch.full(
        (1, 1, 16, 24), -0.5
    )  # 32 px
    kw = dict(left=L, right=R, raw=raw, scheduler="ddim", latents=lat, num_inference_steps=10)
    assert (
        float(pipe(**kw, guidance="raw").disparity.mean())
        > float(pipe(**kw).disparity.mean()) + 0.5
    )


def test_check_inputs_errors_name_parameter_and_allowed_values():
    pipe = D3RoMaPipeline(tiny_unet(), train_scheduler())
    L, R, raw = inputs(16, 24)
    with pytest.raises(ConfigError, match="raw: required by conditioning mode"):
        pipe(left=L, right=R)
    with pytest.raises(ConfigError, match=r"sizes differ.*right 16x20"):
        pipe(left=L, right=R[:, :20], raw=raw)
    with pytest.raises(ConfigError, match=r"num_inference_steps: must be an integer in \[1, 128\]"):
        pipe(left=L, right=R, raw=raw, num_inference_steps=0)
    with pytest.raises(
        ConfigError,
        match=r"guidance: unknown 'stero' \(did you mean 'stereo'\?\); allowed: none, stereo, raw",
    ):
        pipe(left=L, right=R, raw=raw, guidance="stero")
    with pytest.raises(ConfigError, match=r"scheduler: unknown sampler 'ddimm'.*allowed: .*ddim"):
        pipe(left=L, right=R, raw=raw, scheduler="ddimm")
    with pytest.raises(ConfigError, match="num_samples"):
        pipe(left=L, right=R, raw=raw, num_samples=0)
    with pytest.raises(ConfigError, match="16-bit"):
        pipe(left=L.astype(np.uint16), right=R, raw=raw)


def test_scheduler_names_cover_ddpm_ddim():
    names = scheduler_names()
    assert "DDPMScheduler" in names and "DDIMScheduler" in names
    assert type(make_scheduler("ddim", train_scheduler().config)).__name__ == "DDIMScheduler"
    sch = make_scheduler("ddpm", train_scheduler().config, timestep_spacing="trailing")
    sch.set_timesteps(10)
    assert int(sch.timesteps[0]) == 127
