"""Physics: MuJoCo settling of dropped STD objects onto support surfaces.

* :func:`settle` (scene, rng, config) -> (Scene at rest, :class:`SettleReport`)
* :class:`SettleConfig` - every setting, documented (defaults from RENDERING_NOTES.md)
* :func:`collision_parts` - convex collision pieces of a mesh, cached on disk and in memory
* :func:`penetration_depths`, :func:`resting_check` - measurements on the true meshes
* :func:`build_model` - the MjSpec/MjModel of a scene (for inspection and tests)

The modules import only numpy at load time; MuJoCo, CoACD, trimesh and scipy are imported by
the functions that use them, so ``import hiss_gen.physics`` is cheap.
"""

from hiss_gen.physics.collision import collision_parts  # noqa: F401
from hiss_gen.physics.config import SettleConfig  # noqa: F401
from hiss_gen.physics.measure import penetration_depths, resting_check  # noqa: F401
from hiss_gen.physics.model import build_model  # noqa: F401
from hiss_gen.physics.settling import SettleReport, settle  # noqa: F401

__all__ = [
    "SettleConfig",
    "SettleReport",
    "settle",
    "collision_parts",
    "penetration_depths",
    "resting_check",
    "build_model",
]
