"""D3RoMa sampling pipeline (diffusers style): conditioning images -> disparity, optionally
guided by stereo geometry (paper eqs. 9-10) or by the raw disparity (appendix E).

    pipe = D3RoMaPipeline.from_run("runs/exp")
    out = pipe(left=ir_l, right=ir_r, raw=raw_disp, num_inference_steps=10, scheduler="ddpm",
               guidance="stereo", generator=torch.Generator().manual_seed(0))
    out.disparity  # (B, 1, H, W) float32 px

Latent models (``d3roma-train --latent``: a local VAE + conditional UNet) sample through the same
loop: the conditions are encoded with the run's VAE (:class:`d3roma.model.LatentCodec`), the
sample lives in latent space, guidance is applied to the decoded x0 estimate and re-encoded, and
the final latent is decoded to disparity.

Training-time validation (``d3roma.train.validate_epe``), ``d3roma-eval`` and ``d3roma-infer`` all
sample through this class: one sampler.

The loop is written out (``set_timesteps`` / ``step``) so any diffusers scheduler compatible
with the training ``DDPMScheduler`` can sample (:data:`SCHEDULER_ALIASES` or a class name from
:func:`scheduler_names`). Any image size works: ``d3roma.model.unet_forward`` pads to the
UNet's multiple and crops back.

How guidance enters each step (derivation)
-----------------------------------------
With ``x_t = sqrt(abar) x0 + sqrt(1 - abar) eps`` the network's output (x0, eps or v per the
prediction type) gives both ``x0_hat`` and ``eps_hat``, and the learned score is
``grad log p(x_t | y) = -eps_hat / sqrt(1 - abar)``. The guidance module returns an ascent
direction ``a_px`` in pixels (``-s * dL_sm/dd`` per pixel, or ``alpha * w * sign(raw - d)``),
evaluated at the current disparity estimate (``guide_at="x0"``: ``x0_hat`` in pixels;
``"xt"``: the noisy sample itself, literally as eq. 9). The disparity normalisation is affine,
``x = k * d + c`` with slope ``k`` (``2 / max_disp`` fixed, ``2 / (hi - lo)`` minmax), so the
pixel step is ``a = k * a_px`` in network units. Then

- ``form="score"`` (eq. 9): ``score' = score + a``, i.e. ``eps' = eps_hat - sqrt(1 - abar) a`` and
  ``x0' = x0_hat + (1 - abar) / sqrt(abar) a``. For DDPM this moves the posterior mean by
  ``beta_t / sqrt(alpha_t) * a`` exactly as the paper's ancestral update (eq. 8) with the
  perturbed score (eq. 9).
- ``form="x0"``: ``x0' = x0_hat + a``, ``eps'`` recomputed; a step of ``a`` on the clean estimate
  at every timestep.

The modified ``(x0', eps')`` is written back in the model's prediction type (v = sqrt(abar) eps
- sqrt(1 - abar) x0) and handed to ``scheduler.step``, so every scheduler sees a consistent
network output. For Karras-style schedulers (Euler, Heun, LMS, KDPM2; ``init_noise_sigma > 1``)
the VP sample is ``scale_model_input(x)`` and ``abar = 1 / (1 + sigma^2)``.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np
import torch

from d3roma.guidance import (
    GUIDANCE_FORMS,
    GUIDANCE_KINDS,
    GUIDE_AT,
    Guidance,
    RawGuidanceConfig,
    StereoGuidanceConfig,
)
from hiss_gen.errors import ConfigError, closest
from d3roma import target as tgt
from d3roma.checkpoint import load_codec, load_run
from d3roma.conditioning import build_condition, check_mode, cond_keys, needs_scale_shift
from d3roma.config import DiffusionConfig
from d3roma.diffusion import sample_noise
from d3roma.model import unet_forward
from d3roma.normalize import MIN_SPAN, denormalize_disp, disp_range, normalize_disp
from d3roma.target import TARGETS, compose, out_channels

#: Short names for common samplers; any class of :func:`scheduler_names` works too.
SCHEDULER_ALIASES = {
    "ddpm": "DDPMScheduler",
    "ddim": "DDIMScheduler",
    "euler": "EulerDiscreteScheduler",
    "euler_a": "EulerAncestralDiscreteScheduler",
    "heun": "HeunDiscreteScheduler",
    "dpm++": "DPMSolverMultistepScheduler",
    "dpm_single": "DPMSolverSinglestepScheduler",
    "unipc": "UniPCMultistepScheduler",
    "deis": "DEISMultistepScheduler",
    "pndm": "PNDMScheduler",
    "lms": "LMSDiscreteScheduler",
    "kdpm2": "KDPM2DiscreteScheduler",
    "kdpm2_a": "KDPM2AncestralDiscreteScheduler",
}
# Compatible with DDPMScheduler's config but unusable here: EDM has its own sigma
# parameterisation; DPMSolverSDE needs the optional torchsde package.
_EXCLUDED = {"EDMEulerScheduler", "DPMSolverSDEScheduler"}
TIMESTEP_SPACINGS = ("leading", "trailing", "linspace")


def scheduler_names() -> list[str]:
    """Scheduler class names usable by the pipeline (diffusers compatibles of DDPMScheduler)."""
    from diffusers import DDPMScheduler

    return sorted(c.__name__ for c in DDPMScheduler().compatibles if c.__name__ not in _EXCLUDED)


def make_scheduler(name: str, train_config, timestep_spacing: str | None = None):
    """A sampler named ``name`` (alias or class name) built from the training scheduler config.

    ``train_config``: the training scheduler's ``.config`` (betas, T, prediction type, clipping);
    ``timestep_spacing``: override (``TIMESTEP_SPACINGS``), None keeps the config's (diffusers
    default ``leading``, as d3roma's validation sampler).
    """
    import diffusers

    cls_name = SCHEDULER_ALIASES.get(str(name).lower(), name)
    allowed = scheduler_names()
    if cls_name not in allowed:
        opts = sorted(SCHEDULER_ALIASES) + allowed
        raise ConfigError(
            f"scheduler: unknown sampler {name!r}{closest(name, opts)}; allowed: "
            f"{', '.join(sorted(SCHEDULER_ALIASES))} or a class name: {', '.join(allowed)}"
        )
    extra = {}
    if timestep_spacing is not None:
        if timestep_spacing not in TIMESTEP_SPACINGS:
            raise ConfigError(
                f"timestep_spacing: unknown {timestep_spacing!r}"
                f"{closest(timestep_spacing, TIMESTEP_SPACINGS)}; allowed: "
                f"{', '.join(TIMESTEP_SPACINGS)}"
            )
        extra["timestep_spacing"] = timestep_spacing
    return getattr(diffusers, cls_name).from_config(dict(train_config), **extra)


@dataclass
class D3RoMaOutput:
    """Pipeline result (torch, CPU or the pipeline's device).

    disparity : (B, 1, H, W) float32 px, the sample (K = 1) or the per-pixel mean of K samples.
    variance  : (B, 1, H, W) float32 px^2 per-pixel variance over the K samples (None if K = 1).
    samples   : (K, B, 1, H, W) float32 px, every sample.
    x0        : (K, B, 1, H, W) float32, samples in network space [-1, 1].
    needs_alignment : True for the monocular mode (no metric cue): align scale and shift
        (``d3roma.metrics.align_scale_shift``) before reading metres.
    """

    disparity: torch.Tensor
    variance: torch.Tensor | None
    samples: torch.Tensor
    x0: torch.Tensor
    needs_alignment: bool = False


def _to_image(x, name: str, channels: int) -> torch.Tensor:
    """uint8/float array or tensor -> (B, C, H, W) float32 in [0, 1].

    Accepts (H, W) or (H, W, 3) numpy (uint8 /255, float taken as [0, 1]), or torch
    (B, C, H, W) / (C, H, W) float in [0, 1] (uint8 tensors /255).
    """
    if isinstance(x, np.ndarray):
        arr = x
        if arr.dtype == np.uint16:
            raise ConfigError(f"{name}: got a 16-bit image; expected 8-bit IR/colour (uint8)")
        scale = 255.0 if arr.dtype == np.uint8 else 1.0
        t = torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float32)) / scale
        if t.dim() == 2:
            t = t[None, None]
        elif t.dim() == 3 and t.shape[-1] in (1, 3) and t.shape[0] not in (1, 3):
            t = t.permute(2, 0, 1)[None]
        elif t.dim() == 3:
            t = t[None]
    elif torch.is_tensor(x):
        t = x.float() / 255.0 if x.dtype == torch.uint8 else x.float()
        if t.dim() == 2:
            t = t[None, None]
        elif t.dim() == 3:
            t = t[None]
    else:
        raise ConfigError(f"{name}: expected a numpy array or torch tensor, got {type(x).__name__}")
    if t.dim() != 4 or t.shape[1] != channels:
        raise ConfigError(
            f"{name}: expected {channels} channel(s) as (B, {channels}, H, W), "
            f"got shape {tuple(t.shape)}"
        )
    return t


def _to_disp(x, name: str) -> torch.Tensor:
    """Raw disparity (px, 0 = hole): (H, W) numpy or (B, 1, H, W) tensor -> (B, 1, H, W) float32."""
    t = torch.as_tensor(np.asarray(x, np.float32)) if isinstance(x, np.ndarray) else x
    if not torch.is_tensor(t):
        raise ConfigError(f"{name}: expected a numpy array or torch tensor, got {type(x).__name__}")
    t = t.float()
    while t.dim() < 4:
        t = t[None]
    if t.shape[1] != 1:
        raise ConfigError(f"{name}: expected one channel (B, 1, H, W), got shape {tuple(t.shape)}")
    return torch.nan_to_num(t, nan=0.0, posinf=0.0, neginf=0.0).clamp(min=0.0)


def _to_x0_eps(out, x_t, abar, kind):
    sa, s1 = abar.sqrt(), (1 - abar).sqrt()
    if kind == "sample":
        return out, (x_t - sa * out) / s1
    if kind == "epsilon":
        return (x_t - s1 * out) / sa, out
    # v_prediction: v = sa * eps - s1 * x0
    return sa * x_t - s1 * out, s1 * x_t + sa * out


def _from_x0_eps(x0, eps, abar, kind):
    if kind == "sample":
        return x0
    if kind == "epsilon":
        return eps
    return abar.sqrt() * eps - (1 - abar).sqrt() * x0


class D3RoMaPipeline:
    """Disparity sampler around a trained UNet (pixel space, or latent with ``codec``) and its
    training scheduler.

    unet       : diffusers ``UNet2DModel`` with ``in_channels = 1 + condition channels``.
    scheduler  : the training ``DDPMScheduler`` (its config seeds every sampler).
    cond_mode  : ``d3roma.conditioning.COND_MODES`` key the UNet was trained with.
    norm       : ``"fixed"`` or ``"minmax"`` (``d3roma.normalize``); ``max_disp`` for fixed.
    minmax_source : ``"raw"`` (range from the raw disparity) or ``"gt"`` (monocular: the output
        scale is arbitrary, ``needs_alignment`` is set).
    minmax_quantiles : quantiles of the raw disparity giving (lo, hi) for minmax.
    diffusion_cfg : ``d3roma.config.DiffusionConfig`` (initial noise type); None = the
        config's default (pyramid noise).
    codec      : :class:`d3roma.model.LatentCodec` of a latent model (None: pixel space).
    target     : ``d3roma.target.TARGETS``: ``direct`` (the paper), ``residual`` (the sample is
        the correction to the hole-filled raw disparity, added back at the end) or ``blend``
        (a 2-channel UNet: x0 = c * raw + (1 - c) * prediction).
    """

    def __init__(
        self,
        unet,
        scheduler,
        cond_mode: str = "left+right+raw",
        norm: str = "fixed",
        max_disp: float = 128.0,
        minmax_source: str = "raw",
        minmax_quantiles: tuple[float, float] = (0.0, 1.0),
        diffusion_cfg=None,
        codec=None,
        target: str = "direct",
    ):

        if target not in TARGETS:
            raise ConfigError(
                f"D3RoMaPipeline: target: unknown {target!r}{closest(target, TARGETS)};"
                f" allowed: {', '.join(TARGETS)}"
            )
        if target != "direct" and codec is not None:
            raise ConfigError(f"D3RoMaPipeline: target {target!r} is for pixel-space models only")
        if target != "direct" and "raw" not in cond_keys(cond_mode):
            raise ConfigError(
                f"D3RoMaPipeline: target {target!r} needs a raw condition; "
                f"cond_mode {cond_mode!r} has none"
            )
        if target == "blend" and scheduler.config.prediction_type != "sample":
            raise ConfigError(
                "D3RoMaPipeline: target 'blend' needs prediction_type 'sample', got "
                f"{scheduler.config.prediction_type!r}"
            )
        out_ch = int(getattr(unet.config, "out_channels", 1))
        if codec is None and out_ch != out_channels(target):
            raise ConfigError(
                f"D3RoMaPipeline: the UNet outputs {out_ch} channels; a pixel-space "
                f"model with target {target!r} outputs {out_channels(target)} (a "
                "latent model needs its VAE: codec=)"
            )
        if codec is not None and out_ch != codec.latent_channels:
            raise ConfigError(
                f"D3RoMaPipeline: the UNet outputs {out_ch} channels but the VAE has "
                f"{codec.latent_channels} latent channels"
            )
        self.codec = codec
        self.unet = unet
        self.scheduler = scheduler
        self.cond_mode = check_mode(cond_mode)
        self.norm = norm
        self.max_disp = float(max_disp)
        self.minmax_source = minmax_source
        self.minmax_quantiles = tuple(minmax_quantiles)
        self.diffusion_cfg = diffusion_cfg
        self.target = target
        self.train_config = None  # the TrainConfig when built by from_run

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, unet, scheduler, cfg, codec=None) -> D3RoMaPipeline:
        """The pipeline of a :class:`d3roma.config.TrainConfig` (conditioning, normalisation,
        noise) around ``unet`` / ``scheduler``: what :meth:`from_run` and training-time
        validation build, so both sample the same way."""
        src = "gt" if cfg.cond == "rgb" else cfg.data.minmax_source
        pipe = cls(
            unet,
            scheduler,
            cond_mode=cfg.cond,
            norm=cfg.data.norm,
            max_disp=cfg.data.max_disp,
            minmax_source=src,
            diffusion_cfg=cfg.diffusion,
            codec=codec,
            target=cfg.diffusion.target,
        )
        pipe.train_config = cfg
        return pipe

    @classmethod
    def from_run(cls, path, device="cpu") -> "D3RoMaPipeline":
        """Load a run or checkpoint folder (``d3roma.checkpoint.load_run``; a latent run's
        ``vae/`` with :func:`d3roma.checkpoint.load_codec`)."""

        unet, scheduler, cfg = load_run(path, device=device)
        codec = None
        if cfg.model.latent:
            codec = load_codec(path, device=device)
            if codec is None:
                raise ConfigError(f"{path}: a latent checkpoint without its vae/ folder")
        return cls.from_config(unet, scheduler, cfg, codec=codec)

    @property
    def device(self) -> torch.device:
        return next(self.unet.parameters()).device

    @property
    def prediction_type(self) -> str:
        return self.scheduler.config.prediction_type

    # ------------------------------------------------------------------ validation
    def check_inputs(
        self,
        left,
        right,
        raw,
        rgb,
        num_inference_steps,
        scheduler,
        guidance,
        num_samples,
        guidance_config,
    ) -> None:
        """Raise ConfigError naming the parameter, the bad value and the allowed values."""

        need = set(cond_keys(self.cond_mode))
        if guidance == "stereo":
            need |= {"left", "right"}
        if guidance == "raw" or (self.norm == "minmax" and self.minmax_source == "raw"):
            need.add("raw")
        given = {"left": left, "right": right, "raw": raw, "rgb": rgb}
        missing = sorted(k for k in need if given[k] is None)
        if missing:
            why = f"conditioning mode {self.cond_mode!r}"
            if guidance != "none":
                why += f" with guidance={guidance!r}"
            raise ConfigError(
                f"{', '.join(missing)}: required by {why}; pass "
                + ", ".join(f"{k}=" for k in missing)
            )
        sizes = {
            k: (
                tuple(v.shape[:2])
                if isinstance(v, np.ndarray) and v.ndim == 3 and v.shape[-1] == 3
                else tuple(v.shape[-2:])
            )
            for k, v in given.items()
            if v is not None
        }
        if len(set(sizes.values())) > 1:
            raise ConfigError(
                "left/right/raw/rgb: image sizes differ: "
                + ", ".join(f"{k} {h}x{w} (HxW)" for k, (h, w) in sizes.items())
            )
        if min(min(s) for s in sizes.values()) < 2:
            raise ConfigError(f"inputs: images must be at least 2x2 px, got {sizes}")
        T = int(self.scheduler.config.num_train_timesteps)
        if not isinstance(num_inference_steps, int) or not 1 <= num_inference_steps <= T:
            raise ConfigError(
                f"num_inference_steps: must be an integer in [1, {T}] (the training"
                f" timesteps), got {num_inference_steps!r}"
            )
        if not isinstance(num_samples, int) or num_samples < 1:
            raise ConfigError(f"num_samples: must be an integer >= 1, got {num_samples!r}")
        if guidance not in GUIDANCE_KINDS:
            raise ConfigError(
                f"guidance: unknown {guidance!r}{closest(guidance, GUIDANCE_KINDS)};"
                f" allowed: {', '.join(GUIDANCE_KINDS)}"
            )
        if guidance_config is not None:
            if guidance_config.guide_at not in GUIDE_AT:
                raise ConfigError(
                    f"guide_at: unknown {guidance_config.guide_at!r}; allowed: "
                    f"{', '.join(GUIDE_AT)}"
                )
            if guidance_config.form not in GUIDANCE_FORMS:
                raise ConfigError(
                    f"guidance form: unknown {guidance_config.form!r}; allowed: "
                    f"{', '.join(GUIDANCE_FORMS)}"
                )
            if isinstance(guidance_config, StereoGuidanceConfig):
                if guidance_config.levels < 1:
                    raise ConfigError(
                        f"levels: need >= 1 pyramid level, got {guidance_config.levels}"
                    )
                guidance_config.windows()
        if isinstance(scheduler, str):
            make_scheduler(scheduler, self.scheduler.config)  # raises with the allowed names

    # ------------------------------------------------------------------ normalisation
    def _disp_range(self, raw):
        """(lo, hi) (B,1,1,1) px for minmax, from the raw disparity (or 0..max_disp)."""

        if raw is not None:
            return disp_range(raw, quantiles=self.minmax_quantiles)
        b = 1
        return (torch.zeros(b, 1, 1, 1), torch.full((b, 1, 1, 1), self.max_disp))

    def _norm(self, d, lo, hi):

        if self.norm == "fixed":
            return normalize_disp(d, "fixed", max_disp=self.max_disp)
        return normalize_disp(d, "minmax", lo=lo, hi=hi)

    def _denorm(self, x, lo, hi):

        if self.norm == "fixed":
            return denormalize_disp(x, "fixed", max_disp=self.max_disp)
        return denormalize_disp(x, "minmax", lo=lo, hi=hi)

    def _slope(self, lo, hi):
        """d(x)/d(disparity px) of the normalisation: scalar or (B,1,1,1)."""

        if self.norm == "fixed":
            return 2.0 / self.max_disp
        return 2.0 / (hi - lo).clamp(min=MIN_SPAN)

    def build_condition(self, left=None, right=None, raw=None, rgb=None, lo=None, hi=None):
        """Condition tensor (B, C, H, W) for the UNet from [0, 1] images and raw disparity (px)."""

        batch = {}
        if left is not None:
            batch["left"] = left * 2.0 - 1.0  # == uint8 / 127.5 - 1, as in training
        if right is not None:
            batch["right"] = right * 2.0 - 1.0
        if rgb is not None:
            batch["rgb"] = rgb * 2.0 - 1.0
        if raw is not None:
            # raw holes (0) map to -1 under both modes, as the GT's invalid pixels in training
            batch["raw"] = torch.where(raw > 0, self._norm(raw, lo, hi), torch.full_like(raw, -1.0))
        if self.codec is not None:  # latent model: each condition image through the VAE
            return self.codec.encode_cond(batch, self.cond_mode)
        return build_condition(batch, self.cond_mode)

    # ------------------------------------------------------------------ sampling
    @torch.no_grad()
    def __call__(
        self,
        left=None,
        right=None,
        raw=None,
        rgb=None,
        *,
        num_inference_steps: int = 10,
        scheduler="ddpm",
        guidance: str = "none",
        guidance_config: StereoGuidanceConfig | RawGuidanceConfig | None = None,
        num_samples: int = 1,
        generator: torch.Generator | None = None,
        timestep_spacing: str | None = None,
        latents: torch.Tensor | None = None,
        callback=None,
    ) -> D3RoMaOutput:
        """Sample disparity.

        left, right : IR images, (H, W) uint8 numpy or (B, 1, H, W) float in [0, 1].
        raw  : raw disparity px (0 = hole), (H, W) numpy or (B, 1, H, W) tensor.
        rgb  : colour image, (H, W, 3) uint8 numpy or (B, 3, H, W) float in [0, 1].
        num_inference_steps : denoising steps N (paper: 10).
        scheduler : alias (``SCHEDULER_ALIASES``), class name, or a scheduler instance.
        guidance : ``"none"``, ``"stereo"`` (eqs. 9-10) or ``"raw"`` (appendix E).
        guidance_config : :class:`StereoGuidanceConfig` / :class:`RawGuidanceConfig`; None =
            defaults (s = 1, gamma = 0.1, 3 levels / alpha = 1 px).
        num_samples : K samples per image; K > 1 also gives the per-pixel variance.
        generator : torch.Generator (all randomness: initial noise and sampler noise).
        latents : (B, 1, H, W) initial sample x_T (skips the initial noise draw; K must be 1).
        callback : called as ``callback(i, t, x0_hat)`` after every step (x0_hat in [-1, 1]).
        """
        if guidance_config is None and guidance != "none":
            guidance_config = (
                StereoGuidanceConfig() if guidance == "stereo" else RawGuidanceConfig()
            )
        if (
            guidance == "stereo"
            and not isinstance(guidance_config, StereoGuidanceConfig)
            or guidance == "raw"
            and not isinstance(guidance_config, RawGuidanceConfig)
        ):
            raise ConfigError(
                f"guidance_config: guidance={guidance!r} needs a "
                f"{'StereoGuidanceConfig' if guidance == 'stereo' else 'RawGuidanceConfig'}"
                f", got {type(guidance_config).__name__}"
            )
        self.check_inputs(
            left,
            right,
            raw,
            rgb,
            num_inference_steps,
            scheduler,
            guidance,
            num_samples,
            guidance_config,
        )
        dev = self.device
        L = _to_image(left, "left", 1).to(dev) if left is not None else None
        R = _to_image(right, "right", 1).to(dev) if right is not None else None
        C = _to_image(rgb, "rgb", 3).to(dev) if rgb is not None else None
        D = _to_disp(raw, "raw").to(dev) if raw is not None else None
        b = next(t.shape[0] for t in (L, R, C, D) if t is not None)
        lo, hi = (None, None)
        if self.norm == "minmax":
            lo, hi = self._disp_range(D)
            lo, hi = lo.to(dev).expand(b, 1, 1, 1), hi.to(dev).expand(b, 1, 1, 1)
        cond = self.build_condition(L, R, D, C, lo, hi)
        out_hw = next(t.shape[-2:] for t in (L, R, C, D) if t is not None)
        h, w = cond.shape[-2:]
        k = self.codec.latent_channels if self.codec is not None else 1
        if latents is not None and (num_samples != 1 or tuple(latents.shape) != (b, k, h, w)):
            raise ConfigError(
                f"latents: need shape {(b, k, h, w)} and num_samples=1, got "
                f"{tuple(latents.shape)} with num_samples={num_samples}"
            )

        guide = None
        if guidance != "none":
            guide = Guidance(guidance, guidance_config, left=L, right=R, raw=D)
        sch = (
            scheduler
            if not isinstance(scheduler, str)
            else make_scheduler(scheduler, self.scheduler.config, timestep_spacing)
        )
        slope = self._slope(lo, hi)

        base_px = base = None
        if tgt.needs_base(self.target):
            # the raw disparity inside the normalisation's range, holes filled (d3roma.target)
            rlo, rhi = self._px_range(lo, hi)
            mid = float(self._denorm(torch.zeros(1, device=dev), lo, hi).flatten()[0])
            base_px = tgt.fill_holes(torch.minimum(torch.maximum(D, rlo), rhi), D > 0, empty=mid)
            base = self._norm(base_px, lo, hi)
        xs = []
        for _ in range(num_samples):
            x = self._sample_one(
                cond,
                sch,
                num_inference_steps,
                generator,
                latents,
                guide,
                slope,
                lo,
                hi,
                callback,
                out_hw,
                base=base,
                raw_valid=D,
            )
            xs.append(x)
        x = torch.stack(xs)  # (K, B, 1, H, W), the diffusion variable
        if self.target == "residual":
            # in pixels, so a zero correction returns the raw disparity bit for bit
            rlo, rhi = self._px_range(lo, hi)
            samples = torch.minimum(torch.maximum(base_px + x / slope, rlo), rhi)
            x0 = self._norm(samples, lo, hi)
        else:
            x0 = x
            samples = self._denorm(x0, lo, hi)
        mean = samples.mean(0)
        var = samples.var(0, unbiased=False) if num_samples > 1 else None

        return D3RoMaOutput(
            disparity=mean,
            variance=var,
            samples=samples,
            x0=x0,
            needs_alignment=needs_scale_shift(self.cond_mode)
            or (self.norm == "minmax" and self.minmax_source == "gt"),
        )

    def _px_range(self, lo, hi):
        """Disparity range (px) the normalisation covers: tensors broadcastable to (B,1,H,W)."""
        if self.norm == "fixed":
            return torch.tensor(0.0, device=self.device), torch.tensor(
                self.max_disp, device=self.device
            )
        return lo, hi

    def _sample_one(
        self,
        cond,
        sch,
        steps,
        generator,
        latents,
        guide,
        slope,
        lo,
        hi,
        callback,
        out_hw,
        base=None,
        raw_valid=None,
    ):
        """One sample of the diffusion variable, (B, k, H, W) network space: the disparity in
        [-1, 1] (``direct``, ``blend``) or the correction to ``base`` (``residual``)."""

        b, _, h, w = cond.shape
        codec = self.codec
        k = codec.latent_channels if codec is not None else 1
        # network space <-> [-1, 1] disparity (identity in pixel space)
        dec = (lambda z: codec.decode(z, out_hw)) if codec is not None else (lambda z: z)
        sch.set_timesteps(steps, device=cond.device)
        if latents is None:
            x = sample_noise(
                (b, k, h, w), self.diffusion_cfg or DiffusionConfig(), generator, device=cond.device
            )
        else:
            x = latents.to(cond.device, torch.float32)
        x = x * sch.init_noise_sigma
        kind = self.prediction_type
        karras = float(sch.init_noise_sigma) != 1.0
        # only stochastic samplers take a generator (UniPC, DEIS ... reject the keyword)
        step_kw = (
            {"generator": generator}
            if "generator" in inspect.signature(sch.step).parameters
            else {}
        )
        x0_hat = None
        # residual: the sample is a correction; disparity-space estimates are it + base
        shift = base if self.target == "residual" else 0.0
        valid = raw_valid > 0 if raw_valid is not None else None
        for i, t in enumerate(sch.timesteps):
            x_in = sch.scale_model_input(x, t)  # the VP sample x_t (identity for DDPM/DDIM)
            out = compose(unet_forward(self.unet, x_in, cond, t), base, valid, self.target)
            abar = self._alpha_bar(sch, t, karras).to(x_in)
            x0_hat, eps_hat = _to_x0_eps(out, x_in, abar, kind)
            if guide is not None and codec is None:
                cfg = guide.config
                x_eval = (x0_hat if cfg.guide_at == "x0" else x_in) + shift
                a = slope * guide(self._denorm(x_eval.clamp(-1, 1), lo, hi))
                if cfg.form == "score":
                    eps_hat = eps_hat - (1 - abar).sqrt() * a
                    x0_hat = (x_in - (1 - abar).sqrt() * eps_hat) / abar.sqrt()
                else:
                    x0_hat = x0_hat + a
                    eps_hat = (x_in - abar.sqrt() * x0_hat) / (1 - abar).sqrt()
                # disparity lives in [-1, 1] in network space: keep the guided estimate there
                # (bounds the score form's (1 - abar) / sqrt(abar) gain at high noise)
                x0_hat = (x0_hat + shift).clamp(-1.0, 1.0) - shift
                eps_hat = (x_in - abar.sqrt() * x0_hat) / (1 - abar).sqrt()
                out = _from_x0_eps(x0_hat, eps_hat, abar, kind)
            elif guide is not None:
                # latent: the same x0 step, taken on the decoded estimate and re-encoded (the
                # score form's step on x0 is (1 - abar) / sqrt(abar) times the ascent direction)
                cfg = guide.config
                d0 = dec(x0_hat)
                a = slope * guide(self._denorm(d0 if cfg.guide_at == "x0" else dec(x_in), lo, hi))
                gain = (1 - abar) / abar.sqrt() if cfg.form == "score" else 1.0
                x0_hat = codec.encode_disp((d0 + gain * a).clamp(-1.0, 1.0))
                eps_hat = (x_in - abar.sqrt() * x0_hat) / (1 - abar).sqrt()
                out = _from_x0_eps(x0_hat, eps_hat, abar, kind)
            x = sch.step(out, t, x, return_dict=False, **step_kw)[0]
            if callback is not None:
                callback(i, t, (dec(x0_hat) + shift).clamp(-1.0, 1.0))
        if self.target == "residual":
            return x.clamp(-2.0, 2.0)  # a correction; __call__ adds the raw back in pixels
        return dec(x).clamp(-1.0, 1.0)

    @staticmethod
    def _alpha_bar(sch, t, karras: bool) -> torch.Tensor:
        """abar_t as a 0-d tensor: from sigma for Karras-style schedulers, else alphas_cumprod."""
        if karras:
            sigma = sch.sigmas[sch.step_index].float()
            return 1.0 / (1.0 + sigma**2)
        ac = sch.alphas_cumprod
        return ac[int(t)].float().clamp(min=1e-12, max=1.0 - 1e-7)
