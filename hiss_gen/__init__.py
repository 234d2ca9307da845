"""hiss-gen: HISS-style synthetic active-stereo data for specular, transparent and diffuse objects.

Importing this package is cheap: renderers (mitsuba, bpy), physics (mujoco), ray and torch are
imported lazily by the stages that need them.
"""

__version__ = "0.1.0"

from pathlib import Path as _Path

#: Repository data folders (recipes, material presets, projector patterns). They sit beside the
#: package in a source checkout; an installed wheel carries copies inside the package.
_PKG = _Path(__file__).resolve().parent
ROOT = _PKG.parent if (_PKG.parent / "scenes").is_dir() else _PKG / "data"
SCENES_DIR = ROOT / "scenes"
MATERIALS_DIR = ROOT / "materials"
PATTERNS_DIR = ROOT / "projector_patterns"
