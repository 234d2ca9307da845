"""Fit the IR appearance (projector pattern scale, lens blur, ambient level, exposure, shot
noise) so that rendered IR images show the real sensor's dot statistics
(:mod:`hiss_gen.sensor.ir_stats`).

Calibration targets are (scene, view) pairs: for a real capture, its own geometry
(:func:`relief_scene`: the sensor's depth as a diffuse relief mesh, holes filled, seen by the
capture's camera), so that distances, slants and occlusions are the real ones; for a preset, a
few rendered recipe views.

Rendering is linear in the light: per target and projector FOV the renderer draws the left IR
image once, split into the projector's light (``D``) and the room's (``A``, the backend's
``render_ir_components``); a candidate (ambient ratio r, blur sigma, full-scale electrons, and
in manual exposure the dot level k) is then the renderer's own post path
(:func:`simulate`: ``D + s(r) A`` as :func:`hiss_gen.render.post.mix_ir` mixes them, the lens
vignetting, the exposure, blur, shot + read noise, 8 bits) without rendering again. With auto
exposure (the default of ``hiss-gen calibrate``) the setpoint is the real images' metered mean:
the camera's AE reached it, so it is measured, not fitted. The fit:

0. lens vignetting: the cos^n exponent whose images show the real falloff
   (:func:`fit_vignetting`);
1. post parameters at the current FOV: a grid over (lens blur, ambient ratio) on the dot shape
   (first pass only), the full-scale electrons from the background noise, then every figure
   at once (density, mean dot area or the grouped median when only the median is known,
   contrast, background, noise) by Nelder-Mead (scipy) over (ambient, blur, full scale); the
   objective is the weighted sum of squared log ratios sim / real, with a fixed noise seed per
   evaluation (common random numbers, so it is deterministic);
2. pattern scale: the projector FOV is corrected so that the median nearest-dot spacing matches
   (spacing scales with tan(fov / 2)), at most +-20 % per pass, re-rendering; a step that moves
   the spacing the wrong way is undone and ends the search.
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hiss_gen.assets.meshes import import_mesh_file
from hiss_gen.render.post import ExposureState, ir_image, vignetting_map
from hiss_gen.render.settings import RenderSettings
from hiss_gen.render.testscenes import hand_scene, camera_view, ceiling_light, diffuse, look_at_cv
from hiss_gen.sensor.ir_stats import (
    ALL_KEYS,
    RING_MIN_SHARPNESS,
    DotStats,
    central_region,
    dot_stats,
    falloff,
    pool,
)
from hiss_gen.spec import IRModel, Pose, Shape, StereoRig
from hiss_gen.render.lighting import sample_lighting

#: Figures the post-parameter fit matches, with their weights in the objective. The ring's
#: frequency and sharpness weigh in so that shot noise and blur do not wash out the lattice (its
#: scale is the projector FOV's); the falloff is the lens's (:func:`fit_vignetting`).
FIT_WEIGHTS: dict[str, float] = {
    "density": 1.0,
    "area": 1.0,
    "contrast": 2.0,
    "background": 1.0,
    "noise": 0.5,
    "ring_freq": 2.0,
    "ring_sharpness": 0.25,
}


@dataclass
class AppearanceFit:
    ir_model: IRModel
    fov: float  # radians, the projector's fitted horizontal FOV
    before: dict[str, float]
    after: dict[str, float]
    real: dict[str, float | None]
    renders: int = 0
    evaluations: int = 0
    trace: list[dict] = field(default_factory=list)
    samples: list[np.ndarray] = field(default_factory=list)  # simulated left IR images (uint8)


def relief_scene(depth: np.ndarray, rig: StereoRig, step: int = 4, ir_albedo: float = 0.5):
    """A scene whose only surface is the depth map ``depth`` ((H, W) metres, 0 = hole) as a
    diffuse relief mesh seen from the left IR camera of ``rig`` (at the depth's resolution), holes
    filled from their nearest valid neighbours, levelled on its dominant plane
    (:func:`_levelled_camera`) under a ceiling light. Returns ``(scene, view)``, the view target on
    the optical axis at the median depth.

    A grid vertex every ``step`` px keeps the mesh small (23k triangles at 640x360, step 4);
    depth edges become steep skirts, as the sides of real objects are."""
    import cv2
    import trimesh

    z = np.asarray(depth, np.float64)
    h, w = z.shape
    valid = np.isfinite(z) & (z > 0)
    if not valid.any():
        raise ValueError("relief_scene: the depth map has no valid pixel")
    # nearest valid neighbour fill (the band and glass holes)
    _, idx = cv2.distanceTransformWithLabels(
        (~valid).astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    vy, vx = np.nonzero(valid)
    lut = np.zeros(idx.max() + 1, np.int64)
    lab_valid = idx[vy, vx]
    lut[lab_valid] = np.arange(len(vy))
    src = lut[idx]
    zf = np.where(valid, z, z[vy[src], vx[src]])
    us = np.r_[np.arange(0, w, step), w - 1] if (w - 1) % step else np.arange(0, w, step)
    vs = np.r_[np.arange(0, h, step), h - 1] if (h - 1) % step else np.arange(0, h, step)
    # one pixel beyond the image on every side so the mesh covers the whole frame
    uu = np.r_[-step, us, w - 1 + step].astype(np.float64)
    vv = np.r_[-step, vs, h - 1 + step].astype(np.float64)
    zs = zf[np.clip(vv, 0, h - 1).astype(int)][:, np.clip(uu, 0, w - 1).astype(int)]
    U, V = np.meshgrid(uu, vv)
    k = rig.ir
    xc, yc = (U - k.cx) / k.fx * zs, (V - k.cy) / k.fy * zs
    p_cam = np.stack([xc, yc, zs], -1).reshape(-1, 3)
    cam = _levelled_camera(p_cam)
    pts = p_cam @ cam[:3, :3].T + cam[:3, 3]
    nv, nu = U.shape
    i = np.arange(nv - 1)[:, None] * nu + np.arange(nu - 1)[None, :]
    i = i.ravel()
    faces = np.concatenate(
        [np.stack([i, i + nu, i + 1], 1), np.stack([i + 1, i + nu, i + nu + 1], 1)]
    )
    mesh = trimesh.Trimesh(pts, faces, process=False)
    return _relief_from_mesh(mesh, rig, cam, float(np.median(z[valid])), ir_albedo)


def _relief_from_mesh(mesh, rig: StereoRig, cam: np.ndarray, z_med: float, ir_albedo: float):
    """The scene of :func:`relief_scene` around a world-space ``mesh``. The mesh goes through a
    PLY file named by its content hash in the temp folder (scenes reference meshes by file)."""
    data = mesh.export(file_type="ply")
    digest = hashlib.sha256(data).hexdigest()[:16]
    folder = Path(tempfile.gettempdir()) / "hiss-gen-calib"
    folder.mkdir(exist_ok=True)
    path = folder / f"relief-{digest}.ply"
    if not path.is_file():
        tmp = path.with_suffix(f".tmp{digest}")
        tmp.write_bytes(data)
        tmp.replace(path)
    lo, hi = mesh.bounds
    ref = import_mesh_file(path, target_size=float((hi - lo).max()), up="z")
    # file meshes are centred in x/y with their base at z = 0: put it back where it was
    offset = ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2])
    shape = Shape(
        name="relief",
        mesh=ref,
        pose=Pose(position=tuple(float(c) for c in offset)),
        material=diffuse(ir_albedo=ir_albedo),
    )
    target = cam[:3, 3] + cam[:3, 2] * z_med
    light = ceiling_light(z=float(target[2] + 1.7))
    light = light.model_copy(
        update={
            "pose": Pose(
                position=(float(target[0] + 0.3), float(target[1] + 0.3), float(target[2] + 1.7))
            )
        }
    )
    scene = hand_scene(
        rig,
        shapes=[shape],
        lights=[light],
        room_size=(
            float(2 * max(abs(lo[0]), abs(hi[0])) + 2),
            float(2 * max(abs(lo[1]), abs(hi[1])) + 2),
            float(hi[2] + 2),
        ),
    )
    return scene, camera_view(cam, target)


def _levelled_camera(p_cam: np.ndarray, table_z: float = 0.75) -> np.ndarray:
    """(4, 4) camera->world pose that makes the dominant plane of the camera-frame points
    ``p_cam`` (N, 3) horizontal at height ``table_z`` (a RANSAC plane fit, fixed seed): real
    captures are mostly of a table, and room light then falls on it as in a tabletop scene.
    Without a clear plane the camera looks horizontally from 1 m."""
    rng = np.random.default_rng(0)
    pts = p_cam[rng.choice(len(p_cam), size=min(len(p_cam), 4000), replace=False)]
    best_n, best_in, best_d = None, 0, 0.0
    tol = 0.01 * float(np.median(pts[:, 2]))
    for _ in range(200):
        a, b, c = pts[rng.choice(len(pts), 3, replace=False)]
        n = np.cross(b - a, c - a)
        if np.linalg.norm(n) < 1e-9:
            continue
        n /= np.linalg.norm(n)
        d = -n @ a
        inl = int((np.abs(pts @ n + d) < tol).sum())
        if inl > best_in:
            best_n, best_in, best_d = n, inl, d
    if best_n is None or best_in < 0.3 * len(pts):
        return look_at_cv(np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 1.0]))
    n, d = best_n, best_d
    if d < 0:  # orient the normal towards the camera (the origin): it is "up"
        n, d = -n, -d
    fwd = np.array([0.0, 0.0, 1.0]) - n * n[2]  # optical axis projected on the plane = world +y
    fwd = (
        fwd / np.linalg.norm(fwd)
        if np.linalg.norm(fwd) > 1e-6
        else np.array([0.0, 1.0, 0.0]) - n * n[1]
    )
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, n)
    r_wc = np.stack([right, fwd, n])  # rows: world axes in camera coordinates
    m = np.eye(4)
    m[:3, :3] = r_wc
    m[:3, 3] = [0.0, 0.0, table_z + d]  # the camera is d above the plane
    return m


def render_components(
    renderer, scene, view, settings: RenderSettings, dot_level: float
) -> tuple[np.ndarray, np.ndarray]:
    """(D, A): (H, W) float32 linear left IR images of ``view`` (1 = full scale at ``dot_level``)
    from one render: the projector's light at its nominal power and the room's (every lamp on,
    where the scene puts it), as the backend's ``render_ir_components`` splits them."""

    st = settings.model_copy(
        update={
            "ir_ambient": (1.0, 1.0),
            "projector_power": (1.0, 1.0),
            "ir_dot_level": dot_level,
            "light_on_prob": 1.0,
            "light_power": (1.0, 1.0),
            "light_position_jitter": 0.0,
        }
    )
    lit = sample_lighting(scene, np.random.default_rng(0), st)
    dots, room = renderer.render_ir_components(
        scene, view, st, np.random.default_rng(1), lighting=lit
    )
    return np.asarray(dots["ir_l"], np.float32), np.asarray(room["ir_l"], np.float32)


@dataclass
class Components:
    """One calibration target's light components, cropped to the statistics' region plus a margin
    (``d``, ``a``, and ``vig`` the lens vignetting there), with the full-image means the
    renderer's mixing and metering use (:func:`hiss_gen.render.post.mix_ir`,
    :func:`~hiss_gen.render.post.auto_exposure_state`): ``md``/``ma`` of D and A over the
    metered region, ``mvd``/``mva`` the same after vignetting. ``reg``: the statistics' region in
    the crop."""

    d: np.ndarray
    a: np.ndarray
    vig: np.ndarray | None
    reg: tuple[slice, slice]
    md: float
    ma: float
    mvd: float
    mva: float

    def room_scale(self, ambient: float) -> float:
        """The factor on A that puts the room light at ``ambient`` x the projector's (mix_ir)."""
        return ambient * self.md / self.ma if self.md > 1e-12 and self.ma > 1e-12 else 1.0


def make_components(
    d: np.ndarray, a: np.ndarray, intrinsics, vignetting: float, roi=(0.2, 0.8), full: bool = False
) -> Components:
    """:class:`Components` of full left images ``d``, ``a`` (H, W) under lens ``vignetting``
    (cos^n of the camera ``intrinsics``); ``full`` keeps the whole image (no crop)."""
    h, w = d.shape
    rs = slice(int(round(h * roi[0])), max(int(round(h * roi[1])), int(round(h * roi[0])) + 1))
    cs = slice(int(round(w * roi[0])), max(int(round(w * roi[1])), int(round(w * roi[0])) + 1))
    vig = vignetting_map(intrinsics, vignetting) if intrinsics is not None else None
    vd, va = (d, a) if vig is None else (d * vig, a * vig)
    means = [float(np.mean(x[rs, cs], dtype=np.float64)) for x in (d, a, vd, va)]
    if full:
        return Components(d, a, vig, central_region(d.shape), *means)
    dc, ac, reg, sl = _crop(d, a)
    return Components(dc, ac, None if vig is None else vig[sl], reg, *means)


def simulate(
    c: Components, model: IRModel, dot_level0: float, ambient: float, seed: int = 0
) -> np.ndarray:
    """The 8-bit IR image of components ``c`` (rendered at ``dot_level0``) under ``model`` at
    ambient ratio ``ambient``, noise from ``seed``: the renderer's own post path (mix, vignetting,
    exposure: manual from the dot level, auto metered to the setpoint without limits, blur, noise,
    8 bits)."""
    s = c.room_scale(ambient)
    lin = c.d + np.float32(s) * c.a
    if c.vig is not None:
        lin = lin * c.vig
    if model.exposure == "auto":
        m = c.mvd + s * c.mva
        state = ExposureState(model.ae_setpoint / m if m > 1e-12 else 1.0, 1.0)
    else:
        state = ExposureState(model.dot_level / dot_level0, 1.0)
    return ir_image(lin, model, np.random.default_rng(seed), state=state)


#: Margin (px) kept around the central region when components are cropped: 4 x the background
#: blur's sigma, so the cropped statistics equal the full image's.
_CROP_MARGIN = 16


def _crop(d: np.ndarray, a: np.ndarray):
    """Components cropped to the statistics' central region plus a margin, that region's slices
    in the crop, and the crop's slices in the image: the fit's many evaluations only blur and
    noise what is measured."""
    rs, cs = central_region(d.shape)
    r0, c0 = max(0, rs.start - _CROP_MARGIN), max(0, cs.start - _CROP_MARGIN)
    r1, c1 = min(d.shape[0], rs.stop + _CROP_MARGIN), min(d.shape[1], cs.stop + _CROP_MARGIN)
    reg = (slice(rs.start - r0, rs.stop - r0), slice(cs.start - c0, cs.stop - c0))
    sl = (slice(r0, r1), slice(c0, c1))
    return d[sl].copy(), a[sl].copy(), reg, sl


def _stats_of(comps, model: IRModel, level0: float, ambient: float) -> DotStats:
    return pool(
        dot_stats(simulate(c, model, level0, ambient, seed=i), region=c.reg)
        for i, c in enumerate(comps)
    )


def fit_vignetting(full, real_falloff: float, ambient: float, intrinsics) -> float | None:
    """The lens vignetting exponent n (cos^n, 0..8) whose noiseless images of the full-image
    component pairs ``full`` ((D, A) list) at ``ambient`` show ``real_falloff`` (outer ring over
    centre, pooled as the median over images); None when the real figure is unknown."""
    if real_falloff is None or not np.isfinite(real_falloff) or real_falloff <= 0:
        return None
    grid = np.arange(0.0, 8.01, 0.25)
    errs = []
    for n in grid:
        vig = vignetting_map(intrinsics, float(n))
        f = []
        for d, a in full:
            c = make_components(d, a, None, 0.0, full=True)
            img = d + np.float32(c.room_scale(ambient)) * a
            f.append(falloff(img if vig is None else img * vig))
        errs.append(abs(math.log(max(float(np.nanmedian(f)), 1e-6) / real_falloff)))
    return float(grid[int(np.argmin(errs))])


def grouped_median(values) -> float:
    """The median of whole-number ``values`` as grouped data (linear within the median's unit
    bin): continuous in the distribution, where the plain median jumps from 3 to 4, so a fit
    can aim at a reported median of 3 (the bin's centre)."""
    v = np.rint(np.asarray(values, float))
    if not v.size:
        return float("nan")
    ks, counts = np.unique(v, return_counts=True)
    cdf = np.cumsum(counts) / v.size
    i = int(np.searchsorted(cdf, 0.5))
    below = cdf[i - 1] if i > 0 else 0.0
    return float(ks[i] - 0.5 + (0.5 - below) / max(cdf[i] - below, 1e-12))


def _loss(sim: DotStats, real: dict) -> float:
    tot = 0.0
    for k, wgt in FIT_WEIGHTS.items():
        r = real.get(k)
        if r is None or not np.isfinite(r) or r <= 0:
            continue
        s = float(np.mean(sim.areas)) if k == "area" and sim.areas else getattr(sim, k)
        r = (real.get("area_mean") or r) if k == "area" else r
        if k == "area" and not real.get("area_mean"):
            # only the median is known (e.g. SENSORS.md's figures): a whole number of pixels, so
            # any grouped median inside its unit bin reports the same figure
            s = grouped_median(sim.areas)
            if np.isfinite(s) and s > 0:
                tot += wgt * math.log(s / float(np.clip(s, r - 0.4, r + 0.4))) ** 2
                continue
        if not np.isfinite(s) or s <= 0:
            tot += wgt * 25.0
            continue
        tot += wgt * math.log(s / r) ** 2
    return tot


def target_figures(stats: DotStats, ae_mean: float | None = None) -> dict:
    """The figures a fit matches, from real statistics: :data:`ALL_KEYS` plus ``area_mean``
    (the mean dot area: smoother to fit than the median of whole pixel counts) and ``ae_mean``
    (the real images' mean grey over the metered region: the auto-exposure setpoint they show)."""
    return {
        **stats.figures(),
        "area_mean": float(np.mean(stats.areas)) if stats.areas else None,
        "ae_mean": ae_mean,
    }


def fit_appearance(
    targets,
    real: dict,
    rig: StereoRig,
    renderer,
    *,
    settings: RenderSettings | None = None,
    start: IRModel | None = None,
    ambient_spread: float = 0.15,
    iterations: int = 3,
    progress=None,
) -> AppearanceFit:
    """Fit the projector FOV and the IR model of ``rig`` so that renders of ``targets``
    ((scene, view) pairs whose scenes carry ``rig``) match ``real`` (figures of
    :data:`hiss_gen.sensor.ir_stats.ALL_KEYS`, None = unknown; ``area_mean`` optionally the
    real mean dot area, ``ae_mean`` the real mean grey over the metered region). Returns the
    fitted model with an ambient range of +-``ambient_spread`` around the fitted ratio.
    ``settings``: render settings (spp, threads).

    With ``start.exposure == "auto"`` the setpoint is the real images' metered mean
    (``ae_mean`` / 255: the camera's AE reached it) and the dot level plays no part; with
    ``manual`` the dot level is solved from the background level. The lens vignetting exponent
    is fitted to the real falloff first (:func:`fit_vignetting`)."""
    settings = settings or RenderSettings(spp_ir=4)
    start = start if start is not None else rig.ir_model
    if start.exposure == "auto" and real.get("ae_mean"):
        start = start.model_copy(
            update={"ae_setpoint": float(np.clip(real["ae_mean"] / 255.0, 0.01, 0.95))}
        )
    level0 = start.dot_level
    amb0 = float(np.mean(start.ambient))
    fov = rig.projector.fov
    n_render = 0
    trace: list[dict] = []
    raw: dict[float, list] = {}

    def full_components(fov_):
        nonlocal n_render
        if fov_ not in raw:
            r = rig.model_copy(update={"projector": rig.projector.model_copy(update={"fov": fov_})})
            raw[fov_] = [
                render_components(
                    renderer, scene.model_copy(update={"rig": r}), view, settings, level0
                )
                for scene, view in targets
            ]
            n_render += len(targets)
        return raw[fov_]

    def components(fov_, model_, full=False):
        return [
            make_components(d, a, rig.ir, model_.vignetting, model_.ae_roi, full=full)
            for d, a in full_components(fov_)
        ]

    vig = fit_vignetting(full_components(fov), real.get("falloff"), amb0, rig.ir)
    model = start if vig is None else start.model_copy(update={"vignetting": vig})
    if vig is not None:
        trace.append({"step": "lens vignetting from the falloff", "vignetting": vig})
        if progress:
            progress(
                f"appearance: lens vignetting cos^{vig:g} (real falloff {real['falloff']:.3f})"
            )
    comps = components(fov, model)
    before = _stats_of(components(fov, start), start, level0, amb0)
    amb = amb0
    n_eval = 0
    for it in range(iterations + 1):
        # 1. post parameters at this FOV
        model, amb, info, k = _fit_post(comps, model, amb, level0, real, grid=it == 0)
        n_eval += k
        trace.append(
            {"step": f"iteration {it + 1}: post parameters", "fov_deg": math.degrees(fov), **info}
        )
        if progress:
            level = (
                f"setpoint {255 * model.ae_setpoint:.1f} grey"
                if model.exposure == "auto"
                else f"dot level {model.dot_level:.3f}"
            )
            progress(
                f"appearance: ambient {amb:.3f}, {level}, blur {model.blur_sigma:.2f} px, full scale "
                f"{model.full_scale_e:.0f} e- (loss {info['loss']:.4f})"
            )
        if it == iterations:
            break
        # 2. pattern scale (a length in the image ~ tan(fov / 2)) from the pattern's period: the
        # spectral ring's wavelength where both images show a ring (a lattice of ring cells: the
        # sensor's own pattern), else the median nearest-dot spacing; at most +-20 % per step; a
        # step that moves the figure the wrong way is undone and ends the search (the detected
        # dots then no longer follow the pattern's geometry)
        s = _stats_of(comps, model, level0, amb)
        fig = _scale_figure(s, real)
        if fig is None:
            break
        key, sim_len, real_len = fig
        if abs(sim_len / real_len - 1) < 0.015:
            break
        ratio = float(np.clip(real_len / sim_len, 0.8, 1.25))
        t = math.tan(fov / 2) * ratio
        new_fov = float(np.clip(2 * math.atan(t), math.radians(20), math.radians(150)))
        new_comps = components(new_fov, model)
        new_fig = _scale_figure(_stats_of(new_comps, model, level0, amb), real, key)
        if new_fig is not None and (new_fig[1] - sim_len) * (ratio - 1) < 0:
            trace.append(
                {
                    "step": f"iteration {it + 1}: fov {math.degrees(new_fov):.2f} deg moved the "
                    f"{key} the wrong way; kept the previous FOV",
                    key: new_fig[1],
                }
            )
            break
        fov, comps = new_fov, new_comps
        trace.append(
            {"step": f"iteration {it + 1}: projector fov {math.degrees(fov):.2f} deg", key: sim_len}
        )
        if progress:
            progress(
                f"appearance: projector fov {math.degrees(fov):.2f} deg ({key} was {sim_len:.2f} px, "
                f"real {real_len:.2f})"
            )
    after = _stats_of(comps, model, level0, amb)
    lo, hi = amb * (1 - ambient_spread), amb * (1 + ambient_spread)
    model = model.model_copy(update={"ambient": (float(lo), float(hi))})
    samples = [simulate(c, model, level0, amb, seed=99) for c in components(fov, model, full=True)]
    return AppearanceFit(
        ir_model=model,
        fov=fov,
        before=before.figures(),
        after=after.figures(),
        real={k: real.get(k) for k in ALL_KEYS},
        renders=n_render,
        evaluations=n_eval,
        trace=trace,
        samples=samples,
    )


def _scale_figure(sim: DotStats, real: dict, key: str | None = None):
    """(name, simulated, real) of the length that sets the pattern's scale: the ring wavelength
    (1 / ring frequency, px) where both show a sharp ring, else the nearest-dot spacing; None
    when neither is measurable. ``key`` forces one."""
    rf, rs = real.get("ring_freq"), real.get("ring_sharpness")
    ring_ok = (
        rf
        and rs
        and np.isfinite(rf)
        and rs >= RING_MIN_SHARPNESS
        and np.isfinite(sim.ring_freq)
        and sim.ring_sharpness >= RING_MIN_SHARPNESS
    )
    if key in (None, "ring wavelength") and ring_ok:
        return "ring wavelength", 1.0 / sim.ring_freq, 1.0 / rf
    if (
        key in (None, "spacing")
        and real.get("spacing")
        and np.isfinite(sim.spacing)
        and sim.spacing > 0
    ):
        return "spacing", sim.spacing, real["spacing"]
    return None


#: Grid of the post-parameter fit: lens blur sigma (px) and ambient ratio.
BLUR_GRID = (0.0, 0.3, 0.5, 0.7, 0.9, 1.1, 1.4, 1.8)
AMBIENT_GRID = tuple(float(v) for v in np.geomspace(0.03, 4.0, 14))
FULL_SCALE_GRID = tuple(float(v) for v in np.geomspace(300, 40000, 12))


def _fit_post(comps, model: IRModel, amb: float, level0: float, real: dict, grid: bool = True):
    """Lens blur, ambient ratio, full-scale electrons (and in manual exposure the dot level) for
    the components ``comps``: a grid over (blur, ambient) on the dot shape (density, area,
    contrast), then every figure at once (those and background and noise) by Nelder-Mead over
    (log ambient, blur, log full scale). The dot level, where it matters (manual exposure), is
    solved from the background level at each point. Returns (model, ambient, info, evaluations)."""
    from scipy.optimize import minimize

    n = 0
    shape_keys = {k: real.get(k) for k in ("density", "area", "area_mean", "contrast")}
    # the ring: shot noise and blur must not wash out the lattice the real images show
    ring = real.get("ring_sharpness") is not None and real["ring_sharpness"] >= RING_MIN_SHARPNESS
    all_keys = {
        **shape_keys,
        "background": real.get("background"),
        "noise": real.get("noise"),
        "ring_freq": real.get("ring_freq") if ring else None,
        "ring_sharpness": real.get("ring_sharpness"),
    }
    manual = model.exposure != "auto"

    def with_level(m: IRModel, a_: float) -> tuple[IRModel, DotStats]:
        nonlocal n
        st = _stats_of(comps, m, level0, a_)
        n += 1
        bg = real.get("background")
        # the brightness: the dot level (manual exposure), or the setpoint where the real images'
        # metered mean is unknown (auto exposure, e.g. SENSORS.md's figures of a preset)
        if (
            bg
            and np.isfinite(st.background)
            and st.background > 0
            and (manual or not real.get("ae_mean"))
        ):
            if manual:
                m = m.model_copy(
                    update={
                        "dot_level": float(np.clip(m.dot_level * bg / st.background, 1e-3, 10.0))
                    }
                )
            else:
                m = m.model_copy(
                    update={
                        "ae_setpoint": float(
                            np.clip(m.ae_setpoint * bg / st.background, 0.01, 0.95)
                        )
                    }
                )
            st = _stats_of(comps, m, level0, a_)
            n += 1
        return m, st

    m0, st0 = with_level(model, amb)
    best = (_loss(st0, shape_keys), m0, amb)
    for blur in BLUR_GRID if grid else ():
        for a_ in AMBIENT_GRID:
            m, st = with_level(model.model_copy(update={"blur_sigma": blur}), a_)
            loss = _loss(st, shape_keys)
            if loss < best[0]:
                best = (loss, m, a_)
    _, model, amb = best
    if real.get("noise") and grid:  # a start for the joint search: the full scale from the noise
        errs = []
        for fs in FULL_SCALE_GRID:
            st = _stats_of(comps, model.model_copy(update={"full_scale_e": fs}), level0, amb)
            n += 1
            errs.append(abs(math.log(max(st.noise, 1e-3) / real["noise"])))
        i = int(np.argmin(errs))
        # a best match at the end of the grid means the "noise" figure is scene structure the
        # relief lacks (refraction, texture), not sensor noise: keep the start value then
        if 0 < i < len(FULL_SCALE_GRID) - 1:
            model = model.model_copy(update={"full_scale_e": FULL_SCALE_GRID[i]})

    def params(x) -> tuple[IRModel, float]:
        return (
            model.model_copy(
                update={
                    "blur_sigma": float(np.clip(x[1], 0.0, 10.0)),
                    "full_scale_e": float(np.clip(np.exp(x[2]), 50.0, 1e6)),
                }
            ),
            float(np.exp(x[0])),
        )

    def objective(x):
        m, a_ = params(x)
        return _loss(with_level(m, a_)[1], all_keys)

    x0 = np.array([math.log(amb), model.blur_sigma, math.log(model.full_scale_e)])
    f0 = objective(x0)
    res = minimize(
        objective,
        x0,
        method="Nelder-Mead",
        options={
            "maxfev": 60,
            "xatol": 0.01,
            "fatol": 1e-5,
            "initial_simplex": np.array(
                [x0, x0 + [0.15, 0, 0], x0 + [0, 0.15, 0], x0 + [0, 0, 0.3]]
            ),
        },
    )
    if res.fun < f0:
        model, amb = params(res.x)
    m_final, st = with_level(model, amb)
    info = {
        "loss": _loss(st, all_keys),
        "ambient": amb,
        "dot_level": m_final.dot_level,
        "ae_setpoint": m_final.ae_setpoint,
        "blur_sigma": m_final.blur_sigma,
        "full_scale_e": m_final.full_scale_e,
    }
    return m_final, amb, info, n
