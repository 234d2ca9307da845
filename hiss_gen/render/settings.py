"""Render settings shared by every backend (pydantic, one docstring per field)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from hiss_gen.errors import closest, unknown_name


def _range(lo: float, hi: float | None = None):
    """A ``(lo, hi)`` range validator: lo <= hi, both within [lo_ok, hi_ok]."""

    def check(v: tuple[float, float]) -> tuple[float, float]:
        a, b = float(v[0]), float(v[1])
        if a > b:
            raise ValueError(f"range must be (lo, hi) with lo <= hi, got {v}")
        if a < lo or (hi is not None and b > hi):
            raise ValueError(f"range {v} must lie within [{lo}, {hi if hi is not None else 'inf'}]")
        return a, b

    return check


IR_INTEGRATORS: tuple[str, ...] = ("hiss_ir", "path", "mnee")
#: the IR pair's Mitsuba samplers; "auto": stratified when spp_ir is a square, else independent
IR_SAMPLERS: tuple[str, ...] = ("auto", "independent", "stratified", "multijitter", "ldsampler")
DENOISERS: tuple[str, ...] = ("oidn", "none")
#: OIDN filter qualities (``RenderSettings.denoise_quality``); "fast" runs a smaller network
#: than "high" (bench/RESULTS.md, issue 12)
DENOISE_QUALITIES: tuple[str, ...] = ("fast", "balanced", "high")
PASSES: tuple[str, ...] = ("gt", "color", "ir")


def check_ir_sampler(v: str, name: str = "ir_sampler") -> str:
    """``v`` if it is one of :data:`IR_SAMPLERS`, else ValueError naming ``name`` and the allowed values."""
    if v not in IR_SAMPLERS:
        raise ValueError(
            f"unknown {name} {v!r}{closest(v, IR_SAMPLERS)}; allowed: {', '.join(IR_SAMPLERS)}"
        )
    return v


def check_sampler_spp(
    sampler: str, spp: int, spp_name: str = "spp_ir", sampler_name: str = "ir_sampler"
) -> None:
    """ValueError when ``sampler`` would silently render another count than ``spp``."""
    real = sampler_spp(sampler, spp)
    if real != spp:
        takes = {
            "ldsampler": "a square power of two: 1, 4, 16, 64, ...",
            "stratified": "a square: 1, 4, 9, 16, ...",
        }
        raise ValueError(
            f"{spp_name} {spp} with {sampler_name} {sampler}: Mitsuba's {sampler} takes {takes[sampler]} "
            f"samples and would render {real}; choose such a count, or {sampler_name} multijitter "
            f"(any count)"
        )


def sampler_spp(sampler: str, spp: int) -> int:
    """The samples per pixel Mitsuba's ``sampler`` really takes when asked for ``spp``: stratified
    rounds up to a square, ldsampler to a square power of two (1, 4, 16, 64, ...); the others
    (and "auto", which picks stratified only for squares) take any count."""
    import math

    if sampler == "stratified":
        r = math.isqrt(spp)
        return (r + (r * r < spp)) ** 2
    if sampler == "ldsampler":
        n = 1
        while n < spp:
            n *= 4
        return n
    return spp


def check_passes(passes) -> list[str]:
    """``passes`` (a name or a sequence) as a list, each one of :data:`PASSES`, else the
    error naming the closest."""

    passes = [passes] if isinstance(passes, str) else list(passes)
    for p in passes:
        if p not in PASSES:
            raise unknown_name("render pass", p, PASSES)
    return passes


_RANGES = {
    "ir_ambient": _range(0.0),
    "projector_power": _range(0.0),
    "light_power": _range(1e-6),
    "light_temperature_range": _range(1000.0, 40000.0),
    "sky_radiance": _range(0.0),
}


def ir_model_for(settings: "RenderSettings", rig):
    """The IR sensor model a frame renders with: ``rig.ir_model`` (an
    :class:`hiss_gen.spec.IRModel`) with the settings' non-None overrides applied."""
    m = rig.ir_model
    upd = {
        k: v
        for k, v in (
            ("ambient", settings.ir_ambient),
            ("dot_level", settings.ir_dot_level),
            ("full_scale_e", settings.ir_full_scale_e),
            ("read_noise_e", settings.ir_read_noise_e),
        )
        if v is not None
    }
    return m.model_copy(update=upd) if upd else m


class RenderSettings(BaseModel):
    """How to render (not what: that is the Scene). Frozen; change with ``model_copy(update=...)``.

    Sampling, lighting ranges and IR exposure. Every range is sampled per frame by
    :func:`hiss_gen.render.lighting.sample_lighting` from ``seed`` (so separate ``render`` calls
    for the passes of one frame share the lighting)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    # -- sampling ---------------------------------------------------------------------------
    spp_rgb: int = Field(16, ge=1, description="samples per pixel of the colour pass")
    spp_ir: int = Field(
        16, ge=1, description="samples per pixel of each IR image (16 is enough for SGBM)"
    )
    ir_sampler: str = Field(
        "auto",
        description="Mitsuba sampler of the IR pair: auto (stratified when spp_ir is a square, else "
        "independent) | independent | stratified | multijitter | ldsampler",
    )
    gt_light_points: int = Field(
        1,
        ge=1,
        description="Mitsuba (LLVM/CUDA): points per light of the ground-truth rgb's direct light. 1: "
        "each light's centre, the same point every frame (hard shadows, no noise, one shadow ray per light); "
        "N: a jittered grid of N points (soft shadows, with noise)",
    )
    gt_light_samples: int = Field(
        16,
        ge=1,
        description="Blender, and Mitsuba's scalar variant: light samples per pixel of the "
        "ground-truth diffuse-shaded rgb (rendered at the pixel centres with 1 camera ray, so it aligns with "
        "depth and masks); the LLVM/CUDA variants use gt_light_points",
    )
    bounces: int = Field(
        2,
        ge=1,
        description="colour pass: diffuse bounces that gather light (1 = direct light only, "
        "2 = plus one interreflection); glossy, glass and mirror events do not count",
    )
    ir_bounces: int = Field(
        1,
        ge=1,
        description="IR pass: diffuse bounces that gather light (1 = projector dots and "
        "ambient, seen directly, through glass and in metal; 2 adds an interreflection at about "
        "twice the cost)",
    )
    max_depth: int = Field(
        12, ge=2, description="longest path in vertices, glass and mirror events included"
    )
    ir_integrator: str = Field(
        "hiss_ir",
        description="IR glass model: 'hiss_ir' (projector shadow rays cross glass with "
        "Fresnel transmittance; both backends), 'path' (a plain path tracer: glass shadows the dots) "
        "or 'mnee' (Blender only: Cycles' MNEE shadow caustics, refracted dots through simple glass)",
    )
    seed: int | None = Field(
        None,
        ge=0,
        description="frame seed: lighting is drawn from it; None draws lighting from the "
        "rng passed to render()",
    )
    threads: int | None = Field(None, ge=1, description="render threads (None: all cores)")
    variant: str | None = Field(
        None,
        description="Mitsuba variant (None: llvm_ad_rgb when libLLVM >= 16 is found, else scalar_rgb)",
    )

    # -- IR sensor (None: the rig's sensor model, ``StereoRig.ir_model``) --------------------
    ir_noise: bool = Field(
        True, description="add shot + read noise (hiss_gen.sensor.add_ir_noise) to the IR images"
    )
    ir_dot_level: float | None = Field(
        None,
        gt=0,
        description="override of the rig's ir_model.dot_level: fixed IR exposure, shared by "
        "both IR cameras, as the image value (1 = full scale) of a full-intensity dot of the nominal "
        "projector on a surface of IR albedo 0.5 facing it at the view's target distance",
    )
    ir_exposure: float | None = Field(
        None,
        gt=0,
        description="fixed IR exposure (image value per unit radiance) for both cameras, "
        "overriding the one derived from the dot level",
    )
    ir_ambient: tuple[float, float] | None = Field(
        None,
        description="override of the rig's ir_model.ambient: per-frame range of the IR ambient "
        "level, (dimmed room-light irradiance) / (projector dot irradiance) at the view target",
    )
    projector_power: tuple[float, float] = Field(
        (0.7, 1.3),
        description="per-frame range of the multiplier on rig.projector.power (the exposure "
        "uses the nominal power, so this varies dot brightness as on a real sensor)",
    )
    ir_full_scale_e: float | None = Field(
        None,
        gt=0,
        description="override of the rig's ir_model.full_scale_e (electrons at full scale)",
    )
    ir_read_noise_e: float | None = Field(
        None, ge=0, description="override of the rig's ir_model.read_noise_e (electrons rms)"
    )

    # -- room lights (colour, ground truth; dimmed in IR) -------------------------------------
    light_on_prob: float = Field(
        0.8,
        ge=0,
        le=1,
        description="probability that each room light is on (at least one always is)",
    )
    light_power: tuple[float, float] = Field(
        (0.5, 1.6),
        description="per-frame range of the multiplier on each light's power (log-uniform)",
    )
    light_temperature_jitter: float = Field(
        600.0, ge=0, description="per-frame colour temperature jitter, kelvin (uniform +-)"
    )
    light_temperature_range: tuple[float, float] = Field(
        (2200.0, 8000.0), description="colour temperatures are clipped to this range, kelvin"
    )
    light_position_jitter: float = Field(
        0.3,
        ge=0,
        description=(
            "horizontal jitter of each light, metres (uniform +-, kept in the room); "
            "drawn once per scene (lamps stay put between views)"
        ),
    )
    default_light_power: float = Field(
        150.0, gt=0, description="power (W) of the ceiling light added when a scene has none"
    )
    sky_radiance: tuple[float, float] = Field(
        (0.0, 0.6),
        description=(
            "per-frame range of the daylight (constant environment) radiance; only "
            "used when the room has windows"
        ),
    )

    # -- colour output --------------------------------------------------------------------------
    color_key: float = Field(
        0.18,
        gt=0,
        description="auto exposure of the colour/rgb images: log-average luminance maps to this value",
    )
    color_exposure: float | None = Field(
        None,
        gt=0,
        description="fixed colour exposure (multiplier on radiance) instead of the auto exposure",
    )
    denoise: str = Field(
        "oidn",
        description="colour pass denoiser: 'oidn' (Intel Open Image Denoise on the linear HDR "
        "colour before exposure, guided by albedo and normal AOVs; Mitsuba through the pyoidn "
        "binding, Blender through Cycles' built-in OIDN) or 'none'. Never applied to the projector "
        "dots of the IR images: they are the signal (see ir_room_denoise)",
    )
    ir_room_denoise: Literal["smooth", "oidn", "none"] = Field(
        "smooth",
        description="IR pass: take the Monte Carlo noise out of the room light's "
        "component alone (lamps, daylight) before it is mixed with the projector's dots, which stay "
        "as rendered. 'smooth': its irradiance (room / albedo) smoothed over 3 px, times the albedo "
        "(hiss_gen.render.post.smooth_room_light; cheap); 'oidn': Intel Open Image Denoise guided by "
        "albedo and normal (keeps shading edges; about 20x the time; Mitsuba only); 'none'. Why: that "
        "component is a few samples per pixel of smooth light scaled up to the rig's ambient ratio, "
        "and its noise was most of the images' noise (figures: bench/RESULTS.md)",
    )
    denoise_quality: str = Field(
        "fast",
        description="OIDN quality of the colour denoiser: 'fast' (default: about as close to "
        "a high-spp reference as 'high', and faster; bench/throughput_bench.py, figures in "
        "bench/RESULTS.md), 'balanced' or 'high'",
    )
    gt_ambient: float = Field(
        0.15,
        ge=0,
        description="ambient fraction added to the direct-only ground-truth rgb (albedo * this * mean light)",
    )

    @field_validator(
        "ir_ambient", "projector_power", "light_power", "light_temperature_range", "sky_radiance"
    )
    @classmethod
    def _check_range(cls, v, info):
        return None if v is None else _RANGES[info.field_name](v)

    @field_validator("denoise")
    @classmethod
    def _check_denoise(cls, v: str) -> str:
        if v not in DENOISERS:
            raise ValueError(
                f"unknown denoise {v!r}{closest(v, DENOISERS)}; allowed: {', '.join(DENOISERS)}"
            )
        return v

    @field_validator("denoise_quality")
    @classmethod
    def _check_denoise_quality(cls, v: str) -> str:
        if v not in DENOISE_QUALITIES:
            raise ValueError(
                f"unknown denoise_quality {v!r}{closest(v, DENOISE_QUALITIES)}; allowed: "
                f"{', '.join(DENOISE_QUALITIES)}"
            )
        return v

    @field_validator("ir_sampler")
    @classmethod
    def _check_sampler(cls, v: str) -> str:
        return check_ir_sampler(v)

    @model_validator(mode="after")
    def _check_sampler_spp(self):
        check_sampler_spp(self.ir_sampler, self.spp_ir, "spp_ir", "ir_sampler")
        return self

    @field_validator("ir_integrator")
    @classmethod
    def _check_integrator(cls, v: str) -> str:
        if v not in IR_INTEGRATORS:
            raise ValueError(
                f"unknown ir_integrator {v!r}{closest(v, IR_INTEGRATORS)}; allowed: {', '.join(IR_INTEGRATORS)}"
            )
        return v
