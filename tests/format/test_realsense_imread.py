"""hiss_gen.format.realsense._imread on real PNGs with whatever OpenCV is installed, and with the
log-level API of each OpenCV line: ``cv2.utils.logging`` (5.x) or ``cv2.getLogLevel`` /
``cv2.setLogLevel`` (4.x: 4.11, the blender extra's, has no ``cv2.utils.logging``)."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from hiss_gen.errors import ConfigError
from hiss_gen.format import realsense as rs


def _pngs(tmp_path):
    rng = np.random.default_rng(0)
    ir = rng.integers(0, 256, (9, 16), dtype=np.uint8)
    depth = rng.integers(0, 65535, (9, 16), dtype=np.uint16)
    assert cv2.imwrite(str(tmp_path / "ir.png"), ir) and cv2.imwrite(str(tmp_path / "d.png"), depth)
    return ir, depth


def test_imread_reads_real_pngs_and_restores_the_log_level(tmp_path):
    ir, depth = _pngs(tmp_path)
    level = rs._cv_log_level(cv2)
    before = level[0]() if level else None
    got = rs._imread(tmp_path / "ir.png", "--left")
    assert got.dtype == np.uint8 and np.array_equal(got, ir)
    assert np.array_equal(rs._imread(tmp_path / "d.png", "--raw"), depth)
    np.testing.assert_array_equal(rs.read_ir(tmp_path / "ir.png"), ir)
    np.testing.assert_allclose(rs.read_depth(tmp_path / "d.png"), depth * np.float32(0.001))
    (tmp_path / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    with pytest.raises(ConfigError, match=r"bad\.png is not a readable image"):
        rs._imread(tmp_path / "bad.png", "--left")
    if level:
        assert level[0]() == before


def test_log_level_api_of_opencv_5_and_4_and_neither():
    calls = []
    log5 = SimpleNamespace(getLogLevel=lambda: 3, setLogLevel=calls.append, LOG_LEVEL_SILENT=0)
    get, set_, silent = rs._cv_log_level(SimpleNamespace(utils=SimpleNamespace(logging=log5)))
    set_(0)
    assert get() == 3 and silent == 0 and calls == [0]
    cv4 = SimpleNamespace(utils=SimpleNamespace(), getLogLevel=lambda: 4, setLogLevel=calls.append)
    get, set_, silent = rs._cv_log_level(cv4)  # 4.11: no cv2.utils.logging
    assert get() == 4 and silent == 0
    assert rs._cv_log_level(SimpleNamespace(utils=SimpleNamespace())) is None
    assert rs._cv_log_level(SimpleNamespace()) is None


def test_imread_uses_the_opencv_4_api_when_utils_has_no_logging(tmp_path, monkeypatch):
    """The crash of issue 'cv2.utils has no attribute logging' (OpenCV 4.11): emulated here on
    any OpenCV by hiding cv2.utils.logging and giving the 4.x functions."""
    ir, _ = _pngs(tmp_path)
    if hasattr(cv2, "utils") and hasattr(cv2.utils, "logging"):
        monkeypatch.delattr(cv2.utils, "logging")
    levels = [3]
    monkeypatch.setattr(cv2, "getLogLevel", lambda: levels[-1], raising=False)
    monkeypatch.setattr(cv2, "setLogLevel", levels.append, raising=False)
    assert np.array_equal(rs._imread(tmp_path / "ir.png", "--left"), ir)
    assert levels == [3, 0, 3]  # silenced while reading, then restored
    monkeypatch.delattr(cv2, "getLogLevel")
    monkeypatch.delattr(cv2, "setLogLevel")
    assert np.array_equal(
        rs._imread(tmp_path / "ir.png", "--left"), ir
    )  # no API at all: still reads
