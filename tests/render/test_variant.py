"""libLLVM discovery and variant choice, on fake library paths (no Mitsuba import needed)."""

import pytest

from hiss_gen.errors import HissError
from hiss_gen.render.mitsuba import variant as v


@pytest.mark.parametrize(
    "name,version",
    [
        ("libLLVM-19.so", 19),
        ("libLLVM.so.19.1", 19),
        ("libLLVM-14.0.6.so.1", 14),
        ("libLLVM-17git.so", 17),
        ("libLLVM.18.dylib", 18),
        ("libLLVM.so", None),
        ("libfoo.so", None),
    ],
)
def test_llvm_version_from_name(tmp_path, name, version):
    p = tmp_path / name
    p.write_bytes(b"")
    assert v.llvm_version(str(p)) == version


def test_llvm_version_from_folder_and_symlink(tmp_path):
    d = tmp_path / "llvm-18" / "lib"
    d.mkdir(parents=True)
    (d / "libLLVM.so").write_bytes(b"")
    assert v.llvm_version(str(d / "libLLVM.so")) == 18
    real = tmp_path / "libLLVM.so.16.0"
    real.write_bytes(b"")
    (tmp_path / "libLLVM-x.so").symlink_to(real)
    assert v.llvm_version(str(tmp_path / "libLLVM-x.so")) == 16


def _libs(tmp_path, *names):
    out = []
    for n in names:
        p = tmp_path / n
        p.write_bytes(b"")
        out.append(str(p))
    return out


def test_find_prefers_newest_supported(tmp_path):
    libs = _libs(tmp_path, "libLLVM-14.so", "libLLVM-15.so", "libLLVM-17.so", "libLLVM.so.19.1")
    path, notes = v.find_libllvm(env={}, candidates=libs)
    assert path.endswith("libLLVM.so.19.1") and notes == []


def test_find_rejects_old_only(tmp_path):
    libs = _libs(tmp_path, "libLLVM-14.so", "libLLVM-15.so.1")
    path, notes = v.find_libllvm(env={}, candidates=libs)
    assert path is None and "14, 15" in notes[0]
    path, notes = v.find_libllvm(env={}, candidates=[])
    assert path is None and "no libLLVM" in notes[0]


def test_env_var_wins_unless_too_old_or_missing(tmp_path):
    libs = _libs(tmp_path, "libLLVM-19.so", "libLLVM-14.so", "custom_llvm.so")
    path, _ = v.find_libllvm(env={v.ENV_VAR: libs[2]}, candidates=libs[:2])
    assert path == libs[2]  # unknown version: trust the user's choice
    path, notes = v.find_libllvm(env={v.ENV_VAR: libs[1]}, candidates=libs[:1])
    assert path == libs[0] and "LLVM 14" in notes[0]  # too old: searched instead, and said why
    path, notes = v.find_libllvm(env={v.ENV_VAR: str(tmp_path / "nope.so")}, candidates=libs[:1])
    assert path == libs[0] and "does not exist" in notes[0]


def test_select_variant(tmp_path):
    good = _libs(tmp_path, "libLLVM-19.so")
    old = _libs(tmp_path, "libLLVM-14.so")
    assert v.select_variant(None, env={}, candidates=good) == ("llvm_ad_rgb", good[0], None)
    variant, path, msg = v.select_variant(None, env={}, candidates=old)
    assert variant == "scalar_rgb" and path is None
    assert "scalar_rgb" in msg and "libllvm19" in msg and v.ENV_VAR in msg
    with pytest.raises(HissError, match="libLLVM >= 16"):
        v.select_variant("llvm_ad_rgb", env={}, candidates=old)
    assert v.select_variant("scalar_rgb", env={}, candidates=[])[0] == "scalar_rgb"


def test_candidate_paths_globs(tmp_path):
    _libs(tmp_path, "libLLVM-19.so", "libLLVM-19.so.txt2")
    found = v.candidate_paths(
        globs=(str(tmp_path / "libLLVM*.so*"), "{conda}/lib/libLLVM*.so*"), env={}
    )
    assert [p.split("/")[-1] for p in found] == ["libLLVM-19.so", "libLLVM-19.so.txt2"]


# -- the --variant choice (auto | cuda | llvm | scalar) ---------------------------------------
def test_auto_prefers_cuda_then_llvm_then_scalar():
    assert v.variant_for("auto", cuda=True) == v.CUDA_VARIANT
    assert (
        v.variant_for("auto", cuda=False) is None
    )  # select_variant: llvm when libLLVM >= 16, else scalar
    assert v.variant_for("scalar", cuda=True) == v.FALLBACK_VARIANT
    assert v.variant_for("cuda", cuda=True) == v.CUDA_VARIANT


def test_auto_picks_llvm_on_a_machine_without_cuda(tmp_path):
    import ctypes.util

    if ctypes.util.find_library("cuda") is not None:
        pytest.skip("this machine has an NVIDIA driver")
    assert v.cuda_available() is False
    assert v.variant_for("auto") is None
    libs = _libs(tmp_path, "libLLVM.so.19.1")
    assert v.select_variant(None, env={}, candidates=libs)[0] == v.FAST_VARIANT


def test_forced_cuda_without_a_device_names_the_option():
    from hiss_gen.errors import ConfigError

    with pytest.raises(ConfigError, match="--variant cuda: Dr.Jit finds no CUDA device"):
        v.variant_for("cuda", cuda=False)
    with pytest.raises(ConfigError, match="allowed"):
        v.variant_for("optix")


def test_render_variant_cuda_without_cuda_exits_2_before_writing(tmp_path):
    import ctypes.util
    import subprocess
    import sys

    if ctypes.util.find_library("cuda") is not None:
        pytest.skip("this machine has an NVIDIA driver")
    out = tmp_path / "o"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "hiss_gen.cli.main",
            "render",
            "--scenes",
            "1",
            "--variant",
            "cuda",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--variant cuda" in lines[0] and "Traceback" not in r.stderr, (
        r.stderr
    )
    assert not out.exists()
