"""Executors: results in job order, bounded retries of jobs that raise or whose worker dies,
failures recorded while the other jobs complete."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dscale_jobs  # noqa: E402

from hiss_gen.errors import HissError  # noqa: E402
from hiss_gen.run.executor import execute  # noqa: E402


@pytest.mark.parametrize("executor,workers", [("inline", 1), ("local", 1), ("local", 2)])
def test_results_in_job_order(executor, workers):
    seen = []
    res = execute(
        list(range(7)),
        dscale_jobs.square,
        workers=workers,
        executor=executor,
        on_result=seen.append,
    )
    assert [r.value for r in res] == [i * i for i in range(7)]
    assert all(r.ok and r.attempts == 1 for r in res)
    assert sorted(r.position for r in seen) == list(range(7))
    if executor == "local":
        assert all(r.worker["pid"] and r.worker["rss_mb"] > 0 for r in res)
        # the peak (ru_maxrss) is taken before the heap is trimmed: never below the RSS after it
        assert all(r.worker["rss_peak_mb"] >= 0.95 * r.worker["rss_mb"] for r in res)


def test_raise_and_dead_worker_are_retried_then_failed(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    bad = {"1": "raise", "2": "exit", "3": "flaky_raise", "4": "flaky_exit"}
    jobs = dscale_jobs.make_jobs(6, views=1, marks=str(marks), bad=bad, out=str(tmp_path / "out"))
    res = execute(jobs, dscale_jobs.misbehaving_job, workers=2, retries=2)
    by = {r.position: r for r in res}
    assert [by[i].ok for i in range(6)] == [True, False, False, True, True, True]
    # a job that always raises: 3 attempts, the error names the exception
    assert by[1].attempts == 3 and "ValueError: synthetic failure of scene 1" in by[1].error
    assert len(by[1].errors) == 3
    # a worker that dies: detected, replaced, the job retried, then failed with the exit code
    assert by[2].attempts == 3 and "worker process died (exit code 7" in by[2].error
    # failing once then succeeding: retried on a fresh attempt
    assert by[3].attempts == 2 and by[4].attempts == 2 and "exit code 9" in by[4].errors[0]
    assert (marks / "attempt_2").read_text() == "3"
    # the healthy jobs produced their scene records
    assert by[0].value["scene_id"] == "synthetic_000000" and len(by[0].value["frames"]) == 1


def test_retries_zero_fails_at_once(tmp_path):
    marks = tmp_path / "m"
    marks.mkdir()
    jobs = dscale_jobs.make_jobs(
        2, views=1, marks=str(marks), bad={"0": "flaky_raise"}, out=str(tmp_path / "o")
    )
    res = execute(jobs, dscale_jobs.misbehaving_job, workers=1, retries=0, executor="inline")
    assert not res[0].ok and res[0].attempts == 1 and res[1].ok


def test_job_timeout_kills_worker(tmp_path):
    jobs = dscale_jobs.make_jobs(1, views=1, out=str(tmp_path / "o"), delay_s=30)
    res = execute(jobs, dscale_jobs.slow_job, workers=1, retries=0, timeout_s=1.0)
    assert not res[0].ok and "timed out after 1.0 s" in res[0].error


def test_bad_arguments():
    with pytest.raises(HissError, match="did you mean 'local'"):
        execute([1], dscale_jobs.square, executor="locl")
    with pytest.raises(HissError, match="--workers"):
        execute([1], dscale_jobs.square, workers=0)


def test_workers_recycled_after_max_jobs():
    res = execute(list(range(7)), dscale_jobs.square, workers=2, max_jobs_per_worker=2)
    assert [r.value for r in res] == [i * i for i in range(7)]
    pids = [r.worker["pid"] for r in res]
    assert len(set(pids)) >= 4  # 7 jobs, at most 2 per process
    assert all(pids.count(p) <= 2 for p in set(pids))
