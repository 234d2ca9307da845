"""Stereo-geometry guidance for disparity diffusion (D3RoMa, Sec. 3.3, eqs. 9-10; appendix B, E).

The paper perturbs the learned score with the gradient of a stereo-matching loss::

    grad log p(x_t | y) = -s_theta(x_t, t, y) / sqrt(1 - abar_t) + s * grad L_sm(I_l, I_r, x_t)   (9)
    L_sm = sum_k L_ssim^(k)(I_l, I_r, x) + gamma * L_smooth(I_l, x)                               (10)
    L_ssim = SSIM(I_l, I~_l),  I~_l(u, v) = I_r<u + x, v>,  L_smooth = |d_u x| exp(-|d_u I_l|)

How this module reads it (the paper leaves these open; each choice is stated once, here):

- Sign convention. Disparity is positive, ``d = fx * b / z``, and the right IR camera sits at
  +x, so the left pixel (u, v) is seen by the right camera at (u - d, v): ``I~_l(u, v) =
  I_r<u - d, v>``. (The paper's ``u + x_t`` is the same warp under a negative-disparity sign
  convention.) Warping is bilinear ``grid_sample`` with ``align_corners=True`` (pixel centres at
  integer coordinates); samples that fall outside the right image are masked out of the loss.
- Loss, not similarity. ``L_ssim`` is the usual photometric loss ``clamp((1 - SSIM) / 2, 0, 1)``
  (Godard et al.), so that lower is better for both terms of eq. 10; the guidance *descends*
  ``L_sm``, i.e. ``log p(I_r | I_l, x) = -L_sm`` up to the strength ``s``.
- Pyramid. Level k is the area-downsampled pair at ``(H >> k, W >> k)`` with the disparity
  area-downsampled and scaled by ``W_k / W`` (pixels at that level); gradients chain back to the
  full-resolution disparity through autograd. The paper gives no level count; default 3
  (1, 1/2, 1/4). SSIM uses a ``window x window`` box filter (per level configurable, default 3).
- Smoothness is applied once, at full resolution, on disparity in pixels, with the image
  gradient averaged over channels.
- Normalisation and units. ``L_sm`` is a sum of per-level means; :func:`stereo_guidance`
  returns ``H * W * dL_sm/dd`` with ``d`` in **pixels**, i.e. each full-resolution pixel's
  gradient of its own local loss. This makes ``s`` independent of image size and of how the
  sampler normalises disparity; the pipeline maps the pixel-unit step into its normalised space
  with the normalisation's slope (see ``d3roma.pipeline``). With this scaling ``s = 1`` (the
  paper's setting) is about one Newton step for a photometric loss of unit curvature.

The alternative guidance of appendix E, ``alpha * w(u, v) * sign(x~_0 - x)`` with the raw
(sensor) disparity ``x~_0`` and ``w = (x~_0 > 0)``, is :func:`raw_disparity_guidance`.

All tensors are ``torch`` (B, C, H, W); images are float in [0, 1]; disparity in pixels.
"""

from __future__ import annotations

import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import torch
import torch.nn.functional as F

from hiss_gen.options import bounded, check_fields

#: SSIM stabilisers for images in [0, 1] (Wang et al. 2004: K1 = 0.01, K2 = 0.03, L = 1).
SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2


# --------------------------------------------------------------------------- building blocks
def warp_right_to_left(
    right: torch.Tensor, disp: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Sample the right image at ``(u - d, v)`` for every left pixel (u, v).

    right : (B, C, H, W) float image.
    disp  : (B, 1, H, W) float disparity in pixels (positive; right camera at +x).
    Returns ``(warped, inside)``: warped (B, C, H, W), the right image seen from the left view;
    inside (B, 1, H, W) float {0, 1}, 1 where ``0 <= u - d <= W - 1`` (no gradient).
    """
    b, _, h, w = right.shape
    u = torch.arange(w, dtype=disp.dtype, device=disp.device).view(1, 1, 1, w)
    v = torch.arange(h, dtype=disp.dtype, device=disp.device).view(1, 1, h, 1)
    us = u - disp  # (B, 1, H, W)
    # align_corners=True: -1 and +1 are the centres of the first and last pixels.
    gx = 2.0 * us / max(w - 1, 1) - 1.0
    gy = (2.0 * v / max(h - 1, 1) - 1.0).expand_as(gx)
    grid = torch.stack([gx[:, 0], gy[:, 0]], dim=-1)  # (B, H, W, 2)
    warped = F.grid_sample(
        right, grid.to(right.dtype), mode="bilinear", padding_mode="border", align_corners=True
    )
    inside = ((us >= 0) & (us <= w - 1)).to(right.dtype).detach()
    return warped, inside


def ssim_map(x: torch.Tensor, y: torch.Tensor, window: int = 3) -> torch.Tensor:
    """Per-pixel SSIM of two images with a ``window x window`` box filter (reflect-padded).

    x, y : (B, C, H, W) float in [0, 1]. Returns (B, C, H, W) SSIM in [-1, 1].
    """
    if window < 1 or window % 2 == 0:
        raise ValueError(f"window: SSIM window must be an odd integer >= 1, got {window!r}")
    p = window // 2
    if p:
        # reflect padding needs p < size; fall back to replicate on tiny pyramid levels
        mode = "reflect" if min(x.shape[-2:]) > p else "replicate"
        x = F.pad(x, (p, p, p, p), mode=mode)
        y = F.pad(y, (p, p, p, p), mode=mode)
    pool = lambda t: F.avg_pool2d(t, window, stride=1)  # noqa: E731
    mu_x, mu_y = pool(x), pool(y)
    sxx = pool(x * x) - mu_x**2
    syy = pool(y * y) - mu_y**2
    sxy = pool(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * sxy + SSIM_C2)
    den = (mu_x**2 + mu_y**2 + SSIM_C1) * (sxx + syy + SSIM_C2)
    return num / den


def ssim_loss_map(
    left: torch.Tensor, right: torch.Tensor, disp: torch.Tensor, window: int = 3
) -> torch.Tensor:
    """Per-pixel photometric loss ``clamp((1 - SSIM(I_l, I_r<u - d, v>)) / 2, 0, 1)``.

    left, right : (B, C, H, W) in [0, 1]; disp : (B, 1, H, W) pixels.
    Returns (B, 1, H, W): channel-mean loss, zero where the warp leaves the right image.
    """
    warped, inside = warp_right_to_left(right, disp)
    loss = torch.clamp((1.0 - ssim_map(left, warped, window)) / 2.0, 0.0, 1.0)
    return loss.mean(dim=1, keepdim=True) * inside


def smoothness_map(disp: torch.Tensor, left: torch.Tensor) -> torch.Tensor:
    """Edge-aware smoothness ``|d_u x| * exp(-|d_u I_l|)`` per pixel (forward differences in u).

    disp : (B, 1, H, W) pixels; left : (B, C, H, W) in [0, 1]. Returns (B, 1, H, W - 1).
    """
    dx = (disp[..., 1:] - disp[..., :-1]).abs()
    di = (left[..., 1:] - left[..., :-1]).abs().mean(dim=1, keepdim=True)
    return dx * torch.exp(-di)


def _downsample(t: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    return t if tuple(t.shape[-2:]) == size else F.interpolate(t, size=size, mode="area")


def _odd_windows(v) -> None:
    """ValueError unless ``v`` is an odd SSIM window 1-63, or a sequence of them."""
    items = (v,) if isinstance(v, int) else tuple(v) if isinstance(v, (tuple, list)) else (v,)
    for w in items:
        if isinstance(w, bool) or not isinstance(w, int) or w < 1 or w > 63 or w % 2 == 0:
            raise ValueError(
                f"SSIM window must be an odd whole number 1-63 (3, 5, 7, ...), got {w!r}"
            )


# --------------------------------------------------------------------------- eq. 10
GuideAt = Literal["x0", "xt"]
GuidanceForm = Literal["score", "x0"]
GUIDE_AT = typing.get_args(GuideAt)
GUIDANCE_FORMS = typing.get_args(GuidanceForm)


@dataclass(frozen=True)
class StereoGuidanceConfig:
    """Settings of the stereo-geometry guidance (eqs. 9-10)."""

    scale: float = bounded(1.0, ge=0, le=1e6)
    """s in eq. 9: strength of the geometric gradient (paper: 1)."""
    gamma: float = bounded(0.1, ge=0, le=1e6)
    """gamma in eq. 10: weight of the edge-aware smoothness term (the paper gives no value)."""
    levels: int = bounded(3, ge=1, le=8)
    """number of pyramid levels k (1 = full resolution only)."""
    window: int | Sequence[int] = bounded(
        3, ge=1, le=63, check=lambda v: _odd_windows(v), metavar="ODD"
    )
    """SSIM box window, one odd size for all levels or one per level."""
    guide_at: GuideAt = "x0"
    """where L_sm is evaluated: "x0" = the current clean-disparity estimate (Tweedie's
    x0-prediction of the network at this step), "xt" = the noisy sample itself, literally as in
    eq. 9 (only meaningful late in sampling)."""
    form: GuidanceForm = bounded("score", flag="--guidance-form", dest="guidance_form")
    """how the gradient enters the sampler: "score" = eq. 9 (added to the score, i.e. classifier
    guidance, eps <- eps - sqrt(1 - abar) * g); "x0" = added directly to the x0-prediction."""

    def __post_init__(self):
        check_fields(self)  # the same bounds as the command line's, for API callers

    def windows(self) -> tuple[int, ...]:
        if isinstance(self.window, int):
            return (self.window,) * self.levels
        w = tuple(int(v) for v in self.window)
        if len(w) != self.levels:
            raise ValueError(f"window: need one SSIM window per level ({self.levels}), got {w}")
        return w


def stereo_loss(
    left: torch.Tensor,
    right: torch.Tensor,
    disp: torch.Tensor,
    levels: int = 3,
    gamma: float = 0.1,
    window: int | Sequence[int] = 3,
    reduce: bool = True,
) -> torch.Tensor:
    """L_sm of eq. 10: sum over pyramid levels of the mean SSIM loss + gamma * mean smoothness.

    left, right : (B, C, H, W) float in [0, 1]; disp : (B, 1, H, W) disparity in pixels.
    Means are over all pixels of a level (out-of-view pixels contribute 0), so the per-pixel
    scale of every level is the same. Returns a scalar (``reduce``) or (B,) per image.
    """
    if levels < 1:
        raise ValueError(f"levels: need >= 1 pyramid level, got {levels!r}")
    wins = StereoGuidanceConfig(levels=levels, window=window).windows()
    h, w = disp.shape[-2:]
    total = disp.new_zeros(disp.shape[0])
    for k in range(levels):
        size = (max(h >> k, 1), max(w >> k, 1))
        lk, rk = _downsample(left, size), _downsample(right, size)
        dk = _downsample(disp, size) * (size[1] / w)  # disparity in level-k pixels
        total = total + ssim_loss_map(lk, rk, dk, wins[k]).mean(dim=(1, 2, 3))
    if gamma and w > 1:
        total = total + gamma * smoothness_map(disp, left).mean(dim=(1, 2, 3))
    return total.sum() if reduce else total


def stereo_guidance(
    left: torch.Tensor,
    right: torch.Tensor,
    disp: torch.Tensor,
    cfg: StereoGuidanceConfig = StereoGuidanceConfig(),
) -> torch.Tensor:
    """Ascent direction ``-s * H * W * dL_sm/dd`` in pixels (the guidance term of eq. 9).

    left, right : (B, C, H, W) in [0, 1]; disp : (B, 1, H, W) pixels (any grad state).
    Returns (B, 1, H, W) float, same dtype as disp: the step (in pixels of disparity) that the
    guidance adds per unit of the sampler's guidance coefficient. Gradients are per image (the
    loss of one image does not depend on the others).
    """
    with torch.enable_grad():
        d = disp.detach().clone().requires_grad_(True)
        loss = stereo_loss(
            left.to(d.dtype), right.to(d.dtype), d, cfg.levels, cfg.gamma, cfg.window
        )
        (g,) = torch.autograd.grad(loss, d)
    h, w = disp.shape[-2:]
    return -cfg.scale * (h * w) * g


# --------------------------------------------------------------------------- appendix E
@dataclass(frozen=True)
class RawGuidanceConfig:
    """Appendix E: guidance by the raw sensor disparity, ``alpha * w * sign(raw - x)``."""

    alpha: float = bounded(1.0, ge=0, le=1e6)
    """strength, in pixels of disparity per unit guidance coefficient (the paper gives none)."""
    guide_at: GuideAt = "x0"
    """as in :class:`StereoGuidanceConfig`."""
    form: GuidanceForm = bounded("score", flag="--guidance-form", dest="guidance_form")
    """as in :class:`StereoGuidanceConfig`."""

    def __post_init__(self):
        check_fields(self)


def raw_disparity_guidance(
    raw: torch.Tensor, disp: torch.Tensor, cfg: RawGuidanceConfig = RawGuidanceConfig()
) -> torch.Tensor:
    """``alpha * (raw > 0) * sign(raw - disp)`` in pixels.

    raw : (B, 1, H, W) raw disparity in pixels, 0 = hole; disp : (B, 1, H, W) pixels.
    Returns (B, 1, H, W), pixels.
    """
    mask = (raw > 0).to(disp.dtype)
    return cfg.alpha * mask * torch.sign(raw.to(disp.dtype) - disp.detach())


@dataclass
class Guidance:
    """What the pipeline needs to guide one batch: a config and the images it refers to.

    kind : "stereo" or "raw". left/right : (B, C, H, W) in [0, 1] (stereo); raw : (B, 1, H, W)
    raw disparity in pixels (raw). All at the pipeline's (unpadded) input resolution.
    """

    kind: str
    config: StereoGuidanceConfig | RawGuidanceConfig = field(default_factory=StereoGuidanceConfig)
    left: torch.Tensor | None = None
    right: torch.Tensor | None = None
    raw: torch.Tensor | None = None

    def __call__(self, disp: torch.Tensor) -> torch.Tensor:
        """Guidance step in pixels for the disparity estimate ``disp`` (B, 1, H, W) pixels."""
        if self.kind == "stereo":
            return stereo_guidance(self.left, self.right, disp, self.config)
        if self.kind == "raw":
            return raw_disparity_guidance(self.raw, disp, self.config)
        raise ValueError(f"guidance kind: unknown {self.kind!r}; allowed: raw, stereo")


GUIDANCE_KINDS = ("none", "stereo", "raw")
