"""IR shot + read noise and 8-bit conversion."""

import numpy as np
import pytest

from hiss_gen.sensor import add_ir_noise, to_uint8


def test_deterministic_with_seed():
    ir = np.random.default_rng(0).uniform(0, 1, (36, 64)).astype(np.float32)
    a = add_ir_noise(ir, np.random.default_rng(5))
    b = add_ir_noise(ir, np.random.default_rng(5))
    c = add_ir_noise(ir, np.random.default_rng(6))
    assert a.dtype == np.float32 and a.shape == ir.shape
    assert a.tobytes() == b.tobytes() and a.tobytes() != c.tobytes()


@pytest.mark.parametrize("signal", [0.05, 0.25, 0.8])
def test_variance_matches_photon_transfer(signal):
    full, read, gain = 4000.0, 4.0, 1.0
    out = add_ir_noise(
        np.full((300, 300), signal, np.float32),
        np.random.default_rng(1),
        full_scale_e=full,
        read_noise_e=read,
        gain=gain,
    )
    expected = signal * gain / full + (read * gain / full) ** 2
    assert out.mean() == pytest.approx(signal, rel=2e-3)
    assert out.var() == pytest.approx(expected, rel=0.03)


def test_shot_noise_grows_with_signal_and_gain():
    rng = np.random.default_rng(2)
    v = [add_ir_noise(np.full((200, 200), s), rng, read_noise_e=0).var() for s in (0.1, 0.4)]
    assert v[1] / v[0] == pytest.approx(4.0, rel=0.06)  # Poisson: variance proportional to signal
    hi_gain = add_ir_noise(np.full((200, 200), 0.4), rng, read_noise_e=0, gain=4.0).var()
    assert hi_gain / v[1] == pytest.approx(4.0, rel=0.06)
    dark = add_ir_noise(np.zeros((200, 200)), rng, read_noise_e=8.0, full_scale_e=4000.0)
    assert dark.std() == pytest.approx(8.0 / 4000.0, rel=0.03)  # read noise alone


def test_to_uint8():
    x = np.array([-0.1, 0.0, 0.5, 1.0, 1.7], np.float32)
    assert to_uint8(x).tolist() == [0, 0, 128, 255, 255]
    assert to_uint8(x, exposure=0.5).tolist() == [0, 0, 64, 128, 217]
    assert to_uint8(np.array([0.25]), gamma=2.0).tolist() == [128]
    assert to_uint8(x).dtype == np.uint8


def test_bad_parameters():
    with pytest.raises(ValueError):
        add_ir_noise(np.zeros(4), np.random.default_rng(0), full_scale_e=0)
