"""The run's frame hash covers the rig's sensor model and a pattern file's bytes, so a resume
never mixes frames of a recalibrated sensor with older ones."""

from __future__ import annotations

import numpy as np

from hiss_gen.run.render import RenderJobConfig


def _rig_file(folder, pattern_value: int, band: int = 64):
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    img = np.zeros((100, 160), np.uint8)
    img[::7, ::7] = pattern_value
    cv2.imwrite(str(folder / "pat.png"), img)
    rig = folder / "rig.yaml"
    rig.write_text(
        "name: mine\nir: {width: 640, height: 360, fx: 443.9}\nbaseline: 0.055\n"
        f"projector: {{pattern: {folder / 'pat.png'}}}\nmatcher: {{left_band: {band}}}\n"
    )
    return rig


def test_sensor_model_and_pattern_bytes_enter_the_hash(tmp_path):
    a = RenderJobConfig(camera=str(_rig_file(tmp_path / "a", 255)))
    b = RenderJobConfig(camera=str(_rig_file(tmp_path / "b", 255)))
    assert a.frame_hash() != RenderJobConfig(camera="d415").frame_hash()
    # same rig text, other pattern bytes: other frames, other hash
    h_b = b.frame_hash()
    _rig_file(tmp_path / "b", 128)
    assert b.frame_hash() != h_b
    assert "sensor_model" in a._sensor_hash() and "pattern_file" in a._sensor_hash()
    assert (
        RenderJobConfig(camera="d415").frame_hash() == RenderJobConfig(camera="d415").frame_hash()
    )
