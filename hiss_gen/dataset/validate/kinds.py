"""Problem kinds of ``hiss-gen validate``, the :class:`Problem` record and the
:class:`ValidationResult` every check adds to."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

KINDS = {
    "missing_file": "a listed or required file is missing",
    "decode": "a file or shard does not decode (truncated, not an image)",
    "dtype": "dtype or channel count differs from the schema",
    "shape": "an image's size differs from the metadata's width x height",
    "intrinsics": "intrinsics inconsistent with the image size",
    "nonfinite": "NaN or inf in depth / disparity / normals",
    "depth_range": "depth negative, implausibly far, or raw depth outside the camera range",
    "disparity": "disparity is not fx*b/depth",
    "raw_consistency": "raw disparity and raw depth disagree (fx*b/raw_depth)",
    "mask_id": "an instance id is missing from the mask map (or a bad class)",
    "normal": "normals not unit length on surfaces",
    "registration": "registered colour (color_ir + mask) inconsistent with its mask or the depth",
    "checksum": "sha256 differs from the manifest",
    "photometric": "right IR at (u - d, v) does not match left IR at (u, v)",
    "meta": "meta.json missing required keys or not valid JSON",
    "split": "meta.json names another split than where the frame is stored",
    "split_overlap": "a scene is present in two splits",
    "duplicate": "the same frame (scene, view) is stored twice",
    "unlisted": "a frame or shard on disk is not in the manifest",
    "manifest": "manifest.json unreadable or inconsistent",
    "failed_scene": "scene recorded as failed in the manifest (warning)",
    "temp_file": "leftover temp file of an interrupted write (warning)",
    "blank_image": "an IR image is constant, neither saturated nor black (warning)",
    "ir_saturated": "IR over-exposed: more than ir_saturated_frac (default 5%) of an image's pixels at 255 "
    "(exposure / ambient too bright for the setpoint / projector power)",
    "ir_black": "IR black: an image's mean grey level below ir_black_mean (default 2) (exposure too low, "
    "projector off)",
    "raw_holes": "raw depth a hole on more than raw_hole_max (default 50%) of the diffuse pixels, right of the "
    "left band (exposure, projector power, matcher)",
    "hole_rate": "transparent/specular raw depth (hole or > 2% off) not failing clearly more often "
    "than diffuse (warning)",
    "incomplete": "scenes of the run are not in the manifest: a killed run, not yet resumed "
    "(warning; error with --strict)",
    "no_manifest": "no manifest.json: checksums not verified, completeness unknown "
    "(warning; error with --strict)",
    "unsafe_name": "a tar member name is absolute or climbs out with '..'",
    "forced": "packed with `pack --force` past validation errors (the manifest's 'forced' record): "
    "its checksums were written after the damage",
}
WARNING_KINDS = {
    "failed_scene",
    "temp_file",
    "blank_image",
    "hole_rate",
    "incomplete",
    "no_manifest",
}
STRICT_KINDS = {"incomplete", "no_manifest"}
"""warnings that ``strict`` turns into errors"""


@dataclass
class Problem:
    kind: str
    where: str
    message: str
    strict: bool = False
    """``STRICT_KINDS`` count as errors (``ValidateOptions.strict``)"""

    @property
    def severity(self) -> str:
        if self.strict and self.kind in STRICT_KINDS:
            return "error"
        return "warning" if self.kind in WARNING_KINDS else "error"


@dataclass
class ValidationResult:
    root: str
    layouts: list[str]
    frames: int = 0
    """distinct frames (scene, view) found"""
    checked: int = 0
    """frame copies checked (a frame in both layouts counts twice)"""
    problems: list[Problem] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    thumbnails: list[tuple[str, np.ndarray]] = field(default_factory=list)

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]

    @property
    def ok(self) -> bool:
        return not self.errors

    def by_kind(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for p in self.problems:
            out[p.kind] = out.get(p.kind, 0) + 1
        return dict(sorted(out.items()))

    def to_json(self) -> dict:
        return {
            "root": self.root,
            "ok": self.ok,
            "layouts": self.layouts,
            "frames": self.frames,
            "checked": self.checked,
            "errors": len(self.errors),
            "warnings": len(self.problems) - len(self.errors),
            "problems_by_kind": self.by_kind(),
            "stats": self.stats,
            "problems": [asdict(p) | {"severity": p.severity} for p in self.problems],
        }
