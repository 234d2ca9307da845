"""Mitsuba 3 backend: variant selection (``variant``), the pure Scene -> ``load_dict`` compiler
(``compile``), the ``hiss_ir`` integrator (``integrator``), :func:`load_mitsuba` (``loader``)
and the renderer (``backend``).

Nothing here imports mitsuba at import time; :func:`compile_scene` sets the variant itself.
"""

from hiss_gen.render.mitsuba.backend import MitsubaRenderer  # noqa: F401
from hiss_gen.render.mitsuba.compile import PASS_NAMES, bsdf_dict, compile_scene, decode_labels  # noqa: F401
from hiss_gen.render.mitsuba.loader import load_mitsuba  # noqa: F401
from hiss_gen.render.mitsuba.variant import ensure_variant  # noqa: F401
