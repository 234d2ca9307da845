"""Contact sheet of the household object families (issue 13): each family rendered by Mitsuba
on a checkered table top (true materials: colour pass) beside its class mask (S blue, T green,
D red; each part of a multi-material object in its own class), one seed per family.

    python bench/families_sheet.py                       # -> bench/families_sheet.png
    python bench/families_sheet.py --tile 256x144 --spp 32 --out /path/sheet.png

Prints a table (family, parts and their classes, faces, largest extent, render seconds) and
writes it as JSON beside the sheet (``bench/results/families_sheet.json`` by default).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
FAMILIES = ("foil", "knife", "fork", "spoon", "pet_bottle", "food_container", "pot", "glass_liquid")
#: A typical preset per family for the sheet (the body's; other parts draw their own).
PRESET = {
    "foil": "brushed_aluminium",
    "knife": "polished_steel",
    "fork": "brushed_steel",
    "spoon": "silver",
    "pet_bottle": "clear_plastic",
    "food_container": "clear_plastic",
    "pot": "copper",
    "glass_liquid": "clear_glass",
}
CLASS_BGR = {0: (40, 40, 40), 1: (220, 120, 40), 2: (60, 200, 60), 3: (50, 50, 220)}
TABLE_Z = 0.75


def family_scene(family: str, rig, seed: int):
    """(scene, view, object) of one object of ``family`` standing (or lying) on a table."""
    from hiss_gen.assets import build_mesh, sample_material, sample_object_params
    from hiss_gen.compose.objects import number_parts, object_parts
    from hiss_gen.render.testscenes import (
        hand_scene,
        camera_view,
        ceiling_light,
        diffuse,
        look_at_cv,
        pose,
    )
    from hiss_gen.spec import Light, MeshRef, ObjectInstance, Pose, Shape, Texture

    rng = np.random.default_rng(seed)
    params = sample_object_params(family, rng)
    mat = sample_material(PRESET[family], rng)
    ref = MeshRef(source="procedural", family=family, params=params)
    obj = ObjectInstance(
        id=1,
        name=family,
        family=family,
        mesh=ref,
        pose=pose((0.0, 0.0, TABLE_Z)),
        material=mat,
        support="table",
        parts=object_parts(ref, family, mat, rng),
    )
    (obj,) = number_parts([obj])
    checker = Texture(
        kind="checker", color_a=(0.75, 0.72, 0.66), color_b=(0.35, 0.33, 0.3), scale=0.04
    )
    table = Shape(
        name="table",
        mesh=MeshRef(source="procedural", family="box", params={"sx": 1.6, "sy": 1.2, "sz": 0.04}),
        pose=pose((0.0, 0.0, TABLE_Z - 0.02)),
        material=diffuse((0.6, 0.6, 0.6), 0.6, checker),
    )
    wall = Shape(
        name="wall",
        mesh=MeshRef(source="procedural", family="box", params={"sx": 4.0, "sy": 0.05, "sz": 3.0}),
        pose=pose((0.0, 0.6, 1.5)),
        material=diffuse((0.8, 0.8, 0.78), 0.7),
    )
    mesh = build_mesh(family, params)
    lo, hi = mesh.bounds
    target = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, TABLE_Z + (hi[2] - lo[2]) * 0.45])
    flat = family in ("foil", "knife", "fork", "spoon")
    elev = np.radians(62.0 if flat else 32.0)
    az = np.radians(-70.0)
    # frame the object: flat cutlery fills the tile's width, upright objects its height
    dist = (0.95 if flat else 1.45) * float(mesh.extents.max()) / np.tan(np.radians(34.0)) + 0.04
    eye = target + dist * np.array(
        [np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)]
    )
    fill = Light(
        name="fill",
        kind="point",
        pose=Pose(position=(-0.6, -0.8, 1.6)),
        power=40.0,
        temperature=5000.0,
        ir_fraction=0.2,
    )
    scene = hand_scene(rig, shapes=[table, wall], objects=[obj], lights=[ceiling_light(2.6), fill])
    return scene, camera_view(look_at_cv(eye, target), target), obj, mesh


def render_sheet(tile=(192, 108), spp: int = 16, seed: int = 0):
    import cv2

    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.render.testscenes import ideal_rig

    rig = ideal_rig("d415", resolution=tile)
    rig = rig.model_copy(update={"color": rig.ir, "color_x": 0.0})  # colour seen from the IR pose
    renderer = get_renderer("mitsuba")
    st = RenderSettings(seed=seed, spp_rgb=spp, denoise="oidn")
    tiles, rows = [], []
    for i, fam in enumerate(FAMILIES):
        scene, view, obj, mesh = family_scene(fam, rig, seed + i)
        t0 = time.perf_counter()
        out = renderer.render(scene, view, ["gt", "color"], st, np.random.default_rng(seed))
        dt = time.perf_counter() - t0
        color = cv2.cvtColor(out["color"], cv2.COLOR_RGB2BGR)
        mask = np.zeros_like(color)
        for c, bgr in CLASS_BGR.items():
            mask[out["cls"] == c] = bgr
        for img, text in ((color, fam), (mask, "class mask")):
            cv2.putText(
                img, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA
            )
        tiles.append(np.hstack([color, mask]))
        parts = [(p.name, p.material.cls, p.material.preset) for p in obj.parts] or [
            (fam, obj.material.cls, obj.material.preset)
        ]
        rows.append(
            {
                "family": fam,
                "parts": ["{}={} ({})".format(*p) for p in parts],
                "faces": int(len(mesh.faces)),
                "largest_extent_m": round(float(mesh.extents.max()), 4),
                "render_s": round(dt, 2),
            }
        )
    grid = [np.hstack(tiles[k : k + 2]) for k in range(0, len(tiles), 2)]
    return np.vstack(grid), rows


def main(argv=None) -> int:
    import cv2

    from hiss_gen.io import atomic_write_text, atomic_write_with

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tile", default="192x108", help="WxH of each tile (D415 aspect 16:9)")
    ap.add_argument("--spp", type=int, default=16, help="colour samples per pixel")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(HERE / "families_sheet.png"))
    ap.add_argument("--json", default=str(HERE / "results" / "families_sheet.json"))
    a = ap.parse_args(argv)
    from hiss_gen.errors import HissError
    from hiss_gen.sensor import parse_resolution

    try:
        w, h = parse_resolution(a.tile)
    except HissError as e:
        ap.error(f"--tile: {e}")
    if a.spp < 1:
        ap.error(f"--spp must be >= 1, got {a.spp}")
    sheet, rows = render_sheet((w, h), a.spp, a.seed)
    atomic_write_with(Path(a.out), lambda tmp: cv2.imwrite(tmp, sheet))
    print(
        f"| family | parts (class, preset) | faces | largest extent m | render s ({w}x{h}, {a.spp} spp) |"
    )
    print("|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['family']} | {', '.join(r['parts'])} | {r['faces']} | {r['largest_extent_m']} | {r['render_s']} |"
        )
    atomic_write_text(
        Path(a.json),
        json.dumps({"tile": [w, h], "spp": a.spp, "seed": a.seed, "rows": rows}, indent=1) + "\n",
    )
    print(f"wrote {a.out} and {a.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
