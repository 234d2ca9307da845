"""Stereo rig presets (D415, D435, HISS) and user rig YAML files -> :class:`StereoRig`.

Offsets follow the spec (``hiss_gen.spec``): every camera and the projector sit on the left IR
camera's +x axis (OpenCV: +x is image right); the right IR camera is at ``+baseline``. A
negative ``color_x`` puts the colour camera to the left of the left IR camera.

Preset choices (from the real-sensor measurements the project keeps in its design notes, SENSORS.md):

* ``d415`` - one real D415 unit: IR 640x360 fx = fy = 443.9146, cx = 315.9384, cy = 186.5704,
  baseline 0.0547804 m, colour camera at color_x = -0.015 m. Colour intrinsics are *derived*
  (not that unit's): the D415 colour FOV is about 69.4 x 42.5 deg, so at 640x360
  fx = fy = 320 / tan(34.7 deg) = 462.1, principal point at the image centre (319.5, 179.5).
  Projector at x = 0.041 m, the value the D3RoMa authors used for their D415 model (HISS);
  DREDS put it at 0.51 * baseline = 0.028 m instead. The D415 projector sits between the IR
  cameras; its exact offset only moves projector shadows. Its FOV (85.2 deg), the IR model
  (room light 8-10 x the projector's and a 0.45 px lens blur: the bright background and crisp
  dots of a real indoor IR frame) and the matcher (the 64 px left band, texture threshold 1)
  are calibrated to the real D415 figures of SENSORS.md (see ``D415_IR_MODEL``,
  ``D415_MATCHER``: auto exposure, cos^4 lens falloff). Depth 0.2 .. 5.0 m (the D415's
  128-disparity search reaches 0.19 m at 640x360; RealSense quotes ~0.3 .. 10 m but
  beyond ~5 m the raw depth error of a 55 mm baseline is over 10 %).
* ``hiss`` - the idealised D415 of the HISS dataset: 640x360, fx = fy = 446.31, cx 319.5,
  cy 179.5, baseline 0.055 m, colour coincident with the left IR camera (same intrinsics),
  projector 0.041 m, depth 0.2 .. 5.0 m.
* ``d435`` - nominal D435: baseline 0.050 m, depth HFOV 87 deg -> fx = fy = 320 / tan(43.5 deg)
  = 337.2 at 640x360 (VFOV 56 deg), principal point at the centre; colour as the D415's
  (69.4 deg HFOV) at color_x = -0.015 m; projector at 0.025 m (between the IR cameras, assumed)
  with the wider, sparser ``d435`` pattern; depth 0.2 .. 5.0 m.

Other resolutions (``resolution=(w, h)``) rescale with :meth:`CameraIntrinsics.scaled` (same
FOV, pixel-centre convention: cx' = (cx + 0.5) * s - 0.5). The real unit's own table differs from
that by up to 0.35 px in cx at 424x240.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hiss_gen.errors import ConfigError, format_validation, unknown_name
from hiss_gen.io import read_yaml_mapping
from hiss_gen.sensor.patterns import PATTERN_FOV_DEG, PATTERN_NAMES
from hiss_gen.spec import CameraIntrinsics, IRModel, MatcherConfig, Projector, StereoRig

RIG_PRESETS: tuple[str, ...] = ("d415", "d435", "hiss")

#: Common depth-stream resolutions offered in error messages, by aspect.
COMMON_RESOLUTIONS: tuple[tuple[int, int], ...] = (
    (1280, 720),
    (848, 480),
    (640, 360),
    (480, 270),
    (424, 240),
    (1280, 800),
    (640, 400),
    (640, 480),
    (320, 240),
)

_ASPECT_TOL = 0.01


def _centred(w: int, h: int, hfov_deg: float) -> CameraIntrinsics:
    """Square-pixel intrinsics with the principal point at the image centre for a given HFOV."""
    f = (w / 2) / math.tan(math.radians(hfov_deg) / 2)
    return CameraIntrinsics(width=w, height=h, fx=f, fy=f, cx=w / 2 - 0.5, cy=h / 2 - 0.5)


def _projector(pattern: str, x: float, fov_deg: float | None = None) -> Projector:
    return Projector(pattern=pattern, fov=math.radians(fov_deg or PATTERN_FOV_DEG[pattern]), x=x)


#: The d415 preset's sensor model, fitted to the real D415 figures of SENSORS.md ("Measured on
#: real captures": 28.9 dots per 1000 px, dot area 3 px, contrast 1.64, spacing 4.1 px,
#: background 70.3 grey, falloff 0.41; left band 64 px at 640x360) on rendered tabletop views of
#: the bundled recipes (``bench/realism_bench.py``; bench/RESULTS.md has the figures), with
#: the background noise (7.2 grey rms) checked on a flat wall, the analogue of the real frame's
#: plain table cloth: a room's own textures alone measure about 6.6 there. That figure is mostly
#: the projector's mean light between the dots (the top-hat's negative offset), so it falls as
#: the room light's share rises; a sharper lens keeps the dots' contrast and 3 px area. The
#: camera runs auto exposure, as a D4xx does by default: every frame is metered to 0.27 of full
#: scale (69 grey over the central 60 %), the room light is 8-10 x the projector's light over
#: that region (the image-measured ratio of ``mix_ir``), the lens blurs by 0.45 px and dims the
#: corners by the natural cos^4 law (0.43 outer ring / centre on a flat wall; the real frame
#: shows 0.41).
D415_PROJECTOR_FOV_DEG = 85.2
D415_IR_MODEL = IRModel(
    ambient=(8.0, 10.0),
    blur_sigma=0.45,
    full_scale_e=4300.0,
    exposure="auto",
    ae_setpoint=0.27,
    vignetting=4.0,
)
#: Its matcher: the real 64 px left band, a texture threshold of 1 grey level, and a 7x7 window
#: (SAPIEN's D415 census window): on 4 tabletop views of the bundled recipes with the ring-cell
#: pattern and auto exposure, 79 % valid right of the band with 10.7 % of the valid diffuse
#: pixels more than 2 % off, against 73 % / 11.1 % with OpenCV's 5x5 (9x9: 83 % / 10.5 %, with
#: fatter holes at depth edges); the real sensor has 95 % valid.
D415_MATCHER = MatcherConfig(left_band=64, texture_threshold=1.0, block_size=7)
#: The d435 preset: SENSORS.md gives only a D435(i) frame's density (19 per 1000 px at 640x360)
#: and spacing (6 px); the d435 pattern cannot show both (a blue-noise pattern spaced 6 px has
#: ~13 dots per 1000 px), so its FOV is the compromise that puts both within 20 % (95.5 deg,
#: scale 1.10 of the design FOV), with the D415's imager (same sensor family), metered to the
#: D435i frame's brighter background (0.42 of full scale: 102 grey), room light 3-4 x the
#: projector's (contrast 2.2 against the frame's 2.04).
D435_PROJECTOR_FOV_DEG = 95.5
D435_IR_MODEL = IRModel(
    ambient=(3.0, 4.0), blur_sigma=0.73, exposure="auto", ae_setpoint=0.42, vignetting=4.0
)


def _presets() -> dict[str, StereoRig]:
    d415_ir = CameraIntrinsics(
        width=640, height=360, fx=443.9146, fy=443.9146, cx=315.9384, cy=186.5704
    )
    hiss_ir = CameraIntrinsics(width=640, height=360, fx=446.31, fy=446.31, cx=319.5, cy=179.5)
    color_69 = _centred(640, 360, 69.4)
    return {
        "d415": StereoRig(
            name="d415",
            ir=d415_ir,
            baseline=0.0547804,
            color=color_69,
            color_x=-0.015,
            min_depth=0.2,
            max_depth=5.0,
            projector=_projector("d415", 0.041, D415_PROJECTOR_FOV_DEG),
            ir_model=D415_IR_MODEL,
            matcher=D415_MATCHER,
        ),
        "hiss": StereoRig(
            name="hiss",
            ir=hiss_ir,
            baseline=0.055,
            color=hiss_ir,
            color_x=0.0,
            min_depth=0.2,
            max_depth=5.0,
            projector=_projector("d415", 0.041),
        ),
        "d435": StereoRig(
            name="d435",
            ir=_centred(640, 360, 87.0),
            baseline=0.050,
            color=color_69,
            color_x=-0.015,
            min_depth=0.2,
            max_depth=5.0,
            projector=_projector("d435", 0.025, D435_PROJECTOR_FOV_DEG),
            ir_model=D435_IR_MODEL,
        ),
    }


def list_rigs() -> tuple[str, ...]:
    """Names of the built-in rig presets."""
    return RIG_PRESETS


def parse_resolution(text: str) -> tuple[int, int]:
    """``"640x360"`` -> ``(640, 360)`` (width, height). Raises ConfigError on anything else."""
    # ASCII digits only (str.isdigit takes superscripts, which int() then refuses), 1-65536 px
    m = re.fullmatch(r"\s*([0-9]{1,6})\s*[xX]\s*([0-9]{1,6})\s*", str(text)[:40], flags=re.ASCII)
    if m and all(0 < int(g) <= 65536 for g in m.groups()):
        return int(m[1]), int(m[2])
    allowed = ", ".join(f"{w}x{h}" for w, h in COMMON_RESOLUTIONS)
    raise ConfigError(
        f"resolution {str(text)[:40]!r} is not WIDTHxHEIGHT with 1-65536 px per side (e.g. {allowed})"
    )


# ---------------------------------------------------------------------------------------------
# user rig files


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class IntrinsicsFile(_Strict):
    """Intrinsics in a rig file; ``fy`` defaults to ``fx``, ``cx``/``cy`` to the image centre
    (W/2 - 0.5, H/2 - 0.5); ``hfov_deg`` may replace ``fx``."""

    width: int = Field(gt=0)
    height: int = Field(gt=0)
    fx: float | None = Field(default=None, gt=0)
    fy: float | None = Field(default=None, gt=0)
    cx: float | None = None
    cy: float | None = None
    hfov_deg: float | None = Field(default=None, gt=0, lt=180)

    @model_validator(mode="after")
    def _need_f(self):
        if (self.fx is None) == (self.hfov_deg is None):
            raise ValueError("give exactly one of 'fx' or 'hfov_deg'")
        return self

    def build(self) -> CameraIntrinsics:
        fx = (
            self.fx
            if self.fx is not None
            else (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)
        )
        return CameraIntrinsics(
            width=self.width,
            height=self.height,
            fx=fx,
            fy=self.fy if self.fy is not None else fx,
            cx=self.cx if self.cx is not None else self.width / 2 - 0.5,
            cy=self.cy if self.cy is not None else self.height / 2 - 0.5,
        )


class ProjectorFile(_Strict):
    """Projector in a rig file: ``pattern`` (built-in name or PNG path), ``fov_deg`` horizontal
    (default: the pattern's design FOV, 80 deg for a PNG), ``power``, ``x`` metres, ``falloff``
    (radial fall-off exponent n of cos(theta)^n, 0 = none)."""

    pattern: str = "d415"
    fov_deg: float | None = Field(default=None, gt=0, lt=180)
    power: float = Field(default=1.0, gt=0, le=1e6)
    x: float = Field(default=0.041, ge=-1.0, le=1.0)
    falloff: float = Field(default=0.0, ge=0, le=12)

    def build(self) -> Projector:
        fov = self.fov_deg if self.fov_deg is not None else PATTERN_FOV_DEG.get(self.pattern, 80.0)
        return Projector(
            pattern=self.pattern,
            fov=math.radians(fov),
            power=self.power,
            x=self.x,
            falloff=self.falloff,
        )


class RigFile(_Strict):
    """Schema of a user rig YAML file (unknown keys are errors). Example::

        name: my_d415
        ir: {width: 640, height: 360, fx: 443.9, cx: 315.9, cy: 186.6}
        baseline: 0.0548          # metres, right IR at +x
        color: {width: 640, height: 360, hfov_deg: 69.4}   # optional, default = ir
        color_x: -0.015           # metres along +x from the left IR camera
        min_depth: 0.2
        max_depth: 5.0
        projector: {pattern: d415, fov_deg: 80, x: 0.041}
        ir_model: {ambient: [0.3, 0.5], blur_sigma: 0.6,   # optional (IRModel fields)
                   exposure: auto, ae_setpoint: 0.28, vignetting: 4}
        matcher: {left_band: 64, uniqueness_ratio: 15}     # optional (MatcherConfig fields)
        calibration: {...}        # optional, informational: what hiss-gen calibrate measured

    ``ir_model`` and ``matcher`` default to the built-in defaults (not a preset's).
    """

    name: str
    ir: IntrinsicsFile
    baseline: float = Field(gt=0)
    color: IntrinsicsFile | None = None
    color_x: float = 0.0
    min_depth: float = Field(default=0.2, gt=0)
    max_depth: float = Field(default=5.0, gt=0)
    projector: ProjectorFile = ProjectorFile()
    ir_model: IRModel = IRModel()
    matcher: MatcherConfig = MatcherConfig()
    calibration: dict | None = None

    @model_validator(mode="after")
    def _range(self):
        if self.max_depth <= self.min_depth:
            raise ValueError(
                f"max_depth ({self.max_depth}) must exceed min_depth ({self.min_depth})"
            )
        return self

    def build(self) -> StereoRig:
        ir = self.ir.build()
        return StereoRig(
            name=self.name,
            ir=ir,
            baseline=self.baseline,
            color=self.color.build() if self.color is not None else ir,
            color_x=self.color_x,
            min_depth=self.min_depth,
            max_depth=self.max_depth,
            projector=self.projector.build(),
            ir_model=self.ir_model,
            matcher=self.matcher,
        )


def load_rig_file(path) -> StereoRig:
    """Read and validate a user rig YAML file; errors name the file, the field and the bad value."""
    p = Path(path)
    data = read_yaml_mapping(p, "rig")
    try:
        spec = RigFile.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation(p, e, RigFile, "rig file")) from None
    pat = spec.projector.pattern
    if pat not in PATTERN_NAMES:
        if not pat.lower().endswith(".png"):
            err = unknown_name(
                "projector pattern", pat, PATTERN_NAMES, where=f"{p}: field 'projector.pattern'"
            )
            raise ConfigError(f"{err}, or a path to a .png image") from None
        # a relative path is taken as given (from the working directory), else next to the rig
        # file, so that a rig file and its pattern can move together
        pat_path = Path(pat)
        if not pat_path.is_absolute() and not pat_path.is_file() and (p.parent / pat).is_file():
            pat_path = p.parent / pat
        _check_pattern_file(p, pat_path)
        spec = spec.model_copy(
            update={"projector": spec.projector.model_copy(update={"pattern": str(pat_path)})}
        )
    try:
        rig = spec.build()
    except ValidationError as e:
        raise ConfigError(format_validation(p, e, RigFile, "rig file")) from None
    if rig.matcher.num_disparities is not None and rig.matcher.num_disparities % 16:
        raise ConfigError(
            f"{p}: field 'matcher.num_disparities': must be a multiple of 16, got "
            f"{rig.matcher.num_disparities}"
        )
    return rig


def _check_pattern_file(rig_path: Path, pat: Path) -> None:
    """A rig file's pattern PNG must exist and decode as an image, checked before any work."""
    import cv2

    where = f"{rig_path}: field 'projector.pattern'"
    if not pat.is_file():
        raise ConfigError(
            f"{where}: pattern file {str(pat)!r} not found (looked in the working "
            f"directory and beside the rig file; built-in patterns: "
            f"{', '.join(PATTERN_NAMES)})"
        )
    img = cv2.imread(str(pat), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise ConfigError(f"{where}: {str(pat)!r} is not a readable PNG image")


def rig_to_dict(rig: StereoRig, calibration: dict | None = None) -> dict:
    """A rig as the plain mapping of a rig YAML file (:class:`RigFile`), exact: ``fx``, ``fy``,
    ``cx``, ``cy`` and the projector's ``fov_deg`` are written out, and the whole sensor model,
    so that ``load_rig_file`` of the written file gives ``rig`` back (a pattern path as given)."""
    import math

    def intr(k: CameraIntrinsics) -> dict:
        return {
            "width": k.width,
            "height": k.height,
            "fx": k.fx,
            "fy": k.fy,
            "cx": k.cx,
            "cy": k.cy,
        }

    pr = rig.projector
    out = {
        "name": rig.name,
        "ir": intr(rig.ir),
        "baseline": rig.baseline,
        "color": intr(rig.color),
        "color_x": rig.color_x,
        "min_depth": rig.min_depth,
        "max_depth": rig.max_depth,
        "projector": {
            "pattern": pr.pattern,
            "fov_deg": math.degrees(pr.fov),
            "power": pr.power,
            "x": pr.x,
            "falloff": pr.falloff,
        },
        "ir_model": rig.ir_model.model_dump(mode="json"),
        "matcher": rig.matcher.model_dump(mode="json", exclude_defaults=False),
    }
    if calibration is not None:
        out["calibration"] = calibration
    return out


# ---------------------------------------------------------------------------------------------


def rescale_rig(rig: StereoRig, width: int, height: int) -> StereoRig:
    """The rig at another IR resolution (colour camera scaled by the same factors, so the colour
    image keeps the IR image's size ratio). Refuses a change of aspect ratio over 1 %."""
    ir = rig.ir
    if (width, height) == (ir.width, ir.height):
        return rig
    a0, a1 = ir.width / ir.height, width / height
    if abs(a1 / a0 - 1.0) > _ASPECT_TOL:
        same = [f"{w}x{h}" for w, h in COMMON_RESOLUTIONS if abs((w / h) / a0 - 1.0) <= _ASPECT_TOL]
        raise ConfigError(
            f"resolution {width}x{height} (aspect {a1:.4f}) does not match rig {rig.name!r} "
            f"({ir.width}x{ir.height}, aspect {a0:.4f}); allowed: any WIDTHxHEIGHT within 1 % of "
            f"that aspect, e.g. {', '.join(same) or f'{ir.width}x{ir.height}'}"
        )
    sx, sy = width / ir.width, height / ir.height
    c = rig.color
    cw, ch = max(1, round(c.width * sx)), max(1, round(c.height * sy))
    upd = {"ir": ir.scaled(width, height), "color": c.scaled(cw, ch)}
    m, im = rig.matcher, rig.ir_model
    # pixel-sized sensor settings follow the resolution (the real band is a fixed share of the width)
    mu = {k: int(round(getattr(m, k) * sx)) for k in ("left_band",) if getattr(m, k) is not None}
    if (
        m.block_size is not None and m.block_size > 3
    ):  # as the default window: sqrt of the width ratio, odd
        mu["block_size"] = max(3, 2 * int(round((m.block_size * math.sqrt(sx) - 1) / 2)) + 1)
    if mu:
        upd["matcher"] = m.model_copy(update=mu)
    if im.blur_sigma:
        upd["ir_model"] = im.model_copy(update={"blur_sigma": im.blur_sigma * sx})
    return rig.model_copy(update=upd)


def get_rig(name_or_path: str, resolution: tuple[int, int] | None = None) -> StereoRig:
    """A preset name (``RIG_PRESETS``) or a path to a rig YAML file -> :class:`StereoRig`,
    optionally at another IR ``resolution`` (width, height) with rescaled intrinsics.

    Unknown names raise ConfigError with the closest preset; bad files name file and field."""
    s = str(name_or_path)
    presets = _presets()
    if s.lower() in presets:
        rig = presets[s.lower()]
    elif s.lower().endswith((".yaml", ".yml")) or Path(s).is_file():
        rig = load_rig_file(s)
    else:
        raise unknown_name("camera rig", s, RIG_PRESETS)
    if resolution is not None:
        if isinstance(resolution, str):
            resolution = parse_resolution(resolution)
        w, h = (int(v) for v in resolution)
        if w <= 0 or h <= 0:
            raise ConfigError(f"resolution {w}x{h} must be positive")
        rig = rescale_rig(rig, w, h)
    return rig
