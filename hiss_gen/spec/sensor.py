"""The sensor model a rig carries: how its IR imager renders the projector's dots
(:class:`IRModel`) and how its on-chip matcher turns the IR pair into raw depth
(:class:`MatcherConfig`). Plain validated data, so a scene JSON (which holds the rig) re-renders
a frame with the sensor it was made with, and ``hiss-gen calibrate`` can write fitted values into
a rig YAML file.

Units: grey levels are 8-bit values (0..255); image values of :class:`IRModel` are linear with
1.0 = the IR sensor's full scale; lengths in pixels are at the rig's IR resolution.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator


class _Data(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class IRModel(_Data):
    """The IR imager's appearance: exposure, ambient light, optics and noise.

    Each frame's linear IR image is ``exposure * (dots + ambient)`` (the renderer's), dimmed
    towards the corners by the lens (``vignetting``), scaled by the exposure and gain the camera
    chose (``exposure``: auto or manual), blurred by the lens PSF, given shot and read noise,
    offset by the black level and quantised to 8 bits (:func:`hiss_gen.render.post.ir_sensor`).
    ``hiss-gen calibrate`` fits these against real captures.

    Exposure. ``manual``: fixed, from ``dot_level`` at the view's target distance (the old
    model; a capture recorded with manual exposure). ``auto`` (a D4xx's default): per frame the
    exposure and gain are chosen so that the mean of the left IR image over the central
    ``ae_roi`` reaches ``ae_setpoint`` (both IR cameras share them), exposure first within
    ``exposure_range``, then analog gain within ``gain_range`` (gain > 1 amplifies shot and
    read noise, as Intel's tuning guide warns). The room light stays a ratio to the projector
    (``ambient``), so a rig gives the same background level, dot contrast and noise in any
    room: the camera, not the lamps, sets the brightness."""

    ambient: tuple[float, float] = Field(
        (0.1, 0.5),
        description="per-frame range of the IR ambient level: (dimmed room-light "
        "irradiance) / (projector dot irradiance) at the view target; a real sensor indoors "
        "shows a bright ambient-lit background between the dots",
    )
    dot_level: float = Field(
        0.45,
        gt=0,
        description="exposure: the image value (1 = full scale) of a full-intensity "
        "dot of the nominal projector on a surface of IR albedo 0.5 facing it at the view's "
        "target distance",
    )
    blur_sigma: float = Field(
        0.0,
        ge=0,
        le=10,
        description="lens/sensor point-spread function: Gaussian sigma in IR "
        "pixels at the rig's resolution, applied to the linear image before noise (0 = none)",
    )
    full_scale_e: float = Field(4000.0, gt=0, description="electrons at full scale (shot noise)")
    read_noise_e: float = Field(4.0, ge=0, description="read noise, electrons rms")
    black_level: float = Field(
        0.0,
        ge=0,
        le=0.5,
        description="constant offset added after the noise (image units, 1 = full scale)",
    )
    exposure: Literal["manual", "auto"] = Field(
        "manual",
        description="'auto': exposure and gain follow the image to ae_setpoint (a D4xx's "
        "default); 'manual': fixed, from dot_level",
    )
    ae_setpoint: float = Field(
        0.28,
        gt=0,
        lt=1,
        description="auto exposure: the mean linear image value (1 = full scale) "
        "over ae_roi that the camera drives the left IR image to (0.28 = 71 grey)",
    )
    ae_roi: tuple[float, float] = Field(
        (0.2, 0.8),
        description="auto exposure: the region metered, rows and columns from lo to hi "
        "as fractions of the image (0.2-0.8: the central 60 %)",
    )
    exposure_range: tuple[float, float] = Field(
        (0.002, 1.0),
        description="auto exposure: exposure limits, as the image value of a "
        "full-intensity dot of the nominal projector on an albedo-0.5 surface 1 m away",
    )
    gain_range: tuple[float, float] = Field(
        (1.0, 4.0),
        description="auto exposure: analog gain limits (1 = the sensor's lowest); gain "
        "is raised only when the exposure is at its upper limit",
    )
    ae_max_saturated: float = Field(
        0.01,
        ge=0,
        le=1,
        description="auto exposure: highlight guard, the largest fraction of the "
        "whole left image let clip at full scale before noise (a lamp, a sunlit window or a "
        "sharp, bright dot field darkens the frame instead of burning out; a real D415 frame clips "
        "0.015 %; 1 = no guard)",
    )
    vignetting: float = Field(
        0.0,
        ge=0,
        le=12,
        description="lens relative illumination cos(theta)^n (theta the pixel's "
        "angle off the optical axis): 0 = none, 4 = the natural cos^4 law (a real D415 at 640x360: "
        "outer ring / centre 0.41)",
    )

    @field_validator("ambient")
    @classmethod
    def _range(cls, v: tuple[float, float]) -> tuple[float, float]:
        a, b = float(v[0]), float(v[1])
        if not 0 <= a <= b:
            raise ValueError(f"ambient must be (lo, hi) with 0 <= lo <= hi, got {v}")
        return a, b

    @field_validator("ae_roi")
    @classmethod
    def _roi(cls, v: tuple[float, float]) -> tuple[float, float]:
        a, b = float(v[0]), float(v[1])
        if not 0 <= a < b <= 1:
            raise ValueError(f"ae_roi must be (lo, hi) with 0 <= lo < hi <= 1, got {v}")
        return a, b

    @field_validator("exposure_range")
    @classmethod
    def _exposure_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        a, b = float(v[0]), float(v[1])
        if not 0 < a <= b <= 1e6:
            raise ValueError(f"exposure_range must be (lo, hi) with 0 < lo <= hi <= 1e6, got {v}")
        return a, b

    @field_validator("gain_range")
    @classmethod
    def _gain_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        a, b = float(v[0]), float(v[1])
        if not 1 <= a <= b <= 64:
            raise ValueError(f"gain_range must be (lo, hi) with 1 <= lo <= hi <= 64, got {v}")
        return a, b


#: OpenCV SGBM modes by name (``cv2.STEREO_SGBM_MODE_*``).
SGBM_MODES: tuple[str, ...] = ("sgbm", "hh", "3way", "hh4")


class MatcherConfig(_Data):
    """The matcher's settings (OpenCV semi-global matching standing in for the on-chip one).
    ``None`` means "derive from the rig" (see :func:`hiss_gen.sensor.sgbm_params`).

    * ``mode``: OpenCV SGBM variant: ``sgbm`` (5 directions), ``hh`` (8 directions, full
      2-pass), ``3way``, ``hh4``. Default ``sgbm`` (best EPE-per-second trade-off measured in
      ``bench/sgbm_bench.py``; ``hh`` is slightly more accurate at ~2-3x the time).
    * ``num_disparities``: search range (multiple of 16); default covers fx*b/min_depth -
      min_disparity, rounded up to 16, capped at ``max_num_disparities``. A real D415 searches
      128 at every resolution; set 128 to reproduce its larger minimum depth at 1280x720.
    * ``min_disparity``: the search's start (the RealSense "disparity shift"); default
      floor(fx*b/max_depth) (farther surfaces are not searched).
    * ``left_band``: columns blanked on the left (px at the rig's resolution). OpenCV blanks
      ``min_disparity + num_disparities`` columns, where the search range leaves the right image;
      a smaller band pads the images so that the columns between keep the matches their
      truncated search range still holds (a real D415 at 640x360 blanks about 64 columns while
      searching 128 disparities). ``None``: OpenCV's band. Pixels at the rig's resolution
      (``hiss_gen.sensor.rescale_rig`` scales it with the width).
    * ``block_size``: odd matching window; default 5 at 640 px width, scaled by sqrt(width/640)
      (7 at 1280x720), at least 3.
    * ``p1_factor``/``p2_factor``: smoothness penalties P1/P2 = factor * block_size^2 (grey).
    * ``uniqueness_ratio`` (percent), ``disp12_max_diff`` (left-right check, px; < 0 disables),
      ``pre_filter_cap`` (clip of the x-derivative prefilter).
    * ``speckle_window_size``: max area (px at 640x360, scaled by the pixel count) of a blob
      removed as a speckle; ``speckle_range``: max disparity variation inside a blob (px).
    * ``texture_threshold``: invalidate pixels whose left-image standard deviation over a
      ``texture_window`` box (default 2 * block_size - 1) is below this (grey levels), measured
      after a Gaussian blur of ``texture_blur`` px (at 640 px width, scaled with the width) so
      that sensor noise alone does not count as texture; 0 disables. The D415's texture
      threshold: large dark or textureless areas get no depth, small gaps between dots do.
    * ``median``: 3 or 5 applies a median filter to the valid disparities (invalid stays
      invalid); 0 disables.
    * ``blank_left_band``: blank a left band at all (the real D415 does); False pads the images
      by the whole search range, so every column gets a (truncated) search.
    """

    mode: Literal["sgbm", "hh", "3way", "hh4"] = "sgbm"
    num_disparities: int | None = Field(default=None, gt=0)
    max_num_disparities: int = Field(default=256, gt=0)
    min_disparity: int | None = None
    left_band: int | None = Field(default=None, ge=0)
    block_size: int | None = Field(default=None, ge=1, le=31)
    p1_factor: float = Field(default=8.0, ge=0)
    p2_factor: float = Field(default=32.0, ge=0)
    uniqueness_ratio: int = Field(default=10, ge=0, le=100)
    disp12_max_diff: int = 1
    pre_filter_cap: int = Field(default=31, ge=1, le=63)
    speckle_window_size: int = Field(default=100, ge=0)
    speckle_range: int = Field(default=2, ge=0)
    texture_threshold: float = Field(default=2.0, ge=0)
    texture_window: int | None = Field(default=None, ge=1)
    texture_blur: float = Field(default=1.0, ge=0)
    median: Literal[0, 3, 5] = 0
    blank_left_band: bool = True
