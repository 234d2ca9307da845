"""A failed scene keeps its traceback: the manifest record names ``logs/failures/{scene}.txt``
(every attempt's whole traceback), the run's summary prints that path and says when every
attempt failed the same way (a bug: ``--retry-failed`` cannot help)."""

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import dscale_jobs  # noqa: E402


def _run(out, bad, executor="inline", retries=2):
    from hiss_gen.run.dataset_run import RunOptions, run_dataset

    marks = out.parent / f"marks_{out.name}"
    marks.mkdir(exist_ok=True)
    jobs = dscale_jobs.make_jobs(4, 1, marks=str(marks), bad=bad)
    for j in jobs:
        j["scene_id"] = f"synth_{j['index']:06d}"
    lines: list[str] = []
    opts = RunOptions(layout="hiss", workers=1, executor=executor, retries=retries, progress=False)
    s = run_dataset(
        out,
        jobs,
        dscale_jobs.misbehaving_job,
        config={"synthetic": True},
        config_hash="cfg1",
        base_seed=0,
        opts=opts,
        log=lines.append,
    )
    return s, json.loads((out / "manifest.json").read_text()), "\n".join(lines)


def test_failure_traceback_file(tmp_path):
    out = tmp_path / "ds"
    s, m, printed = _run(out, {"1": "raise", "2": "flaky_raise"})
    assert s.failed == 1 and s.rendered == 3
    rec = m["scenes"][1]
    assert rec["status"] == "failed" and rec["attempts"] == 3 and rec["error_repeated"] is True
    assert rec["error"] == "ValueError: synthetic failure of scene 1"
    assert rec["error_log"] == "logs/failures/synth_000001.txt"
    # the whole traceback, the job's own frames included (not only the innermost two)
    assert (
        "Traceback (most recent call last)" in rec["error_detail"]
        and "misbehaving_job" in rec["error_detail"]
    )
    text = (out / rec["error_log"]).read_text()
    assert "seed" in text and "the same error every time" in text
    assert text.count("--- attempt") == 3 and text.count("(the same error as attempt 1)") == 2
    assert "misbehaving_job" in text and 'raise ValueError(f"synthetic failure' in text
    # the summary names the file and does not promise that a retry helps
    assert str(out / rec["error_log"]) in printed
    assert (
        "the same error on every attempt" in printed
        and "--retry-failed will not get past" in printed
    )
    assert "re-run the same command with --retry-failed" not in printed
    # a scene that failed once and then rendered has no failure record
    assert m["scenes"][2]["status"] == "done" and "error_log" not in m["scenes"][2]


def test_dead_worker_failure_file_and_retry_hint(tmp_path):
    out = tmp_path / "ds"
    s, m, printed = _run(out, {"3": "exit"}, executor="local", retries=1)
    rec = m["scenes"][3]
    assert s.failed == 1 and rec["error_log"] == "logs/failures/synth_000003.txt"
    text = (out / rec["error_log"]).read_text()
    assert "worker process died (exit code 7" in text and text.count("--- attempt") == 2
    assert str(out / rec["error_log"]) in printed
