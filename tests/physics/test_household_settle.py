"""Each household family (foil, cutlery, PET bottle, clamshell, pot, glass with liquid) dropped
onto the table settles: it stays, rests on the top, sleeps, and no pair of touching objects
sinks into another beyond the physics checks' 1 mm bound (judged on the true meshes)."""

from __future__ import annotations

import numpy as np
import pytest

from hiss_gen.physics import SettleConfig, resting_check, settle
from hiss_gen.physics.demo import GLASS, STEEL, TABLE_TOP, make_scene, obj
from hiss_gen.spec import Material

PET = Material(preset="clear_plastic", cls="T", bsdf="dielectric", ior=1.58)
FOIL = Material(preset="brushed_aluminium", cls="S", bsdf="conductor", conductor="Al")


@pytest.fixture(scope="module")
def household_settled(physics_cache):
    objs = [
        obj(1, "foil", (-0.36, -0.16), material=FOIL),
        obj(2, "knife", (-0.2, -0.2), yaw=0.3, material=STEEL),
        obj(3, "fork", (-0.12, -0.05), yaw=1.2, material=STEEL),
        obj(4, "spoon", (0.02, -0.2), yaw=-0.2, material=STEEL),
        obj(5, "pet_bottle", (0.2, -0.15), material=PET),
        obj(6, "food_container", (0.34, 0.12), material=PET),
        obj(7, "pot", (-0.25, 0.13), material=STEEL),
        obj(8, "glass_liquid", (0.12, 0.12), material=GLASS),
        obj(9, "pet_bottle", (0.33, -0.1), tilt=np.pi / 2, yaw=np.pi / 2, material=PET),
    ]
    scene = make_scene(objs, seed=5)
    out, report = settle(scene, np.random.default_rng(5), SettleConfig(cache_dir=physics_cache))
    return scene, out, report


@pytest.mark.slow
def test_every_household_family_settles_stably(household_settled):
    scene, out, report = household_settled
    assert set(report.kept) == {o.name for o in scene.objects}, report.dropped
    for name, gap in resting_check(out).items():  # lowest true-mesh point on the table top
        assert -0.0005 <= gap <= 0.002, (name, gap)
    for name, (lin, ang) in report.speeds.items():
        assert lin < 1e-3 and ang < 1e-2, (name, lin, ang)
    assert report.asleep
    before = {o.name: o for o in scene.objects}
    for o in out.objects:
        up = float(o.pose.matrix()[2, 2])
        if o.name != "pet_bottle_09":  # upright ones stay upright (flat ones stay flat)
            assert up > 0.98, (o.name, up)
        moved = np.hypot(*np.subtract(o.pose.position[:2], before[o.name].pose.position[:2]))
        assert moved < 0.03, (o.name, moved)
        assert o.pose.position[2] > TABLE_TOP - 0.01
