"""Job functions for the dataset-at-scale tests. Imported by plain name (the test puts this
folder on sys.path), so spawned worker processes can unpickle them."""

import os
import time
from pathlib import Path

from hiss_gen.run.synthetic_job import synthetic_scene_job
from hiss_gen.run.seeds import assign_split, frame_seed, scene_seed

SPLITS = {"train": 0.6, "val": 0.2, "test": 0.2}


def make_jobs(n: int, views: int = 2, base_seed: int = 0, **extra) -> list[dict]:
    """Job dicts of n synthetic scenes (seeds and splits from hiss_gen.run.seeds)."""
    return [
        {
            "index": i,
            "recipe": "synthetic",
            "seed": scene_seed(base_seed, i),
            "split": assign_split(base_seed, i, SPLITS),
            "views": views,
            "base_seed": base_seed,
            "frame_seeds": [frame_seed(base_seed, i, v) for v in range(views)],
            "config_hash": "cfg1",
            **extra,
        }
        for i in range(n)
    ]


def _attempt(job) -> int:
    """Count attempts of this job in a marker file (shared by all worker processes)."""
    p = Path(job["marks"]) / f"attempt_{job['index']}"
    n = int(p.read_text()) + 1 if p.exists() else 1
    p.write_text(str(n))
    return n


def misbehaving_job(job: dict) -> dict:
    """job["bad"]: {index: "raise" | "exit" | "flaky_raise" | "flaky_exit"}; others render."""
    mode = job.get("bad", {}).get(str(job["index"]))
    if mode is not None:
        n = _attempt(job)
        if mode == "raise":
            raise ValueError(f"synthetic failure of scene {job['index']}")
        if mode == "exit":
            os._exit(7)
        if mode == "flaky_raise" and n == 1:
            raise RuntimeError("first attempt fails")
        if mode == "flaky_exit" and n == 1:
            os._exit(9)
    return synthetic_scene_job(job)


def slow_job(job: dict) -> dict:
    time.sleep(float(job.get("delay_s", 0.3)))
    return synthetic_scene_job(job)


def square(job):
    return job * job
