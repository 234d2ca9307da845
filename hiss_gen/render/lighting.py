"""Per-frame lighting: which room lights are on, their power, colour temperature and placement,
the IR ambient level, the projector power and daylight, drawn from a seeded rng.

Renderer-neutral (numpy + pydantic). Units: power watts, temperature kelvin, positions metres
(world, +z up), ``rgb`` linear sRGB with luminance 1. The IR pass turns the sampled *ambient
ratio* into a room-light scale and a fixed exposure with :func:`ir_calibration`, which needs the
view (the exposure is set for the view's target distance, the same for both IR cameras).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict

from hiss_gen.render.settings import ir_model_for
from hiss_gen.spec import Light, Pose, Scene, View
from hiss_gen.render.post import lighting_rng
from hiss_gen.sensor import rig_poses

#: IR albedo of the reference surface of ``IRModel.dot_level``.
REFERENCE_IR_ALBEDO = 0.5
SKY_TEMPERATURE = 7500.0
_PLACEMENT_STREAM = 0x1A3B  # the per-scene stream of the light position jitter


class LightState(BaseModel):
    """One room light in one frame: the scene's light with this frame's jitter applied."""

    model_config = ConfigDict(frozen=True)

    light: Light
    on: bool
    rgb: tuple[float, float, float]


class FrameLighting(BaseModel):
    """Lighting of one frame (stored in the frame metadata via ``model_dump()``).

    ``ir_light_scale`` and ``ir_exposure`` are ``None`` until :func:`calibrate` fills them for a
    view."""

    model_config = ConfigDict(frozen=True)

    lights: tuple[LightState, ...]
    sky_radiance: float = 0.0
    sky_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ir_ambient_ratio: float
    projector_power: float  # the projector's Mitsuba scale this frame (rig power x multiplier)
    ir_light_scale: float | None = None
    ir_exposure: float | None = None
    ir_target_distance: float | None = None


def blackbody_rgb(temperature: float) -> tuple[float, float, float]:
    """Linear sRGB colour (luminance 1, non-negative) of a black body at ``temperature`` kelvin.

    Planck's law integrated against the CIE 1931 observer (Wyman, Sloan and Shirley 2013
    multi-lobe fit), XYZ -> linear sRGB (D65). 6500 K gives roughly (1, 1, 1)."""
    lam = np.arange(380.0, 781.0, 5.0)  # nm

    def g(x, mu, s1, s2):
        s = np.where(x < mu, s1, s2)
        return np.exp(-0.5 * ((x - mu) / s) ** 2)

    xb = (
        1.056 * g(lam, 599.8, 37.9, 31.0)
        + 0.362 * g(lam, 442.0, 16.0, 26.7)
        - 0.065 * g(lam, 501.1, 20.4, 26.2)
    )
    yb = 0.821 * g(lam, 568.8, 46.9, 40.5) + 0.286 * g(lam, 530.9, 16.3, 31.1)
    zb = 1.217 * g(lam, 437.0, 11.8, 36.0) + 0.681 * g(lam, 459.0, 26.0, 13.8)
    lm = lam * 1e-9
    planck = 1.0 / (lm**5 * (np.exp(1.438776877e-2 / (lm * temperature)) - 1.0))
    xyz = np.array([np.sum(planck * xb), np.sum(planck * yb), np.sum(planck * zb)])
    m = np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]])
    rgb = np.clip(m @ xyz, 0.0, None)
    rgb /= float(np.dot([0.2126, 0.7152, 0.0722], rgb))
    return tuple(float(c) for c in rgb)


def _default_light(scene: Scene, power: float) -> Light:
    """A 0.6 m square ceiling panel at the room centre, facing down (for scenes without lights)."""
    sz = scene.room.size[2]
    return Light(
        name="default_ceiling",
        kind="area",
        pose=Pose(position=(0.0, 0.0, sz - 0.02)),
        size=(0.6, 0.6),
        power=power,
        temperature=4000.0,
    )


def sample_lighting(scene: Scene, rng: np.random.Generator, settings) -> FrameLighting:
    """Draw one frame's lighting from ``settings`` (a :class:`RenderSettings`).

    Per light, in scene order: on/off (at least one light is on), power multiplier (log-uniform in
    ``settings.light_power``), temperature (+- ``light_temperature_jitter``, clipped). Then the IR
    ambient ratio, the projector power and the daylight level. Draw order is fixed, so the same
    rng state gives the same lighting.

    The horizontal position jitter (kept 5 cm inside the room) is drawn once per *scene*, from
    ``scene.seed``'s own stream: lamps do not move between the views of a room, and static light
    geometry lets the renderer keep the scene's acceleration structure between views (moving a
    panel rebuilds it: 0.3 CPU-s per pass at 640x360 on the kitchen)."""
    lights = list(scene.lights) or [_default_light(scene, settings.default_light_power)]
    half = np.array(scene.room.size[:2]) / 2 - 0.05
    lo_p, hi_p = settings.light_power
    t_lo, t_hi = settings.light_temperature_range
    states: list[LightState] = []
    on = rng.random(len(lights)) < settings.light_on_prob
    if not on.any():
        on[int(rng.integers(len(lights)))] = True
    place = np.random.default_rng(
        np.random.SeedSequence([int(scene.seed) % 2**63, _PLACEMENT_STREAM])
    )
    for light, is_on in zip(lights, on):
        mult = math.exp(rng.uniform(math.log(lo_p), math.log(hi_p)))
        temp = float(
            np.clip(
                light.temperature + rng.uniform(-1, 1) * settings.light_temperature_jitter,
                t_lo,
                t_hi,
            )
        )
        j = settings.light_position_jitter
        xy = np.array(light.pose.position[:2]) + place.uniform(-j, j, 2)
        xy = np.clip(xy, -half, half) if scene.room.size[0] > 0 else xy
        pos = (float(xy[0]), float(xy[1]), float(light.pose.position[2]))
        new = light.model_copy(
            update={
                "pose": Pose(position=pos, quat=light.pose.quat),
                "power": float(light.power * mult),
                "temperature": temp,
            }
        )
        states.append(LightState(light=new, on=bool(is_on), rgb=blackbody_rgb(temp)))
    ratio = float(rng.uniform(*ir_model_for(settings, scene.rig).ambient))
    proj = float(rng.uniform(*settings.projector_power)) * scene.rig.projector.power
    sky = float(rng.uniform(*settings.sky_radiance)) if scene.room.windows > 0 else 0.0
    return FrameLighting(
        lights=tuple(states),
        ir_ambient_ratio=ratio,
        projector_power=proj,
        sky_radiance=sky,
        sky_rgb=blackbody_rgb(SKY_TEMPERATURE),
    )


def frame_lighting(
    scene: Scene,
    view: View,
    settings,
    rng: np.random.Generator,
    lighting: FrameLighting | None = None,
) -> FrameLighting:
    """The lighting a backend renders a frame with: ``lighting`` if given, else drawn by
    :func:`sample_lighting` from ``settings.seed``'s own stream (or ``rng`` when no seed is set,
    see :func:`hiss_gen.render.post.lighting_rng`), then calibrated for ``view``. The same on
    every backend, so Mitsuba and Blender frames of one seed share their lighting."""

    if lighting is None:
        lighting = sample_lighting(scene, lighting_rng(settings, rng), settings)
    return ir_calibration(scene, view, lighting, settings)


def light_irradiance(light: Light, point: np.ndarray) -> float:
    """Unoccluded irradiance (W/m^2) of ``light`` at world ``point`` (3,) on a surface facing the
    light (small-source approximation). Area lights are Lambertian and face -z of their pose."""
    p = np.asarray(light.pose.position, dtype=np.float64)
    d = np.asarray(point, dtype=np.float64) - p
    r2 = max(float(d @ d), 1e-6)
    if light.kind == "point":
        return light.power / (4 * math.pi * r2)
    down = -light.pose.matrix()[:3, 2]
    cos_e = max(0.0, float(d @ down) / math.sqrt(r2))
    if light.kind == "spot":
        return light.power / (4 * math.pi * r2) * (cos_e > math.cos(math.radians(SPOT_CUTOFF_DEG)))
    return light.power * cos_e / (math.pi * r2)


SPOT_CUTOFF_DEG = 50.0
SPOT_BEAM_DEG = 40.0


def ir_calibration(scene: Scene, view: View, lighting: FrameLighting, settings) -> FrameLighting:
    """Fill ``ir_light_scale``, ``ir_exposure`` and ``ir_target_distance`` for ``view``.

    Radiance of a Lambertian surface of albedo rho at distance z facing a Mitsuba projector of
    power P is ``rho * P / z**2`` per unit pattern value, so

    * exposure (image value per unit radiance) = ``dot_level * z**2 / (0.5 * P_nominal)``, with
      z the projector-to-target distance clipped to the rig's depth range (or
      ``settings.ir_exposure`` when set);
    * room lights in IR = power * ir_fraction * ``ir_light_scale``, chosen so that the lights'
      irradiance at the target is ``ir_ambient_ratio`` x the dot irradiance (pi * P / z**2)."""

    rig = scene.rig
    proj_pos = rig_poses(rig, view.cam_to_world)["projector"][:3, 3]
    target = np.asarray(view.target, dtype=np.float64)
    z = float(np.linalg.norm(target - proj_pos))
    z = float(np.clip(z if np.isfinite(z) and z > 1e-6 else 1.0, rig.min_depth, rig.max_depth))
    nominal = max(rig.projector.power, 1e-12)
    dot_level = ir_model_for(settings, rig).dot_level
    exposure = settings.ir_exposure or dot_level * z * z / (REFERENCE_IR_ALBEDO * nominal)
    p = lighting.projector_power
    e_lights = sum(
        light_irradiance(s.light, target) * s.light.ir_fraction for s in lighting.lights if s.on
    )
    scale = lighting.ir_ambient_ratio * math.pi * p / (z * z) / e_lights if e_lights > 0 else 0.0
    return lighting.model_copy(
        update={
            "ir_light_scale": float(scale),
            "ir_exposure": float(exposure),
            "ir_target_distance": z,
        }
    )
