"""The Scene as plain, validated data (pydantic v2). Every later stage reads it; nothing here
imports a renderer, physics engine or torch.

Conventions (stated once, used everywhere):

* Units: metres, radians, kilograms; right-handed world frame with +z up.
* Poses: ``Pose.position`` (3,) metres and ``Pose.quat`` (4,) unit quaternion **w, x, y, z**
  (MuJoCo's order) mapping the body frame to the world frame.
* Cameras: OpenCV convention (+x right, +y down, +z forward). ``View.cam_to_world`` is the 4x4
  pose of the **left IR camera**; the right IR camera sits at +baseline along the camera's +x,
  the projector and the colour camera at their rig offsets (also along +x, in metres).
* Depth is planar z in the left IR frame; disparity d = fx * baseline / z in pixels.
* Views are drawn from a :class:`ViewDistribution` (distance m, elevation and roll degrees,
  target jitter m; profiles ``tabletop``, the default, and ``room``, :mod:`hiss_gen.spec.views`),
  recorded as ``Scene.view_distribution``.

A Scene serialises to JSON and back exactly (``Scene.model_validate_json(s.to_json())`` equals
``s``, and ``to_json`` is byte-stable), so a scene JSON beside a frame re-renders that frame.
"""

from hiss_gen.spec.scene import (  # noqa: F401
    SPEC_VERSION,
    CameraIntrinsics,
    DroppedObject,
    Furniture,
    ImageRef,
    Light,
    Material,
    MeshRef,
    ObjectInstance,
    ObjectPart,
    Pose,
    Projector,
    Room,
    Scene,
    Shape,
    StereoRig,
    SupportSurface,
    SurfaceMaps,
    Texture,
    View,
)
from hiss_gen.spec.sensor import SGBM_MODES, IRModel, MatcherConfig  # noqa: F401
from hiss_gen.spec.views import (  # noqa: F401
    DEFAULT_VIEW_PROFILE,
    VIEW_PROFILES,
    ViewDistribution,
    ViewOverrides,
    resolve_views,
    view_profile,
)
