"""What the network's diffusion variable is, relative to the raw sensor disparity
(``DiffusionConfig.target``; issue 14 part 8).

- ``direct`` (the paper): the diffusion variable is the normalised GT disparity ``x0``.
- ``residual``: the diffusion variable is the correction ``y = x0 - base`` to the normalised raw
  disparity ``base``; the sampler adds ``base`` back. A zero correction keeps the raw value, so
  where the sensor is right the model has nothing to learn.
- ``blend``: the UNet has a second output channel, a confidence logit ``l``; the x0 prediction
  is ``c * base + (1 - c) * p`` with ``c = sigmoid(l)`` on raw-valid pixels (0 on holes) and
  ``p`` the first channel. Needs ``prediction_type = sample`` (the blend is defined on x0).

``base`` is the raw disparity in network space with its holes filled by the mean of the image's
valid raw values (0, mid-range, if it has none): a hole has no raw value to keep, and the mean
keeps the correction there within the [-1, 1] that x0 clipping allows. With the ``residual``
target corrections are clipped like x0 ([-1, 1], i.e. up to ``max_disp / 2`` px under ``fixed``
normalisation).

All tensors ``(B, 1, H, W)`` float in network space unless stated; ``raw_valid`` bool.
"""

from __future__ import annotations

import torch

TARGETS = ("direct", "residual", "blend")


def out_channels(target: str) -> int:
    """UNet output channels of a pixel-space model: 2 for ``blend`` (x0 + confidence logit)."""
    return 2 if target == "blend" else 1


def needs_base(target: str) -> bool:
    """Whether the formulation uses the raw disparity (all but ``direct``)."""
    return target != "direct"


def fill_holes(x: torch.Tensor, valid: torch.Tensor, empty: float = 0.0) -> torch.Tensor:
    """``x`` with the pixels where ``valid`` is False replaced by the mean of the valid ones, per
    image (``empty`` for an image with none). Works in any affine unit (px or network space).
    x : (B, 1, H, W) float; valid : (B, 1, H, W) bool. Returns (B, 1, H, W)."""
    v = valid.to(x.dtype)
    n = v.flatten(1).sum(1)
    mean = (x * v).flatten(1).sum(1) / n.clamp(min=1.0)
    mean = torch.where(n > 0, mean, torch.full_like(mean, empty)).reshape(-1, 1, 1, 1)
    return torch.where(valid, x, mean.expand_as(x))


def raw_base(raw_n: torch.Tensor, raw_valid: torch.Tensor) -> torch.Tensor:
    """The normalised raw disparity with holes filled (see the module docstring), in [-1, 1]."""
    return fill_holes(raw_n, raw_valid.bool()).clamp(-1.0, 1.0)


def compose(
    out: torch.Tensor, base: torch.Tensor | None, raw_valid: torch.Tensor | None, target: str
) -> torch.Tensor:
    """The network output in the diffusion variable's terms: ``blend`` turns the 2-channel output
    into ``c * base + (1 - c) * p`` (B, 1, H, W); other targets pass ``out`` through."""
    if target != "blend":
        return out
    c = torch.sigmoid(out[:, 1:2].float()) * raw_valid.to(torch.float32)
    return (c * base + (1.0 - c) * out[:, :1].float()).to(out.dtype)


def confidence(out: torch.Tensor, raw_valid: torch.Tensor) -> torch.Tensor:
    """``blend``: the weight ``c`` of the raw value per pixel, (B, 1, H, W) in [0, 1]."""
    return torch.sigmoid(out[:, 1:2].float()) * raw_valid.to(torch.float32)


def to_diffusion(x0: torch.Tensor, base: torch.Tensor | None, target: str) -> torch.Tensor:
    """Normalised disparity -> the diffusion variable (``x0 - base`` for ``residual``)."""
    return x0 - base if target == "residual" else x0
