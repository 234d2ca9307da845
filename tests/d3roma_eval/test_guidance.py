"""Stereo-geometry guidance (paper eqs. 9-10): gradients and behaviour on a known stereo pair."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from d3roma.guidance import (
    RawGuidanceConfig,
    StereoGuidanceConfig,
    raw_disparity_guidance,
    smoothness_map,
    ssim_loss_map,
    ssim_map,
    stereo_guidance,
    stereo_loss,
    warp_right_to_left,
)


def textured_pair(h=48, w=96, disp=6, seed=0):
    """Left/right (1, 1, H, W) float32 in [0, 1] with right(u - disp, v) == left(u, v)."""
    rng = np.random.default_rng(seed)
    t = torch.tensor(rng.random((1, 1, h, w + 40)))
    t = F.avg_pool2d(F.pad(t, (1, 1, 1, 1), mode="replicate"), 3, 1)  # dot-like, 2-3 px blobs
    off = 10
    return t[..., off : off + w].float(), t[..., off + disp : off + disp + w].float()


def test_warp_convention_right_camera_at_plus_x():
    left, right = textured_pair(disp=6)
    d = torch.full((1, 1, *left.shape[-2:]), 6.0)
    warped, inside = warp_right_to_left(right, d)
    # right(u - 6) == left(u) wherever u - 6 is inside the right image
    assert torch.allclose(warped[..., 6:], left[..., 6:], atol=1e-6)
    assert inside[..., :6].sum() == 0 and inside[..., 6:].min() == 1


def test_ssim_of_identical_images_is_one():
    x = torch.rand(1, 1, 10, 12, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(ssim_map(x, x), torch.ones_like(x), atol=1e-6)
    assert float(ssim_map(x, 1 - x).mean()) < 0.5


@pytest.mark.parametrize("window", [3, 5])
def test_ssim_term_gradient_matches_finite_differences(window):
    g = torch.Generator().manual_seed(1)
    L = torch.rand(1, 1, 8, 12, dtype=torch.float64, generator=g)
    R = torch.rand(1, 1, 8, 12, dtype=torch.float64, generator=g)
    # non-integer disparities: bilinear sampling is smooth between pixel centres
    d = (torch.rand(1, 1, 8, 12, dtype=torch.float64, generator=g) * 3 + 1.3).requires_grad_()
    assert torch.autograd.gradcheck(
        lambda d: ssim_loss_map(L, R, d, window).sum(), (d,), eps=1e-6, atol=1e-5, fast_mode=True
    )


def test_smoothness_term_gradient_matches_finite_differences():
    g = torch.Generator().manual_seed(2)
    L = torch.rand(1, 1, 6, 9, dtype=torch.float64, generator=g)
    d = (torch.rand(1, 1, 6, 9, dtype=torch.float64, generator=g) * 10).requires_grad_()
    assert torch.autograd.gradcheck(
        lambda d: smoothness_map(d, L).sum(), (d,), eps=1e-6, atol=1e-5, fast_mode=True
    )
    # value: |d_u x| exp(-|d_u I|) at one pixel, by hand
    m = smoothness_map(d.detach(), L)
    d = d.detach()
    want = abs(float(d[0, 0, 2, 4] - d[0, 0, 2, 3])) * np.exp(
        -abs(float(L[0, 0, 2, 4] - L[0, 0, 2, 3]))
    )
    assert float(m[0, 0, 2, 3]) == pytest.approx(want, rel=1e-12)


def test_pyramid_loss_and_guidance_gradient_match_finite_differences():
    g = torch.Generator().manual_seed(3)
    L = torch.rand(1, 1, 12, 16, dtype=torch.float64, generator=g)
    R = torch.rand(1, 1, 12, 16, dtype=torch.float64, generator=g)
    d = (torch.rand(1, 1, 12, 16, dtype=torch.float64, generator=g) * 3 + 1.2).requires_grad_()
    assert torch.autograd.gradcheck(
        lambda d: stereo_loss(L, R, d, levels=3, gamma=0.1),
        (d,),
        eps=1e-6,
        atol=1e-5,
        fast_mode=True,
    )
    # stereo_guidance is -s * H * W * dL/dd; check one entry against a central difference
    cfg = StereoGuidanceConfig(scale=2.0, gamma=0.1, levels=3)
    step = stereo_guidance(L, R, d.detach(), cfg)
    e = torch.zeros_like(d)
    e[0, 0, 5, 7] = 1e-6
    with torch.no_grad():
        fd = (stereo_loss(L, R, d + e, 3, 0.1) - stereo_loss(L, R, d - e, 3, 0.1)) / 2e-6
    assert float(step[0, 0, 5, 7]) == pytest.approx(-2.0 * 12 * 16 * float(fd), rel=1e-5)


def test_guidance_alone_moves_wrong_constant_disparity_toward_true_shift():
    left, right = textured_pair(disp=6)
    cfg = StereoGuidanceConfig()  # paper defaults: s = 1
    d = torch.full((1, 1, *left.shape[-2:]), 4.0)  # 2 px wrong everywhere
    epe = lambda d: float((d - 6.0)[..., 12:].abs().mean())  # noqa: E731 (skip the occluded border)
    before = epe(d)
    for _ in range(20):
        d = d + stereo_guidance(left, right, d, cfg)
    after = epe(d)
    assert before == pytest.approx(2.0)
    assert after < 0.75 * before, (before, after)
    assert abs(float(d[..., 12:].mean()) - 6.0) < 1.5  # the mean moved toward the true shift


def test_raw_guidance_is_sign_toward_raw_and_masked():
    raw = torch.tensor([[[[0.0, 5.0, 5.0]]]])
    d = torch.tensor([[[[3.0, 3.0, 7.0]]]])
    out = raw_disparity_guidance(raw, d, RawGuidanceConfig(alpha=0.5))
    assert out.flatten().tolist() == [0.0, 0.5, -0.5]
