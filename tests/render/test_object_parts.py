"""Multi-material objects in the renderer: a PET bottle (T body, D label, cap) and a glass
holding liquid (T glass, T liquid), each part its own shape, mask id and class."""

import numpy as np
import pytest

from hiss_gen.compose.objects import number_parts, object_parts
from hiss_gen.render.testscenes import hand_scene, camera_view, diffuse, ideal_rig, look_at_cv, pose
from hiss_gen.spec import Material, MeshRef, ObjectInstance, Shape

PET = Material(preset="clear_plastic", cls="T", bsdf="dielectric", ior=1.58)
GLASS = Material(preset="clear_glass", cls="T", bsdf="dielectric", ior=1.5)


def parts_scene(rig):
    """(scene, view, objects): a bottle (id 1) and a glass of liquid (id 2) on a table top,
    seen from 43 degrees above (the liquid shows through the opening)."""
    table = Shape(
        name="table",
        mesh=MeshRef(source="procedural", family="box", params={"sx": 1.6, "sy": 1.2, "sz": 0.04}),
        pose=pose((0.0, 0.0, 0.73)),
        material=diffuse((0.7, 0.68, 0.62), 0.7),
    )
    rng = np.random.default_rng(0)
    objs = []
    for i, (fam, mat, x, params) in enumerate(
        [
            ("pet_bottle", PET, -0.05, {"height": 0.2, "radius": 0.035, "label_frac": 0.5}),
            ("glass_liquid", GLASS, 0.05, {"height": 0.1, "radius": 0.035, "fill_frac": 0.7}),
        ],
        start=1,
    ):
        ref = MeshRef(source="procedural", family=fam, params=params)
        objs.append(
            ObjectInstance(
                id=i,
                name=f"{fam}_{i:02d}",
                family=fam,
                mesh=ref,
                pose=pose((x, 0.0, 0.75)),
                material=mat,
                support="table",
                parts=object_parts(ref, fam, mat, rng),
            )
        )
    objs = number_parts(objs)
    target = np.array([0.0, 0.0, 0.82])
    eye = target + np.array([0.0, -0.32, 0.3])
    return (
        hand_scene(rig, shapes=[table], objects=objs),
        camera_view(look_at_cv(eye, target), target),
        objs,
    )


def _expected(objs):
    return {p.id: {"S": 1, "T": 2, "D": 3}[p.material.cls] for o in objs for p in o.parts}


def test_parts_get_their_own_ids_and_classes_in_the_mask():
    pytest.importorskip("mitsuba")
    from hiss_gen.render import RenderSettings, get_renderer

    rig = ideal_rig("d415", resolution=(96, 54))
    scene, view, objs = parts_scene(rig)
    bottle, glass = objs
    assert [p.name for p in bottle.parts] == ["body", "label", "cap"]
    assert [p.id for p in bottle.parts] == [1, 3, 4] and [p.id for p in glass.parts] == [2, 5]
    assert bottle.parts[1].material.cls == "D" and glass.parts[1].material.cls == "T"
    assert glass.parts[1].material.ior == pytest.approx(1.33, abs=0.03)
    out = get_renderer("mitsuba").render(
        scene, view, ["gt"], RenderSettings(seed=0, threads=2), np.random.default_rng(0)
    )
    want = _expected(objs)
    ids = set(np.unique(out["instance"]).tolist()) - {0}
    assert {1, 2, 3, 5} <= ids <= set(want)  # body, glass, label and liquid are seen
    for i in ids:
        assert set(np.unique(out["cls"][out["instance"] == i]).tolist()) == {want[i]}, i
    # The label wraps the bottle's middle: its pixels lie between the body's above and below.
    rows = lambda i: np.nonzero((out["instance"] == i).any(axis=1))[0]  # noqa: E731
    assert rows(1).min() < rows(3).min() and rows(3).max() < rows(1).max()
    # Scene JSON round trip keeps the parts.
    from hiss_gen.spec import Scene

    assert Scene.from_json(scene.to_json()) == scene


def test_part_ids_must_not_clash():
    rig = ideal_rig("d415", resolution=(96, 54))
    scene, _, objs = parts_scene(rig)
    bad = objs[1].model_copy(
        update={"parts": (objs[1].parts[0], objs[1].parts[1].model_copy(update={"id": 3}))}
    )
    with pytest.raises(ValueError, match="part ids must be unique"):
        type(scene).model_validate(
            {**scene.model_dump(), "objects": [objs[0].model_dump(), bad.model_dump()]}
        )


@pytest.mark.slow
def test_rendered_dataset_maps_every_part_id_and_validates(tmp_path):
    """`hiss-gen render` of a recipe of PET bottles and glasses of liquid: mask.json maps every
    part's id to its class, the mask holds only mapped ids, and `hiss-gen validate` passes."""
    import json
    import subprocess
    import sys

    import yaml

    from hiss_gen import SCENES_DIR

    data = yaml.safe_load((SCENES_DIR / "kitchen.yaml").read_text())
    data["objects"].update(
        {"families": {"pet_bottle": 1, "glass_liquid": 1}, "classes": {"T": 1}, "count": [4, 4]}
    )
    recipe = tmp_path / "parts.yaml"
    recipe.write_text(yaml.safe_dump(data))
    out = tmp_path / "data"
    cli = [sys.executable, "-m", "hiss_gen.cli.main"]
    r = subprocess.run(
        [
            *cli,
            "render",
            "--scenes",
            "1",
            "--views-per-scene",
            "1",
            "--out",
            str(out),
            "--recipes",
            str(recipe),
            "--resolution",
            "64x36",
            "--spp-rgb",
            "1",
            "--spp-ir",
            "2",
            "--denoise",
            "none",
            "--seed",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    from hiss_gen.spec import Scene

    (scene_file,) = out.rglob("scene.json")
    s = Scene.load(scene_file)
    assert s.objects and all(o.parts for o in s.objects)
    (mask_json,) = out.rglob("*_mask.json")
    m = json.loads(mask_json.read_text())
    m = m.get("objects", m)
    for o in s.objects:
        for p in o.parts:
            assert m[str(p.id)]["cls"] == p.material.cls
            assert m[str(p.id)]["name"] == (o.name if p.id == o.id else f"{o.name}/{p.name}")
    labels = {m[str(p.id)]["cls"] for o in s.objects for p in o.parts}
    assert labels == {"T", "D"}  # bodies, glasses, liquids T; labels (and plastic caps) D
    v = subprocess.run([*cli, "validate", str(out)], capture_output=True, text=True, timeout=600)
    assert v.returncode == 0, v.stdout + v.stderr
