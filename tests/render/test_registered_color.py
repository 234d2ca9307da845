"""The registered colour image lines up with the left IR camera (a rendered test scene)."""

import numpy as np

from hiss_gen.render.testscenes import ideal_rig, stereo_scene
from hiss_gen.sensor import register_rig_color


def _edges(img):
    import cv2

    g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    return cv2.Canny(cv2.GaussianBlur(g, (5, 5), 1.0), 30, 90) > 0


def test_registered_colour_edges_agree_with_the_left_ir_within_1px(renderer, settings):
    """stereo_scene (checker wall, noise-textured box, ball at 0.8-1.2 m) with the d415 rig at
    160x90: colour camera 15 mm left of the left IR, 69.4 deg against 71.6 deg HFOV. The
    reference is the colour pass rendered from the left IR camera itself (same lights and
    materials); the edges of the registered colour agree with its edges within 1 px, where the
    colour image merely resized to the IR size (what RGB modes read before) does not."""
    import cv2

    rig = ideal_rig("d415", resolution=(160, 90))
    scene, view = stereo_scene(rig)
    rng = lambda: np.random.default_rng(0)  # noqa: E731
    depth = renderer.render(scene, view, ["gt"], settings, rng())["depth"]
    color = renderer.render(scene, view, ["color"], settings, rng())["color"]
    at_left = rig.model_copy(update={"color": rig.ir, "color_x": 0.0})
    ref = renderer.render(
        scene.model_copy(update={"rig": at_left}), view, ["color"], settings, rng()
    )["color"]
    assert color.shape == (90, 160, 3) and ref.shape == (90, 160, 3)

    reg, mask = register_rig_color(color, depth, rig)
    assert reg.shape == (90, 160, 3) and mask.dtype == np.uint8 and set(np.unique(mask)) <= {0, 255}
    assert not reg[mask == 0].any()
    assert (
        0.85 < (mask > 0).mean() < 0.98
    )  # image borders and the strips hidden beside box and ball
    inner = cv2.erode(mask, np.ones((7, 7), np.uint8)) > 0  # no edges from the masked pixels
    e_ref = _edges(ref)
    dist = cv2.distanceTransform((~e_ref).astype(np.uint8), cv2.DIST_L2, 5)

    def agreement(img):
        d = dist[_edges(img) & inner]
        matched = d[d <= 3]
        return (d <= 1).mean(), matched.mean(), len(d)

    within, mean, n = agreement(reg)
    assert n > 1000
    assert within >= 0.9 and mean <= 0.5, (within, mean)  # measured: 0.96, 0.32 px
    within_u, mean_u, _ = agreement(cv2.resize(color, (160, 90), interpolation=cv2.INTER_AREA))
    assert within_u < within - 0.1 and mean_u > mean + 0.3, (within_u, mean_u)  # 0.79, 0.81 px
    # the colours agree too (render noise of 4 spp aside)
    diff = np.abs(reg.astype(int) - ref.astype(int))[inner].mean()
    assert diff < 15, diff


def test_hiss_rig_registered_colour_is_the_colour_image(renderer, settings):
    rig = ideal_rig("hiss", resolution=(64, 36))
    scene, view = stereo_scene(rig)
    depth = renderer.render(scene, view, ["gt"], settings, np.random.default_rng(0))["depth"]
    color = renderer.render(scene, view, ["color"], settings, np.random.default_rng(0))["color"]
    reg, mask = register_rig_color(color, depth, rig)
    has = depth > 0
    assert has.all() and np.array_equal(reg, color) and (mask == 255).all()
