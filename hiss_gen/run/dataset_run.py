"""A dataset run: scene jobs -> executor -> manifest -> shards, resumable at any point.

Reading order of :func:`run_dataset`:

1. prepare ``out``: writable (clear error otherwise), locked against a second concurrent run,
   interrupted shard commits rolled forward/back, temp files of killed writes removed;
2. load ``manifest.json`` (refusing one made with other frame-affecting options) and keep the
   scenes it records as done whose files are all there; failed scenes are kept as failed unless
   ``retry_failed``;
3. run the other scenes with :func:`hiss_gen.run.executor.execute` (K local processes or Ray);
   each job writes only its own scene's files (folder layout; frames already complete are kept)
   and returns its scene record; the parent alone writes the manifest (atomically, in scene-
   index order, at most every few seconds and at the end), so nothing depends on K or timing;
4. layout ``shards`` / ``both``: pack every done scene into shards (two-phase commit, from the
   folder layout or the previous shards), then drop the staged folders of layout ``shards``;
5. write the manifest, a run log ``logs/render-*.json`` (timings, workers, RSS: everything that
   may differ between runs stays out of the manifest), print the summary. The log's ``jobs``
   hold one entry per job: ``index``, ``ok``, ``attempts``, ``errors``, the worker's ``pid``,
   ``seconds``, ``rss_mb`` (its resident memory after the job, after freeing the heap, MiB),
   ``rss_peak_mb`` (its largest resident memory so far, ``ru_maxrss``, MiB) and the record's
   ``_`` keys without the underscore (``timings``: seconds per stage; ``frames_rendered``).
   A failed scene's record keeps its error and traceback (``error``, ``error_detail``) and names
   ``logs/failures/{scene_id}.txt`` (``error_log``: every attempt's whole traceback), which the
   summary prints too.

A job function has the contract of :func:`hiss_gen.run.synthetic_job.synthetic_scene_job`:
``fn(job: dict) -> scene record`` where job holds ``index``, ``seed``, ``split``, ``recipe``,
``frame_seeds`` and ``out`` (the folder root to write into), plus whatever the function needs.
Keys of the record starting with ``_`` (``_timings``) go to the run log, not the manifest.
"""

from __future__ import annotations

import fcntl
import functools
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BeforeValidator, ConfigDict, Field, model_validator
from pydantic.dataclasses import dataclass as pydantic_dataclass

from hiss_gen.dataset import manifest as mf, shards as sh
from hiss_gen.errors import HissError, unknown_name
from hiss_gen.io import atomic_write_text, output_folder, parse_size
from hiss_gen.dataset.shards import recover_shards
from hiss_gen.run.executor import execute

LAYOUTS = ("hiss", "shards", "both")
STAGING = ".staging"
LOCK = ".hiss-gen.lock"
WORKERS_LOCK = ".hiss-gen.workers.lock"
_HELD: list[int] = []


def _size(v):
    return parse_size(v) if isinstance(v, str) else v


def _zero_is_never(v):
    return None if v in (0, "0") else v


#: memory (MiB) one local render worker is given by ``--workers auto``: the largest worker RSS
#: measured at 640x360 was 813-896 MiB (4 scenes x 3 views), 1.16 GiB at 1280x720
WORKER_MEMORY_MB = 1200


def usable_cores() -> int:
    """CPUs this process may run on (its affinity mask, else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def auto_workers() -> int:
    """``--workers auto``: one render process per usable core, fewer when the available memory
    holds fewer workers of ``WORKER_MEMORY_MB``. Why processes, not threads: tracing the
    integrator, post-processing, SGBM, writing and compose/physics are single-threaded, so one
    process leaves cores idle (processes against threads, measured: bench/RESULTS.md, issue 12)."""
    n = usable_cores()
    avail_mb = available_memory_mb()
    if avail_mb is not None:
        n = min(n, int(avail_mb // WORKER_MEMORY_MB))
    return max(1, n)


def available_memory_mb() -> float | None:
    """Memory a new process can have without swapping (Linux ``MemAvailable``: free memory plus
    reclaimable caches), else the free pages; None where neither is known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (ValueError, OSError, AttributeError):
        return None


def _workers(v):
    return auto_workers() if v is None or v == "auto" else v


def _run_opt(
    default,
    description: str,
    flag: str | None = None,
    hidden: bool = False,
    shown: str | None = None,
    allowed: str | None = None,
    **kw,
):
    cli = {"group": "dataset run"}
    if shown:
        cli["default"] = shown
    if allowed:
        cli["allowed"] = allowed
    if flag:
        cli["flag"] = flag
    if hidden:
        cli["hidden"] = True
    return Field(default, description=description, json_schema_extra={"cli": cli}, **kw)


@pydantic_dataclass(config=ConfigDict(allow_inf_nan=False))
class RunOptions:
    """How to run (none of these change a frame, so none enter the config hash). The
    ``hiss-gen render`` run options are generated from these fields
    (:mod:`hiss_gen.options`)."""

    layout: Literal["hiss", "shards", "both"] = _run_opt(
        "hiss", "hiss: D3RoMa folders; shards: WebDataset shards only; both"
    )
    workers: Annotated[int, BeforeValidator(_workers)] = _run_opt(
        "auto",
        "worker processes (or CPUs of a local Ray instance); auto: one per core, as many as "
        f"the available memory holds at {WORKER_MEMORY_MB} MiB each",
        shown="auto",
        allowed="auto or an integer 1-1024",
        ge=1,
        le=1024,
        validate_default=True,
    )
    executor: Literal["local", "ray", "inline"] = _run_opt(
        "local",
        "local processes | ray (a Ray cluster, optional extra) | inline (this process, "
        "no crash isolation; debugging)",
    )
    ray_address: str | None = _run_opt(None, "Ray cluster address (default: start a local Ray)")
    retries: int = _run_opt(
        2, "extra attempts of a scene whose job raised or whose worker died", ge=0, le=100
    )
    retry_failed: bool = _run_opt(False, "re-run scenes a previous run recorded as failed")
    max_shard_samples: int = _run_opt(
        1000, "max samples per shard", flag="--shard-samples", ge=1, le=10_000_000
    )
    max_shard_bytes: Annotated[int, BeforeValidator(_size)] = _run_opt(
        1 << 30,
        "max bytes per shard: a number with an optional unit k, M, G, T, e.g. 500M",
        flag="--shard-size",
        shown="1G",
        ge=1 << 20,
        le=1 << 40,
    )
    timeout_s: float | None = _run_opt(
        None,
        "seconds per scene attempt (local executor); default: no limit",
        flag="--scene-timeout",
        gt=0,
        le=7 * 86400,
    )
    max_scenes_per_worker: Annotated[int | None, BeforeValidator(_zero_is_never)] = _run_opt(
        20,
        "start a fresh worker process after this many scenes, bounding the memory renderer "
        "and asset caches take in long runs (0: never)",
        flag="--worker-max-scenes",
        ge=0,
        le=10_000_000,
    )
    progress: bool = _run_opt(True, "progress bars", hidden=True)
    save_every_s: float = _run_opt(
        5.0, "manifest write throttle while jobs complete (s)", hidden=True, ge=0
    )

    @model_validator(mode="after")
    def _ray(self):
        if self.executor != "ray" and self.ray_address:
            raise ValueError("--ray-address needs --executor ray")
        return self


@dataclass
class RunSummary:
    """What a run did. ``failed`` counts the scenes recorded as failed (this run or before and
    not retried); their records (index, seed, error, attempts) are in ``failed_scenes``."""

    scenes: int = 0
    rendered: int = 0
    skipped: int = 0
    failed: int = 0
    failed_scenes: list[dict] = field(default_factory=list)
    frames: int = 0
    frames_done: int = 0
    """frames rendered by this run (frames of a resumed scene that were complete are not)"""
    shards: int = 0
    wall_s: float = 0.0
    log: str | None = None

    @property
    def errors(self) -> list[str]:
        return [
            f"scene {f['index']} ({f.get('recipe')}, seed {f['seed']}): {f['error']}"
            for f in self.failed_scenes
        ]

    @property
    def exit_code(self) -> int:
        return 1 if self.failed else 0


# -- preparing the output folder (hiss_gen.io.prepare_out) ------------------------------------
class RunLock:
    """An exclusive ``flock`` on ``{out}/.hiss-gen.lock`` (released by the kernel even on kill -9).

    The lock file is removed when the run ends (also on an error): it is unlinked while still
    locked, and a run that locked a file which is no longer the one at that path retries, so two
    runs never both hold "the" lock. A killed run leaves the file; the next run takes it over."""

    def __init__(self, out: Path):
        self.path = out / LOCK
        self.fd = None

    def __enter__(self):
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise HissError(
                    f"{self.path}: cannot create the run lock ({e.strerror or e}); "
                    "is the output folder writable?"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                other = os.pread(fd, 64, 0).decode(errors="replace").strip()
                os.close(fd)
                raise HissError(
                    f"{self.path.parent}: another hiss-gen run is writing this folder "
                    f"(pid {other or '?'}); wait for it or choose another --out"
                ) from None
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the run before us removed it after we opened it: lock the new one
        self.fd = fd
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, str(os.getpid()).encode(), 0)
        return self

    def __exit__(self, *exc):
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)


def remove_workers_lock(out: Path) -> None:
    """Remove ``{out}/.hiss-gen.workers.lock`` when no worker process holds it any more (called
    by the run holding the :class:`RunLock`, after its workers have exited)."""
    path = out / WORKERS_LOCK
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.unlink(path)
    except OSError:
        pass  # still held by a worker (or gone): keep it
    finally:
        os.close(fd)


def hold_worker_lock(path: str) -> None:
    """Worker-process init: hold a shared lock on ``path`` for the worker's life, so a later run
    can wait until workers orphaned by a killed run have exited (they exit within a second)."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_SH)
    _HELD.append(fd)


def wait_for_orphans(out: Path, timeout_s: float = 120.0, log=print) -> None:
    """Block until no worker of an earlier (killed) run still holds the workers lock."""
    fd = os.open(out / WORKERS_LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        t0, told = time.monotonic(), False
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                # no orphan holds it: remove it now (this run's workers make it again), so a run
                # refused before any work leaves no lock behind
                try:
                    os.unlink(out / WORKERS_LOCK)
                except FileNotFoundError:
                    pass
                return
            except BlockingIOError:
                if time.monotonic() - t0 > timeout_s:
                    raise HissError(
                        f"{out}: worker processes of an earlier run are still running after "
                        f"{timeout_s:.0f} s; stop them (see `fuser {out / WORKERS_LOCK}`)"
                    ) from None
                if not told:
                    log("waiting for worker processes of an interrupted run to exit ...")
                    told = True
                time.sleep(0.2)
    finally:
        os.close(fd)  # releases the lock again


def clean_temp(out: Path) -> int:
    """Delete the temp halves of atomic writes a killed run left: names ending in ``.tmp``,
    ``.tmpXXXXXXXX`` (mkstemp's 8 characters) or either with one suffix (``x.tmpab12cd_3.png``,
    ``shard.tar.tmpab12cd_3``). Other files, a user's ``notes.tmp.d/`` included, stay. Returns count."""
    import re

    pattern = re.compile(r".*\.tmp([a-z0-9_]{8})?(\.[A-Za-z0-9]+)?")
    n = 0
    for p in out.rglob("*.tmp*"):
        if p.is_file() and pattern.fullmatch(p.name) and p.name not in (LOCK, WORKERS_LOCK):
            p.unlink()
            n += 1
    return n


# -- what is already done ---------------------------------------------------------------------
def _scene_complete(out: Path, rec: dict, layout: str, shard_keys: set) -> bool:
    frames = [f for f in rec.get("frames", []) if f.get("status", "done") == "done"]
    if not frames:
        return False
    for f in frames:
        if layout in ("hiss", "both"):
            if not f.get("files") or not all((out / rel).is_file() for rel in f["files"]):
                return False
        elif f.get("key") not in shard_keys:  # shards: packed, or staged and waiting to be packed
            staged = f.get("staged_files")
            if not staged or not all((out / rel).is_file() for rel in staged):
                return False
    return True


FAILURES = "logs/failures"


def _failure_file(out: Path, job: dict, res) -> str:
    """Write every attempt's error with its whole traceback to ``logs/failures/{scene id}.txt``
    (atomically; a later failure of the scene replaces it) and return that path, relative to
    ``out``. Why: the manifest's one-line ``error`` names the exception, not where it came from,
    and a scene that fails the same way on every attempt is a bug to fix, not a flaky worker."""
    import re

    name = re.sub(
        r"[^A-Za-z0-9._-]", "_", str(job.get("scene_id") or f"scene_{int(job['index']):06d}")
    )
    rel = f"{FAILURES}/{name}.txt"
    errors = list(res.errors) or [res.error or "unknown error"]
    same = len(errors) > 1 and len(set(errors)) == 1
    lines = [
        f"scene {job['index']} ({job.get('scene_id')}, recipe {job.get('recipe')}, seed {job['seed']}, "
        f"split {job['split']}): failed {res.attempts} attempt(s)"
        + (
            "; the same error every time (deterministic: --retry-failed will fail again)"
            if same
            else ""
        ),
        f"frame seeds: {list(job.get('frame_seeds', []))}",
        "",
    ]
    for i, err in enumerate(errors, 1):
        lines += [
            f"--- attempt {i} of {len(errors)} ---",
            "(the same error as attempt 1)" if i > 1 and err == errors[0] else err,
            "",
        ]
    atomic_write_text(out / rel, "\n".join(lines))
    return rel


def _failure_record(job: dict, res, out: Path | None = None) -> dict:
    """The manifest record of a failed scene: ``error`` (the last attempt's first line),
    ``error_detail`` (its whole traceback), ``error_log`` (the file with every attempt's
    traceback, see :func:`_failure_file`; when ``out`` is given) and ``error_repeated`` (every
    attempt failed the same way)."""
    first = (res.error or "").splitlines()[0] if res.error else "unknown error"
    rec = {
        "index": int(job["index"]),
        "scene_id": job.get("scene_id"),
        "recipe": job.get("recipe"),
        "seed": int(job["seed"]),
        "split": job["split"],
        "status": "failed",
        "attempts": res.attempts,
        "error": first,
        "error_detail": res.error,
        "objects": {},
        "error_repeated": len(res.errors) > 1 and len(set(res.errors)) == 1,
        "frames": [
            {"view": v, "seed": s, "status": "failed"}
            for v, s in enumerate(job.get("frame_seeds", []))
        ],
    }
    if out is not None:
        try:
            rec["error_log"] = _failure_file(out, job, res)
        except OSError:  # a full or read-only disk: the manifest still records the failure
            pass
    return rec


def _done_record(job: dict, res, layout: str, out: Path) -> tuple[dict, dict]:
    rec = dict(res.value)
    extra = {k[1:]: rec.pop(k) for k in list(rec) if k.startswith("_")}
    if int(rec["index"]) != int(job["index"]):
        raise HissError(f"job function returned scene {rec['index']} for job {job['index']}")
    rec["attempts"] = res.attempts
    rec.setdefault("status", "done")
    rec.setdefault("error", None)
    if layout == "shards":  # frames live in the staging folder until packed
        staging = f"{STAGING}/"
        for f in rec.get("frames", []):
            f["staged_files"] = {(staging + k): v for k, v in f.pop("files", {}).items()}
    return rec, extra


# -- packing ----------------------------------------------------------------------------------
def _pack(out: Path, m: mf.Manifest, layout: str, opts: RunOptions) -> list:

    done = m.done_scenes()
    want = {f["key"] for s in done for f in s["frames"] if f.get("status", "done") == "done"}
    have = {k: s["path"] for s in m.data.get("shards", []) for k in s.get("keys", [])}
    current = m.data.get("shards", [])
    if (
        want == set(have)
        and all((out / s["path"]).is_file() for s in current)
        and m.data.get("shard_limits") == [opts.max_shard_samples, opts.max_shard_bytes]
    ):
        return current  # nothing new: shards are already these scenes' (resume after the pack)
    folder_root = out if layout == "both" else out / STAGING
    staged_keys = set()
    prefixes = []
    for s in done:
        for f in s["frames"]:
            files = f.get("files") or {
                k[len(STAGING) + 1 :]: v for k, v in (f.get("staged_files") or {}).items()
            }
            meta = next((r for r in files if r.endswith("_meta.json")), None)
            if meta and (folder_root / meta).is_file():
                prefixes.append(folder_root / meta[: -len("_meta.json")])
                staged_keys.add(f["key"])
    refs = sh.folder_samples(folder_root, prefixes)
    old = sorted({Path(p) for k, p in have.items() if k in want and k not in staged_keys})
    if old:
        refs += [
            r
            for r in sh.shard_samples([out / p for p in old])
            if r.key in want and r.key not in staged_keys
        ]
    missing = want - {r.key for r in refs}
    if missing:
        raise HissError(
            f"{out}: {len(missing)} frames recorded as done are neither in the folders nor in the "
            f"shards (e.g. {sorted(missing)[0]}); run `hiss-gen validate {out}`"
        )
    infos = sh.commit_shards(
        out, refs, max_samples=opts.max_shard_samples, max_bytes=opts.max_shard_bytes
    )
    m.data["shard_limits"] = [opts.max_shard_samples, opts.max_shard_bytes]
    return [i.to_json() for i in infos]


def _drop_staging(out: Path, m: mf.Manifest) -> None:
    """Layout ``shards``: once packed, a done scene's staged folder goes; its scene JSON is kept
    as ``scenes/{split}/{scene_id}.json`` (it re-renders the scene)."""
    staging = out / STAGING
    for s in m.done_scenes():
        d = staging / s["split"] / str(s.get("scene_id"))
        if d.is_dir():
            sj = d / "scene.json"
            if sj.is_file():
                dest = out / "scenes" / s["split"] / f"{s['scene_id']}.json"
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(sj, dest)
            shutil.rmtree(d)
        for f in s["frames"]:
            f.pop("staged_files", None)
    for d in sorted(staging.glob("*"), reverse=True) + [
        staging
    ]:  # empty split folders, then staging
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()


# -- the run ----------------------------------------------------------------------------------
def run_dataset(
    out,
    jobs: list[dict],
    job_fn: Callable[[dict], dict],
    *,
    config: dict,
    config_hash: str,
    base_seed: int,
    opts: RunOptions | None = None,
    log: Callable[[str], None] = print,
) -> RunSummary:
    """Run (or resume) a dataset; see the module docstring. Returns the :class:`RunSummary`."""

    opts = opts or RunOptions()
    if opts.layout not in LAYOUTS:
        raise unknown_name("layout", opts.layout, LAYOUTS, "--layout")
    out = Path(out)
    t_start = time.perf_counter()
    with output_folder(out), RunLock(out):
        wait_for_orphans(out, log=log)
        recover_shards(out)
        clean_temp(out)
        m = mf.load(out)
        if m is not None:
            mf.check_compatible(m, config, config_hash, out)
            if m.data.get("layout") != opts.layout:
                raise HissError(
                    f"{out / mf.MANIFEST}: dataset was rendered with --layout {m.data.get('layout')}, "
                    f"not {opts.layout}; re-run with --layout {m.data.get('layout')} "
                    f"(or `hiss-gen pack {out}` to add shards to a folder layout)"
                )
        else:
            m = mf.Manifest.new(
                config=config, config_hash=config_hash, base_seed=base_seed, layout=opts.layout
            )
        # how many scenes the run is meant to have (the largest --scenes so far), so that
        # `hiss-gen validate` can tell a killed, not yet resumed run from a complete one
        planned = 1 + max((int(j["index"]) for j in jobs), default=-1)
        m.data["planned_scenes"] = max(int(m.data.get("planned_scenes") or 0), planned)
        shard_keys = {
            k
            for s in m.data.get("shards", [])
            if (out / s["path"]).is_file()
            for k in s.get("keys", [])
        }
        folder_root = out if opts.layout in ("hiss", "both") else out / STAGING
        summary = RunSummary(scenes=len(jobs))
        todo = []
        for job in jobs:
            rec = m.scenes.get(int(job["index"]))
            if (
                rec is not None
                and rec["status"] == "done"
                and _scene_complete(out, rec, opts.layout, shard_keys)
            ):
                summary.skipped += 1
                continue
            if rec is not None and rec["status"] == "failed" and not opts.retry_failed:
                continue
            todo.append({**job, "out": str(folder_root)})
        # scenes beyond this run's --scenes stay recorded (a smaller N never deletes data)

        worker_log: list[dict] = []
        last_save = [time.monotonic()]
        save_cost = [0.0]

        def on_result(res):
            job = todo[res.position]
            if res.ok:
                try:
                    rec, extra = _done_record(job, res, opts.layout, out)
                except (KeyError, TypeError, ValueError, HissError) as e:
                    res.ok, res.error = False, f"job returned a bad record: {type(e).__name__}: {e}"
                    rec, extra = _failure_record(job, res, out), {}
            else:
                rec, extra = _failure_record(job, res, out), {}
            m.set_scene(rec)
            worker_log.append(
                {
                    "index": job["index"],
                    "ok": res.ok,
                    "attempts": res.attempts,
                    "errors": res.errors,
                    **res.worker,
                    **extra,
                }
            )
            if res.ok:
                summary.rendered += 1
                summary.frames_done += int(extra.get("frames_rendered", len(rec.get("frames", []))))
            bar_advance()
            # throttled, and never more than ~5 % of the time (big manifests take a while to write)
            if time.monotonic() - last_save[0] > max(opts.save_every_s, 20 * save_cost[0]):
                t0 = time.monotonic()
                m.save(out)
                last_save[0] = time.monotonic()
                save_cost[0] = last_save[0] - t0

        bar = None
        if opts.progress and todo:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeRemainingColumn,
            )

            bar = Progress(
                TextColumn("[bold]scenes"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[frames]}"),
                TimeRemainingColumn(),
            )
            task = bar.add_task("scenes", total=len(todo), frames="")
            bar.start()

        def bar_advance():
            if bar is not None:
                mins = (time.perf_counter() - t_start) / 60
                rate = f", {summary.frames_done / mins:.1f} frames/min" if mins > 0 else ""
                bar.update(task, advance=1, frames=f"{summary.frames_done} frames{rate}")

        try:
            init = (
                functools.partial(hold_worker_lock, str(out / WORKERS_LOCK))
                if opts.executor == "local"
                else None
            )
            execute(
                todo,
                job_fn,
                workers=opts.workers,
                executor=opts.executor,
                ray_address=opts.ray_address,
                retries=opts.retries,
                on_result=on_result,
                timeout_s=opts.timeout_s,
                init=init,
                max_jobs_per_worker=opts.max_scenes_per_worker,
            )
        except BaseException:
            remove_workers_lock(out)  # the workers have exited: a stopped run leaves no lock either
            raise
        finally:
            if bar is not None:
                bar.stop()
            m.save(out)  # whatever finished is recorded, even on Ctrl-C

        if opts.layout in ("shards", "both"):
            m.set_shards(_pack(out, m, opts.layout, opts))
            m.save(out)  # the new shards are recorded before their staged sources go
            if opts.layout == "shards":
                _drop_staging(out, m)
        m.save(out)
        summary.failed_scenes = m.failed_scenes()
        summary.failed = len(summary.failed_scenes)
        summary.frames = m.recount()["frames"]
        summary.shards = len(m.data.get("shards", []))
        summary.wall_s = time.perf_counter() - t_start
        summary.log = _write_log(out, opts, summary, worker_log)
        remove_workers_lock(out)
    _print_summary(summary, out, log)
    return summary


def _write_log(out: Path, opts: RunOptions, summary: RunSummary, worker_log: list[dict]) -> str:
    from dataclasses import asdict

    name = f"logs/render-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.json"
    body = {
        "options": asdict(opts),
        "wall_s": round(summary.wall_s, 3),
        "rendered": summary.rendered,
        "skipped": summary.skipped,
        "failed": summary.failed,
        "jobs": worker_log,
    }
    atomic_write_text(out / name, json.dumps(body, indent=1, default=str) + "\n")
    return name


def _print_summary(s: RunSummary, out: Path, log) -> None:
    log(
        f"{s.scenes} scenes: {s.rendered} rendered, {s.skipped} already complete, {s.failed} failed; "
        f"{s.frames} frames{f', {s.shards} shards' if s.shards else ''} in {out} ({s.wall_s:.1f} s)"
    )
    for f in s.failed_scenes[:20]:
        log(
            f"  failed: scene {f['index']} ({f.get('recipe')}, seed {f['seed']}, "
            f"{f['attempts']} attempts): {f['error']}"
            + (" [the same error on every attempt]" if f.get("error_repeated") else "")
        )
        if f.get("error_log"):
            log(f"    traceback: {out / f['error_log']}")
    if s.failed > 20:
        log(f"  ... and {s.failed - 20} more (see manifest.json, {out / FAILURES})")
    repeated = sum(1 for f in s.failed_scenes if f.get("error_repeated"))
    if repeated:
        log(
            f"  {repeated} of {s.failed} failed scenes failed the same way on every attempt: most likely a "
            "bug (or a limit: memory, --scene-timeout) that --retry-failed will not get past; see the tracebacks"
        )
    if repeated < s.failed:
        log("  re-run the same command with --retry-failed to retry the failed scenes")
