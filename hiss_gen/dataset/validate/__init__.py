"""``hiss-gen validate``: every check of DATASET_FORMAT.md, on folder layouts and shards.

Frames are checked in worker processes (chunks of folder frames, or one shard per task) with a
bounded number of tasks in flight; each task returns only problems, per-frame statistics (a
few hundred numbers) and, for a handful of frames chosen up front, a thumbnail row, so memory
does not grow with the dataset.

Checks per frame (problem kind in brackets):

* every required / listed file exists [missing_file] and decodes [decode]
* dtypes and channel counts match the schema [dtype]; every image has the size the metadata
  gives [shape] (when all images agree with each other but not with the metadata, the metadata's
  intrinsics are wrong [intrinsics])
* intrinsics consistent with the image size: fx, fy > 0, principal point inside the image and
  near its centre [intrinsics]
* depth finite [nonfinite], non-negative and below ``max_gt_depth`` [depth_range]; raw depth
  where valid within the camera's [min_depth, max_depth] [depth_range]
* ``disp == fx*b/depth`` (0 where depth is 0) [disparity]; ``raw_disp == fx*b/raw_depth``,
  both zero together [raw_consistency]
* every instance id of ``mask.png`` is in its map (``mask.json`` / ``meta.objects``), classes are
  S, T or D, and mask.json equals meta.objects [mask_id]
* normals finite and unit length on surfaces [normal]
* registered colour (optional: datasets before it lack it): ``color_ir`` and ``color_ir_mask``
  come together, the mask is 0 / 255, 0 where there is no depth, and ``color_ir`` is 0 where
  the mask is [registration]
* sha256 of every file / shard equals the manifest's [checksum]
* photometric: the right IR sampled at (u - d, v), d = fx*b/depth, matches the left IR at (u, v)
  on diffuse (class D; optionally also background), non-occluded, non-edge pixels better than
  with a swapped, zero or doubled baseline (correlation of 1 px blurred images, robust to
  render noise), and, for clean images, well [photometric]
* metadata has the required keys [meta] and names the split it is stored in [split]

Dataset-level: a scene in two splits [split_overlap], the same frame twice [duplicate], frames
or shards on disk but not in the manifest [unlisted]; a broken sensor (:mod:`.sensor`), one
error per kind naming the worst frames, the measured figure and the threshold: IR images with
more than 5 % of their pixels at 255 [ir_saturated] or a mean below 2 grey levels [ir_black],
raw depth a hole on more than half of the diffuse pixels right of the matcher's left band
[raw_holes]; warnings (do not fail): scenes recorded as failed [failed_scene], leftover temp
files [temp_file], a constant IR image neither saturated nor black [blank_image], raw-depth
failure rates (hole, or depth more than 2 % off the GT, right of the matcher's left band) where
transparent or specular do not fail clearly more often than diffuse, over the frames with
working IR and only when [raw_holes] does not fire [hole_rate].

Modules by concern: :mod:`.kinds` (problem kinds, :class:`Problem`, :class:`ValidationResult`),
:mod:`.options` (:class:`ValidateOptions`), :mod:`.frame` (per-frame checks), :mod:`.photometric`,
:mod:`.sensor` (the broken-sensor checks), :mod:`.sources` (folder frames and shard samples),
:mod:`.dataset` (dataset-level checks and :func:`validate`).
"""

from hiss_gen.dataset.validate.dataset import failure_rate_problems, validate  # noqa: F401
from hiss_gen.dataset.validate.frame import check_frame, check_registered_color  # noqa: F401
from hiss_gen.dataset.validate.kinds import (  # noqa: F401
    KINDS,
    STRICT_KINDS,
    WARNING_KINDS,
    Problem,
    ValidationResult,
)
from hiss_gen.dataset.validate.options import ValidateOptions  # noqa: F401
from hiss_gen.dataset.validate.photometric import occlusion_mask, photometric_consistency  # noqa: F401
