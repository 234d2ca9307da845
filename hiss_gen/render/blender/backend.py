"""The Blender Cycles renderer: build (``build.py``), render to a multi-layer EXR, read the passes
back with OpenEXR, and post-process exactly as the Mitsuba backend (:mod:`hiss_gen.render.post`),
so both write the same arrays and metadata.

Reading order of :meth:`BlenderRenderer.render`: this frame's lighting (from ``settings.seed``,
shared with the Mitsuba backend's draw) -> per pass: :func:`build_scene` into a factory-empty
file, ``bpy.ops.render.render`` per camera with a seed drawn from ``rng``, read the EXR.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import weakref
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hiss_gen.errors import ConfigError, HissError, unknown_name
from hiss_gen.render.lighting import FrameLighting, frame_lighting
from hiss_gen.render.post import (
    auto_exposure,
    camera_normals,
    gt_rgb,
    ir_sensor,
    mix_ir,
    nominal_exposure,
    pixel_rays,
    render_seed,
    smooth_room_light,
    to_srgb8,
)
from hiss_gen.render.settings import PASSES, RenderSettings, check_passes, ir_model_for
from hiss_gen.spec import Scene, View
from hiss_gen.render.blender.build import build_scene
from hiss_gen.render.blender.materials import AOV_CLASS, AOV_INSTANCE
from hiss_gen.render.meshes import MeshCache

DEVICES: tuple[str, ...] = ("auto", "cpu", "gpu")
_GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "ONEAPI", "METAL")
_BACKGROUND_Z = 1.0e9  # Cycles writes 1e10 where a ray hits nothing


@contextlib.contextmanager
def quiet_fd(fd: int = 1):
    """Silence what Blender's C code writes to file descriptor ``fd`` (1: its per-render log
    lines; 2: GPU loader warnings) for the duration of the block."""
    import sys

    stream = sys.stdout if fd == 1 else sys.stderr
    try:
        stream.flush()
        os.fstat(fd)
    except (AttributeError, OSError, ValueError):
        yield
        return
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


def read_multilayer_exr(path: Path) -> dict[str, np.ndarray]:
    """Every channel of a Blender multi-layer EXR as (H, W) float32, row 0 = top, keyed without
    the view-layer prefix: ``"Combined.R"``, ``"Depth.Z"``, ``"Normal.X"``, ``"inst.X"``, ..."""
    import OpenEXR

    out: dict[str, np.ndarray] = {}
    with OpenEXR.File(str(path), separate_channels=True) as f:
        for part in f.parts:
            for name, ch in part.channels.items():
                key = name.split(".", 1)[1] if "." in name else name
                out[key] = np.array(ch.pixels, dtype=np.float32)
    return out


def _stack(ch: dict[str, np.ndarray], prefix: str, comps: str) -> np.ndarray:
    keys = [f"{prefix}.{c}" for c in comps]
    missing = [k for k in keys if k not in ch]
    if missing:
        raise RuntimeError(f"Blender render has no {missing} (channels: {sorted(ch)})")
    return np.stack([ch[k] for k in keys], axis=-1).astype(np.float64)


def _channel(ch: dict[str, np.ndarray], name: str) -> np.ndarray:
    if name not in ch:
        raise RuntimeError(f"Blender render has no {name!r} (channels: {sorted(ch)})")
    return ch[name].astype(np.float64)


def probe_variant(device: str = "auto") -> str:
    """The variant (``cycles-cpu`` / ``cycles-gpu-<backend>``) a :class:`BlenderRenderer` with
    ``device`` would render with, found in a child process: importing bpy into a process that
    then starts worker processes breaks their own import of it (measured: "No module named
    '_bpy'"), and holds about 400 MB (and a GPU context) for nothing. Raises HissError with the
    child's message when bpy cannot be imported or the device is not there."""
    import subprocess
    import sys

    code = (
        "import sys\nfrom hiss_gen.errors import HissError\n"
        "try:\n    import bpy  # noqa: F401\nexcept ImportError as e:\n"
        "    sys.exit(f'Blender (bpy) is installed but cannot be imported: {e}')\n"
        "from hiss_gen.render.blender.backend import BlenderRenderer\n"
        "try:\n    print(BlenderRenderer(sys.argv[1]).variant)\n"
        "except HissError as e:\n    sys.exit(str(e))\n"
    )
    r = subprocess.run([sys.executable, "-c", code, device], capture_output=True, text=True)
    lines = [x for x in r.stdout.splitlines() if x.startswith("cycles-")]
    if r.returncode != 0 or not lines:
        raise HissError((r.stderr.strip().splitlines() or ["probing Blender failed"])[-1])
    return lines[-1]


class BlenderRenderer:
    """Blender Cycles backend (``get_renderer("blender")``).

    ``device``: "auto" (a GPU when Cycles finds one, else the CPU), "cpu" or "gpu".
    :meth:`save_blend` writes a frame as a .blend to inspect. Keeps a mesh cache across calls;
    the lighting is an input of every call, never state."""

    name = "blender"

    def __init__(self, device: str = "auto"):

        if device not in DEVICES:
            raise unknown_name("Blender device", device, DEVICES)
        self.device = device
        self.meshes = MeshCache()
        self.last_color_exposure: float | None = None  # of the last colour pass (auto or fixed)
        self._cycles_device: str | None = None
        self._tmp = Path(tempfile.mkdtemp(prefix="hiss_blender_"))  # EXRs, deleted once read
        weakref.finalize(self, shutil.rmtree, str(self._tmp), True)

    # -- identity ----------------------------------------------------------------------------
    @property
    def version(self) -> str:
        import bpy

        return str(bpy.app.version_string)

    @property
    def variant(self) -> str:
        """``cycles-cpu`` or ``cycles-gpu-<backend>`` (the device the renders run on)."""
        return f"cycles-{(self._cycles_device or self._pick_device()).lower()}"

    def _pick_device(self) -> str:
        """ "CPU" or "GPU-<backend>": the first GPU backend Cycles reports devices for."""
        if self._cycles_device is not None:
            return self._cycles_device
        dev = "CPU"
        if self.device != "cpu":
            import bpy

            prefs = bpy.context.preferences.addons["cycles"].preferences
            with (
                quiet_fd(1),
                quiet_fd(2),
            ):  # "CUEW initialization failed" etc. where there is no GPU
                for backend in _GPU_BACKENDS:
                    try:
                        prefs.compute_device_type = backend
                        prefs.get_devices()
                    except (TypeError, ValueError, RuntimeError):
                        continue
                    if any(d.type == backend for d in prefs.devices):
                        dev = f"GPU-{backend}"
                        break
            if dev == "CPU" and self.device == "gpu":
                raise HissError(
                    "Blender device 'gpu' asked for, but Cycles finds no GPU "
                    f"(tried {', '.join(_GPU_BACKENDS)}): use --blender-device cpu or auto"
                )
        self._cycles_device = dev
        return dev

    def _activate_device(self) -> str:
        """Select the picked device in the (freshly reset) preferences; returns "CPU" or "GPU"."""
        import bpy

        dev = self._pick_device()
        if dev == "CPU":
            return "CPU"
        prefs = bpy.context.preferences.addons["cycles"].preferences
        prefs.compute_device_type = dev.split("-", 1)[1]
        prefs.get_devices()
        for d in prefs.devices:
            d.use = d.type != "CPU"
        return "GPU"

    # -- rendering -----------------------------------------------------------------------------
    def render(
        self,
        scene: Scene,
        view: View,
        passes: Sequence[str],
        settings: RenderSettings,
        rng: np.random.Generator,
        lighting: FrameLighting | None = None,
    ) -> dict[str, np.ndarray]:
        """Render ``passes`` (any of "gt", "color", "ir") of ``view``: the same arrays as
        :meth:`hiss_gen.render.mitsuba.backend.MitsubaRenderer.render` (see
        :mod:`hiss_gen.render`). ``lighting``: the frame's lighting, drawn once by the caller
        (None: drawn from ``settings.seed``)."""
        passes = check_passes(passes)
        lighting = frame_lighting(scene, view, settings, rng, lighting)
        out: dict[str, np.ndarray] = {}
        for p in PASSES:  # fixed order: rng draws do not depend on the order asked
            if p in passes:
                out.update(getattr(self, f"_render_{p}")(scene, view, settings, rng, lighting))
        return out

    def _build(self, scene, view, pass_name, settings, lighting, inspect=False):
        import bpy

        # the factory reset inside build_scene also resets the preferences: build, then select
        cams = build_scene(
            bpy,
            scene,
            view,
            pass_name,
            settings,
            lighting,
            meshes=self.meshes,
            device="CPU",
            inspect=inspect,
        )
        bpy.context.scene.cycles.device = self._activate_device()
        return bpy, cams

    def _render_camera(self, bpy, cam, seed: int, tag: str) -> dict[str, np.ndarray]:
        sc = bpy.context.scene
        sc.camera = cam
        sc.cycles.seed = int(seed)
        path = self._tmp / f"{tag}.exr"
        sc.render.filepath = str(path)
        # Cycles' log lines (fd 1) and, on first use, its GPU loader warnings (fd 2); a failed
        # render raises with Blender's message
        with quiet_fd(1), quiet_fd(2):
            result = bpy.ops.render.render(write_still=True)
        if "FINISHED" not in result or not path.is_file():
            raise RuntimeError(f"Blender render of {tag!r} failed ({result})")
        try:
            return read_multilayer_exr(path)
        finally:
            path.unlink(missing_ok=True)

    def _render_gt(self, scene, view, settings, rng, lighting) -> dict[str, np.ndarray]:

        bpy, cams = self._build(scene, view, "gt", settings, lighting)
        ch = self._render_camera(bpy, cams["ir_left"], render_seed(rng), "gt")
        z = _channel(ch, "Depth.Z")
        valid = z < _BACKGROUND_Z
        r_cv = np.asarray(view.cam_to_world, dtype=np.float64)[:3, :3]
        normal = camera_normals(_stack(ch, "Normal", "XYZ"), pixel_rays(scene.rig.ir), r_cv, valid)
        inst = np.rint(_channel(ch, f"{AOV_INSTANCE}.X"))
        cls = np.rint(_channel(ch, f"{AOV_CLASS}.X"))
        inst = np.where(valid, inst, 0).astype(np.uint16)
        cls = np.where(valid, cls, 0).astype(np.uint8)
        albedo = _stack(ch, "Diffuse Color", "RGB")
        # Cycles stores the diffuse lighting divided by the colour; emitters seen directly apart
        direct = _stack(ch, "Diffuse Direct", "RGB") * albedo + _stack(ch, "Emission", "RGB")
        depth = np.where(valid, z, 0.0).astype(np.float32)
        return {
            "depth": depth,
            "normal": normal,
            "instance": inst,
            "cls": cls,
            "rgb_gt": gt_rgb(direct, albedo, valid, settings),
        }

    def _render_color(self, scene, view, settings, rng, lighting) -> dict[str, np.ndarray]:
        bpy, cams = self._build(scene, view, "color", settings, lighting)
        img = _stack(
            self._render_camera(bpy, cams["color"], render_seed(rng), "color"), "Combined", "RGB"
        )
        exposure = settings.color_exposure or auto_exposure(img, settings.color_key)
        self.last_color_exposure = exposure
        return {"color": to_srgb8(img, exposure)}

    def render_ir_linear(
        self,
        scene: Scene,
        view: View,
        settings: RenderSettings,
        rng: np.random.Generator,
        lighting: FrameLighting | None = None,
    ) -> dict[str, np.ndarray]:
        """Both IR images before noise and quantisation: ``ir_l``, ``ir_r`` (H, W) float32,
        1.0 = full scale. ``lighting``: the frame's lighting (None: drawn from ``settings.seed``)."""
        lighting = frame_lighting(scene, view, settings, rng, lighting)
        return self._ir_linear(scene, view, settings, rng, lighting)

    def ir_integrator(self, settings: RenderSettings) -> str:
        """The IR glass model the IR pass runs with ``settings``."""
        return settings.ir_integrator

    def render_ir_components(
        self,
        scene: Scene,
        view: View,
        settings: RenderSettings,
        rng: np.random.Generator,
        lighting: FrameLighting | None = None,
    ):
        """``(dots, room)``: the projector's and the room's light of both IR images, each
        ``{"ir_l", "ir_r"}`` (H, W) float32 at the nominal exposure (as Mitsuba's)."""
        lighting = frame_lighting(scene, view, settings, rng, lighting)
        return self._ir_components(scene, view, settings, rng, lighting)

    def _ir_components(self, scene, view, settings, rng, lighting):
        """Both IR cameras rendered, split into the projector's (red) and the room's (green)
        channels (``shading.IR_DOTS_RGB``)."""
        if settings.ir_room_denoise not in ("none", "smooth"):
            raise ConfigError(
                f"ir_room_denoise {settings.ir_room_denoise!r}: the Blender backend offers "
                "smooth or none"
            )
        bpy, cams = self._build(scene, view, "ir", settings, lighting)
        dots, room = {}, {}
        for key, cam in (("ir_l", "ir_left"), ("ir_r", "ir_right")):
            ch = self._render_camera(bpy, cams[cam], render_seed(rng), cam)
            img = _stack(ch, "Combined", "RGB")
            lit = img[..., 1]
            if settings.ir_room_denoise == "smooth":  # as Mitsuba's: the room light's samples only
                lit = smooth_room_light(lit, _stack(ch, "Diffuse Color", "RGB").mean(axis=-1))
            dots[key] = (img[..., 0] * lighting.ir_exposure).astype(np.float32)
            room[key] = (lit * lighting.ir_exposure).astype(np.float32)
        return dots, room

    def _ir_linear(self, scene, view, settings, rng, lighting) -> dict[str, np.ndarray]:
        dots, room = self._ir_components(scene, view, settings, rng, lighting)
        return mix_ir(
            dots, room, lighting.ir_ambient_ratio, ir_model_for(settings, scene.rig).ae_roi
        )

    def _render_ir(self, scene, view, settings, rng, lighting) -> dict[str, np.ndarray]:
        return ir_sensor(
            self._ir_linear(scene, view, settings, rng, lighting),
            settings,
            rng,
            ir_model_for(settings, scene.rig),
            scene.rig.ir,
            nominal_exposure(lighting.ir_exposure, scene.rig.projector.power),
        )

    def release(self) -> None:
        """Nothing to free between scenes: every frame builds into a factory-empty Blender
        scene, and the mesh cache is what later scenes reuse."""

    # -- inspection ------------------------------------------------------------------------------
    def save_blend(
        self,
        scene: Scene,
        view: View,
        settings: RenderSettings,
        lighting: FrameLighting,
        path: str | os.PathLike,
    ) -> Path:
        """Save the frame as a .blend a person can open: colour-pass materials and lights, the
        three cameras, the projector (hidden in renders). Atomic (temp file + rename)."""
        bpy, _ = self._build(scene, view, "color", settings, lighting, inspect=True)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        # an atomic-write temp name (hiss_gen.io's pattern), which resume clean-up removes
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem + ".tmp", suffix=".blend")
        os.close(fd)
        try:
            with quiet_fd(1):
                bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, compress=True)
            os.replace(tmp, path)
        finally:
            Path(tmp).unlink(missing_ok=True)
        return path
