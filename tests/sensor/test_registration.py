"""The colour image registered to the left IR camera (hiss_gen.sensor.registration), on arrays."""

import numpy as np

from hiss_gen.sensor import get_rig, register_rig_color
from hiss_gen.sensor.registration import color_is_left_ir, registration_maps


def test_hiss_rig_is_the_identity():
    rig = get_rig("hiss", resolution=(64, 36))
    assert color_is_left_ir(rig.ir, rig.color, rig.color_x)
    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (36, 64, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 3.0, (36, 64)).astype(np.float32)
    depth[5:9, 10:20] = 0  # no depth: masked
    reg, mask = register_rig_color(color, depth, rig)
    has = depth > 0
    assert reg.dtype == np.uint8 and reg.shape == (36, 64, 3) and mask.dtype == np.uint8
    assert np.array_equal(mask, np.where(has, 255, 0))
    assert np.array_equal(reg[has], color[has]) and not reg[~has].any()


def test_plane_maps_to_the_projected_point():
    """d415 at 64x36: a fronto-parallel plane at z; every pixel lands where the colour camera
    sees its 3-D point; the colour image of a colour-space ramp comes back as that projection."""
    rig = get_rig("d415", resolution=(64, 36))
    assert not color_is_left_ir(rig.ir, rig.color, rig.color_x)
    z = 0.8
    depth = np.full((36, 64), z, np.float32)
    mx, my, valid = registration_maps(depth, rig.ir, rig.color, rig.color_x)
    k, c = rig.ir, rig.color
    u, v = 10, 20
    x, y = (u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z
    assert abs(mx[v, u] - (c.fx * (x - rig.color_x) / z + c.cx)) < 1e-4
    assert abs(my[v, u] - (c.fy * y / z + c.cy)) < 1e-4
    assert mx[v, u] > u  # colour camera to the left: points move right
    assert valid[2:-2, 5:-5].all()  # a plane: no occlusion (the borders: outside the colour image)
    ramp = np.zeros((c.height, c.width, 3), np.uint8)
    ramp[..., 0] = np.arange(c.width, dtype=np.uint8)[None] * 3
    reg, mask = register_rig_color(ramp, depth, rig)
    ok = (mask > 0) & (mx >= 0) & (mx <= c.width - 1)  # beyond the last centre: the border pixel
    assert np.abs(reg[..., 0][ok].astype(float) - 3 * mx[ok]).max() < 1.0


def test_occluded_background_is_masked():
    """A near box in front of a far wall: the wall just right of the box (as the left IR sees it)
    is hidden from the colour camera 15 mm to the left, by fxc * 0.015 * (1/z_near - 1/z_far) px."""
    rig = get_rig("d415", resolution=(320, 180))
    depth = np.full((180, 320), 2.0, np.float32)
    depth[60:120, 100:160] = 0.4
    _, _, valid = registration_maps(depth, rig.ir, rig.color, rig.color_x)
    width = rig.color.fx * 0.015 * (1 / 0.4 - 1 / 2.0) / (rig.color.fx / rig.ir.fx)  # in IR px
    hidden = ~valid[90, 160:200]
    n = int(hidden.sum())
    assert hidden[0] and abs(n - width) <= 1.5, (n, width)
    assert valid[90, 100:160].all() and valid[90, 60:99].all()  # box and wall left of it seen
    assert valid[30, 60:260].all()  # rows without the box: nothing hidden
    # mirrored rig (colour camera to the right): the wall left of the box is hidden
    _, _, valid_r = registration_maps(depth, rig.ir, rig.color, +0.015)
    assert (~valid_r[90, 60:100]).sum() == n and valid_r[90, 160:200].all()
