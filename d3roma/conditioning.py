"""Conditioning modes: which sample tensors are concatenated (in this order) as the UNet's extra
input channels, after the noisy disparity channel.

=====================  ==========================================  ========
mode                   sample keys (channels)                      channels
=====================  ==========================================  ========
``left+right+raw``     left (1), right (1), raw (1)   (default)    3
``left+right``         left, right                                 2
``rgb+raw``            rgb (3), raw                                4
``rgb+left+right+raw`` rgb, left, right, raw                       6
``rgb``                rgb  (monocular; scale-and-shift at eval)   3
=====================  ==========================================  ========

Sample tensors (see :mod:`d3roma.data`): ``left``/``right`` ``(1, H, W)`` IR in [-1, 1], ``rgb``
``(3, H, W)`` in [-1, 1] (the colour image registered to the left IR camera, ``color_ir.png``),
``raw`` ``(1, H, W)`` raw disparity normalised like the GT.
"""

from __future__ import annotations
from hiss_gen.errors import unknown_name

COND_MODES: dict[str, tuple[str, ...]] = {
    "left+right+raw": ("left", "right", "raw"),
    "left+right": ("left", "right"),
    "rgb+raw": ("rgb", "raw"),
    "rgb+left+right+raw": ("rgb", "left", "right", "raw"),
    "rgb": ("rgb",),
}
DEFAULT_MODE = "left+right+raw"
#: Channels each sample key contributes.
KEY_CHANNELS = {"left": 1, "right": 1, "raw": 1, "rgb": 3}


def check_mode(mode: str) -> str:
    """Return ``mode`` if known, else raise a ConfigError naming the allowed modes."""
    if mode not in COND_MODES:
        raise unknown_name("conditioning mode", mode, COND_MODES, "--cond")
    return mode


def cond_keys(mode: str) -> tuple[str, ...]:
    """Sample keys the mode concatenates, in order (e.g. ``("left", "right", "raw")``)."""
    return COND_MODES[check_mode(mode)]


def cond_channels(mode: str) -> list[str]:
    """Per-channel names in input order: ``["left", "right", "raw"]``,
    ``["rgb.r", "rgb.g", "rgb.b", "raw"]`` ... ``len()`` is the number of condition channels."""
    out: list[str] = []
    for k in cond_keys(mode):
        out += [f"{k}.{c}" for c in "rgb"] if KEY_CHANNELS[k] == 3 else [k]
    return out


def num_cond_channels(mode: str) -> int:
    """Number of condition channels of ``mode``."""
    return len(cond_channels(mode))


def is_stereo(mode: str) -> bool:
    """True if the mode conditions on the left/right pair (a plain flip would break geometry)."""
    return "left" in cond_keys(mode)


def needs_scale_shift(mode: str) -> bool:
    """True for the monocular mode (``rgb``): no metric cue, so evaluation aligns scale/shift."""
    return "raw" not in cond_keys(mode) and not is_stereo(mode)


def build_condition(batch: dict, mode: str):
    """Concatenate the condition tensors of ``mode`` along channels.

    ``batch``: dict with the keys of :func:`cond_keys` as torch tensors ``(B, c, H, W)`` or
    unbatched ``(c, H, W)`` (a batch dim is added); ``(B, H, W)`` is read as one channel.
    Returns float32 ``(B, C, H, W)`` with ``C = num_cond_channels(mode)``. Raises KeyError naming
    a missing key (e.g. ``rgb`` absent because the data has no ``color_ir.png``).
    """
    import torch

    parts = []
    for k in cond_keys(mode):
        if k not in batch or batch[k] is None:
            raise KeyError(
                f"conditioning mode {mode!r} needs sample key {k!r}, which is missing"
                f" (present: {sorted(x for x in batch if not x.startswith('_'))})"
            )
        t = torch.as_tensor(batch[k]).float()
        want = KEY_CHANNELS[k]
        if t.dim() == 2:
            t = t[None, None]
        elif t.dim() == 3:  # (c, H, W) unbatched, else (B, H, W) single-channel batch
            t = t[None] if t.shape[0] == want else t[:, None]
        if t.shape[1] != want:
            raise ValueError(
                f"condition {k!r}: expected {want} channel(s), got shape {tuple(t.shape)}"
            )
        parts.append(t)
    shapes = {tuple(p.shape[-2:]) for p in parts}
    if len(shapes) != 1:
        raise ValueError(f"condition tensors differ in size: {shapes}")
    return torch.cat(parts, dim=1)
