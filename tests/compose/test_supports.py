"""detect_supports finds table tops and shelf boards at the right heights and sizes."""

import math

import numpy as np
import pytest
import trimesh

from hiss_gen.compose import detect_supports
from hiss_gen.compose.supports import inscribed_rectangle


def _box(extents, center):
    b = trimesh.creation.box(extents=extents)
    b.apply_translation(center)
    return b


def table_mesh(w=1.2, d=0.7, h=0.75, t=0.04, leg=0.05):
    parts = [_box((w, d, t), (0, 0, h - t / 2))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(
                _box((leg, leg, h - t), (sx * (w / 2 - leg), sy * (d / 2 - leg), (h - t) / 2))
            )
    return trimesh.util.concatenate(parts)


def shelf_mesh(w=0.9, d=0.35, h=1.6, boards=(0.3, 0.7, 1.1, 1.6), s=0.02, bt=0.02):
    parts = [
        _box((s, d, h), (-(w / 2 - s / 2), 0, h / 2)),
        _box((s, d, h), (w / 2 - s / 2, 0, h / 2)),
        _box((w, 0.01, h), (0, d / 2 + 0.005, h / 2)),
    ]
    for z in boards:
        parts.append(_box((w - 2 * s, d, bt), (0, 0, z - bt / 2)))
    return trimesh.util.concatenate(parts)


def test_table_top_found_with_height_and_area():
    m = table_mesh()
    m.apply_translation((0.4, -0.3, 0.0))
    found = detect_supports(m)
    assert len(found) == 1
    s = found[0]
    assert s.center[2] == pytest.approx(0.75, abs=1e-9)
    assert s.center[:2] == pytest.approx((0.4, -0.3), abs=1e-6)
    assert sorted(s.size) == pytest.approx([0.7, 1.2], abs=0.011)
    assert s.size[0] * s.size[1] == pytest.approx(0.84, rel=0.03)


def test_rotated_table_gets_its_yaw():
    m = table_mesh()
    m.apply_transform(trimesh.transformations.rotation_matrix(0.6, [0, 0, 1]))
    (s,) = detect_supports(m)
    long_axis = 0.6 if s.size[0] > s.size[1] else 0.6 - math.pi / 2
    assert math.remainder(s.yaw - long_axis, math.pi) == pytest.approx(0.0, abs=1e-4)
    assert max(s.size) == pytest.approx(1.2, abs=0.02) and min(s.size) == pytest.approx(
        0.7, abs=0.02
    )


def test_shelf_boards_found_with_heights():
    found = detect_supports(shelf_mesh())
    heights = [s.center[2] for s in found]
    assert heights == pytest.approx([0.3, 0.7, 1.1, 1.6], abs=1e-9)
    for s in found[:3]:  # boards between the sides
        assert sorted(s.size) == pytest.approx([0.35, 0.86], abs=0.011)
    # The top board is flush with the sides and the back panel: one 0.9 x 0.36 m top.
    assert sorted(found[3].size) == pytest.approx([0.36, 0.9], abs=0.011)
    assert [s.name for s in found] == ["surface00", "surface01", "surface02", "surface03"]


def test_small_faces_floor_and_out_of_range_ignored():
    floor = trimesh.creation.box(extents=(4, 4, 0.02))  # top at z = 0.01: below min_height
    small = _box((0.15, 0.15, 0.5), (1.5, 1.5, 0.25))  # 0.0225 m^2 top at 0.5 m: too small
    tall = _box((1.0, 0.5, 2.5), (-1.5, 1.5, 1.25))  # top at 2.5 m: above max_height
    m = trimesh.util.concatenate([floor, small, tall, table_mesh()])
    found = detect_supports(m)
    assert len(found) == 1 and found[0].center[2] == pytest.approx(0.75)
    assert detect_supports(m, min_area=0.01, min_height=0.3)[0].center[2] == pytest.approx(0.5)


def test_tilted_faces_rejected_by_normal_tolerance():
    m = table_mesh()
    m.apply_transform(trimesh.transformations.rotation_matrix(math.radians(15), [1, 0, 0]))
    assert detect_supports(m, normal_tol_deg=10) == []
    assert len(detect_supports(m, normal_tol_deg=20, height_tol=0.5)) == 1


def test_split_vertices_still_one_region():
    """A top whose triangles share no vertices (as in many GLB exports) is still one support."""
    m = table_mesh().subdivide().subdivide()
    soup = trimesh.Trimesh(
        m.triangles.reshape(-1, 3), np.arange(3 * len(m.faces)).reshape(-1, 3), process=False
    )
    (s,) = detect_supports(soup)
    assert sorted(s.size) == pytest.approx([0.7, 1.2], abs=0.011)


def test_l_shaped_counter_gives_two_rectangles_and_a_hole_is_avoided():
    a = _box((2.0, 0.6, 0.04), (1.0, 0.3, 0.9))
    b = _box((0.6, 0.9, 0.04), (0.3, 1.05, 0.9))
    found = detect_supports(trimesh.util.concatenate([a, b]))
    areas = sorted(s.size[0] * s.size[1] for s in found)
    assert areas == pytest.approx([0.54, 1.2], abs=0.02)
    from shapely.geometry import box

    sink = box(0, 0, 1.2, 0.6).difference(box(0.5, 0.1, 0.9, 0.5))
    (cx, cy), (sx, sy), _ = inscribed_rectangle(sink)
    assert (cx, cy) == pytest.approx((0.25, 0.3), abs=0.01)
    assert (sx, sy) == pytest.approx((0.5, 0.6), abs=0.011)
