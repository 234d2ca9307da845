"""Mitsuba 3 backend: variant selection (``variant``), the pure Scene -> ``load_dict`` compiler
(``compile``), the ``hiss_ir`` integrator (``integrator``) and the renderer (``backend``).

Nothing here imports mitsuba at import time; :func:`compile_scene` sets the variant itself.
"""

from hiss_gen.render.mitsuba.compile import PASS_NAMES, bsdf_dict, compile_scene, decode_labels  # noqa: F401


def load_mitsuba(variant: str | None = None):
    """The ``mitsuba`` module with ``variant`` set (None: automatic) and the hiss integrators
    (``hiss_ir``, ``hiss_gt_rgb``) registered, ready for ``mi.load_dict`` of a compiled tree."""
    from hiss_gen.render.mitsuba.variant import ensure_variant

    mi = ensure_variant(variant)
    from hiss_gen.render.mitsuba.integrator import register

    register()
    return mi


def __getattr__(name):
    if name == "MitsubaRenderer":
        from hiss_gen.render.mitsuba.backend import MitsubaRenderer

        return MitsubaRenderer
    raise AttributeError(name)
