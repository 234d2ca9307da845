"""Scene + view + pass -> a Blender scene, in one function (:func:`build_scene`).

``bpy`` is passed in (never imported here). The build starts from a factory-empty file, so no
state leaks between passes or frames. Passes, as the Mitsuba backend's:

* ``gt``: left IR camera, every sample through the pixel centre (a 0.01 px Gaussian filter), every
  shape diffuse (:func:`hiss_gen.render.shading.gt_albedo`), direct light only (no bounces),
  daylight included; passes Depth (planar z), Normal (world), diffuse colour and direct, Emission
  (light panels seen directly), and the ``inst``/``cls`` AOVs.
* ``color``: colour camera, true materials, room lights and daylight, ``settings.bounces``;
  Cycles' OIDN denoiser (albedo + normal guides) when ``settings.denoise == "oidn"``.
* ``ir``: cameras ``ir_left`` and ``ir_right``, IR materials, room lights scaled to the IR
  ambient, and the projector: a spot light (radius 0) whose emission colour is the dot pattern,
  looked up through a pinhole projection of the light-space direction (Texture Coordinate
  "Normal" of a light is the unit direction light -> point in the light's axes, +x right, +y up,
  -z forward). Glass and the dots behind it, by ``settings.ir_integrator``:

  - ``"hiss_ir"`` (default, the Mitsuba backend's model): shadow rays cross thick glass straight,
    attenuated by the Fresnel transmittance of each interface (Light Path "Is Shadow Ray" ->
    Transparent BSDF of colour 1 - R), so dots show through glassware, any number of walls;
  - ``"mnee"``: Cycles' MNEE shadow caustics (projector = caustic light, thick glass = casters,
    every other shape a receiver): truly refracted dots, but measured to reach through solid
    glass (2 interfaces) and hardly through a cup's 4 (see bench/RESULTS.md);
  - ``"path"``: neither (glass, thin glass too, shadows the dots, as a plain path tracer).

Radiometry, measured against Mitsuba (tests/render_blender): a Blender point or spot light of
power E (W) has radiant intensity E / (4 pi) per unit colour, so a Mitsuba point/spot of the same
"gain" gets E = gain, and Mitsuba's projector of scale P (radiance rho P v / z^2 on a Lambertian
surface facing it on-axis, intensity growing as 1 / cos^3 off-axis) gets E = 4 pi^2 P with the
strength scaled by 1 / cos^3. Emission shaders and the world background are radiance.

Conventions: OpenCV cameras; Blender cameras look down their -z with +y up, so R_bl = R_cv @
diag(1, -1, -1); horizontal sensor fit with lens = fx * sensor_width / W; shift_x = (W/2 - 0.5 -
cx) / W and shift_y = (cy - (H/2 - 0.5)) / W (with a horizontal fit both shifts are fractions of
the width; verified to 1e-6 m of depth on tilted planes, landscape and portrait). Meshes are
world-space copies of the renderer-neutral arrays (:mod:`hiss_gen.render.meshes`) with their
vertex normals as custom normals.
"""

from __future__ import annotations

import math

import numpy as np

from hiss_gen.errors import ConfigError, unknown_name
from hiss_gen.render.blender.materials import (
    AOV_CLASS,
    AOV_INSTANCE,
    ImageCache,
    build_material,
    new_image,
    panel_material,
    stop_at_diffuse_rays,
)
from hiss_gen.render.lighting import SPOT_BEAM_DEG, SPOT_CUTOFF_DEG, FrameLighting, ir_calibration
from hiss_gen.render.meshes import MeshCache, place, planar_uv
from hiss_gen.render.shading import (
    IR_DOTS_RGB,
    IR_ROOM_RGB,
    analytic_sphere,
    safe_name,
    scene_shapes,
)
from hiss_gen.spec import CameraIntrinsics, Scene, View
from hiss_gen.sensor import projector_image, rig_poses

PASS_NAMES: tuple[str, ...] = ("gt", "color", "ir")
SENSOR_WIDTH_MM = 36.0
NEAR_CLIP = 0.01
GT_FILTER_WIDTH = 0.01  # px: Cycles' minimum; every sample within 0.005 px of the pixel centre
SPHERE_SUBDIVISIONS = 5  # icosphere for analytic spheres: sagitta about 3e-4 x radius
_CV_TO_BL = np.diag([1.0, -1.0, -1.0, 1.0])


def ir_caustics(settings) -> bool:
    """Whether the IR pass uses Cycles' MNEE shadow caustics (``ir_integrator == "mnee"``)."""
    return settings.ir_integrator == "mnee"


def cv_to_blender(cam_to_world) -> np.ndarray:
    """OpenCV camera->world (4, 4) -> Blender camera/light matrix_world (looks down local -z)."""
    return np.asarray(cam_to_world, dtype=np.float64) @ _CV_TO_BL


def camera_params(k: CameraIntrinsics) -> dict:
    """Blender camera settings for intrinsics ``k`` (square pixels)."""
    if abs(k.fy - k.fx) > 1e-3 * k.fx:
        raise ConfigError(
            f"camera fx={k.fx} and fy={k.fy} differ: the Blender backend needs square pixels (fx == fy)"
        )
    return {
        "sensor_fit": "HORIZONTAL",
        "sensor_width": SENSOR_WIDTH_MM,
        "lens": k.fx * SENSOR_WIDTH_MM / k.width,
        # horizontal sensor fit: both shifts are fractions of the width
        "shift_x": (k.width / 2 - 0.5 - k.cx) / k.width,
        "shift_y": (k.cy - (k.height / 2 - 0.5)) / k.width,
        "clip_start": NEAR_CLIP,
        "clip_end": 1.0e4,
    }


def _matrix(m: np.ndarray):
    import mathutils

    return mathutils.Matrix(np.asarray(m, dtype=np.float64).tolist())


def add_camera(bpy, name: str, k: CameraIntrinsics, cam_to_world):
    """A camera object ``name`` at ``cam_to_world`` (OpenCV axes) with intrinsics ``k``."""
    cam = bpy.data.cameras.new(name)
    for key, v in camera_params(k).items():
        setattr(cam, key, v)
    obj = bpy.data.objects.new(name, cam)
    bpy.context.scene.collection.objects.link(obj)
    obj.matrix_world = _matrix(cv_to_blender(cam_to_world))
    return obj


def add_mesh(
    bpy,
    name: str,
    vertices: np.ndarray,
    normals: np.ndarray,
    faces: np.ndarray,
    material,
    uv: np.ndarray | None = None,
):
    """A mesh object from world-space ``vertices``/``normals`` (N, 3), ``faces`` (M, 3) and
    optional per-vertex ``uv`` (N, 2); the normals become custom (split) normals."""
    me = bpy.data.meshes.new(name)
    n_v, n_f = len(vertices), len(faces)
    me.vertices.add(n_v)
    me.vertices.foreach_set("co", np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    loops = np.ascontiguousarray(faces, dtype=np.int32).ravel()
    me.loops.add(len(loops))
    me.loops.foreach_set("vertex_index", loops)
    me.polygons.add(n_f)
    me.polygons.foreach_set("loop_start", np.arange(0, len(loops), 3, dtype=np.int32))
    me.polygons.foreach_set("use_smooth", np.ones(n_f, dtype=bool))
    if uv is not None:
        layer = me.uv_layers.new(name="UVMap")
        layer.data.foreach_set("uv", np.ascontiguousarray(uv[loops], dtype=np.float32).ravel())
    me.update()
    me.normals_split_custom_set_from_vertices(np.ascontiguousarray(normals, dtype=np.float32))
    me.materials.append(material)
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _sphere_arrays(centre, radius: float):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=radius)
    v = np.asarray(s.vertices, dtype=np.float64)
    return v + np.asarray(centre), v / radius, np.asarray(s.faces, dtype=np.uint32)


def _shape(bpy, key, ref, to_world, scale, material, meshes: MeshCache, period: float | None):
    sph = analytic_sphere(ref, to_world, scale)
    if sph is not None:
        v, n, f = _sphere_arrays(*sph)
        return add_mesh(bpy, key, v, n, f, material)
    arrays = meshes.get(ref)
    v, n, local, faces = place(arrays, to_world, scale)
    uv = arrays.uv  # an imported part's own UVs
    if period is not None:
        idx, uv, faces = planar_uv(local, faces, period)
        v, n = v[idx], n[idx]
    return add_mesh(bpy, key, v, n, faces, material, uv)


def _light_panel(bpy, key, pose: np.ndarray, sx: float, sy: float, material):
    """An ``sx`` x ``sy`` m rectangle in the pose's z = 0 plane facing the pose's -z."""
    a, b = sx / 2, sy / 2
    local = np.array([[-a, -b, 0.0], [a, -b, 0.0], [a, b, 0.0], [-a, b, 0.0]])
    v = local @ pose[:3, :3].T + pose[:3, 3]
    n = np.tile(-pose[:3, 2], (4, 1))
    faces = np.array([[0, 2, 1], [0, 3, 2]], dtype=np.uint32)  # clockwise seen from +z: normal -z
    return add_mesh(bpy, key, v, n, faces, material)


def _delta_light(bpy, name: str, kind: str, matrix: np.ndarray, energy: float, colour):
    light = bpy.data.lights.new(name, kind)
    light.energy = float(energy)
    light.color = tuple(float(c) for c in colour)
    light.shadow_soft_size = 0.0  # a delta light, as Mitsuba's
    light.use_soft_falloff = False
    obj = bpy.data.objects.new(name, light)
    bpy.context.scene.collection.objects.link(obj)
    obj.matrix_world = _matrix(matrix)
    return light, obj


def add_lights(bpy, lighting: FrameLighting, pass_name: str, ir_scale: float) -> None:
    """Room lights as Mitsuba's: area lights are emitting panels (visible, as meshes), point and
    spot lights delta lights (spot: 50 degree cutoff, 40 degree beam); daylight is the world
    background. Lights that are off are left out (Cycles compiles no kernels per scene)."""
    ir = pass_name == "ir"
    for i, st in enumerate(lighting.lights):
        light = st.light
        key = f"light_{i:02d}_{safe_name(light.name)}"
        gain = light.power * light.ir_fraction * ir_scale if ir else light.power
        colour = IR_ROOM_RGB if ir else st.rgb
        gain = gain if st.on else 0.0
        m = light.pose.matrix()
        if light.kind == "area":
            sx, sy = light.size
            radiance = [gain / (math.pi * sx * sy) * c for c in colour]
            _light_panel(bpy, key, m, sx, sy, panel_material(bpy, key, radiance, pass_name))
        elif gain > 0:
            kind = "POINT" if light.kind == "point" else "SPOT"
            bl, _ = _delta_light(bpy, key, kind, m, gain, colour)
            if kind == "SPOT":  # Mitsuba's falloff is linear in angle, Blender's blend a
                bl.spot_size = math.radians(2 * SPOT_CUTOFF_DEG)  # smoothstep: close, not equal
                bl.spot_blend = (SPOT_CUTOFF_DEG - SPOT_BEAM_DEG) / SPOT_CUTOFF_DEG
    world = bpy.data.worlds.new("world")
    bpy.context.scene.world = world
    world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    sky = lighting.sky_radiance * (ir_scale if ir else 1.0)  # gt too, as Mitsuba's gt_rgb
    sky_rgb = IR_ROOM_RGB if ir else lighting.sky_rgb
    bg.inputs["Color"].default_value = (*[float(c) for c in sky_rgb], 1.0)
    bg.inputs["Strength"].default_value = float(sky)


def add_projector(bpy, scene: Scene, view: View, lighting: FrameLighting, caustics: bool):
    """The dot projector as a textured spot light at the rig's projector pose (see module doc)."""

    rig = scene.rig
    pattern = projector_image(rig.projector)
    h, w = pattern.shape[:2]
    tx = math.tan(rig.projector.fov / 2)
    ty = tx * h / w
    pose = rig_poses(rig, view.cam_to_world)["projector"]
    light, obj = _delta_light(
        bpy,
        "projector",
        "SPOT",
        cv_to_blender(pose),
        4 * math.pi**2 * lighting.projector_power,
        (1.0, 1.0, 1.0),
    )
    light.spot_size = min(math.pi, 2 * math.atan(math.hypot(tx, ty)) + math.radians(2))
    light.spot_blend = 0.0
    light.cycles.is_caustics_light = caustics
    light.use_nodes = True
    nt = light.node_tree
    em = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeEmission")
    coord = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(coord.outputs["Normal"], sep.inputs[0])

    def op(kind, a, b):
        n = nt.nodes.new("ShaderNodeMath")
        n.operation = kind
        for i, x in enumerate((a, b)):
            if isinstance(x, (int, float)):
                n.inputs[i].default_value = float(x)
            else:
                nt.links.new(x, n.inputs[i])
        return n.outputs[0]

    # pinhole: u = 0.5 + (x / -z) / (2 tan(fov/2)), v = 0.5 + (y / -z) / (2 tan(fov_y/2))
    depth = op("MULTIPLY", sep.outputs["Z"], -1.0)
    u = op("ADD", op("DIVIDE", op("DIVIDE", sep.outputs["X"], depth), 2 * tx), 0.5)
    v = op("ADD", op("DIVIDE", op("DIVIDE", sep.outputs["Y"], depth), 2 * ty), 0.5)
    uv = nt.nodes.new("ShaderNodeCombineXYZ")
    nt.links.new(u, uv.inputs["X"])
    nt.links.new(v, uv.inputs["Y"])
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = new_image(bpy, "projector_pattern", pattern, top_at_v1=True)  # v = 0.5 + y_up / ...
    tex.interpolation = "Closest"  # crisp dots, as Mitsuba's nearest filter
    tex.extension = "CLIP"  # no light outside the pattern
    nt.links.new(uv.outputs[0], tex.inputs["Vector"])
    red = nt.nodes.new("ShaderNodeVectorMath")  # the projector's light in the red channel only
    red.operation = "MULTIPLY"
    red.inputs[1].default_value = IR_DOTS_RGB
    nt.links.new(tex.outputs["Color"], red.inputs[0])
    nt.links.new(red.outputs["Vector"], em.inputs["Color"])
    # Mitsuba's projector puts the pattern's irradiance on the plane at unit distance, i.e. its
    # intensity grows as 1 / cos^3 off-axis; a Blender spot light's is flat: scale it
    nt.links.new(op("POWER", depth, -3.0), em.inputs["Strength"])
    return obj


def configure_cycles(bpy, pass_name: str, settings, spp: int, device: str) -> None:
    """Cycles settings: fixed seed per render (set by the caller), no denoiser (but OIDN on the
    colour pass when ``settings.denoise == "oidn"``), no adaptive
    sampling, no clamping or glossy filter (unbiased, as Mitsuba), box pixel filter (pixel-area
    integral), and the bounce limits of the pass."""
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    cy = sc.cycles
    cy.device = device
    cy.samples = int(spp)
    cy.use_adaptive_sampling = False
    # OIDN on the colour pass only (settings.denoise), on the CPU (deterministic), guided by
    # albedo and normal; never on the IR pair (the dots are the signal) nor the ground truth
    denoise = pass_name == "color" and getattr(settings, "denoise", "none") == "oidn"
    cy.use_denoising = denoise
    if denoise:
        cy.denoiser = "OPENIMAGEDENOISE"
        cy.denoising_input_passes = "RGB_ALBEDO_NORMAL"
        cy.denoising_prefilter = "ACCURATE"
        cy.denoising_quality = getattr(settings, "denoise_quality", "high").upper()
        if hasattr(cy, "denoising_use_gpu"):
            cy.denoising_use_gpu = False
    cy.use_animated_seed = False
    cy.sample_clamp_direct = 0.0
    cy.sample_clamp_indirect = 0.0
    cy.blur_glossy = 0.0
    cy.light_sampling_threshold = 0.0
    # our rooms have a handful of lights: the light tree costs more than it saves (1.17x to
    # 1.29x the time per pass on a kitchen view, bench/cycles_settings_bench.py)
    cy.use_light_tree = False
    # box: the pixel-area integral; ground truth: a 0.01 px Gaussian, since Cycles' box filter
    # ignores the width for AOVs (labels averaged across edges: 0.61% of a kitchen view's pixels
    # against 0.01%, bench/cycles_settings_bench.py)
    cy.pixel_filter_type = "GAUSSIAN" if pass_name == "gt" else "BOX"
    cy.filter_width = GT_FILTER_WIDTH if pass_name == "gt" else 1.0
    if pass_name == "gt":
        cy.max_bounces = 0  # direct light only
    else:
        bounces = settings.bounces if pass_name == "color" else settings.ir_bounces
        cy.max_bounces = settings.max_depth
        cy.diffuse_bounces = max(0, bounces - 1)
        if pass_name == "ir" and ir_caustics(settings):
            # Cycles runs MNEE only while a diffuse bounce is left (measured: none through glass
            # with 0); receivers then stop diffuse rays themselves (stop_at_diffuse_rays)
            cy.diffuse_bounces = max(1, bounces - 1)
        cy.glossy_bounces = settings.max_depth
        cy.transmission_bounces = settings.max_depth
        cy.transparent_max_bounces = settings.max_depth
        cy.volume_bounces = 0
    sc.render.threads_mode = "FIXED" if settings.threads else "AUTO"
    if settings.threads:
        sc.render.threads = int(settings.threads)
    sc.render.film_transparent = False
    sc.view_settings.view_transform = "Standard"
    sc.render.use_persistent_data = (
        False  # tried: no faster for the IR pair, and holds memory across frames
    )
    sc.render.image_settings.media_type = "MULTI_LAYER_IMAGE"  # before file_format (Blender 5)
    sc.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
    sc.render.image_settings.color_depth = "32"
    sc.render.image_settings.exr_codec = "ZIP"
    vl = sc.view_layers[0]
    if pass_name == "ir" and settings.ir_room_denoise != "none":
        vl.use_pass_diffuse_color = True  # the albedo the room light's smoothing divides out
    if pass_name == "gt":
        vl.use_pass_z = True
        vl.use_pass_normal = True
        vl.use_pass_diffuse_color = True
        vl.use_pass_diffuse_direct = True
        vl.use_pass_emit = True  # light panels seen directly, as Mitsuba's gt shading
        for name in (AOV_INSTANCE, AOV_CLASS):
            aov = vl.aovs.add()
            aov.name = name
            aov.type = "VALUE"


def build_scene(
    bpy,
    scene: Scene,
    view: View,
    pass_name: str,
    settings,
    lighting: FrameLighting,
    *,
    meshes: MeshCache | None = None,
    device: str = "CPU",
    inspect: bool = False,
) -> dict:
    """Replace Blender's current file by the ``pass_name`` scene of ``view`` (no rendering).

    ``pass_name``: one of :data:`PASS_NAMES`; ``settings``: :class:`RenderSettings`;
    ``lighting``: this frame's :class:`FrameLighting` (calibrated for ``view`` here for "ir");
    ``device``: "CPU" or "GPU"; ``inspect``: add every camera and the projector (hidden in
    renders) for a .blend a person opens. Returns the camera objects by name ("ir_left",
    "ir_right", "color"); the scene camera is set to the pass's first camera."""

    if pass_name not in PASS_NAMES:
        raise unknown_name("render pass", pass_name, PASS_NAMES)
    meshes = meshes if meshes is not None else MeshCache()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    rig = scene.rig
    poses = rig_poses(rig, view.cam_to_world)
    spp = {"gt": settings.gt_light_samples, "color": settings.spp_rgb, "ir": settings.spp_ir}[
        pass_name
    ]
    configure_cycles(bpy, pass_name, settings, spp, device)

    # -- cameras ---------------------------------------------------------------------------------
    names = {"gt": ["ir_left"], "color": ["color"], "ir": ["ir_left", "ir_right"]}[pass_name]
    if inspect:
        names = names + [n for n in ("ir_left", "ir_right", "color") if n not in names]
    cams = {n: add_camera(bpy, n, rig.color if n == "color" else rig.ir, poses[n]) for n in names}
    k = rig.color if pass_name == "color" else rig.ir
    sc.render.resolution_x, sc.render.resolution_y = k.width, k.height
    sc.render.resolution_percentage = 100
    sc.camera = cams[names[0]]

    # -- geometry ----------------------------------------------------------------------------------
    images = ImageCache(bpy)
    caustics = pass_name == "ir" and ir_caustics(settings)
    for key, ref, to_world, scale, material, inst, cls in scene_shapes(scene):
        mat = build_material(
            bpy,
            key,
            material,
            pass_name,
            images,
            instance=inst,
            cls=cls,
            ir_glass=settings.ir_integrator,
        )
        textured = material.texture is not None and material.bsdf in ("diffuse", "plastic")
        period = material.texture.scale if textured else None
        obj = _shape(bpy, key, ref, to_world, scale, mat, meshes, period)
        if caustics:
            caster = material.bsdf == "dielectric" and not material.thin
            obj.cycles.is_caustics_caster = caster
            obj.cycles.is_caustics_receiver = not caster
            if not caster and settings.ir_bounces == 1:
                stop_at_diffuse_rays(mat)

    # -- lights --------------------------------------------------------------------------------------
    if pass_name == "ir" and lighting.ir_exposure is None:
        lighting = ir_calibration(scene, view, lighting, settings)
    ir_scale = (lighting.ir_light_scale or 0.0) if pass_name == "ir" else 1.0
    add_lights(bpy, lighting, pass_name, ir_scale)
    if pass_name == "ir" or inspect:
        if pass_name != "ir":
            lighting = ir_calibration(scene, view, lighting, settings)
        proj = add_projector(bpy, scene, view, lighting, caustics)
        proj.hide_render = pass_name != "ir"
    return cams
