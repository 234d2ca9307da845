"""Run independent jobs on local worker processes or a Ray cluster, with bounded retries.

``execute(jobs, fn, workers=K, executor="local" | "ray" | "inline")`` calls ``fn(job)`` once per
job and returns one :class:`JobResult` per job, in the order of ``jobs`` (never the order they
finished), so callers that write shared outputs (the manifest) in that order get the same bytes
for any K, executor or timing. ``fn`` must be a module-level function (it is pickled by
reference) whose outputs depend only on its job.

Local executor: K long-lived worker processes (``spawn`` start method: renderers start threads,
which do not survive ``fork``), one job at a time each, talking to the parent over their own
pipe. A worker that dies mid-job (segfault, ``os._exit``, OOM killer, ``kill -9``) is seen through
its process sentinel, replaced, and its job retried; a job that raises is retried too; after
``retries`` extra attempts the job is reported failed with its last error. Workers exit by
themselves when the parent dies (a watchdog thread polls the parent pid), so a killed run
leaves no orphans writing into the output.

Ray executor (``ray`` is imported only here, only when asked for): the same jobs as Ray tasks,
``ray.init(address=ray_address)`` (None: a local instance with K CPUs); retries are ours, not
Ray's, so the error of every attempt is known. Outputs must go to a file system all nodes share.
"""

from __future__ import annotations

import os
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from hiss_gen.errors import HissError, unknown_name
from hiss_gen.io import quiet_closed_pipes

EXECUTORS = ("local", "ray", "inline")


@dataclass
class JobResult:
    """Outcome of one job: ``value`` (what ``fn`` returned) when ``ok``, else ``error`` (the last
    attempt's, with its traceback); ``attempts`` tried; ``worker`` pid / RSS / seconds of the
    successful (or last) attempt; ``errors`` of every failed attempt."""

    position: int
    ok: bool
    value: Any = None
    error: str | None = None
    attempts: int = 0
    worker: dict = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)


def rss_mb() -> float:
    """Resident set size of this process in MiB (Linux /proc; else peak RSS)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _format_exc(e: BaseException) -> str:
    """``Type: message`` (the first line: the manifest's ``error``), then the whole traceback,
    chained exceptions included (the run's failure file keeps it; the innermost frames alone
    were Mitsuba's, not the job's own)."""
    tb = "".join(traceback.format_exception(type(e), e, e.__traceback__)).rstrip()
    return f"{type(e).__name__}: {e}\n{tb}"


def peak_rss_mb() -> float:
    """The largest resident set size this process has had, in MiB (``ru_maxrss``)."""
    import resource

    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024 if sys.platform != "darwin" else kb / 2**20


def trim_heap() -> None:
    """Collect garbage and give freed heap pages back to the system (glibc ``malloc_trim``;
    elsewhere only the collection). Why: a worker renders scene after scene, and without it
    the memory of the last scene's meshes and images stayed resident until reused."""
    import ctypes
    import gc

    gc.collect()
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6").malloc_trim(0)
        except (OSError, AttributeError):  # not glibc (musl): nothing to trim
            pass


def _call(fn, job) -> tuple[bool, Any, dict]:
    t0 = time.perf_counter()
    try:
        value, ok = fn(job), True
    except Exception as e:  # noqa: BLE001 - the job's failure is data, reported to the parent
        value, ok = _format_exc(e), False
    seconds = round(time.perf_counter() - t0, 3)
    peak = round(peak_rss_mb(), 1)  # the worker's peak so far, this job included
    trim_heap()
    info = {
        "pid": os.getpid(),
        "rss_mb": round(rss_mb(), 1),
        "rss_peak_mb": peak,
        "seconds": seconds,
    }
    return ok, value, info


# -- local worker processes -------------------------------------------------------------------
def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent_pid:
            os._exit(3)  # the parent is gone (killed): stop writing into its output


def _worker_main(conn, fn, parent_pid: int, init) -> None:
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    quiet_closed_pipes()  # a worker's warnings to a closed terminal do not fail its scene
    if init is not None:
        init()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        pos, job = msg
        ok, value, info = _call(fn, job)
        try:
            conn.send((pos, ok, value, info))
        except (BrokenPipeError, OSError):
            return
        except Exception as e:  # unpicklable result: report it as the job's error
            conn.send(
                (pos, False, f"job result cannot be sent to the parent: {_format_exc(e)}", info)
            )


class _Worker:
    def __init__(self, ctx, fn, init):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(
            target=_worker_main, args=(child, fn, os.getpid(), init), daemon=True
        )
        self.proc.start()
        child.close()
        self.pos: int | None = None
        self.started = 0.0
        self.timed_out = False
        self.done = 0  # jobs finished by this process (recycled after max_jobs_per_worker)

    def send(self, pos: int, job) -> None:
        self.pos, self.started = pos, time.monotonic()
        self.conn.send((pos, job))

    def stop(self, kill: bool = False) -> None:
        try:
            if kill:
                self.proc.kill()
            else:
                self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.proc.join(timeout=None if not kill else 5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def _run_local(
    jobs, fn, workers, retries, on_result, timeout_s, start_method, init, max_jobs_per_worker=None
) -> list[JobResult]:
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context(start_method)
    results: list[JobResult | None] = [None] * len(jobs)
    attempts = [0] * len(jobs)
    errors: list[list[str]] = [[] for _ in jobs]
    todo = deque(range(len(jobs)))
    pool = [_Worker(ctx, fn, init) for _ in range(min(workers, len(jobs)))]
    finished = 0

    def finish(pos, ok, value, info):
        nonlocal finished
        attempts[pos] += 1
        if ok:
            res = JobResult(pos, True, value, None, attempts[pos], info, errors[pos])
        else:
            errors[pos].append(value)
            if attempts[pos] <= retries:
                todo.appendleft(pos)  # retry soon, on whichever worker is free
                return
            res = JobResult(pos, False, None, value, attempts[pos], info, errors[pos])
        results[pos] = res
        finished += 1
        if on_result is not None:
            on_result(res)

    try:
        while finished < len(jobs):
            for w in pool:
                if w.pos is None and todo:
                    pos = todo.popleft()
                    try:
                        w.send(pos, jobs[pos])
                    except (BrokenPipeError, OSError):
                        w.pos = pos  # seen as dead below
            busy = [w for w in pool if w.pos is not None]
            ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=0.5)
            dead = []
            for w in busy:
                if w.conn in ready:
                    try:
                        pos, ok, value, info = w.conn.recv()
                    except (EOFError, OSError):
                        dead.append(w)
                        continue
                    w.pos = None
                    w.done += 1
                    if (
                        max_jobs_per_worker
                        and w.done >= max_jobs_per_worker
                        and finished + 1 < len(jobs)
                    ):
                        w.stop()  # a fresh process: memory held by caches and allocators is returned
                        pool[pool.index(w)] = _Worker(ctx, fn, init)
                    finish(pos, ok, value, info)
                elif w.proc.sentinel in ready or not w.proc.is_alive():
                    dead.append(w)
                elif timeout_s is not None and time.monotonic() - w.started > timeout_s:
                    w.proc.kill()
                    w.proc.join()
                    w.timed_out = True
                    dead.append(w)
            for w in dead:
                pos = w.pos
                w.proc.join(timeout=5)
                code = w.proc.exitcode
                why = (
                    f"timed out after {timeout_s} s (worker killed)"
                    if w.timed_out
                    else f"worker process died (exit code {code}{_signal_name(code)}) while running the job"
                )
                info = {
                    "pid": w.proc.pid,
                    "rss_mb": None,
                    "seconds": round(time.monotonic() - w.started, 3),
                }
                w.conn.close()
                pool[pool.index(w)] = _Worker(ctx, fn, init)
                finish(pos, False, why, info)
    except BaseException:
        for w in pool:
            w.stop(kill=True)
        raise
    for w in pool:
        w.stop()
    return results  # type: ignore[return-value]


def _signal_name(code) -> str:
    if code is None or code >= 0:
        return ""
    import signal

    try:
        return f", {signal.Signals(-code).name}"
    except ValueError:
        return ""


# -- in-process (debugging; no crash isolation) -----------------------------------------------
def _run_inline(jobs, fn, retries, on_result) -> list[JobResult]:
    out = []
    for pos, job in enumerate(jobs):
        errs = []
        for attempt in range(1, retries + 2):
            ok, value, info = _call(fn, job)
            if ok:
                res = JobResult(pos, True, value, None, attempt, info, errs)
                break
            errs.append(value)
        else:
            res = JobResult(pos, False, None, errs[-1], retries + 1, info, errs)
        out.append(res)
        if on_result is not None:
            on_result(res)
    return out


# -- Ray --------------------------------------------------------------------------------------
def _ray_entry(fn, job):
    return _call(fn, job)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise HissError(
            "--executor ray needs the optional Ray extra: pip install 'hiss-gen[ray]' "
            "(or pip install 'ray>=2.9')"
        ) from None
    return ray


def _run_ray(jobs, fn, workers, retries, on_result, ray_address) -> list[JobResult]:
    ray = _import_ray()
    started_here = False
    if not ray.is_initialized():
        kw = {"ignore_reinit_error": True, "include_dashboard": False, "log_to_driver": False}
        if ray_address is None:
            kw["num_cpus"] = workers
        # workers import hiss_gen by name: make the driver's import path theirs
        kw["runtime_env"] = {"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}}
        try:
            ray.init(address=ray_address, **kw)
        except Exception as e:  # connection refused, bad address
            raise HissError(f"--ray-address {ray_address}: cannot connect to Ray: {e}") from None
        started_here = True
    remote = ray.remote(num_cpus=1, max_retries=0)(_ray_entry)
    results: list[JobResult | None] = [None] * len(jobs)
    attempts = [0] * len(jobs)
    errors: list[list[str]] = [[] for _ in jobs]
    todo = deque(range(len(jobs)))
    inflight: dict = {}
    limit = max(1, workers) * 2
    try:
        while todo or inflight:
            while todo and len(inflight) < limit:
                pos = todo.popleft()
                inflight[remote.remote(fn, jobs[pos])] = (pos, time.monotonic())
            done, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
            for ref in done:
                pos, t0 = inflight.pop(ref)
                attempts[pos] += 1
                try:
                    ok, value, info = ray.get(ref)
                except Exception as e:  # worker died, node lost, task cancelled
                    ok, value = (
                        False,
                        f"ray task failed: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}",
                    )
                    info = {"pid": None, "rss_mb": None, "seconds": round(time.monotonic() - t0, 3)}
                if not ok:
                    errors[pos].append(value)
                    if attempts[pos] <= retries:
                        todo.appendleft(pos)
                        continue
                res = JobResult(
                    pos,
                    ok,
                    value if ok else None,
                    None if ok else value,
                    attempts[pos],
                    info,
                    errors[pos],
                )
                results[pos] = res
                if on_result is not None:
                    on_result(res)
    finally:
        if started_here:
            ray.shutdown()
    return results  # type: ignore[return-value]


def execute(
    jobs: Sequence,
    fn: Callable,
    *,
    workers: int = 1,
    executor: str = "local",
    ray_address: str | None = None,
    retries: int = 2,
    on_result: Callable[[JobResult], None] | None = None,
    timeout_s: float | None = None,
    start_method: str = "spawn",
    init: Callable[[], None] | None = None,
    max_jobs_per_worker: int | None = None,
) -> list[JobResult]:
    """Run ``fn(job)`` for every job; see the module docstring.

    ``workers``: local processes (or Ray CPUs of a local instance); ``retries``: extra attempts
    after a failure (so at most ``retries + 1`` runs per job); ``on_result``: called in this
    process as each job ends for good (completion order); ``timeout_s``: per attempt, local
    executor only (the worker is killed); ``init``: called once in each local worker;
    ``max_jobs_per_worker``: replace a local worker process after this many jobs (bounds the
    memory of long runs whatever the job code caches; None: never)."""
    if executor not in EXECUTORS:
        raise unknown_name("executor", executor, EXECUTORS, "--executor")
    if workers < 1:
        raise HissError(f"--workers must be >= 1, got {workers}")
    if retries < 0:
        raise HissError(f"--retries must be >= 0, got {retries}")
    jobs = list(jobs)
    if not jobs:
        return []
    if executor == "inline":
        return _run_inline(jobs, fn, retries, on_result)
    if executor == "ray":
        return _run_ray(jobs, fn, workers, retries, on_result, ray_address)
    return _run_local(
        jobs, fn, workers, retries, on_result, timeout_s, start_method, init, max_jobs_per_worker
    )
