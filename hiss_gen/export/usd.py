"""Write a Scene as USD (usd-core, optional extra ``usd``) for any USD viewer.

Z-up, metres. Each shape is a ``UsdGeom.Mesh`` in world coordinates with a display colour (and
opacity 0.3 for transparent objects); each view a ``UsdGeom.Camera`` with the rig's intrinsics.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hiss_gen.errors import HissError
from hiss_gen.spec import Scene
from hiss_gen.geometry import display_color, scene_meshes
from hiss_gen.io import atomic_write_with


def _safe(name: str) -> str:
    out = "".join(c if c.isalnum() else "_" for c in name)
    return out if out and not out[0].isdigit() else "_" + out


def write_usd(scene: Scene, path) -> None:
    """Write ``scene`` to ``path`` (.usda text or .usdc/.usd binary), atomically."""
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, Vt
    except ImportError:
        raise HissError("USD export needs usd-core: pip install 'hiss-gen[usd]'") from None

    path = Path(path)
    if path.suffix not in (".usda", ".usdc", ".usd"):
        raise HissError(f"--usd {path}: extension must be .usda, .usdc or .usd")

    def write(tmp: str) -> None:
        stage = Usd.Stage.CreateNew(tmp)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        root = UsdGeom.Xform.Define(stage, "/" + _safe(scene.scene_id))
        stage.SetDefaultPrim(root.GetPrim())
        base = root.GetPath()
        for group in ("room", "furniture", "object"):
            UsdGeom.Xform.Define(stage, base.AppendChild(group))
        for pm in scene_meshes(scene):
            prim_path = base.AppendChild(pm.kind).AppendChild(_safe(pm.name))
            mesh = UsdGeom.Mesh.Define(stage, prim_path)
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pm.vertices.astype(np.float32)))
            mesh.CreateFaceVertexCountsAttr(
                Vt.IntArray.FromNumpy(np.full(len(pm.faces), 3, np.int32))
            )
            mesh.CreateFaceVertexIndicesAttr(
                Vt.IntArray.FromNumpy(pm.faces.reshape(-1).astype(np.int32))
            )
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            mesh.CreateDisplayColorAttr([Gf.Vec3f(*map(float, display_color(pm.material)))])
            if pm.material.cls == "T" and pm.kind == "object":
                mesh.CreateDisplayOpacityAttr([0.3])
            prim = mesh.GetPrim()
            prim.CreateAttribute("hiss:material", Sdf.ValueTypeNames.String).Set(pm.material.preset)
            prim.CreateAttribute("hiss:class", Sdf.ValueTypeNames.String).Set(pm.material.cls)
            prim.CreateAttribute("hiss:id", Sdf.ValueTypeNames.Int).Set(pm.object_id)
        rig = scene.rig
        UsdGeom.Xform.Define(stage, base.AppendChild("views"))
        for v in scene.views:
            cam = UsdGeom.Camera.Define(
                stage, base.AppendChild("views").AppendChild(f"view_{v.index:03d}")
            )
            # USD cameras look down -Z with +Y up: flip the OpenCV y and z axes.
            m = np.asarray(v.cam_to_world, dtype=np.float64) @ np.diag([1.0, -1.0, -1.0, 1.0])
            cam.AddTransformOp().Set(Gf.Matrix4d(m.T.tolist()))  # USD is row-vector convention
            # Aperture in mm with a 1 mm-per-pixel-scale convention: focal/aperture = fx/width.
            w, h = rig.ir.width, rig.ir.height
            cam.CreateHorizontalApertureAttr(20.955)
            cam.CreateVerticalApertureAttr(20.955 * h / w)
            cam.CreateFocalLengthAttr(20.955 * rig.ir.fx / w)
            cam.CreateClippingRangeAttr(Gf.Vec2f(0.05, 50.0))
        stage.GetRootLayer().Save()

    atomic_write_with(path, write)
