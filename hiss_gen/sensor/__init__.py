"""Sensor model: stereo rig presets, projector dot patterns, IR noise and the sensor-like raw
disparity/depth from OpenCV semi-global matching.

Pure functions of arrays plus a :class:`hiss_gen.spec.StereoRig`; nothing here reads renderer
state. OpenCV is imported lazily by the functions that need it.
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
from hiss_gen.sensor.patterns import PATTERN_FOV_DEG, PATTERN_NAMES, load_pattern, pattern_path  # noqa: F401
