"""Scene + view + pass -> Mitsuba ``load_dict`` tree, in one pure function (:func:`compile_scene`).

Passes (the renderer's "gt" pass renders ``gt_rgb`` alone on JIT variants, ``gt`` + ``gt_rgb``
on scalar ones):

* ``gt_rgb``: left IR camera, one sample exactly at each pixel centre (``stratified`` without
  jitter, ``box`` filter: no blending across depth edges), diffuse materials (true albedo and
  textures), room lights. JIT variants: the ``hiss_gt_rgb`` integrator returns the
  direct-light shading plus albedo, hit flag, position, normal and the shape's registry id (the
  backend maps ids to labels). Scalar: ``aov`` + ``direct``, shading and albedo only.
* ``gt``: same camera, ``aov`` integrator (depth, position, shading normal, albedo) where every
  shape's diffuse albedo *encodes* its labels: R = instance id / 65536, G = class / 4 (0
  background, 1 S, 2 T, 3 D), exact in float32 (:func:`decode_labels`). Used on scalar variants.
* ``color``: colour camera, true materials, room lights (and daylight), projector off; on JIT
  variants ``hiss_ir`` also returns the first hit's albedo and normal (the denoiser's guides).
* ``ir``: both IR cameras in one launch (a ``batch`` sensor ``ir_pair`` holding ``ir_left`` and
  ``ir_right``: one trace and one kernel per frame instead of two), true materials in the near-IR
  (grey: ``ir_albedo``, IR metal reflectances), room lights scaled to the IR ambient level, the
  projector on (scene emitter ``projector``), and the ``hiss_ir`` integrator (projector shadow
  rays cross glass) or Mitsuba's ``path``.

Conventions: OpenCV cameras are converted once here (:func:`cv_to_mitsuba`); Mitsuba's
``principal_point_offset_x/_y`` are fractions of the film width/height with the sign measured in
the tests (cx = W/2 - 0.5 - offset_x * W). Meshes (and area-light panels) are in-memory
``mi.Mesh`` objects in world space, bitmaps are ``mi.Bitmap`` copies, the room lights' point and
spot emitters and the daylight are instantiated one by one (:func:`own_emitter`: else Mitsuba's
loader merges equal spectra of different lights, see there); everything else is plain dicts, so a
tree can be inspected, and loaded more than once.

A loaded tree serves every view of its scene: :func:`view_params` gives the parameters that
change from view to view (cameras, projector, light powers, colours and placement) and
:func:`structure_key` what must not change for that.
"""

from __future__ import annotations

import math

import numpy as np

from hiss_gen.errors import ConfigError, unknown_name
from hiss_gen.render.lighting import SPOT_BEAM_DEG, SPOT_CUTOFF_DEG, FrameLighting, ir_calibration
from hiss_gen.render.shading import (
    CONDUCTOR_IR,
    IR_BLEND_MIN,
    IR_ROOM_RGB,  # noqa: F401
    analytic_sphere,
    gt_albedo,
    ir_reflectance_map,
    ir_texture,
    map_image,
    safe_name,
    scene_shapes,
    texture_image,
)
from hiss_gen.spec import CameraIntrinsics, Material, Scene, View
from hiss_gen.render.meshes import MeshCache
from hiss_gen.render.meshes import place, planar_uv
from hiss_gen.render.mitsuba.meshes import build_mi_mesh
from hiss_gen.render.mitsuba.variant import ensure_variant, warn_once
from hiss_gen.sensor import projector_image, rig_poses

PASS_NAMES: tuple[str, ...] = ("gt", "gt_rgb", "color", "ir")
ID_SCALE = 65536.0
CLS_SCALE = 4.0
NEAR_CLIP = 0.01


# ---------------------------------------------------------------------------------------------
# cameras


def cv_to_mitsuba(cam_to_world) -> np.ndarray:
    """OpenCV camera->world (4, 4) -> Mitsuba camera->world: ``R_mi = R_cv @ diag(-1, -1, 1)``
    (Mitsuba's camera +x points to the image left, +y up)."""
    m = np.array(cam_to_world, dtype=np.float64)
    m[:3, :3] = m[:3, :3] @ np.diag([-1.0, -1.0, 1.0])
    return m


def intrinsics_to_mitsuba(k: CameraIntrinsics) -> dict:
    """``fov`` (degrees, along x), ``principal_point_offset_x/_y`` for a perspective sensor.

    Mitsuba has square pixels: the vertical focal length follows ``fx``."""
    fov = math.degrees(2.0 * math.atan(0.5 * k.width / k.fx))
    return {
        "fov": fov,
        "fov_axis": "x",
        "principal_point_offset_x": (k.width / 2 - 0.5 - k.cx) / k.width,
        "principal_point_offset_y": (k.height / 2 - 0.5 - k.cy) / k.height,
    }


def camera_dict(
    mi, k: CameraIntrinsics, cam_to_world, spp: int, pixel_centres: bool, sampler: str = "auto"
) -> dict:
    """A ``perspective`` sensor at ``cam_to_world`` (OpenCV axes), its film and sampler.

    ``pixel_centres``: one sample exactly at each pixel centre (ground truth); otherwise ``spp``
    samples with a box filter (the pixel-area integral; the box splat keeps the render
    deterministic) from ``sampler``: "auto" = stratified when ``spp`` is a square, else
    independent; or a Mitsuba sampler plugin name (``hiss_gen.render.settings.IR_SAMPLERS``)."""
    if abs(k.fy - k.fx) > 1e-3 * k.fx:
        raise ConfigError(
            f"camera fx={k.fx} and fy={k.fy} differ: the Mitsuba backend needs square pixels (fx == fy)"
        )
    if pixel_centres:
        sampler = {"type": "stratified", "sample_count": 1, "jitter": False}
    elif sampler != "auto":
        sampler = {"type": sampler, "sample_count": spp}
    elif math.isqrt(spp) ** 2 == spp:
        sampler = {"type": "stratified", "sample_count": spp, "jitter": True}
    else:
        sampler = {"type": "independent", "sample_count": spp}
    return {
        "type": "perspective",
        **intrinsics_to_mitsuba(k),
        "near_clip": NEAR_CLIP,
        "far_clip": 1.0e4,
        "to_world": mi.ScalarTransform4f(cv_to_mitsuba(cam_to_world).tolist()),
        "film": {
            "type": "hdrfilm",
            "width": k.width,
            "height": k.height,
            "pixel_format": "rgb",
            "component_format": "float32",
            "rfilter": {"type": "box"},
            "sample_border": False,
        },
        "sampler": sampler,
    }


# ---------------------------------------------------------------------------------------------
# materials


def _rgb(c) -> dict:
    return {"type": "rgb", "value": [float(x) for x in c]}


def _grey(g: float) -> dict:
    return {"type": "rgb", "value": [float(g)] * 3}


def _bitmap(mi, img: np.ndarray, filter_type: str = "bilinear") -> dict:
    # an mi.Bitmap (a copy), not a TensorXf: the bitmap plugin takes a tensor over, so a tree
    # holding one could be loaded only once
    data = np.array(
        img if img.ndim == 3 else img[..., None], dtype=np.float32, order="C", copy=True
    )
    return {
        "type": "bitmap",
        "bitmap": mi.Bitmap(data),
        "raw": True,
        "filter_type": filter_type,
        "wrap_mode": "repeat",
    }


def _reflectance(mi, m: Material, pass_name: str, albedo):
    """Reflectance texture: the material texture if any (visible), its luminance scaled to
    ``ir_albedo`` (IR), else a constant."""
    if m.texture is None or m.bsdf not in ("diffuse", "plastic"):
        return _grey(albedo) if np.isscalar(albedo) else _rgb(albedo)
    img = texture_image(m.texture)
    if pass_name == "ir":
        return _bitmap(mi, ir_texture(img, m.ir_albedo))
    return _bitmap(mi, img)


def _twosided(b: dict) -> dict:
    return {"type": "twosided", "material": b}


def bsdf_dict(mi, m: Material, pass_name: str) -> dict:
    """Mitsuba BSDF dict of ``m`` for ``pass_name`` ("gt_rgb", "color" or "ir").

    Mapping: diffuse -> ``diffuse``; plastic -> ``plastic``/``roughplastic`` (GGX alpha =
    roughness); dielectric -> ``dielectric``/``roughdielectric``/``thindielectric`` (thin wins);
    conductor -> ``conductor``/``roughconductor`` with Mitsuba's named ``material`` ("none" =
    mirror scaled by ``specular``). gt_rgb: everything ``diffuse`` with :func:`gt_albedo`. IR:
    grey, diffuse/plastic use ``ir_albedo``, metals a grey mirror of their near-IR reflectance,
    and glass/metal get a faint diffuse lobe of weight ``ir_albedo`` (``blendbsdf``). Opaque
    BSDFs are two-sided."""
    if pass_name not in ("gt_rgb", "color", "ir"):
        raise unknown_name("material pass", pass_name, ("gt_rgb", "color", "ir"))
    ir = pass_name == "ir"
    if m.bsdf == "principled":
        return principled_dict(mi, m, pass_name)
    if pass_name == "gt_rgb":
        if m.bsdf in ("diffuse", "plastic") and m.texture is not None:
            return _twosided(
                {"type": "diffuse", "reflectance": _reflectance(mi, m, pass_name, m.albedo)}
            )
        return _twosided({"type": "diffuse", "reflectance": _rgb(gt_albedo(m))})
    if m.bsdf == "diffuse":
        albedo = m.ir_albedo if ir else m.albedo
        return _twosided({"type": "diffuse", "reflectance": _reflectance(mi, m, pass_name, albedo)})
    if m.bsdf == "plastic":
        albedo = m.ir_albedo if ir else m.albedo
        b = {
            "type": "plastic",
            "diffuse_reflectance": _reflectance(mi, m, pass_name, albedo),
            "int_ior": float(m.ior),
        }
        if m.roughness > 0:
            b.update(type="roughplastic", distribution="ggx", alpha=float(m.roughness))
        return _twosided(b)
    if m.bsdf == "dielectric":
        tint = (
            _grey(float(np.max(m.tint))) if ir else _rgb(m.tint)
        )  # glass is clearer in the near-IR than its visible tint
        if m.thin:
            b = {
                "type": "thindielectric",
                "int_ior": float(m.ior),
                "ext_ior": 1.0,
                "specular_transmittance": tint,
            }
        elif m.roughness > 0:
            b = {
                "type": "roughdielectric",
                "distribution": "ggx",
                "alpha": float(m.roughness),
                "int_ior": float(m.ior),
                "ext_ior": 1.0,
                "specular_transmittance": tint,
            }
        else:
            b = {
                "type": "dielectric",
                "int_ior": float(m.ior),
                "ext_ior": 1.0,
                "specular_transmittance": tint,
            }
        return _ir_blend(b, m) if ir else b
    if m.bsdf == "conductor":
        if ir:
            r = (
                CONDUCTOR_IR.get(m.conductor, 0.8)
                if m.conductor != "none"
                else float(np.mean(m.specular))
            )
            b = {"type": "conductor", "material": "none", "specular_reflectance": _grey(r)}
        else:
            b = {
                "type": "conductor",
                "material": m.conductor,
                "specular_reflectance": _rgb(m.specular),
            }
        if m.roughness > 0:
            b.update(type="roughconductor", distribution="ggx", alpha=float(m.roughness))
        return _twosided(_ir_blend(b, m) if ir else b)
    raise unknown_name("material bsdf", m.bsdf, ("diffuse", "plastic", "dielectric", "conductor"))


def _value(mi, v):
    """A float, an (H, W) map (a raw bitmap) or an (H, W, 3) map / RGB triple."""
    if np.isscalar(v):
        return float(v)
    v = np.asarray(v)
    return _bitmap(mi, v) if v.ndim >= 2 else _rgb(v)


def principled_dict(mi, m: Material, pass_name: str) -> dict:
    """An imported scene part's own PBR material (``bsdf == "principled"``, class S or D).

    colour: Mitsuba ``principled`` with ``base_color`` (factor x sRGB-decoded base map, a raw
    bitmap looked up with the part's UVs), ``metallic`` and ``roughness`` (glTF's B and G
    channels x factors; Mitsuba's roughness is perceptual, as glTF's), under a ``normalmap``
    when the material has one, in ``twosided``, and cut out by ``mask`` (opacity = alpha >=
    cutoff) in glTF's alpha ``mask`` mode. gt_rgb: ``diffuse`` base colour. IR: as the presets
    (the IR parity of both renderers rests on it): D a grey ``diffuse`` of
    :func:`ir_reflectance_map`, S a grey ``roughconductor`` mirror (alpha = roughness^2) with
    the faint diffuse lobe of :func:`_ir_blend`; normal map and cut-out kept."""
    mp = m.maps
    base_map = mp.base_color if mp is not None else None
    base = map_image(base_map, "base", m.albedo) if base_map is not None else m.albedo
    if pass_name == "gt_rgb":
        return _twosided({"type": "diffuse", "reflectance": _value(mi, base)})
    metallic = mp.metallic if mp is not None else 0.0
    rough = m.roughness
    if mp is not None and mp.metallic_roughness is not None:
        metallic = map_image(mp.metallic_roughness, "metallic", scale=metallic)
        rough = map_image(mp.metallic_roughness, "roughness", scale=m.roughness)
    if pass_name == "ir" and m.cls == "S":
        # as the metal presets in IR: a grey GGX mirror (alpha = roughness^2)
        alpha = np.square(rough) if not np.isscalar(rough) else float(rough) ** 2
        b = {
            "type": "conductor",
            "material": "none",
            "specular_reflectance": _grey(ir_reflectance_map(m)),
        }
        if not np.isscalar(alpha) or alpha > 0:
            b.update(type="roughconductor", distribution="ggx", alpha=_value(mi, alpha))
    elif pass_name == "ir":
        # as the diffuse presets in IR: grey Lambertian (its luminance map scaled to ir_albedo)
        r = ir_reflectance_map(m)
        b = {"type": "diffuse", "reflectance": _grey(r) if np.isscalar(r) else _bitmap(mi, r)}
    else:
        b = {
            "type": "principled",
            "base_color": _value(mi, base),
            "metallic": _value(mi, metallic),
            "roughness": _value(mi, rough),
        }
    if mp is not None and mp.normal is not None:
        b = {
            "type": "normalmap",
            "normalmap": _bitmap(mi, map_image(mp.normal, "normal", scale=mp.normal_scale)),
            "bsdf": b,
        }
    if pass_name == "ir" and m.cls == "S":
        b = _ir_blend(b, m)
    b = _twosided(b)
    if mp is not None and mp.alpha_mode == "mask":
        alpha = (
            map_image(base_map, "alpha", scale=mp.alpha)
            if base_map is not None
            else np.float32(mp.alpha)
        )
        cut = (np.asarray(alpha) >= mp.alpha_cutoff).astype(np.float32)
        b = {
            "type": "mask",
            "opacity": _value(mi, float(cut) if cut.ndim == 0 else cut),
            "material": b,
        }
    return b


def emitter_dict(m: Material, pass_name: str, mi=None) -> dict | None:
    """The area emitter of an imported emissive material in the colour pass (radiance =
    emissive factor x emissive map, linear RGB), else None."""
    mp = m.maps
    if pass_name != "color" or mp is None or max(mp.emissive) <= 0:
        return None
    if mp.emissive_map is not None and mi is not None:
        return {
            "type": "area",
            "radiance": _bitmap(mi, map_image(mp.emissive_map, "emissive", mp.emissive)),
        }
    return {"type": "area", "radiance": _rgb(mp.emissive)}


def _ir_blend(b: dict, m: Material) -> dict:
    """Glass and metal scatter a little near-IR diffusely (dust, micro-scratches): blend in a
    white diffuse lobe of weight ``ir_albedo`` so faint dots land on them, as on a real D415."""
    if m.ir_albedo < IR_BLEND_MIN:
        return b
    return {
        "type": "blendbsdf",
        "weight": float(m.ir_albedo),
        "bsdf_0": b,
        "bsdf_1": {"type": "diffuse", "reflectance": _grey(1.0)},
    }


def label_bsdf(instance: int, cls: int) -> dict:
    """Diffuse BSDF whose albedo encodes (instance id, class) for the ``gt`` pass."""
    if not 0 <= instance < ID_SCALE:
        raise ConfigError(f"object id {instance} out of range for uint16 masks (1..65535)")
    return {"type": "diffuse", "reflectance": _rgb((instance / ID_SCALE, cls / CLS_SCALE, 0.0))}


def decode_labels(albedo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) albedo AOV of the ``gt`` pass -> (instance (H, W) uint16, cls (H, W) uint8)."""
    inst = np.rint(albedo[..., 0].astype(np.float64) * ID_SCALE).astype(np.uint16)
    cls = np.rint(albedo[..., 1].astype(np.float64) * CLS_SCALE).astype(np.uint8)
    return inst, cls


# ---------------------------------------------------------------------------------------------
# geometry


def shape_entry(
    mi,
    key,
    ref,
    to_world,
    scale,
    bsdf,
    meshes,
    texture_period: float | None,
    emitter: dict | None = None,
):
    """A tree entry for one shape: a ``sphere`` dict, or an in-memory ``mi.Mesh`` object (with
    the file's own UVs for an imported part, planar UVs for a procedural texture). ``bsdf``: a
    BSDF dict, or an instantiated ``mi.BSDF`` (shared by the shapes of one material)."""

    sph = analytic_sphere(ref, to_world, scale)
    if sph is not None:
        return {
            "type": "sphere",
            "center": [float(c) for c in sph[0]],
            "radius": sph[1],
            "bsdf": bsdf,
        }
    arrays = meshes.get(ref)
    v, n, local, faces = place(arrays, to_world, scale)
    uv = arrays.uv
    if texture_period is not None:
        idx, uv, faces = planar_uv(local, faces, texture_period)
        v, n = v[idx], n[idx]
    return build_mi_mesh(
        mi,
        key,
        v,
        n,
        faces,
        mi.load_dict(bsdf) if isinstance(bsdf, dict) else bsdf,
        uv,
        emitter=None if emitter is None else mi.load_dict(emitter),
    )


def panel_geometry(
    pose: np.ndarray, sx: float, sy: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World vertices (4, 3), normals (4, 3) and faces (2, 3) of an ``sx`` x ``sy`` m rectangle
    in the z = 0 plane of ``pose`` (4, 4), facing its -z."""
    a, b = sx / 2, sy / 2
    local = np.array([[-a, -b, 0.0], [a, -b, 0.0], [a, b, 0.0], [-a, b, 0.0]])
    v = local @ pose[:3, :3].T + pose[:3, 3]
    n = np.tile(-pose[:3, 2], (4, 1))
    faces = np.array([[0, 2, 1], [0, 3, 2]], dtype=np.uint32)  # clockwise seen from +z: normal -z
    return v, n, faces


def light_panel(
    mi, key: str, pose: np.ndarray, sx: float, sy: float, bsdf: dict, emitter: dict | None
):
    """An area light's panel: an ``sx`` x ``sy`` m rectangle in the pose's z = 0 plane, facing
    (and emitting towards) the pose's -z. Built as an in-memory mesh with world-space vertices,
    so a moved light changes only buffers (a kernel input), not a transform baked into the
    kernel."""

    v, n, faces = panel_geometry(pose, sx, sy)
    return build_mi_mesh(
        mi,
        key,
        v,
        n,
        faces,
        mi.load_dict(bsdf),
        emitter=None if emitter is None else mi.load_dict(emitter),
    )


def _light_values(lighting: FrameLighting, pass_name: str, ir_scale: float):
    """Per room light of this frame: (key, light, gain (W), linear colour, sampling weight).

    Light sampling is proportional to each light's power. A light that is off keeps its emitter
    with zero power and a negligible sampling weight, so the kernel structure (hence Dr.Jit's
    compiled kernel) stays the same across the views of a scene."""
    ir = pass_name == "ir"
    on_power = [s.light.power for s in lighting.lights if s.on] or [1.0]
    off_weight = 1e-6 * float(np.mean(on_power))
    for i, st in enumerate(lighting.lights):
        light = st.light
        if ir:
            gain, colour = light.power * light.ir_fraction * ir_scale, IR_ROOM_RGB
        else:
            gain, colour = light.power, st.rgb
        yield (
            f"light_{i:02d}_{safe_name(light.name)}",
            light,
            gain if st.on else 0.0,
            colour,
            float(light.power) if st.on else off_weight,
        )


def _sky_values(lighting: FrameLighting, pass_name: str, ir_scale: float):
    """(radiance values (3,), sampling weight) of the daylight, or None (no sky, or gt)."""
    if lighting.sky_radiance <= 0 or pass_name == "gt":
        return None
    ir = pass_name == "ir"
    gain = lighting.sky_radiance * (ir_scale if ir else 1.0)
    colour = IR_ROOM_RGB if ir else lighting.sky_rgb
    on_power = [s.light.power for s in lighting.lights if s.on] or [1.0]
    # daylight mostly arrives through windows: few light samples go to it
    return [gain * c for c in colour], 0.1 * float(np.mean(on_power))


def _spot_matrix(m: np.ndarray) -> np.ndarray:
    return m @ np.diag([1.0, -1.0, -1.0, 1.0])


def own_emitter(mi, d: dict):
    """The emitter dict ``d`` instantiated on its own, for the tree: ``load_dict`` takes an object
    as it is, so the light keeps its own spectrum whatever the other lights' values.

    Why: ``mi.load_dict`` merges equal nodes of a tree into one object (Mitsuba 3.7+,
    ``optimize=True``: "merge_equivalent"; emitters are kept apart, their spectra are not). Two
    lamps with equal intensities in the view a tree was loaded for (both off in the IR pass,
    whose spectra were ``uniform`` nodes: 0 and 0) then shared one spectrum: ``mi.traverse``
    named it after the first lamp only, so the second's ``intensity.value`` from
    :func:`view_params` was missing (a KeyError on every attempt of the scene), and setting one
    lamp would have set both. ``rgb`` values are not merged today, but nothing promises that: an
    object of its own is never merged. The area lights' emitters are instantiated one by one too
    (:func:`light_panel`)."""
    return mi.load_dict(d)


def _light_entries(mi, lighting: FrameLighting, pass_name: str, ir_scale: float) -> dict:
    """Room lights: area lights as emitting one-sided panels facing -z of their pose
    (:func:`light_panel`), point and spot lights as delta emitters; the ``gt`` pass has no
    emitters (see :func:`_light_values` for powers and sampling weights). Every light and the
    daylight is an object of its own (:func:`own_emitter`), so that each keeps the parameters
    :func:`view_params` sets."""
    out = {}
    for key, light, gain, colour, weight in _light_values(lighting, pass_name, ir_scale):
        m = light.pose.matrix()
        if light.kind == "area":
            sx, sy = light.size
            bsdf = (
                label_bsdf(0, 0)
                if pass_name == "gt"
                else {"type": "diffuse", "reflectance": _grey(0.8)}
            )
            emitter = None
            if pass_name != "gt":
                radiance = gain / (math.pi * sx * sy)
                emitter = {
                    "type": "area",
                    "radiance": _rgb([radiance * c for c in colour]),
                    "sampling_weight": weight,
                }
            out[key] = light_panel(mi, key, m, sx, sy, bsdf, emitter)
        elif pass_name != "gt":
            intensity = _rgb([gain / (4 * math.pi) * c for c in colour])
            if light.kind == "point":
                d = {
                    "type": "point",
                    "position": [float(c) for c in light.pose.position],
                    "intensity": intensity,
                    "sampling_weight": weight,
                }
            else:
                d = {
                    "type": "spot",
                    "cutoff_angle": SPOT_CUTOFF_DEG,
                    "beam_width": SPOT_BEAM_DEG,
                    "to_world": mi.ScalarTransform4f(_spot_matrix(m).tolist()),
                    "intensity": intensity,
                    "sampling_weight": weight,
                }
            out[key] = own_emitter(mi, d)
    sky = _sky_values(lighting, pass_name, ir_scale)
    if sky is not None:
        out["sky"] = own_emitter(
            mi, {"type": "constant", "radiance": _rgb(sky[0]), "sampling_weight": sky[1]}
        )
    return out


def projector_dict(mi, scene: Scene, view: View, lighting: FrameLighting) -> dict:
    """The dot projector: ``projector`` emitter at the rig's projector pose, the pattern (with
    the projector's fall-off) as a raw (linear) nearest-filtered bitmap spread over
    ``rig.projector.fov`` horizontally, in the red channel only (:data:`IR_DOTS_RGB`), so that
    the IR film keeps the projector's light apart from the room's."""

    rig = scene.rig
    p = projector_image(rig.projector)
    pattern = np.zeros(p.shape + (3,), np.float32)
    pattern[..., 0] = p
    pose = rig_poses(rig, view.cam_to_world)["projector"]
    return {
        "type": "projector",
        "irradiance": _bitmap(mi, pattern, filter_type="nearest") | {"wrap_mode": "clamp"},
        "scale": float(lighting.projector_power),
        "fov": math.degrees(rig.projector.fov),
        "fov_axis": "x",
        "to_world": mi.ScalarTransform4f(cv_to_mitsuba(pose).tolist()),
    }


# ---------------------------------------------------------------------------------------------
# the tree


def compile_scene(
    scene: Scene, view: View, pass_name: str, settings, lighting: FrameLighting, *, meshes=None
) -> dict:
    """The ``mi.load_dict`` tree of one pass of one view (no rendering).

    ``scene``/``view``: what to render (``view.cam_to_world`` = left IR camera, OpenCV axes);
    ``pass_name``: one of :data:`PASS_NAMES`; ``settings``: :class:`RenderSettings`;
    ``lighting``: this frame's :class:`FrameLighting` (for "ir" it is calibrated for ``view``
    here when needed); ``meshes``: a :class:`MeshCache` (a fresh one if None).

    Sets the Mitsuba variant (``settings.variant`` or the automatic choice) because transforms
    and in-memory meshes are Mitsuba objects. Deterministic: same inputs, same tree."""

    if pass_name not in PASS_NAMES:
        raise unknown_name("render pass", pass_name, PASS_NAMES)
    mi = ensure_variant(settings.variant)
    meshes = meshes if meshes is not None else MeshCache()
    rig = scene.rig
    poses = rig_poses(rig, view.cam_to_world)
    tree: dict = {"type": "scene"}

    # -- integrator and sensors --------------------------------------------------------------
    if pass_name == "gt":
        tree["integrator"] = {"type": "aov", "aovs": "d:depth,p:position,n:sh_normal,a:albedo"}
        tree["ir_left"] = camera_dict(mi, rig.ir, poses["ir_left"], 1, pixel_centres=True)
    elif pass_name == "gt_rgb":
        if mi.variant().startswith("scalar"):
            tree["integrator"] = {
                "type": "aov",
                "aovs": "a:albedo",
                "shade": {
                    "type": "direct",
                    "emitter_samples": settings.gt_light_samples,
                    "bsdf_samples": 0,
                },
            }
        else:
            tree["integrator"] = {"type": "hiss_gt_rgb", "light_samples": settings.gt_light_points}
        tree["ir_left"] = camera_dict(mi, rig.ir, poses["ir_left"], 1, pixel_centres=True)
    elif pass_name == "color":
        tree["integrator"] = path_integrator(mi, settings, settings.bounces)
        if tree["integrator"]["type"] == "hiss_ir":  # the denoiser's guides from the same samples
            tree["integrator"]["guides"] = True
        tree["color"] = camera_dict(
            mi, rig.color, poses["color"], settings.spp_rgb, pixel_centres=False
        )
    else:
        if lighting.ir_exposure is None:
            lighting = ir_calibration(scene, view, lighting, settings)
        proj = projector_dict(mi, scene, view, lighting)
        if ir_integrator_for(mi, settings) == "hiss_ir":
            tree["integrator"] = path_integrator(mi, settings, settings.ir_bounces)
            if settings.ir_room_denoise != "none":  # the room-light denoiser's guides, same samples
                tree["integrator"]["guides"] = True
            # sampled by hiss_ir itself, through glass; never by the room-light sampling
            tree["projector"] = proj | {"sampling_weight": 0.0}
        else:
            tree["integrator"] = {"type": "path", "max_depth": settings.ir_bounces + 4}
            # as a scene emitter it competes with the lights (sampled by power): give it half
            tree["projector"] = proj | {
                "sampling_weight": sum(s.light.power for s in lighting.lights)
            }
        left = camera_dict(
            mi, rig.ir, poses["ir_left"], settings.spp_ir, False, settings.ir_sampler
        )
        right = camera_dict(
            mi, rig.ir, poses["ir_right"], settings.spp_ir, False, settings.ir_sampler
        )
        tree["ir_pair"] = ir_pair_dict(left, right)

    # -- geometry ------------------------------------------------------------------------------
    # One BSDF object per distinct material, shared by its shapes: 17-31 BSDFs to build and to
    # dispatch the kernels' BSDF calls over instead of 45-69 (the bundled recipes); Dr.Jit's code
    # generation per render fell by about 30 % (its kernel history). Same values, same bytes.
    shared: dict[str, object] = {}
    for key, ref, to_world, scale, material, inst, cls in scene_shapes(scene):
        if pass_name == "gt":
            bsdf, period = label_bsdf(inst, cls), None
        else:
            mkey = material.model_dump_json()
            if mkey not in shared:
                shared[mkey] = mi.load_dict(bsdf_dict(mi, material, pass_name))
            bsdf = shared[mkey]
            textured = material.texture is not None and material.bsdf in ("diffuse", "plastic")
            period = material.texture.scale if textured else None
        tree[key] = shape_entry(
            mi,
            key,
            ref,
            to_world,
            scale,
            bsdf,
            meshes,
            period,
            emitter=None if pass_name == "gt" else emitter_dict(material, pass_name, mi),
        )

    # -- lights --------------------------------------------------------------------------------
    ir_scale = (lighting.ir_light_scale or 0.0) if pass_name == "ir" else 1.0
    tree.update(_light_entries(mi, lighting, pass_name, ir_scale))
    return tree


def ir_pair_dict(left: dict, right: dict) -> dict:
    """Both IR cameras as one Mitsuba ``batch`` sensor: its film is the two (H, W) images side by
    side, (H, 2W), left then right; each camera keeps its own film size for its intrinsics.

    Why: each ``mi.render`` call re-traces the Python integrator, so one launch for the pair
    traces it once per frame instead of twice (what that saved: bench/RESULTS.md, issue 12)."""
    film = dict(left["film"], width=2 * left["film"]["width"])
    return {
        "type": "batch",
        "ir_left": left,
        "ir_right": right,
        "film": film,
        "sampler": dict(left["sampler"]),
    }


def path_integrator(mi, settings, bounces: int) -> dict:
    """The path tracer of the colour and IR passes: ``hiss_ir`` (bounces counted without glass
    and mirror events) on JIT variants, Mitsuba's ``path`` on scalar ones (where a Python
    integrator would run per sample), with room for a few delta events."""
    if mi.variant().startswith("scalar"):
        return {"type": "path", "max_depth": bounces + 4}
    return {"type": "hiss_ir", "max_diffuse": bounces, "max_depth": settings.max_depth}


def ir_integrator_for(mi, settings) -> str:
    """The IR integrator actually used: ``hiss_ir`` needs a JIT (llvm/cuda) variant, since a
    Python integrator runs per sample in scalar variants (far too slow): there it is ``path``.
    ``mnee`` is Cycles' (the Blender backend's) and is refused here."""
    if settings.ir_integrator == "mnee":
        raise ConfigError(
            "ir_integrator 'mnee' (Cycles' shadow caustics) needs the Blender renderer; "
            "the Mitsuba renderer allows: hiss_ir, path"
        )
    if settings.ir_integrator == "hiss_ir" and mi.variant().startswith("scalar"):
        warn_once(
            f"the 'hiss_ir' integrator needs a JIT variant (llvm_ad_rgb); variant {mi.variant()!r} "
            "renders the IR pass with the plain path tracer (no projector dots through glass)"
        )
        return "path"
    return settings.ir_integrator


def sensor_index(scene_obj, name: str) -> int:
    """Index of the sensor whose id is ``name`` in a loaded ``mi.Scene``."""
    ids = [s.id() for s in scene_obj.sensors()]
    if name not in ids:
        raise KeyError(f"sensor {name!r} not in scene (have {ids})")
    return ids.index(name)


# ---------------------------------------------------------------------------------------------
# loaded once per scene: what changes from view to view


#: RenderSettings fields that change a compiled tree's structure (samplers, integrators); the
#: others (seed, lighting ranges, exposure, noise) change parameters or post-processing only.
STRUCTURE_FIELDS = (
    "spp_rgb",
    "spp_ir",
    "ir_sampler",
    "gt_light_samples",
    "gt_light_points",
    "bounces",
    "ir_bounces",
    "max_depth",
    "ir_integrator",
    "variant",
    "ir_room_denoise",
)


def structure_key(scene: Scene, settings, lighting: FrameLighting) -> str:
    """A digest of everything that fixes the loaded trees of ``scene`` (its geometry, materials,
    rig and lights, the structural settings, whether there is daylight), not the view or this
    frame's light powers and positions: two frames with the same key can share loaded scenes
    and differ only by :func:`view_params`."""
    import hashlib
    import json

    h = hashlib.sha256(scene.model_dump_json(exclude={"views", "view_distribution"}).encode())
    h.update(
        json.dumps({f: getattr(settings, f) for f in STRUCTURE_FIELDS}, sort_keys=True).encode()
    )
    h.update(json.dumps([len(lighting.lights), lighting.sky_radiance > 0]).encode())
    return h.hexdigest()


def view_params(
    scene: Scene,
    view: View,
    pass_name: str,
    settings,
    lighting: FrameLighting,
    ir_integrator: str = "hiss_ir",
) -> dict[str, tuple[str, np.ndarray | float]]:
    """The parameters of a loaded ``pass_name`` tree that depend on the view and this frame's
    lighting, as ``mi.traverse`` key -> (kind, value): kind "transform" (4, 4) camera->world in
    Mitsuba's convention, "buffer" (N*3,) float32 vertex data, "spectrum" (3,) linear RGB (or a
    float for the grey IR pass), "point" (3,) m, "float". Same values :func:`compile_scene` puts
    in the tree, so a tree loaded for one view and updated with these renders any other view.

    ``ir_integrator``: the IR integrator actually run (``ir_integrator_for``), which decides the
    projector's sampling weight."""

    if pass_name not in PASS_NAMES:
        raise unknown_name("render pass", pass_name, PASS_NAMES)
    poses = rig_poses(scene.rig, view.cam_to_world)
    ir = pass_name == "ir"
    out: dict[str, tuple[str, np.ndarray | float]] = {}
    sensors = {"color": ("color",), "ir": ("ir_pair.ir_left", "ir_pair.ir_right")}.get(
        pass_name, ("ir_left",)
    )
    for name in sensors:
        out[f"{name}.to_world"] = ("transform", cv_to_mitsuba(poses[name.rpartition(".")[2]]))
    if ir:
        if lighting.ir_exposure is None:
            lighting = ir_calibration(scene, view, lighting, settings)
        out["projector.to_world"] = ("transform", cv_to_mitsuba(poses["projector"]))
        out["projector.scale"] = ("float", float(lighting.projector_power))
        if ir_integrator != "hiss_ir":
            out["projector.sampling_weight"] = (
                "float",
                float(sum(s.light.power for s in lighting.lights)),
            )
    ir_scale = (lighting.ir_light_scale or 0.0) if ir else 1.0

    def spectrum(values):
        return ("spectrum", np.array(values, dtype=np.float64))

    for key, light, gain, colour, weight in _light_values(lighting, pass_name, ir_scale):
        m = light.pose.matrix()
        if light.kind == "area":
            sx, sy = light.size
            v, n, _ = panel_geometry(m, sx, sy)
            out[f"{key}.vertex_positions"] = ("buffer", v.astype(np.float32).ravel())
            out[f"{key}.vertex_normals"] = ("buffer", n.astype(np.float32).ravel())
            if pass_name != "gt":
                radiance = gain / (math.pi * sx * sy)
                out[f"{key}.emitter.radiance.value"] = spectrum([radiance * c for c in colour])
                out[f"{key}.emitter.sampling_weight"] = ("float", weight)
        elif pass_name != "gt":
            if light.kind == "point":
                out[f"{key}.position"] = ("point", np.array(light.pose.position, dtype=np.float64))
            else:
                out[f"{key}.to_world"] = ("transform", _spot_matrix(m))
            out[f"{key}.intensity.value"] = spectrum([gain / (4 * math.pi) * c for c in colour])
            out[f"{key}.sampling_weight"] = ("float", weight)
    sky = _sky_values(lighting, pass_name, ir_scale)
    if sky is not None:
        out["sky.radiance.value"] = spectrum(sky[0])
        out["sky.sampling_weight"] = ("float", sky[1])
    return out
