"""Training-side diffusion: the DDPM scheduler from a :class:`DiffusionConfig`, noise (Gaussian or
multi-resolution pyramid), targets for the three prediction types, the masked loss and the EPE.
Sampling (training-time validation included) is ``d3roma.pipeline.D3RoMaPipeline``.

Tensors are ``(B, C, H, W)`` float32 in network space ([-1, 1] for x0). All randomness comes from
an explicit ``torch.Generator``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from d3roma.config import DiffusionConfig


def make_scheduler(cfg: DiffusionConfig, *, latent: bool = False):
    """``diffusers.DDPMScheduler`` with the config's betas, T and prediction type. ``latent``:
    no x0 clipping (VAE latents are not confined to [-1, 1]; the decoded disparity is clipped)."""
    from diffusers import DDPMScheduler

    return DDPMScheduler(
        num_train_timesteps=cfg.num_train_timesteps,
        beta_schedule=cfg.beta_schedule,
        beta_start=cfg.beta_start,
        beta_end=cfg.beta_end,
        prediction_type=cfg.prediction_type,
        clip_sample=cfg.clip_sample and not latent,
        clip_sample_range=cfg.clip_sample_range,
    )


def _levels(h: int, w: int) -> list[tuple[int, int]]:
    """Grid sizes of the pyramid: full resolution, then H/2^i x W/2^i while both are >= 1
    (at most 10 levels)."""
    out = [(h, w)]
    for i in range(1, 10):
        hh, ww = h >> i, w >> i
        if hh < 1 or ww < 1:
            break
        out.append((hh, ww))
    return out


def pyramid_noise(shape, generator=None, *, discount: float = 0.9, device="cpu"):
    """Multi-resolution noise (Marigold / Ke et al. 2023, the paper's appendix): the sum of
    Gaussian noise drawn at H/2^i x W/2^i (i = 0, 1, ...; full resolution first), upsampled
    bilinearly and weighted ``discount**i``, rescaled to unit variance per sample.
    ``(B, C, H, W)``.

    How much of the variance each level carries is :func:`pyramid_level_shares`: with the
    default ``discount=0.9`` on a 64x64 image the levels at 1/2, 1/4 and 1/8 resolution and
    coarser carry 62%, 50% and 38% of it (bilinear upsampling keeps 40-90% of a level's unit
    variance), and the power spectrum has about that share below Nyquist/2, /4 and /8 (white
    noise: 25%, 6%, 1.6%)."""
    b, c, h, w = shape
    noise = torch.randn(shape, generator=generator, device=device)
    for i, (hh, ww) in enumerate(_levels(h, w)[1:], start=1):
        n = torch.randn((b, c, hh, ww), generator=generator, device=device)
        noise = noise + F.interpolate(n, size=(h, w), mode="bilinear", align_corners=False) * (
            discount**i
        )
    return noise / noise.std(dim=(1, 2, 3), keepdim=True).clamp(min=1e-6)


def pyramid_level_shares(h: int, w: int, discount: float = 0.9) -> list[float]:
    """Expected share of the variance of :func:`pyramid_noise` (before the final rescale) that
    each level carries, full resolution first (sums to 1). Exact: level ``i`` contributes
    ``discount**(2 i)`` times the mean variance of bilinearly upsampled unit noise, which is the
    product of the mean squared interpolation weights along each axis."""

    def axis_var(n_small: int, n: int) -> float:
        if n_small == n:
            return 1.0
        eye = torch.eye(n_small, dtype=torch.float64)[:, None, :]  # (n_small, 1, n_small)
        m = F.interpolate(eye, size=n, mode="linear", align_corners=False)[:, 0, :]
        return float(m.square().sum(0).mean())  # sum over sources, mean over outputs

    var = [
        discount ** (2 * i) * axis_var(hh, h) * axis_var(ww, w)
        for i, (hh, ww) in enumerate(_levels(h, w))
    ]
    total = sum(var)
    return [v / total for v in var]


def sample_noise(shape, cfg: DiffusionConfig, generator=None, device="cpu"):
    """Noise of ``shape`` per ``cfg.noise`` (``gaussian`` | ``pyramid``)."""
    if cfg.noise == "pyramid":
        return pyramid_noise(shape, generator, discount=cfg.pyramid_discount, device=device)
    return torch.randn(shape, generator=generator, device=device)


def training_target(scheduler, x0, noise, t):
    """What the network regresses: x0 (``sample``), the noise (``epsilon``) or
    ``v = sqrt(abar) eps - sqrt(1-abar) x0`` (``v_prediction``)."""
    kind = scheduler.config.prediction_type
    if kind == "sample":
        return x0
    if kind == "epsilon":
        return noise
    if kind == "v_prediction":
        return scheduler.get_velocity(x0, noise, t)
    raise ValueError(f"unknown prediction_type {kind!r}")


def predict_x0(scheduler, model_out, x_t, t):
    """x0 estimate from a network output at timesteps ``t`` (int or ``(B,)``)."""
    kind = scheduler.config.prediction_type
    if kind == "sample":
        return model_out
    ac = scheduler.alphas_cumprod.to(x_t.device, x_t.dtype)
    tt = torch.as_tensor(t, device=x_t.device).long().reshape(-1)
    a = ac[tt].reshape(-1, 1, 1, 1)
    if kind == "epsilon":
        return (x_t - (1 - a).sqrt() * model_out) / a.sqrt()
    return a.sqrt() * x_t - (1 - a).sqrt() * model_out  # v_prediction


def masked_loss(pred, target, mask=None, kind: str = "mse"):
    """Mean ``(pred-target)^2`` (``mse``) or ``|pred-target|`` (``l1``) over ``mask`` pixels
    (bool ``(B, 1|C, H, W)``, broadcast over channels); all pixels when ``mask`` is None. Returns
    a 0-d tensor (0 if the mask is empty, still differentiable)."""
    err = (pred - target).float()
    err = err.abs() if kind == "l1" else err.square()
    if mask is None:
        return err.mean()
    m = mask.to(err.dtype).expand_as(err)
    return (err * m).sum() / m.sum().clamp(min=1.0)


def sample_timesteps(batch: int, num_train_timesteps: int, generator=None, device="cpu"):
    """Uniform integer timesteps in ``[0, T)``, ``(B,)`` long."""
    return torch.randint(0, num_train_timesteps, (batch,), generator=generator, device=device)


def endpoint_error(pred_px, gt_px, valid):
    """Mean absolute disparity error (px) over ``valid`` pixels, per image: ``(B,)``. Images with
    no valid pixel give NaN."""
    v = valid.float()
    err = (pred_px - gt_px).abs() * v
    n = v.flatten(1).sum(1)
    return err.flatten(1).sum(1) / n.where(n > 0, torch.tensor(math.nan, device=n.device))
