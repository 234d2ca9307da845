"""Blender Cycles backend (optional extra ``hiss-gen[blender]``: the ``bpy`` wheel).

``build`` compiles a Scene into a factory-empty Blender scene (one function, ``build_scene``),
``materials`` maps our presets to Cycles node trees, ``backend`` renders and reads the passes.
Nothing here imports ``bpy`` at import time: ``import hiss_gen`` and the Mitsuba path never load
Blender.
"""

from hiss_gen.render.blender.backend import BlenderRenderer


def __getattr__(name):
    if name == "BlenderRenderer":
        return BlenderRenderer
    raise AttributeError(name)
