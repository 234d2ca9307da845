"""Training-side diffusion maths: targets, x0 recovery, noise, masked loss, scheduler."""

import pytest
import torch

from d3roma.config import DiffusionConfig
from d3roma.diffusion import make_scheduler, masked_loss, predict_x0, pyramid_noise, training_target


@pytest.mark.parametrize("pred", ["sample", "epsilon", "v_prediction"])
def test_target_inverts_to_x0(pred):
    sch = make_scheduler(DiffusionConfig(prediction_type=pred))
    g = torch.Generator().manual_seed(0)
    x0 = torch.rand(3, 1, 8, 8, generator=g) * 2 - 1
    eps = torch.randn(x0.shape, generator=g)
    t = torch.tensor([0, 60, 127])
    x_t = sch.add_noise(x0, eps, t)
    torch.testing.assert_close(
        predict_x0(sch, training_target(sch, x0, eps, t), x_t, t), x0, rtol=1e-4, atol=1e-3
    )


def test_cosine_schedule_with_128_steps():
    sch = make_scheduler(DiffusionConfig())
    assert sch.config.num_train_timesteps == 128 and len(sch.betas) == 128
    ac = sch.alphas_cumprod
    assert ac[0] > 0.999 and ac[-1] < 1e-3 and (ac[1:] < ac[:-1]).all()


def test_pyramid_noise_is_unit_variance_and_correlated():
    g = torch.Generator().manual_seed(0)
    n = pyramid_noise((4, 1, 64, 64), g)
    assert abs(float(n.std()) - 1) < 0.02
    corr = lambda x: float((x[..., 1:] * x[..., :-1]).mean() / x.var())  # noqa: E731
    assert corr(n) > 0.3 > abs(corr(torch.randn(4, 1, 64, 64, generator=g)))


def test_masked_loss_ignores_invalid_pixels():
    pred, target = torch.zeros(1, 1, 2, 2), torch.tensor([[[[1.0, 3.0], [100.0, -2.0]]]])
    mask = torch.tensor([[[[True, True], [False, True]]]])
    assert masked_loss(pred, target, mask, "mse").item() == pytest.approx((1 + 9 + 4) / 3)
    assert masked_loss(pred, target, mask, "l1").item() == pytest.approx(2.0)
    assert masked_loss(pred, target, torch.zeros_like(mask)).item() == 0.0


def test_pyramid_noise_is_the_default():
    assert DiffusionConfig().noise == "pyramid"


def test_pyramid_noise_spectrum_carries_the_stated_coarse_shares():
    """The docstring's figures: at 64x64 (discount 0.9) the levels at 1/2, 1/4, 1/8 resolution
    and coarser carry 62%, 50%, 38% of the variance, and the measured power spectrum of the
    noise has about that share (not less, at most 12 points more: bilinear leakage and the
    full-resolution level's own low frequencies) below Nyquist/2, /4, /8."""
    from d3roma.diffusion import pyramid_level_shares

    shares = pyramid_level_shares(64, 64)
    assert sum(shares) == pytest.approx(1.0)
    coarse = [sum(shares[k:]) for k in (1, 2, 3)]
    assert coarse == pytest.approx([0.62, 0.50, 0.38], abs=0.01)
    g = torch.Generator().manual_seed(0)
    f = torch.fft.fftfreq(64).abs()

    def band_shares(x):
        p = torch.fft.fft2(x).abs().square()
        return [
            float((p * ((f[:, None] < 0.5 / 2**k) & (f[None, :] < 0.5 / 2**k))).sum() / p.sum())
            for k in (1, 2, 3)
        ]

    pyr = band_shares(pyramid_noise((256, 1, 64, 64), g))
    white = band_shares(torch.randn(256, 1, 64, 64, generator=g))
    for k, (p, c, wn) in enumerate(zip(pyr, coarse, white), start=1):
        assert c - 0.01 <= p <= c + 0.12, (k, p, c)
        area = float((f < 0.5 / 2**k).float().mean()) ** 2
        assert wn == pytest.approx(area, rel=0.1)  # white noise: the band's area
        assert p > 2.5 * wn
