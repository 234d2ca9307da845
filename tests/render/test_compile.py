"""compile_scene trees, inspected without rendering."""

import math

import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.lighting import ir_calibration, sample_lighting
from hiss_gen.render.mitsuba.compile import (
    PASS_NAMES,
    bsdf_dict,
    compile_scene,
    cv_to_mitsuba,
    decode_labels,
    intrinsics_to_mitsuba,
    label_bsdf,
)
from hiss_gen.render.testscenes import glass_on_table_scene, mirror_metal, stereo_scene
from hiss_gen.render.shading import IR_ROOM_RGB
from hiss_gen.sensor import rig_poses
from hiss_gen.spec import CameraIntrinsics, Material


@pytest.fixture(scope="module")
def mi():
    from hiss_gen.render.mitsuba.variant import ensure_variant

    return ensure_variant(None)


def _matrix(t) -> np.ndarray:
    return np.array(t.matrix, dtype=np.float64)


def _lit(scene, view, st=RenderSettings()):
    return ir_calibration(scene, view, sample_lighting(scene, np.random.default_rng(1), st), st)


def test_intrinsics_mapping():
    k = CameraIntrinsics(width=64, height=36, fx=40.0, fy=40.0, cx=25.0, cy=20.0)
    m = intrinsics_to_mitsuba(k)
    assert math.isclose(m["fov"], math.degrees(2 * math.atan(32 / 40.0)))
    assert m["fov_axis"] == "x"
    # measured convention: cx = W/2 - 0.5 - offset_x * W (fractions of width / height)
    assert math.isclose(m["principal_point_offset_x"], (31.5 - 25.0) / 64)
    assert math.isclose(m["principal_point_offset_y"], (17.5 - 20.0) / 36)


def test_camera_nodes(mi, rig64):
    scene, view = stereo_scene(rig64)
    st = RenderSettings(spp_ir=9, spp_rgb=8)
    lit = _lit(scene, view, st)
    poses = rig_poses(rig64, view.cam_to_world)
    gt = compile_scene(scene, view, "gt", st, lit)
    cam = gt["ir_left"]
    assert (
        cam["type"] == "perspective" and cam["film"]["width"] == 64 and cam["film"]["height"] == 36
    )
    assert cam["sampler"] == {"type": "stratified", "sample_count": 1, "jitter": False}
    assert cam["film"]["rfilter"] == {"type": "box"}
    assert np.allclose(_matrix(cam["to_world"]), cv_to_mitsuba(poses["ir_left"]), atol=1e-6)
    assert math.isclose(cam["principal_point_offset_x"], (32 - 0.5 - rig64.ir.cx) / 64)
    ir = compile_scene(scene, view, "ir", st, lit)
    pair = ir["ir_pair"]  # both IR cameras in one batch sensor, side by side on one film
    assert (
        pair["type"] == "batch" and pair["film"]["width"] == 2 * 64 and pair["film"]["height"] == 36
    )
    left, right = _matrix(pair["ir_left"]["to_world"]), _matrix(pair["ir_right"]["to_world"])
    assert np.allclose(
        right[:3, 3] - left[:3, 3], rig64.baseline * poses["ir_left"][:3, 0], atol=1e-6
    )
    assert pair["sampler"]["sample_count"] == 9 and pair["sampler"]["jitter"]
    color = compile_scene(scene, view, "color", st, lit)
    assert color["color"]["film"]["width"] == rig64.color.width
    assert color["color"]["sampler"] == {
        "type": "independent",
        "sample_count": 8,
    }  # 8 is not a square
    assert np.allclose(
        _matrix(color["color"]["to_world"]), cv_to_mitsuba(poses["color"]), atol=1e-6
    )
    # Mitsuba's camera x points left, y up: R_mi = R_cv diag(-1, -1, 1)
    assert np.allclose(_matrix(cam["to_world"])[:3, 0], -poses["ir_left"][:3, 0], atol=1e-6)


def test_projector_only_in_ir(mi, rig64):
    scene, view = stereo_scene(rig64)
    st = RenderSettings()
    lit = _lit(scene, view, st)
    for p in ("gt", "gt_rgb", "color"):
        tree = compile_scene(scene, view, p, st, lit)
        assert "projector" not in tree and not any(
            "projector" in str(v) for v in tree["integrator"].values()
        )
    ir = compile_scene(scene, view, "ir", st, lit)
    assert (
        ir["integrator"]["type"] == "hiss_ir" and ir["integrator"]["max_diffuse"] == st.ir_bounces
    )
    proj = ir["projector"]
    assert (
        proj["sampling_weight"] == 0
    )  # sampled by hiss_ir itself (through glass), not by light sampling
    assert proj["type"] == "projector" and math.isclose(
        proj["fov"], math.degrees(rig64.projector.fov)
    )
    assert proj["irradiance"]["raw"] and proj["irradiance"]["filter_type"] == "nearest"
    assert math.isclose(proj["scale"], lit.projector_power)
    pose = rig_poses(rig64, view.cam_to_world)["projector"]
    assert np.allclose(_matrix(proj["to_world"]), cv_to_mitsuba(pose), atol=1e-6)
    plain = compile_scene(scene, view, "ir", st.model_copy(update={"ir_integrator": "path"}), lit)
    assert plain["integrator"]["type"] == "path" and plain["projector"]["type"] == "projector"
    assert plain["projector"]["sampling_weight"] > 0


def _emitters(mi, tree):
    """{key: (radiance (3,), sampling weight, radiance type)} of the area lights (in-memory meshes)."""
    out = {}
    for k, v in tree.items():
        if isinstance(v, mi.Mesh) and v.emitter() is not None:
            p = mi.traverse(v)
            rad = np.broadcast_to(
                np.array(p["emitter.radiance.value"], dtype=np.float64).ravel(), 3
            )
            out[k] = (
                rad,
                float(
                    p["emitter.sampling_weight"][0]
                    if hasattr(p["emitter.sampling_weight"], "__len__")
                    else p["emitter.sampling_weight"]
                ),
                type(v.emitter()).__name__,
            )
    return out


def test_lights_dimmed_in_ir(mi, rig64):
    scene, view = glass_on_table_scene(rig64)
    st = RenderSettings()
    lit = _lit(scene, view, st)
    color = _emitters(mi, compile_scene(scene, view, "color", st, lit))
    ir = _emitters(mi, compile_scene(scene, view, "ir", st, lit))
    assert color.keys() == ir.keys() and len(ir) == 1
    (key,) = ir
    light = lit.lights[0].light
    lum = float(color[key][0] @ [0.2126, 0.7152, 0.0722])
    assert np.ptp(color[key][0]) > 0.05 * lum  # coloured (4500 K) in the colour pass ...
    # ... in IR dimmed, and in the film's room-light channel only (green; the projector is red)
    assert np.allclose(
        ir[key][0], np.array(IR_ROOM_RGB) * lum * light.ir_fraction * lit.ir_light_scale, rtol=1e-5
    )
    # the room light is a ratio to the projector's: twice the ratio, twice the IR light scale
    twice = ir_calibration(
        scene, view, lit.model_copy(update={"ir_ambient_ratio": 2 * lit.ir_ambient_ratio}), st
    )
    assert twice.ir_light_scale == pytest.approx(2 * lit.ir_light_scale)
    assert np.isclose(color[key][1], light.power)  # light sampling in proportion to power
    off = lit.model_copy(update={"lights": (lit.lights[0].model_copy(update={"on": False}),)})
    rad, weight, _ = _emitters(mi, compile_scene(scene, view, "color", st, off))[key]
    assert weight < 1e-5 * light.power and not np.any(rad)
    assert not _emitters(
        mi, compile_scene(scene, view, "gt", st, lit)
    )  # no emitters in the label pass
    # the panel faces down (-z of the light pose), where the area emitter emits
    panel = compile_scene(scene, view, "color", st, lit)[key]
    n = np.array(mi.traverse(panel)["vertex_normals"]).reshape(-1, 3)
    assert np.allclose(n, [0, 0, -1])


def test_bsdf_mapping(mi):
    diffuse = Material(preset="d", cls="D", bsdf="diffuse", albedo=(0.2, 0.4, 0.6), ir_albedo=0.7)
    b = bsdf_dict(mi, diffuse, "color")
    assert b["type"] == "twosided" and b["material"]["reflectance"]["value"] == [0.2, 0.4, 0.6]
    assert bsdf_dict(mi, diffuse, "ir")["material"]["reflectance"]["value"] == [0.7] * 3

    glaze = Material(
        preset="g", cls="S", bsdf="plastic", albedo=(0.9, 0.9, 0.8), ior=1.5, roughness=0.1
    )
    b = bsdf_dict(mi, glaze, "color")["material"]
    assert b["type"] == "roughplastic" and b["alpha"] == 0.1 and b["int_ior"] == 1.5
    assert (
        bsdf_dict(mi, glaze.model_copy(update={"roughness": 0.0}), "color")["material"]["type"]
        == "plastic"
    )

    glass = Material(
        preset="c", cls="T", bsdf="dielectric", ior=1.52, tint=(0.9, 1.0, 0.95), ir_albedo=0.03
    )
    b = bsdf_dict(mi, glass, "color")
    assert (
        b["type"] == "dielectric"
        and b["int_ior"] == 1.52
        and b["specular_transmittance"]["value"] == [0.9, 1.0, 0.95]
    )
    assert (
        bsdf_dict(mi, glass.model_copy(update={"roughness": 0.2}), "color")["type"]
        == "roughdielectric"
    )
    assert (
        bsdf_dict(mi, glass.model_copy(update={"thin": True}), "color")["type"] == "thindielectric"
    )
    b = bsdf_dict(mi, glass, "ir")
    assert b["type"] == "blendbsdf" and b["weight"] == 0.03 and b["bsdf_0"]["type"] == "dielectric"
    assert np.ptp(b["bsdf_0"]["specular_transmittance"]["value"]) == 0  # grey in IR

    copper = Material(
        preset="cu", cls="S", bsdf="conductor", conductor="Cu", roughness=0.05, ir_albedo=0.0
    )
    b = bsdf_dict(mi, copper, "color")["material"]
    assert b["type"] == "roughconductor" and b["material"] == "Cu" and b["alpha"] == 0.05
    b = bsdf_dict(mi, copper, "ir")["material"]
    assert (
        b["material"] == "none" and b["specular_reflectance"]["value"][0] > 0.9
    )  # copper mirrors near-IR
    steel = mirror_metal()
    b = bsdf_dict(mi, steel, "color")["material"]
    assert (
        b["type"] == "conductor"
        and b["material"] == "none"
        and b["specular_reflectance"]["value"] == [0.9] * 3
    )
    for m in (diffuse, glaze, glass, copper):  # ground-truth rgb: always diffuse
        assert bsdf_dict(mi, m, "gt_rgb")["material"]["type"] == "diffuse"
    for b in [
        bsdf_dict(mi, m, p)
        for m in (diffuse, glaze, glass, copper)
        for p in ("color", "ir", "gt_rgb")
    ]:
        mi.load_dict(b)  # every dict is a valid Mitsuba BSDF


def test_label_encoding_roundtrip():
    ids = np.array([[0, 1, 7], [300, 65535, 12]])
    cls = np.array([[0, 3, 1], [2, 3, 1]])
    albedo = np.zeros(ids.shape + (3,), np.float32)
    for (r, c), i in np.ndenumerate(ids):
        v = label_bsdf(int(i), int(cls[r, c]))["reflectance"]["value"]
        albedo[r, c] = np.float32(v)
    inst, k = decode_labels(albedo)
    assert inst.dtype == np.uint16 and k.dtype == np.uint8
    assert np.array_equal(inst, ids) and np.array_equal(k, cls)


def test_gt_tree_labels_and_meshes(mi, rig64):
    scene, view = stereo_scene(rig64)
    tree = compile_scene(scene, view, "gt", RenderSettings(), _lit(scene, view))
    assert tree["integrator"]["type"] == "aov" and "position" in tree["integrator"]["aovs"]
    box = tree["obj_00001_box"]  # a mesh object built in memory
    assert isinstance(box, mi.Mesh) and box.face_count() == 12
    assert tree["obj_00002_ball"]["type"] == "sphere"  # primitive spheres stay analytic
    v = tree["obj_00002_ball"]["bsdf"]["reflectance"]["value"]
    assert v[0] * 65536 == 2 and v[1] * 4 == 3
    assert sorted(PASS_NAMES) == ["color", "gt", "gt_rgb", "ir"]


def test_one_bsdf_object_per_material(mi, rig64):
    # shapes of one material share one instantiated BSDF in every pass (smaller kernels);
    # another material gets its own
    scene, view = stereo_scene(rig64)
    box, ball = scene.objects
    scene = scene.model_copy(
        update={"objects": [box, ball.model_copy(update={"material": box.material})]}
    )
    st = RenderSettings()
    lit = _lit(scene, view, st)
    for p in ("gt_rgb", "color", "ir"):
        tree = compile_scene(scene, view, p, st, lit)
        shared = tree["obj_00001_box"].bsdf()
        assert tree["obj_00002_ball"]["bsdf"] is shared, p
        assert tree["room_00_wall"].bsdf() is not shared, p


@pytest.mark.parametrize(
    "sampler,spp,expected",
    [
        ("auto", 8, {"type": "independent", "sample_count": 8}),
        ("auto", 4, {"type": "stratified", "sample_count": 4, "jitter": True}),
        ("ldsampler", 4, {"type": "ldsampler", "sample_count": 4}),
        ("multijitter", 6, {"type": "multijitter", "sample_count": 6}),
    ],
)
def test_ir_sampler_in_tree(mi, rig64, sampler, spp, expected):
    scene, view = stereo_scene(rig64)
    st = RenderSettings(spp_ir=spp, ir_sampler=sampler)
    pair = compile_scene(scene, view, "ir", st, _lit(scene, view, st))["ir_pair"]
    assert pair["sampler"] == expected
    # the colour camera keeps its own rule
    color = compile_scene(scene, view, "color", st, _lit(scene, view, st))["color"]
    assert color["sampler"]["type"] == "stratified"  # spp_rgb 16


def test_sampler_counts_checked():
    from pydantic import ValidationError

    from hiss_gen.render.settings import sampler_spp

    assert [sampler_spp("ldsampler", n) for n in (1, 2, 4, 5, 16)] == [1, 4, 4, 16, 16]
    assert [sampler_spp("stratified", n) for n in (1, 2, 4, 5, 9, 10)] == [1, 4, 4, 9, 9, 16]
    assert (
        sampler_spp("multijitter", 6)
        == sampler_spp("independent", 6)
        == sampler_spp("auto", 6)
        == 6
    )
    with pytest.raises(
        ValidationError, match=r"spp_ir 8 with ir_sampler ldsampler: .* would render 16"
    ):
        RenderSettings(spp_ir=8, ir_sampler="ldsampler")
    with pytest.raises(
        ValidationError, match=r"unknown ir_sampler 'sobol'.*allowed: auto, independent"
    ):
        RenderSettings(ir_sampler="sobol")
