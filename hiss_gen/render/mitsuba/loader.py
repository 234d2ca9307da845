"""The ``mitsuba`` module, ready to load compiled trees: variant set, hiss integrators registered."""

from __future__ import annotations

from hiss_gen.render.mitsuba.variant import ensure_variant


def load_mitsuba(variant: str | None = None):
    """The ``mitsuba`` module with ``variant`` set (None: automatic) and the hiss integrators
    (``hiss_ir``, ``hiss_gt_rgb``) registered, ready for ``mi.load_dict`` of a compiled tree."""
    mi = ensure_variant(variant)
    # lazy: the integrator classes subclass mitsuba's, so their module imports mitsuba itself
    from hiss_gen.render.mitsuba.integrator import register

    register()
    return mi
