"""The camera distribution of a scene's views, and its named profiles.

:func:`hiss_gen.compose.sample_views` aims the left IR camera at a point near an object on a
support (moved by up to ``target_jitter`` m in x and y), from a distance, elevation and roll drawn
uniformly from the ranges of a :class:`ViewDistribution` (azimuth uniform in [0, 360)).

Profiles (``VIEW_PROFILES``):

* ``tabletop`` (the default): 0.5-0.95 m, 32-90 degrees, the range where robots use these
  sensors and the one the HISS generator used. Glass and metal fail there as on a real D415:
  their see-through and mirror reads land several pixels of disparity off.
* ``room``: 0.4-1.5 m, 25-85 degrees, the views of earlier releases (same draws, same bytes).

A recipe chooses one with its ``views:`` field and ``hiss-gen render`` / ``hiss-gen scene``
override it (``--view-profile``, ``--view-distance``, ``--view-elevation``); both are a
:class:`ViewOverrides`: a profile and/or single fields replacing the profile's.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, field_validator
from hiss_gen.errors import closest, unknown_name

#: Distances (m) a view may use: open interval, the sensor sees nothing nearer than 0.1 m and
#: rooms are smaller than 10 m.
DISTANCE_LIMITS = (0.1, 10.0)
#: Elevations (degrees above the horizontal) a view may use, closed interval (90 = straight down).
ELEVATION_LIMITS = (0.0, 90.0)
#: Rolls (degrees about the optical axis) a view may use, closed interval.
ROLL_LIMITS = (-45.0, 45.0)
#: Largest target jitter (m).
MAX_JITTER = 0.5


def _pair(v: Any):
    if isinstance(v, str):
        parts = [p.strip() for p in v.split(",")]
        try:
            v = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"expected two numbers LO,HI, got {v!r}") from None
    if isinstance(v, bool):
        raise ValueError(f"expected a [lo, hi] pair, got {v!r}")
    if isinstance(v, (int, float)):
        return (v, v)
    if isinstance(v, (list, tuple)) and len(v) == 2 and not any(isinstance(x, bool) for x in v):
        return tuple(v)
    raise ValueError(f"expected two numbers [lo, hi], got {v!r}")


def _within(lo: float, hi: float, what: str, unit: str, open_: bool):
    def check(v):
        a, b = v
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ValueError(f"{what} [{a}, {b}] must be finite")
        inside = (lambda x: lo < x < hi) if open_ else (lambda x: lo <= x <= hi)
        if not (inside(a) and inside(b)):
            br = ("(", ")") if open_ else ("[", "]")
            raise ValueError(
                f"{what} [{a:g}, {b:g}] must lie within {br[0]}{lo:g}, {hi:g}{br[1]} {unit}"
            )
        if a > b:
            raise ValueError(f"{what} [{a:g}, {b:g}] has min > max; give min <= max")
        return (float(a), float(b))

    return check


DistanceRange = Annotated[
    tuple[float, float],
    BeforeValidator(_pair),
    AfterValidator(_within(*DISTANCE_LIMITS, "distance", "m", True)),
]
ElevationRange = Annotated[
    tuple[float, float],
    BeforeValidator(_pair),
    AfterValidator(_within(*ELEVATION_LIMITS, "elevation", "degrees", False)),
]
RollRange = Annotated[
    tuple[float, float],
    BeforeValidator(_pair),
    AfterValidator(_within(*ROLL_LIMITS, "roll", "degrees", False)),
]
Jitter = Annotated[float, Field(ge=0.0, le=MAX_JITTER)]


class ViewDistribution(BaseModel):
    """Where cameras go: each view draws distance, elevation and roll uniformly from these
    ranges ([lo, hi], lo <= hi), azimuth uniformly from [0, 360) degrees, and moves its target
    point by a uniform offset of up to ``target_jitter`` m in x and in y (kept on the support)."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, use_attribute_docstrings=True
    )

    distance: DistanceRange
    """Camera-to-target distance, metres, within (0.1, 10)."""
    elevation_deg: ElevationRange
    """Angle of the line of sight above the horizontal, degrees, within [0, 90] (90: the camera
    looks straight down; image right is then perpendicular to the drawn azimuth)."""
    roll_deg: RollRange
    """Rotation about the optical axis, degrees, within [-45, 45]."""
    target_jitter: Jitter
    """Largest offset (m, in x and in y, uniform) of the aimed point from the chosen object's
    centre; within [0, 0.5]."""


#: Named camera distributions; ``tabletop`` is the default.
VIEW_PROFILES: dict[str, ViewDistribution] = {
    "tabletop": ViewDistribution(
        distance=(0.5, 0.95), elevation_deg=(32.0, 90.0), roll_deg=(-5.0, 5.0), target_jitter=0.05
    ),
    "room": ViewDistribution(
        distance=(0.4, 1.5), elevation_deg=(25.0, 85.0), roll_deg=(-5.0, 5.0), target_jitter=0.05
    ),
}
DEFAULT_VIEW_PROFILE = "tabletop"


def view_profile(name: str) -> ViewDistribution:
    """The named profile; ConfigError (closest name, allowed names) for an unknown one."""

    if name not in VIEW_PROFILES:
        raise unknown_name("view profile", name, VIEW_PROFILES)
    return VIEW_PROFILES[name]


def _profile_name(v):
    if v is not None and v not in VIEW_PROFILES:
        raise ValueError(
            f"unknown view profile {v!r}{closest(v, VIEW_PROFILES)}; allowed: "
            f"{', '.join(sorted(VIEW_PROFILES))}"
        )
    return v


def _from_name(v):
    if isinstance(v, str):
        return {"profile": v}
    if not isinstance(v, (dict, ViewOverrides)):
        raise ValueError(
            f"expected a view profile name ({', '.join(sorted(VIEW_PROFILES))}) or a "
            f"mapping of profile, distance, elevation_deg, roll_deg, target_jitter; "
            f"got {v!r}"
        )
    return v


class ViewOverrides(BaseModel):
    """A choice of camera distribution: a ``profile`` and/or fields replacing that profile's
    (a recipe's ``views:``, or the ``--view-*`` options). A plain string is a profile name."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, use_attribute_docstrings=True
    )

    profile: str | None = None
    """Profile to start from (``tabletop`` or ``room``); None: keep what is being overridden."""
    distance: DistanceRange | None = None
    """Replaces the distance range (m, within (0.1, 10))."""
    elevation_deg: ElevationRange | None = None
    """Replaces the elevation range (degrees, within [0, 90])."""
    roll_deg: RollRange | None = None
    """Replaces the roll range (degrees, within [-45, 45])."""
    target_jitter: Jitter | None = None
    """Replaces the target jitter (m, within [0, 0.5])."""

    @field_validator("profile")
    @classmethod
    def _known(cls, v):
        return _profile_name(v)

    def is_empty(self) -> bool:
        return all(getattr(self, k) is None for k in type(self).model_fields)

    def apply(self, base: ViewDistribution) -> ViewDistribution:
        """``base`` with this choice applied: a named profile replaces ``base`` entirely, then the
        given fields replace the profile's."""
        if self.profile is not None:
            base = VIEW_PROFILES[self.profile]
        upd = {
            k: getattr(self, k)
            for k in ViewDistribution.model_fields
            if getattr(self, k) is not None
        }
        return ViewDistribution(**{**base.model_dump(), **upd})


#: A recipe's or option's view choice: a profile name or a mapping (profile + fields).
ViewChoice = Annotated[ViewOverrides, BeforeValidator(_from_name)]


def resolve_views(*choices: ViewOverrides | None) -> ViewDistribution:
    """The default profile with ``choices`` applied in order (later ones win: recipe, then
    command line)."""
    d = VIEW_PROFILES[DEFAULT_VIEW_PROFILE]
    for c in choices:
        if c is not None:
            d = c.apply(d)
    return d


def look_at_cv(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) float64 camera->world pose with OpenCV axes (+x right, +y down, +z forward)."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m
