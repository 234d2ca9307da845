"""Fixtures of the dataset-at-scale tests: a small synthetic dataset (both layouts) rendered
once per session with the inline executor, copied per test that corrupts it."""

import shutil
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # spawned workers inherit sys.path, so they can import dscale_jobs
    sys.path.insert(0, str(HERE))


def build(out, n=6, views=2, layout="both", workers=1, executor="inline", job=None, **kw):
    import dscale_jobs

    from hiss_gen.run.dataset_run import RunOptions, run_dataset

    jobs = dscale_jobs.make_jobs(n, views, **kw.pop("job_extra", {}))
    opts = RunOptions(
        layout=layout,
        workers=workers,
        executor=executor,
        progress=False,
        max_shard_samples=kw.pop("max_shard_samples", 4),
        **kw,
    )
    return run_dataset(
        out,
        jobs,
        job or dscale_jobs.synthetic_scene_job,
        config={"synthetic": True, "views": views},
        config_hash="cfg1",
        base_seed=0,
        opts=opts,
        log=lambda s: None,
    )


@pytest.fixture(scope="session")
def base_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("base") / "ds"
    build(out)
    return out


@pytest.fixture
def dataset_copy(base_dataset, tmp_path):
    dst = tmp_path / "ds"
    shutil.copytree(base_dataset, dst)
    return dst
