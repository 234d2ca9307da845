"""The denoising network: diffusers ``UNet2DModel`` built from a :class:`ModelConfig` (pixel
space), or a local pretrained ``UNet2DConditionModel`` + ``AutoencoderKL`` (latent variant,
Marigold-style widened ``conv_in``). Nothing here downloads: pretrained weights come from a local
directory only.

Input layout (pixel): ``cat([x_t (B,1,H,W), cond (B,C,H,W)], dim=1)``, output ``(B, 1, H, W)``
interpreted per ``DiffusionConfig.prediction_type``. :func:`unet_forward` pads H, W up to a
multiple of ``2**(levels-1)`` (replicate padding) and crops the output back, so any image size
works (e.g. the paper's 320x240 crops run padded to 320x256 with the 6-level preset).
"""

from __future__ import annotations

from pathlib import Path

from d3roma.conditioning import cond_keys, num_cond_channels
from d3roma.config import ModelConfig
from hiss_gen.errors import ConfigError

#: Latent channels of a Stable-Diffusion VAE.
LATENT_CHANNELS = 4


def size_multiple(unet) -> int:
    """Spatial multiple the UNet needs: ``2**(levels-1)`` (x8 more for a latent model's VAE is
    handled by :func:`d3roma.model.pad_multiple` callers)."""
    return 2 ** (len(unet.config.block_out_channels) - 1)


def in_channels_for(model_cfg: ModelConfig, cond_mode: str) -> int:
    """UNet input channels: 1 + condition channels (pixel), or 4 * (1 + #condition images)."""
    if model_cfg.latent:
        return LATENT_CHANNELS * (1 + len(cond_keys(cond_mode)))
    return 1 + num_cond_channels(cond_mode)


def build_unet(model_cfg: ModelConfig, cond_mode: str, *, sample_size=None, out_channels: int = 1):
    """A freshly initialised (or local-pretrained, widened) UNet for ``cond_mode``.

    Pixel presets give ``UNet2DModel(in_channels=1+C, out_channels=out_channels)`` (2 for the
    ``blend`` target, :func:`d3roma.target.out_channels`). With ``pretrained_dir``
    the ``{dir}/unet`` model (either class) is loaded with safetensors only and its ``conv_in``
    widened to the new input channels, each copy of the original kernel divided by the number of
    copies so the initial response is unchanged (Marigold / paper appendix).
    """
    from diffusers import UNet2DModel

    cin = in_channels_for(model_cfg, cond_mode)
    if model_cfg.pretrained_dir:
        return _load_pretrained_unet(Path(model_cfg.pretrained_dir), cin, model_cfg)
    return UNet2DModel(
        sample_size=sample_size,
        in_channels=cin,
        out_channels=out_channels,
        block_out_channels=tuple(model_cfg.block_out_channels),
        down_block_types=tuple(model_cfg.down_block_types),
        up_block_types=tuple(model_cfg.up_block_types),
        layers_per_block=model_cfg.layers_per_block,
        norm_num_groups=model_cfg.norm_num_groups,
        attention_head_dim=model_cfg.attention_head_dim,
        add_attention=model_cfg.add_attention,
    )


def _unet_class(folder: Path):
    import json

    from diffusers import UNet2DConditionModel, UNet2DModel

    cfg_file = folder / "config.json"
    if not cfg_file.is_file():
        raise ConfigError(
            f"--pretrained: {folder} has no config.json (expected a diffusers "
            "save_pretrained folder)"
        )
    name = json.loads(cfg_file.read_text()).get("_class_name", "UNet2DModel")
    classes = {"UNet2DModel": UNet2DModel, "UNet2DConditionModel": UNet2DConditionModel}
    if name not in classes:
        raise ConfigError(
            f"{cfg_file}: unsupported UNet class {name!r}; allowed: {sorted(classes)}"
        )
    return classes[name]


def load_unet_dir(folder, device="cpu"):
    """Load a diffusers UNet folder (``config.json`` + ``*.safetensors``) without unpickling."""
    folder = Path(folder)
    cls = _unet_class(folder)
    if not any(folder.glob("*.safetensors")):
        raise ConfigError(f"{folder}: no .safetensors weights (pickled .bin files are refused)")
    unet = cls.from_pretrained(str(folder), use_safetensors=True, local_files_only=True)
    return unet if str(device) == "cpu" else unet.to(device)


def _load_pretrained_unet(root: Path, cin: int, model_cfg: ModelConfig):
    import torch

    folder = root / "unet" if (root / "unet").is_dir() else root
    unet = load_unet_dir(folder)
    old = unet.conv_in
    if old.in_channels != cin:
        reps = -(-cin // old.in_channels)
        w = old.weight.data.repeat(1, reps, 1, 1)[:, :cin] * (old.in_channels / cin)
        new = torch.nn.Conv2d(cin, old.out_channels, old.kernel_size, old.stride, old.padding)
        new.weight.data.copy_(w)
        new.bias.data.copy_(old.bias.data)
        unet.conv_in = new
        unet.register_to_config(in_channels=cin)
    if not model_cfg.latent and getattr(unet.config, "out_channels", 1) != 1:
        raise ConfigError(
            f"{folder}: a pixel-space model needs out_channels 1, got "
            f"{unet.config.out_channels} (use --latent with a VAE)"
        )
    return unet


def load_vae(root, device="cpu"):
    """The ``AutoencoderKL`` in ``{root}/vae`` (safetensors only), frozen, in eval mode."""
    from diffusers import AutoencoderKL

    folder = Path(root) / "vae"
    if not (folder / "config.json").is_file():
        raise ConfigError(f"--latent: {folder} is missing (need a local diffusers vae/ folder)")
    vae = AutoencoderKL.from_pretrained(str(folder), use_safetensors=True, local_files_only=True)
    vae.requires_grad_(False)
    return vae.eval().to(device)


def count_parameters(module) -> int:
    """Number of parameters of a torch module."""
    return sum(p.numel() for p in module.parameters())


def pad_multiple(x, multiple: int):
    """Replicate-pad ``(B, C, H, W)`` on the bottom/right to multiples of ``multiple``.
    Returns ``(padded, (H, W))``."""
    import torch.nn.functional as F

    h, w = x.shape[-2:]
    ph, pw = (-h) % multiple, (-w) % multiple
    if ph or pw:
        x = F.pad(x, (0, pw, 0, ph), mode="replicate")
    return x, (h, w)


def unet_forward(unet, x_t, cond, t):
    """One network evaluation: ``unet(cat([x_t, cond]), t)`` with padding handled.

    ``x_t``: ``(B, k, H, W)`` noisy sample (k = 1 pixel, 4 latent); ``cond``: ``(B, C, H, W)`` or
    ``None``; ``t``: int, 0-d or ``(B,)`` timesteps. Returns the raw network output
    ``(B, k, H, W)`` (x0, epsilon or v per the prediction type). ``UNet2DConditionModel`` gets an
    all-zero ``encoder_hidden_states`` (the "empty prompt"; no text encoder is involved).
    """
    import torch

    base = getattr(unet, "module", unet)  # DDP / compiled wrappers hide .config
    inp = x_t if cond is None else torch.cat([x_t, cond.to(x_t.dtype)], dim=1)
    inp, (h, w) = pad_multiple(inp, size_multiple(base))
    if not torch.is_tensor(t):
        t = torch.tensor(t, device=inp.device)
    if t.dim() == 0:
        t = t.expand(inp.shape[0])
    kwargs = {}
    cad = getattr(base.config, "cross_attention_dim", None)
    if cad is not None:  # UNet2DConditionModel
        kwargs["encoder_hidden_states"] = torch.zeros(
            inp.shape[0],
            1,
            cad if isinstance(cad, int) else cad[0],
            device=inp.device,
            dtype=inp.dtype,
        )
    out = unet(inp, t, return_dict=False, **kwargs)[0]
    return out[..., :h, :w]


class LatentCodec:
    """VAE wrapper of the latent variant (Marigold-style): disparity and each condition image
    (1-channel maps repeated to 3) are encoded separately and concatenated along channels.

    Images are padded (replicate) to the VAE's downsampling factor; latents are
    ``(B, latent_channels, ceil(H/f), ceil(W/f))``. The VAE is frozen.
    """

    def __init__(self, root, device="cpu"):
        self.vae = load_vae(root, device=device)
        cfg = self.vae.config
        self.scale = float(getattr(cfg, "scaling_factor", 1.0))
        self.latent_channels = int(cfg.latent_channels)
        self.factor = 2 ** (len(cfg.block_out_channels) - 1)

    def _encode(self, x):
        import torch

        x3 = x.repeat(1, 3, 1, 1) if x.shape[1] == 1 else x
        x3, _ = pad_multiple(x3.float(), self.factor)
        with torch.no_grad():
            return self.vae.encode(x3).latent_dist.mode() * self.scale

    def encode_disp(self, disp):
        """``(B, 1, H, W)`` in [-1, 1] -> latents."""
        return self._encode(disp)

    def encode_cond(self, batch: dict, mode: str):
        """Latents of every condition image of ``mode``, concatenated: ``(B, 4*k, h, w)``."""
        import torch

        return torch.cat([self._encode(batch[k]) for k in cond_keys(mode)], dim=1)

    def latent_mask(self, valid):
        """Latent-resolution mask: a latent pixel is valid if its whole ``f x f`` patch is."""
        import torch.nn.functional as F

        v, _ = pad_multiple(valid.float(), self.factor)
        return (-F.max_pool2d(-v, self.factor)) > 0.5

    def decode(self, z, size):
        """Latents -> ``(B, 1, H, W)`` disparity in network space (mean of the 3 channels)."""
        import torch

        with torch.no_grad():
            x = self.vae.decode(z / self.scale).sample
        return x.mean(dim=1, keepdim=True)[..., : size[0], : size[1]].clamp(-1, 1)
