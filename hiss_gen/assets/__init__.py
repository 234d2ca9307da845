"""Meshes, textures and materials for hiss-gen scenes.

* Procedural STD objects (:data:`OBJECT_FAMILIES`: cups, mugs, glasses, bottles, jars, bowls,
  vases, plates, cans, boxes; crumpled foil, cutlery, PET bottles with cap and label, food
  clamshells, pots, glasses holding liquid) with randomised real-world dimensions, built as watertight
  revolved solids with real wall thickness, base at z = 0, +z up, metres.
* Primitives (:data:`PRIMITIVE_FAMILIES`: box, cylinder, sphere, quad, wall) centred on the
  origin, for rooms, furniture and tests.
* Mesh files (OBJ/PLY/STL/GLB/GLTF/OFF via trimesh, USD via usd-core) imported, hashed and
  normalised.
* ``load_mesh(ref)`` resolves any :class:`hiss_gen.spec.MeshRef`, cached by content hash.
* Material presets (``materials/*.yaml``) sampled into :class:`hiss_gen.spec.Material`, and
  procedural textures (:mod:`hiss_gen.assets.textures`).
"""

from hiss_gen.assets.families import (  # noqa: F401
    OBJECT_FAMILIES,
    OBJECT_PARAM_RANGES,
    build_mesh,
    build_parts,
    is_hollow,
    sample_object_params,
)
from hiss_gen.assets.household import FAMILY_PARTS  # noqa: F401
from hiss_gen.assets.materials import (  # noqa: F401
    MITSUBA_CONDUCTORS,
    MaterialPreset,
    diffuse_material,
    list_presets,
    load_preset,
    sample_material,
    sample_preset,
)
from hiss_gen.assets.meshes import (  # noqa: F401
    MESH_EXTENSIONS,
    cache_dir,
    cache_info,
    clear_cache,
    import_folder,
    import_mesh_file,
    load_mesh,
    mesh_key,
)
from hiss_gen.assets.primitives import PRIMITIVE_FAMILIES  # noqa: F401
from hiss_gen.assets.textures import TEXTURE_KINDS, make_texture, sample_texture  # noqa: F401
