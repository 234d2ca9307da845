"""IR sensor noise and 8-bit quantisation.

Units: ``ir`` is a linear, radiance-like float image where 1.0 is the sensor's full scale at the
chosen exposure (what maps to 255 in :func:`to_uint8`; values may exceed 1 and then clip). The
noise model is the standard photon-transfer one:

* ``electrons = ir * full_scale_e / gain`` photo-electrons are collected (``full_scale_e`` is
  the electron count that reaches full scale at unit gain; analog ``gain`` > 1 makes the same
  output from fewer electrons, as an auto-exposed sensor does in the dark);
* shot noise: the collected count is Poisson(electrons);
* read noise: Gaussian with ``read_noise_e`` electrons rms (before gain);
* back to the ``ir`` scale: ``(count + read) * gain / full_scale_e``.

So the output variance at signal s is ``s * gain / full_scale_e + (read_noise_e * gain /
full_scale_e)^2``. Defaults (4000 e- full scale, 4 e- read noise) are typical of the small
(1.4 um - 3 um) global/rolling-shutter pixels of RealSense IR imagers: about 2 grey levels rms at
mid-grey. All randomness comes from the caller's ``rng`` (seeded per frame).
"""

from __future__ import annotations

import numpy as np


def add_ir_noise(
    ir: np.ndarray,
    rng: np.random.Generator,
    *,
    full_scale_e: float = 4000.0,
    gain: float = 1.0,
    read_noise_e: float = 4.0,
    dark_level: float = 0.0,
) -> np.ndarray:
    """Shot + read noise on a linear IR image.

    ``ir``: (H, W) (or any shape) float array, linear, 1.0 = full scale, negatives treated as 0.
    ``dark_level``: a constant offset added after the noise (ir units, e.g. a black level).
    Returns float32 of the same shape (may be slightly negative from read noise; ``to_uint8``
    clips). Deterministic for a given ``rng`` state."""
    if full_scale_e <= 0 or gain <= 0 or read_noise_e < 0:
        raise ValueError("full_scale_e and gain must be > 0 and read_noise_e >= 0")
    x = np.clip(np.asarray(ir, dtype=np.float64), 0.0, None)
    k = gain / full_scale_e  # ir units per electron
    count = rng.poisson(x / k).astype(np.float64)
    if read_noise_e > 0:
        count += rng.normal(0.0, read_noise_e, x.shape)
    return (count * k + dark_level).astype(np.float32)


def to_uint8(ir: np.ndarray, exposure: float = 1.0, gamma: float = 1.0) -> np.ndarray:
    """Linear IR (1.0 = full scale) -> 8-bit: ``round(255 * clip(ir * exposure, 0, 1) ** (1 /
    gamma))``. ``gamma = 1`` (default) keeps it linear, as IR depth imagers output. Returns uint8
    of the same shape."""
    x = np.clip(np.asarray(ir, dtype=np.float64) * exposure, 0.0, 1.0)
    if gamma != 1.0:
        x = x ** (1.0 / gamma)
    return np.round(x * 255.0).astype(np.uint8)
