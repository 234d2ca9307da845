"""The render path imports pyoidn without dragging PyTorch into the worker (RSS)."""

import subprocess
import sys

import pytest

pytest.importorskip("pyoidn")


def test_pyoidn_import_leaves_torch_out_and_importable():
    code = (
        "import sys\n"
        "from hiss_gen.render.denoise import _import_pyoidn, check_denoiser\n"
        "check_denoiser('oidn')\n"
        "_import_pyoidn()\n"
        "assert 'torch' not in sys.modules, 'torch imported by the denoiser'\n"
        "import importlib.util\n"
        "assert importlib.util.find_spec('torch') is None or __import__('torch')\n"
        "print('ok')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
