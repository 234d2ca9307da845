"""Scene composition: recipe (``scenes/*.yaml``) + rng -> :class:`hiss_gen.spec.Scene`.

* :func:`list_recipes`, :func:`load_recipe` - the recipes and their schema
  (:mod:`hiss_gen.compose.recipe`, documented in ``scenes/README.md``).
* :func:`compose` - room shell with windows, procedural furniture laid out without overlaps,
  named support surfaces, lights, and STD objects 1-3 cm above their supports.
* :func:`sample_views` - D415-rig poses looking at supports with objects, checked by ray casting.
* :func:`detect_supports` - horizontal support rectangles of any mesh (external scenes).

Scene ids (``f"{slug}_{seed:06d}"``) and support names become folder names of the dataset, so
they never contain ``glass``, ``mirror`` or ``bed`` (the D3RoMa HISS loader skips such paths).
"""

from hiss_gen.compose.compose import compose  # noqa: F401
from hiss_gen.compose.recipe import Recipe, list_recipes, load_recipe, recipe_from_dict  # noqa: F401
from hiss_gen.compose.sampling import FORBIDDEN_PATH_WORDS, path_safe  # noqa: F401
from hiss_gen.compose.supports import detect_supports  # noqa: F401
from hiss_gen.compose.views import look_at, sample_views  # noqa: F401
