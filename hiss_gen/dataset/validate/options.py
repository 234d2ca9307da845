"""Tolerances and resources of a validation run (:class:`ValidateOptions`)."""

from __future__ import annotations

from dataclasses import dataclass

from hiss_gen.options import bounded, check_fields


@dataclass
class ValidateOptions:
    """Tolerances and resources of a validation run."""

    workers: int | None = bounded(None, ge=1, le=1024)
    """Worker processes (default: all cores; 1: in this process)."""
    disp_rtol: float = 1e-4
    """relative tolerance of disp == fx*b/depth (float32 EXR round-off is ~1e-7)"""
    disp_atol: float = 1e-4
    """absolute tolerance in px of the disparity checks"""
    max_gt_depth: float = 50.0
    """GT depth beyond this (m) is implausible for indoor scenes"""
    principal_tol: float = 0.25
    """|cx - (W-1)/2| must be below this fraction of W (same for cy, H)"""
    normal_tol: float = 0.05
    """| |n| - 1 | tolerance on surface pixels"""
    photometric_tol: float = 0.02
    """fail when the left IR correlates this much better with the right IR warped by -d, 0 or 2d
    (swapped images, no or doubled baseline) than by the GT disparity d (both blurred 1 px)"""
    photometric_min_ncc: float = 0.5
    """... or, for clean images (below), when the correlation at d is below this"""
    photometric_clean: float = 0.9
    """images whose noise allows a correlation of at least this count as clean"""
    photometric_min_std: float = 2.0
    """the check is skipped when the left image has less structure than this (grey levels)"""
    photometric_background: bool | None = None
    """Use room/furniture pixels (class 0) in the photometric check at any size (default: only
    for images at least ``photometric_background_min_width`` px wide; D objects always). None: when
    the image is at least ``photometric_background_min_width`` wide. Below that the dot pattern
    is sub-pixel and render noise and glossy furniture highlights dominate (measured: 64x36
    renders at 2 spp give false alarms, 320x180 at 8 spp peak sharply at the GT disparity)"""
    photometric_background_min_width: int = 160
    photometric_min_disp: float = 3.0
    """only pixels with a GT disparity of at least this (px) are compared (tiny images have too
    little: their frames are skipped, counted in the statistics)"""
    photometric_min_pixels: int = 64
    """fewer eligible pixels than this: the photometric check is skipped"""
    photometric: bool = True
    """The left/right IR consistency check (the photometric check); ``--no-photometric`` skips it."""
    failure_rel: float = 0.02
    """raw depth off the GT by more than this fraction of it is a failure (as is a hole)"""
    failure_ratio: float = 2.0
    """[hole_rate] warns unless the T and the S failure rates are each at least this many times
    the diffuse (D) one ..."""
    failure_margin: float = 0.02
    """... and at least this much above it (absolute)"""
    failure_min_pixels: int = 1000
    """classes with fewer judged pixels than this over the dataset are not compared"""
    ir_saturated_frac: float = 0.05
    """[ir_saturated] error: an IR image with more than this fraction of its pixels at 255 is
    over-exposed (renders of a working sensor measured 0.4 % at 64x36 and 1.3 % at 160x90 at
    most: the cores of dots on near, bright surfaces)"""
    ir_black_mean: float = 2.0
    """[ir_black] error: an IR image whose mean grey level is below this is black (exposure too low
    or projector off; an image 99 % at 0 has a mean of at most 2.55). Renders of a working sensor
    measured a mean of 10 (a room at 64x36, 2 spp) to 36 grey levels (160x90); auto exposure aims
    at 71"""
    raw_hole_max: float = 0.5
    """[raw_holes] error: the raw depth is a hole on more than this fraction of the diffuse (class
    D) pixels of the dataset, counted where the GT depth is in the camera's range right of the
    matcher's blank left band (``meta.sgbm.band``; renders of a working sensor measured 19-24 %)"""
    raw_hole_min_pixels: int = 200
    """[raw_holes] is judged only with at least this many such diffuse pixels over the dataset"""
    list_frames: int = 5
    """frames named in a broken-sensor message (the worst ones; the rest are counted)"""
    strict: bool = False
    """an incomplete dataset (scenes missing) or one without manifest.json (checksums not
    verified) fails instead of warning (the ``STRICT_KINDS`` problems become errors)"""
    thumbnails: int = bounded(8, ge=0, le=1000)
    """frames in the report's contact sheet (evenly spread over the dataset)"""
    thumb_width: int = 112
    """width in px of one contact-sheet cell"""
    chunk: int = 16
    """folder frames per worker task"""
    min_frames_per_worker: int = 100
    """fewer frames than this per reader process: use fewer processes (each costs ~1 s to start)"""

    def __post_init__(self):
        check_fields(self)  # the bounds of the command line's options, for API callers too
