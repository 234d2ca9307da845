"""Sensor model: stereo rig presets, projector dot patterns, IR noise and the sensor-like raw
disparity/depth from OpenCV semi-global matching.

Pure functions of arrays plus a :class:`hiss_gen.spec.StereoRig`; nothing here reads renderer
state. OpenCV is imported lazily by the functions that need it.

* ``get_rig(name_or_path, resolution=None) -> StereoRig`` presets ``d415``, ``d435``, ``hiss``
  or a rig YAML file; ``rig_poses(rig, cam_to_world)`` the (4, 4) poses of every device.
* ``load_pattern(name) -> (H, W) float32`` projector dot patterns; ``projector_image(projector)``
  the pattern with the projector's radial fall-off, as the renderers emit it.
* ``raw_disparity`` / ``raw_depth`` sensor-like raw maps (OpenCV SGBM, D415-like settings);
  ``disparity_to_depth`` / ``depth_to_disparity``.
* ``add_ir_noise`` / ``to_uint8`` IR noise and quantisation (``hiss_gen.sensor.noise``).
* ``register_color`` / ``register_rig_color`` the colour image warped into the left IR camera
  with the GT depth, and its validity mask (``hiss_gen.sensor.registration``).
"""

from hiss_gen.sensor.cameras import (  # noqa: F401
    COMMON_RESOLUTIONS,
    RIG_PRESETS,
    get_rig,
    list_rigs,
    load_rig_file,
    parse_resolution,
    rescale_rig,
)
from hiss_gen.sensor.geometry import POSE_KEYS, rig_offsets, rig_poses  # noqa: F401
from hiss_gen.sensor.noise import add_ir_noise, to_uint8  # noqa: F401
from hiss_gen.sensor.patterns import (  # noqa: F401
    PATTERN_FOV_DEG,
    PATTERN_NAMES,
    load_pattern,
    pattern_path,
    pattern_scale,
    projector_image,
    splat_dots,
)
from hiss_gen.sensor.registration import (  # noqa: F401
    color_is_left_ir,
    register_color,
    register_rig_color,
)
from hiss_gen.sensor.stereo import (  # noqa: F401
    SGBMConfig,
    depth_to_disparity,
    disparity_to_depth,
    raw_depth,
    raw_disparity,
    sgbm_params,
)
