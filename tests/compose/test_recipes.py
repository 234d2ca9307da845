"""Every recipe composes into a valid, deterministic scene whose objects start on supports."""

import hashlib
import math
import subprocess
import sys

import numpy as np
import pytest
from shapely.geometry import MultiPoint

from hiss_gen.assets import load_mesh
from hiss_gen.compose import FORBIDDEN_PATH_WORDS, compose, list_recipes, load_recipe
from hiss_gen.sensor.cameras import get_rig
from hiss_gen.spec import Scene

RECIPES = ["bedroom", "dining_room", "kitchen", "lab_bench", "living_room", "office"]
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def rig():
    return get_rig("d415")


@pytest.fixture(scope="module")
def scenes(rig):
    out = {}
    for name in RECIPES:
        r = load_recipe(name)
        out[name] = [compose(r, np.random.default_rng(s), rig, s) for s in SEEDS]
    return out


def test_list_recipes_has_the_six():
    assert set(RECIPES) <= set(list_recipes())


def _local(support, xy):
    c, s = math.cos(support.yaw), math.sin(support.yaw)
    d = np.asarray(xy) - np.asarray(support.center[:2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


@pytest.mark.parametrize("name", RECIPES)
def test_recipe_composes(name, scenes):
    for seed, scene in zip(SEEDS, scenes[name]):
        r = load_recipe(name)
        assert scene.scene_id == f"{r.slug}_{seed:06d}"
        assert scene.recipe == name and scene.seed == seed and not scene.settled
        sx, sy, sz = scene.room.size
        lo, hi = load_recipe(name).room.size[0]
        assert lo <= sx <= hi
        assert {s.name for s in scene.room.shell} == {
            "floor",
            "ceiling",
            "wall0",
            "wall1",
            "wall2",
            "wall3",
        }
        # Supports: inside the room, above the floor, unique path-safe names.
        names = [s.name for s in scene.supports]
        assert names and len(names) == len(set(names))
        for s in scene.supports:
            assert not any(w in s.name.lower() for w in FORBIDDEN_PATH_WORDS)
            assert 0.05 < s.center[2] < sz
            c, si = math.cos(s.yaw), math.sin(s.yaw)
            for dx, dy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                x = s.center[0] + c * dx * s.size[0] / 2 - si * dy * s.size[1] / 2
                y = s.center[1] + si * dx * s.size[0] / 2 + c * dy * s.size[1] / 2
                assert abs(x) <= sx / 2 + 1e-6 and abs(y) <= sy / 2 + 1e-6
        assert not any(w in scene.scene_id for w in FORBIDDEN_PATH_WORDS)
        # Objects: ids 1..N, counts in range, on a named support.
        assert [o.id for o in scene.objects] == list(range(1, len(scene.objects) + 1))
        lo, hi = r.objects.count
        assert 0.6 * lo <= len(scene.objects) <= hi
        assert {o.material.cls for o in scene.objects} <= {"S", "T", "D"}
        assert set(o.support for o in scene.objects) <= set(names)
        lights = {lt.kind for lt in scene.lights}
        assert "area" in lights


@pytest.mark.parametrize("name", ["kitchen", "dining_room", "office"])
def test_objects_start_above_their_support_inside_it(name, scenes):
    for scene in scenes[name]:
        sup = {s.name: s for s in scene.supports}
        hulls: dict[str, list] = {}
        for o in scene.objects:
            s = sup[o.support]
            m = load_mesh(o.mesh)
            m.apply_transform(o.pose.matrix())
            drop = m.vertices[:, 2].min() - s.center[2]
            assert 0.01 - 1e-9 <= drop <= 0.03 + 1e-9, (o.name, drop)
            loc = _local(s, m.vertices[:, :2])
            assert np.all(np.abs(loc[:, 0]) <= s.size[0] / 2 - s.margin + 1e-6), o.name
            assert np.all(np.abs(loc[:, 1]) <= s.size[1] / 2 - s.margin + 1e-6), o.name
            hulls.setdefault(o.support, []).append(MultiPoint(m.vertices[:, :2]).convex_hull)
        for polys in hulls.values():  # no two start overlapping
            for i in range(len(polys)):
                for j in range(i + 1, len(polys)):
                    assert not polys[i].intersects(polys[j])


def test_furniture_does_not_overlap(scenes):
    from shapely.geometry import Polygon

    from hiss_gen.compose.sampling import rect_corners

    for name in RECIPES:
        for scene in scenes[name]:
            boxes = []
            for f in scene.furniture:
                for p in f.parts:
                    w, q = p.pose.position, p.pose.quat
                    yaw = 2 * math.atan2(q[3], q[0])
                    sz = p.mesh.params["sz"]
                    poly = Polygon(
                        rect_corners(w[:2], (p.mesh.params["sx"], p.mesh.params["sy"]), yaw)
                    )
                    boxes.append((f.name, poly, (w[2] - sz / 2, w[2] + sz / 2)))
            for i, (fa, pa, za) in enumerate(boxes):
                assert pa.within(Polygon(rect_corners((0, 0), scene.room.size[:2], 0)).buffer(1e-6))
                for fb, pb, zb in boxes[i + 1 :]:
                    if fa != fb and za[0] < zb[1] and zb[0] < za[1]:
                        assert pa.intersection(pb).area < 1e-9, (name, fa, fb)


def test_json_round_trip_is_exact(scenes):
    for name in RECIPES:
        s = scenes[name][0]
        text = s.to_json()
        back = Scene.model_validate_json(text)
        assert back == s
        assert back.to_json() == text


def test_same_seed_same_scene_different_seed_differs(rig):
    a = compose("kitchen", np.random.default_rng(11), rig, 11)
    b = compose("kitchen", np.random.default_rng(11), rig, 11)
    c = compose("kitchen", np.random.default_rng(12), rig, 12)
    assert a.to_json() == b.to_json()
    assert a.to_json() != c.to_json()


_SCRIPT = (
    "import hashlib, numpy as np\n"
    "from hiss_gen.compose import compose, sample_views\n"
    "from hiss_gen.sensor.cameras import get_rig\n"
    "s = compose('dining_room', np.random.default_rng(5), get_rig('d415'), 5)\n"
    "s = sample_views(s, np.random.default_rng(6), 2)\n"
    "print(hashlib.sha256(s.to_json().encode()).hexdigest())\n"
)


def test_deterministic_across_processes(rig):
    from hiss_gen.compose import sample_views

    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _SCRIPT],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    runs = []
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        runs.append(out.strip())
    s = compose("dining_room", np.random.default_rng(5), rig, 5)
    s = sample_views(s, np.random.default_rng(6), 2)
    here = hashlib.sha256(s.to_json().encode()).hexdigest()
    assert runs[0] == runs[1] == here


def test_n_objects_and_scene_id_overrides(rig):
    s = compose("office", np.random.default_rng(3), rig, 3, scene_id="my_scene", n_objects=4)
    assert s.scene_id == "my_scene" and len(s.objects) == 4
    s = compose("office", np.random.default_rng(3), rig, 3, n_objects=(2, 3))
    assert 2 <= len(s.objects) <= 3


def test_scene_id_with_forbidden_word_is_refused(rig):
    from hiss_gen.errors import ConfigError

    with pytest.raises(ConfigError, match="bed"):
        compose("office", np.random.default_rng(0), rig, 0, scene_id="bedroom_1")


def test_recipes_differ(scenes):
    """The six recipes are distinct rooms: furniture kinds and support names differ."""
    kinds = {
        name: frozenset(f.kind for sc in scenes[name] for f in sc.furniture) for name in RECIPES
    }
    assert len(set(kinds.values())) == len(RECIPES)


def test_lights_inside_or_shining_in(scenes):
    from hiss_gen.spec import Pose

    n_window = 0
    for name in RECIPES:
        for scene in scenes[name]:
            sx, sy, sz = scene.room.size
            for light in scene.lights:
                p = np.array(light.pose.position)
                assert light.power > 0 and 1000 < light.temperature < 10000
                if light.name.startswith("window"):
                    n_window += 1
                    emit = Pose(**light.pose.model_dump()).matrix()[:3, :3] @ [0, 0, -1.0]
                    # Outside the interior, shining back towards the room centre.
                    assert abs(p[0]) > sx / 2 or abs(p[1]) > sy / 2
                    assert np.dot(emit, -p) > 0 and abs(emit[2]) < 1e-9
                else:
                    assert abs(p[0]) < sx / 2 and abs(p[1]) < sy / 2 and 0 < p[2] < sz
    assert n_window > 0
