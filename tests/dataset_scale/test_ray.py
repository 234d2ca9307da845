"""The Ray executor on a local Ray instance: same dataset bytes as the local executor, failures
retried and recorded the same way."""

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import dscale_jobs  # noqa: E402
from conftest import build  # noqa: E402
from test_run import tree  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.ray]


def test_ray_dataset_equals_local(tmp_path):
    pytest.importorskip("ray")
    marks = tmp_path / "marks"
    marks.mkdir()
    extra = {"marks": str(marks), "bad": {"2": "raise", "4": "flaky_exit"}}
    a = build(
        tmp_path / "ray",
        n=6,
        layout="both",
        executor="ray",
        workers=2,
        retries=1,
        job=dscale_jobs.misbehaving_job,
        job_extra=extra,
    )
    assert [f["index"] for f in a.failed_scenes] == [2]
    for p in marks.iterdir():
        p.unlink()
    b = build(
        tmp_path / "local",
        n=6,
        layout="both",
        executor="local",
        workers=2,
        retries=1,
        job=dscale_jobs.misbehaving_job,
        job_extra=extra,
    )
    assert [f["index"] for f in b.failed_scenes] == [2]
    assert tree(tmp_path / "ray") == tree(tmp_path / "local")
