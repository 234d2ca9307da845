"""settle() on hand-built scenes, judged on the TRUE meshes (never the engine's report)."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from hiss_gen.errors import ConfigError
from hiss_gen.physics import SettleConfig, build_model, penetration_depths, resting_check, settle
from hiss_gen.physics.demo import CERAMIC, GLASS, TABLE_TOP, make_scene, obj
from hiss_gen.physics.measure import object_mesh
from hiss_gen.physics.model import density_for
from hiss_gen.spec import Scene


def _up(o) -> float:
    """Cosine between an object's body z axis and world +z."""
    return float(o.pose.matrix()[2, 2])


def test_tabletop_objects_rest_on_the_table(tabletop_settled):
    scene, out, report = tabletop_settled
    assert out.settled and not scene.settled
    names = {o.name for o in scene.objects}
    assert set(report.kept) == names - {"cup_09"}
    gaps = resting_check(out)
    assert set(gaps) == set(report.kept)
    for name, gap in gaps.items():  # lowest true-mesh point within 2 mm of the table top
        assert -0.0005 <= gap <= 0.002, (name, gap)
    for name, (lin, ang) in report.speeds.items():
        assert lin < 1e-3 and ang < 1e-2, (name, lin, ang)
    assert all(o.support == "table_top" for o in out.objects)
    assert report.asleep and report.sim_time < 3.0


def test_off_edge_object_is_dropped_and_recorded(tabletop_settled):
    scene, out, report = tabletop_settled
    assert [d.name for d in report.dropped] == ["cup_09"]
    (d,) = out.dropped
    assert d.name == "cup_09" and d.family == "cup" and "fell off" in d.reason
    # It really fell: it ended well below the table top.
    assert report.final_poses["cup_09"].position[2] < TABLE_TOP - 0.04


def test_upright_cup_stays_upright(tabletop_settled):
    scene, out, _ = tabletop_settled
    before = {o.name: o for o in scene.objects}
    for o in out.objects:
        if o.name in ("cup_01", "tumbler_07", "bottle_03", "wine_glass_04"):
            assert _up(o) > 0.9999, o.name
            dx = np.subtract(o.pose.position[:2], before[o.name].pose.position[:2])
            assert np.hypot(*dx) < 0.002, o.name  # dropped 1 cm straight down: no wandering


def test_masses_and_inertia_come_from_trimesh(tabletop_settled, physics_cache):
    scene, out, _ = tabletop_settled
    cfg = SettleConfig(cache_dir=physics_cache)
    built = build_model(scene, cfg)
    m = built.model
    for i, o in enumerate(scene.objects):
        mesh = object_mesh(o, posed=False)
        rho = density_for(o.material, cfg, o.family)
        assert m.body_mass[i + 1] == pytest.approx(mesh.volume * rho, rel=1e-9)
        mesh.density = rho
        principal = np.sort(np.linalg.eigvalsh(mesh.moment_inertia))
        assert np.sort(m.body_inertia[i + 1]) == pytest.approx(principal, rel=1e-6)
    glass = next(o for o in out.objects if o.name == "cup_01")
    assert glass.mass == pytest.approx(object_mesh(glass).volume * 2500.0, rel=1e-9)
    # Densities: glass 2500, glazed ceramic 2300; a can is a full container (~1050).
    assert density_for(GLASS, cfg) == 2500.0 and density_for(CERAMIC, cfg) == 2300.0
    assert density_for(GLASS, cfg, "can") == 1050.0


def test_cluster_touching_objects_do_not_interpenetrate(physics_cache):
    """Cups, tumblers and bottles dropped side by side, a bottle lying across two cups' feet and
    a cup on its side: they touch, and still no pair sinks > 1 mm into another (true meshes)."""
    objs = [
        obj(1, "cup", (0.0, 0.0), {"radius": 0.04, "height": 0.09}),
        obj(2, "cup", (0.082, 0.0), {"radius": 0.04, "height": 0.09}),
        obj(3, "tumbler", (0.04, 0.07), {"radius": 0.035, "height": 0.1}),
        obj(
            4,
            "bottle",
            (0.04, -0.075),
            {"radius": 0.035},
            tilt=np.pi / 2,
            yaw=np.pi / 2,
            drop=0.005,
        ),
        obj(5, "cup", (-0.1, -0.05), {"radius": 0.04, "height": 0.09}, tilt=np.pi / 2, drop=0.003),
        obj(6, "can", (-0.085, 0.04), {"radius": 0.03, "height": 0.12}),
    ]
    scene = make_scene(objs, seed=3)
    out, report = settle(scene, np.random.default_rng(3), SettleConfig(cache_dir=physics_cache))
    pen = penetration_depths(out, n_points=3000, rng=np.random.default_rng(0))
    assert len(pen) >= 3  # the pairs really are in contact range
    assert max(pen.values()) < 0.001, pen
    for name, gap in resting_check(out).items():
        assert -0.0005 <= gap <= 0.002, (name, gap)
    lying = next(o for o in out.objects if o.name == "cup_05")
    assert abs(_up(lying)) < 0.2  # still on its side


def test_nested_bowls_do_not_explode(physics_cache):
    big = obj(
        1, "bowl", (0.0, 0.0), {"radius": 0.1, "height": 0.07, "base": 0.006}, material=CERAMIC
    )
    small = obj(
        2,
        "bowl",
        (0.01, 0.0),
        {"radius": 0.06, "height": 0.045},
        material=CERAMIC,
        z=TABLE_TOP + 0.03,
    )
    scene = make_scene([big, small], seed=1)
    out, report = settle(scene, np.random.default_rng(1), SettleConfig(cache_dir=physics_cache))
    assert report.kept == ("bowl_01",)
    (d,) = report.dropped
    assert d.name == "bowl_02" and "another object" in d.reason
    b = out.objects[0]
    assert _up(b) > 0.999 and np.hypot(*b.pose.position[:2]) < 0.005
    # The small bowl came to rest inside the big one, without sinking into it.
    final = report.final_poses["bowl_02"]
    assert np.hypot(*final.position[:2]) < 0.05 and TABLE_TOP < final.position[2] < TABLE_TOP + 0.06
    both = scene.model_copy(update={"objects": (b, small.model_copy(update={"pose": final}))})
    assert penetration_depths(both)[("bowl_01", "bowl_02")] < 0.001


def test_scaled_instance_settles_on_its_scaled_mesh(physics_cache):
    o = obj(1, "cup", (0.0, 0.0), {"radius": 0.04, "height": 0.09}, scale=(1.5, 1.2, 0.8))
    out, report = settle(
        make_scene([o]), np.random.default_rng(0), SettleConfig(cache_dir=physics_cache)
    )
    assert report.kept == ("cup_01",)
    assert 0 <= resting_check(out)["cup_01"] <= 0.002
    mesh = object_mesh(out.objects[0])
    assert mesh.extents[0] == pytest.approx(0.08 * 1.5, rel=0.02)


_SCRIPT = textwrap.dedent("""
    import hashlib, sys
    import numpy as np
    from hiss_gen.physics import SettleConfig, settle
    from hiss_gen.spec import Scene
    scene = Scene.load(sys.argv[1])
    out, rep = settle(scene, np.random.default_rng(int(sys.argv[2])), SettleConfig(cache_dir=sys.argv[3]))
    print(hashlib.sha256(out.to_json().encode()).hexdigest())
""")


def test_deterministic_across_processes(tmp_path, physics_cache):
    objs = [
        obj(1, "mug", (0.0, 0.0), yaw=0.3),
        obj(2, "wine_glass", (0.1, 0.05)),
        obj(3, "bottle", (-0.1, 0.02), tilt=np.pi / 2, drop=0.02),
        obj(4, "bowl", (0.05, -0.14), material=CERAMIC),
    ]
    scene = make_scene(objs, seed=7)
    path = tmp_path / "scene.json"
    scene.save(path)
    script = tmp_path / "run.py"
    script.write_text(_SCRIPT)
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    digests = []
    for cache in (physics_cache, str(tmp_path / "fresh_cache")):  # warm cache and cold cache
        r = subprocess.run(
            [sys.executable, str(script), str(path), "7", cache],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr
        digests.append(r.stdout.strip().splitlines()[-1])
    out, _ = settle(scene, np.random.default_rng(7), SettleConfig(cache_dir=physics_cache))
    here = hashlib.sha256(out.to_json().encode()).hexdigest()
    assert digests[0] == digests[1] == here
    # A different seed draws different spins: different bytes.
    other, _ = settle(scene, np.random.default_rng(8), SettleConfig(cache_dir=physics_cache))
    assert other.to_json() != out.to_json()


def test_outputs_are_plain_data(tabletop_settled):
    _, out, report = tabletop_settled
    assert Scene.from_json(out.to_json()) == out
    d = json.loads(json.dumps(report.to_dict()))
    assert d["kept"] == list(report.kept) and d["dropped"][0]["name"] == "cup_09"
    for o in out.objects:
        assert abs(np.linalg.norm(o.pose.quat) - 1) < 1e-12 and o.pose.quat[0] >= 0


def test_config_errors_name_field_and_closest():
    with pytest.raises(
        ConfigError, match=r"SettleConfig.cone.*'elliptical'.*did you mean 'elliptic'"
    ):
        SettleConfig(cone="elliptical")
    with pytest.raises(ConfigError, match="hollow_method"):
        SettleConfig(hollow_method="vhacd")
    with pytest.raises(ConfigError, match="timestep"):
        SettleConfig(timestep=0.0)


def test_import_is_cheap():
    """The engine and the decomposer load at first use (trimesh comes with hiss_gen.assets,
    which physics imports at module top like every stage below it)."""
    code = "import sys, hiss_gen.physics; print(sorted(m for m in ('mujoco', 'coacd') if m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_imported_static_mesh_collides_as_its_surface(tmp_path, physics_cache):
    """A table that is one imported mesh (top, legs and a shelf below, whose convex hull would
    be a solid block) holds objects on its real top, and one dropped beside the top falls."""
    import trimesh

    from hiss_gen.assets import import_mesh_file
    from hiss_gen.physics.demo import WOOD, room_and_table
    from hiss_gen.spec import Furniture, Shape, SupportSurface

    parts = [
        trimesh.creation.box(
            (1.0, 0.6, 0.04), trimesh.transformations.translation_matrix((0, 0, 0.73))
        )
    ]
    parts += [
        trimesh.creation.box(
            (0.05, 0.05, 0.71),
            trimesh.transformations.translation_matrix((sx * 0.45, sy * 0.25, 0.355)),
        )
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]
    parts.append(
        trimesh.creation.box(
            (0.9, 0.5, 0.02), trimesh.transformations.translation_matrix((0, 0, 0.3))
        )
    )
    path = tmp_path / "table.obj"
    trimesh.util.concatenate(parts).export(path)
    ref = import_mesh_file(path, target_size=1.0)
    room, _ = room_and_table()
    table = Furniture(
        name="ext",
        kind="external",
        parts=(Shape(name="ext_table", mesh=ref, material=WOOD),),
        supports=(SupportSurface(name="ext_top", center=(0.0, 0.0, 0.75), size=(1.0, 0.6)),),
    )
    objs = [
        obj(1, "cup", (0.1, 0.0)),
        obj(2, "bowl", (-0.2, 0.1), material=CERAMIC),
        obj(3, "cup", (0.56, 0.0)),
    ]
    objs = [o.model_copy(update={"support": "ext_top"}) for o in objs]
    base = make_scene(objs)
    scene = base.model_copy(update={"furniture": (table,)})
    out, report = settle(scene, np.random.default_rng(0), SettleConfig(cache_dir=physics_cache))
    assert report.kept == ("cup_01", "bowl_02")
    for name, gap in resting_check(out).items():
        assert -0.0005 <= gap <= 0.002, (name, gap)
    assert report.final_poses["cup_03"].position[2] < 0.7
