"""Settings of :func:`hiss_gen.physics.settle` (a frozen dataclass, one docstring per field).

The defaults are the MuJoCo settings measured to settle 15 to 20 revolved STD objects on a table
without creep or millimetre interpenetration (on the true meshes, :mod:`hiss_gen.physics.measure`):
2 ms steps, elliptic friction cones, ``impratio = 10``, ``solref = (0.01, 1)``, ``condim = 6`` and
island sleeping.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from hiss_gen.errors import ConfigError, closest

#: Density (kg/m^3) by material keyword, matched against ``Material.preset`` (first hit in this
#: order wins); see :func:`hiss_gen.physics.model.density_for`.
DEFAULT_DENSITIES: dict[str, float] = {
    "glass": 2500.0,
    "crystal": 2900.0,
    "acrylic": 1180.0,
    "plastic": 1050.0,
    "ceramic": 2300.0,
    "porcelain": 2400.0,
    "steel": 7850.0,
    "chrome": 7850.0,
    "iron": 7870.0,
    "copper": 8960.0,
    "brass": 8500.0,
    "gold": 19300.0,
    "silver": 10490.0,
    "aluminium": 2700.0,
    "aluminum": 2700.0,
    "metal": 2700.0,
    "wood": 700.0,
    "paper": 800.0,
    "cardboard": 700.0,
    "rubber": 1100.0,
    "fabric": 400.0,
}

#: Fallback density (kg/m^3) by ``Material.bsdf`` when no keyword of the preset name matches.
BSDF_DENSITIES: dict[str, float] = {
    "dielectric": 2500.0,  # glass
    "conductor": 2700.0,  # aluminium
    "plastic": 2300.0,  # glazed ceramic
    "diffuse": 1000.0,
}


#: Effective density (kg/m^3) of families whose mesh is a closed solid standing for a filled
#: container: the volume is mostly contents, not the material of the shell.
FAMILY_DENSITIES: dict[str, float] = {
    "can": 1050.0,  # a full 330 ml can: ~0.36 kg
    "box_object": 350.0,  # a packed carton / tea box
}


@dataclass(frozen=True)
class SettleConfig:
    """How objects are dropped, simulated and judged. Lengths in metres, times in seconds."""

    # --- simulation -------------------------------------------------------------------------
    timestep: float = 0.002
    """MuJoCo step (s)."""
    max_time: float = 3.0
    """Simulated time limit (s); the run ends earlier once every body sleeps."""
    min_time: float = 0.1
    """Simulate at least this long (s) before accepting "all asleep" (bodies start at rest)."""
    check_every: int = 25
    """Steps between checks of ``d.ntree_awake`` (the steps run inside MuJoCo's C loop)."""
    integrator: str = "implicitfast"
    """MuJoCo integrator: ``euler``, ``implicit`` or ``implicitfast``."""
    impratio: float = 10.0
    """Ratio of frictional to normal constraint impedance (elliptic cones; less slip)."""
    cone: str = "elliptic"
    """Friction cone: ``elliptic`` or ``pyramidal``."""
    solref: tuple[float, float] = (0.01, 1.0)
    """Contact (timeconst s, dampratio): stiffer than MuJoCo's default (0.02, 1), so resting
    objects sink less into each other."""
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    """Contact impedance (dmin, dmax, width m); near 1 keeps steady-state penetration small."""
    condim: int = 6
    """Contact dimensionality for object geoms (6: sliding, torsional and rolling friction)."""
    friction: tuple[float, float, float] = (0.6, 0.005, 0.0001)
    """(sliding, torsional m, rolling m) friction of every geom (MuJoCo takes the max)."""
    margin: float = 0.0005
    """Contact margin (m) of object geoms: contacts act from this distance, which keeps the
    steady-state penetration of the collision shapes near zero."""
    sleep_tolerance: float = 1e-3
    """MuJoCo's sleep threshold on the velocity of a tree (its ``opt.sleep_tolerance``)."""
    initial_spin: float = 0.05
    """Each object starts with a random angular velocity up to this (rad/s), drawn from the rng
    passed to ``settle``, so exactly balanced stacks do not stay balanced by symmetry."""
    resettle: bool = True
    """After removing objects, simulate the rest again when a removed object was near a kept
    one (it may have been holding it up, or pushing into it)."""
    max_passes: int = 3
    """Most simulation passes (the first plus re-settles after removals)."""
    retire_below: float = 0.05
    """An object whose centre of mass falls this far (m) below the lowest support top can reach
    no support any more: its contacts are switched off and it no longer keeps the run awake."""

    # --- judging the rest state -------------------------------------------------------------
    rest_gap: float = 0.002
    """A kept object's lowest point (true mesh) lies within this height (m) above its support
    surface's top; higher means it rests on something else and is dropped."""
    max_below: float = 0.005
    """Lowest point more than this (m) below every support top under it: fell off, dropped."""
    max_overhang: float = 0.0
    """The object's centre of mass may lie at most this far (m) outside its support rectangle
    (0: the centre of mass must be over the surface)."""
    max_penetration: float = 0.001
    """Two kept objects whose collision shapes interpenetrate deeper than this (m, MuJoCo's
    contact distance) at the end: the later one in scene order is removed. The collision
    shapes contain the true meshes, so the true meshes interpenetrate no deeper."""
    rest_speed: float = 0.01
    """Linear speed (m/s) of the body (and ``rest_speed / 0.05`` rad/s angular) above which a
    body counts as still moving at the end and is dropped."""

    # --- collision shapes -------------------------------------------------------------------
    hollow_method: str = "auto"
    """Collision decomposition of hollow objects: ``sectors`` (fast exact cut into z-slabs and
    angular sectors, see :mod:`hiss_gen.physics.collision`), ``coacd``, or ``auto`` (sectors
    for procedural meshes, CoACD for imported files)."""
    sector_fill: float = 0.01
    """``sectors``: the largest depth (m) by which a sector's chord may fill a cavity; sets the
    number of angular sectors from the object's radius."""
    min_sectors: int = 8
    """``sectors``: fewest angular sectors of a hollow slab."""
    max_sectors: int = 24
    """``sectors``: most angular sectors of a hollow slab."""
    slab_height: float = 0.015
    """``sectors``: the tallest z-slab (m) before merging."""
    merge_fill: float = 0.001
    """``sectors`` on lathe bodies: merge vertically adjacent pieces while the merged hull stands
    at most this far (m) off the true profile (what merging may add, inside or out)."""
    merge_tolerance: float = 0.1
    """``sectors`` on other bodies (3-D clipping): merge vertically adjacent pieces while the
    merged hull's volume exceeds the sum of the two hulls by at most this fraction."""
    hull_bulge: float = 0.00025
    """How much (m) a revolved piece's circumscribed polygon may stand out of the true surface
    of revolution (fewer hull vertices: faster compile and contacts)."""
    coacd_threshold: float = 0.05
    """``coacd``: concavity threshold (smaller = more, tighter pieces)."""
    coacd_max_hulls: int = 24
    """``coacd``: most convex pieces per shape (-1: no limit)."""
    coacd_seed: int = 0
    """``coacd``: its internal random seed (fixed, so decompositions are reproducible)."""
    disk_cache_min_s: float = 0.25
    """Also write a decomposition to the disk cache when it took at least this much CPU (s);
    CoACD results are always written. Faster ones are only kept in memory."""
    cache_dir: str | None = None
    """Where decompositions are cached (npz); None: ``$HISS_GEN_CACHE/collision``, default
    ``~/.cache/hiss_gen/collision``."""

    # --- static meshes (imported scenes) ----------------------------------------------------
    static_reach: float = 0.4
    """Triangles of a non-primitive static mesh within this distance (m) of a support
    rectangle (sideways and above its top) collide; the rest of the mesh is ignored."""
    static_thickness: float = 0.02
    """Each such triangle collides as a prism this thick (m) behind its face."""
    max_static_triangles: int = 6000
    """At most this many static triangles (the closest to a support centre) collide."""

    # --- mass -------------------------------------------------------------------------------
    densities: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_DENSITIES))
    """kg/m^3 by material keyword (matched in ``Material.preset``)."""
    bsdf_densities: dict[str, float] = field(default_factory=lambda: dict(BSDF_DENSITIES))
    """kg/m^3 by ``Material.bsdf`` when no keyword matches."""
    family_densities: dict[str, float] = field(default_factory=lambda: dict(FAMILY_DENSITIES))
    """kg/m^3 by object family, overriding the material: families modelled as closed solids
    that are really filled containers (a full can weighs ~1000 kg/m^3 of its volume, not steel's
    7850)."""

    def __post_init__(self) -> None:
        choices = {
            "integrator": ("euler", "implicit", "implicitfast"),
            "cone": ("elliptic", "pyramidal"),
            "hollow_method": ("auto", "sectors", "coacd"),
        }
        for name, allowed in choices.items():
            v = getattr(self, name)
            if v not in allowed:
                raise ConfigError(
                    f"SettleConfig.{name}: unknown value {v!r}{closest(v, allowed)}; "
                    f"allowed: {', '.join(allowed)}"
                )
        positive = (
            "timestep",
            "max_time",
            "sector_fill",
            "slab_height",
            "rest_gap",
            "max_below",
            "rest_speed",
            "sleep_tolerance",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"SettleConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.condim not in (1, 3, 4, 6):
            raise ConfigError(f"SettleConfig.condim must be 1, 3, 4 or 6, got {self.condim!r}")
        if not 1 <= self.min_sectors <= self.max_sectors:
            raise ConfigError(
                f"SettleConfig: need 1 <= min_sectors <= max_sectors, got "
                f"{self.min_sectors}, {self.max_sectors}"
            )

    def collision_cache_dir(self) -> Path:
        """The folder of cached decompositions."""
        if self.cache_dir:
            return Path(self.cache_dir)
        root = os.environ.get("HISS_GEN_CACHE") or os.path.join(
            os.path.expanduser("~"), ".cache", "hiss_gen"
        )
        return Path(root) / "collision"

    def decomposition_settings(self, method: str) -> dict:
        """The fields that change a ``method`` decomposition (part of its cache key)."""
        if method == "sectors":
            names = (
                "sector_fill",
                "min_sectors",
                "max_sectors",
                "slab_height",
                "merge_fill",
                "merge_tolerance",
                "hull_bulge",
            )
        elif method == "coacd":
            names = ("coacd_threshold", "coacd_max_hulls", "coacd_seed")
        else:
            names = ("hull_bulge",)
        return {"method": method, **{n: getattr(self, n) for n in names}}

    def to_dict(self) -> dict:
        """Plain dict (JSON-able) of every field, for manifests and bench output."""
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """Short sha256 of the settings (recorded with outputs)."""
        blob = json.dumps(self.to_dict(), sort_keys=True, default=list)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]
