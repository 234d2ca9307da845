"""Training-side diffusion maths: targets, x0 recovery, noise, masked loss, scheduler."""

import pytest
import torch

from d3roma.config import DiffusionConfig
from d3roma.diffusion import (make_scheduler, masked_loss, predict_x0, pyramid_noise,
                              training_target)


@pytest.mark.parametrize("pred", ["sample", "epsilon", "v_prediction"])
def test_target_inverts_to_x0(pred):
    sch = make_scheduler(DiffusionConfig(prediction_type=pred))
    g = torch.Generator().manual_seed(0)
    x0 = torch.rand(3, 1, 8, 8, generator=g) * 2 - 1
    eps = torch.randn(x0.shape, generator=g)
    t = torch.tensor([0, 60, 127])
    x_t = sch.add_noise(x0, eps, t)
    torch.testing.assert_close(predict_x0(sch, training_target(sch, x0, eps, t), x_t, t), x0,
                               rtol=1e-4, atol=1e-3)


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
