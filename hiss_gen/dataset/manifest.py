"""``manifest.json``: what a dataset holds, written atomically by the parent process only.

Layout (keys sorted, deterministic: no timestamps, host names or worker counts, so an
interrupted-and-resumed run ends with the same bytes as an uninterrupted one; run logs with
timings go to ``logs/``)::

    {
      "format": "hiss-gen-dataset", "format_version": 1, "hiss_gen_version": "0.1.0",
      "layout": "hiss" | "shards" | "both",
      "config": {...resolved frame-affecting config...}, "config_hash": "…", "base_seed": 0,
      "planned_scenes": n,   (the largest scene count a run was started with: `validate` warns
                              "incomplete" while scenes below it are not recorded)
      "scenes": [ {"index": 0, "scene_id": "kitchen_000000", "recipe": "kitchen", "seed": 123,
                   "split": "train", "status": "done" | "failed", "attempts": 1,
                   "error": null | "ValueError: …",
                   "objects": {"S": 1, "T": 2, "D": 3},
                   "frames": [ {"view": 0, "seed": 456, "status": "done" | "failed",
                                "key": "kitchen_000000/000",
                                "files": {"train/kitchen_000000/table/0000_depth.exr": "<sha256>", …},
                                "class_pixels": {"background": n, "S": n, "T": n, "D": n}} ]} ],
      "shards": [ {"path": "shards/train-000000.tar", "split": "train", "index": 0,
                   "samples": 12, "bytes": 123456, "sha256": "…", "keys": ["kitchen_000000/000", …]} ],
      "counts": {"scenes": {"done": n, "failed": n}, "frames": n,
                 "splits": {"train": {"scenes": n, "frames": n}},
                 "classes": {"S": {"objects": n, "frames": n, "pixels": n}, …}}
    }

Paths are relative to the dataset root (the folder holding ``manifest.json``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hiss_gen.dataset.reader import find_frames, read_frame
from hiss_gen.errors import HissError
from hiss_gen.format.schema import CLASS_CODES, OBJECT_CLASSES
from hiss_gen.format.shards import sample_key, sha256_file
from hiss_gen.io import atomic_write_text
import hiss_gen

FORMAT = "hiss-gen-dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
CLASSES = tuple(CLASS_CODES)  # class names in code order: background, S, T, D


class ManifestError(HissError):
    """A manifest that does not parse or belongs to another run configuration."""


class ManifestUnreadable(ManifestError):
    """A manifest the operating system will not let us read (permissions, an I/O error)."""


class Manifest:
    """A mutable view of ``manifest.json``; ``scenes`` are keyed by scene index in memory."""

    def __init__(self, data: dict):
        self.data = data
        self.scenes: dict[int, dict] = {int(s["index"]): s for s in data.pop("scenes", [])}

    @classmethod
    def new(cls, *, config: dict, config_hash: str, base_seed: int, layout: str) -> Manifest:

        return cls(
            {
                "format": FORMAT,
                "format_version": FORMAT_VERSION,
                "hiss_gen_version": hiss_gen.__version__,
                "layout": layout,
                "config": config,
                "config_hash": config_hash,
                "base_seed": base_seed,
                "shards": [],
            }
        )

    # -- scenes ----------------------------------------------------------------------------------
    def set_scene(self, record: dict) -> None:
        self.scenes[int(record["index"])] = record

    def done_scenes(self) -> list[dict]:
        return [self.scenes[i] for i in sorted(self.scenes) if self.scenes[i]["status"] == "done"]

    def failed_scenes(self) -> list[dict]:
        return [self.scenes[i] for i in sorted(self.scenes) if self.scenes[i]["status"] == "failed"]

    def frames(self):
        """Yield (scene record, frame record) for every frame with status done."""
        for i in sorted(self.scenes):
            s = self.scenes[i]
            for f in s.get("frames", []):
                if f.get("status", "done") == "done":
                    yield s, f

    def file_checksums(self) -> dict[str, str]:
        """relative path -> sha256 of every listed folder-layout file."""
        out = {}
        for _, f in self.frames():
            out.update(f.get("files", {}))
        return out

    # -- shards ----------------------------------------------------------------------------------
    def set_shards(self, infos) -> None:
        self.data["shards"] = [i.to_json() if hasattr(i, "to_json") else dict(i) for i in infos]
        where = {k: s["path"] for s in self.data["shards"] for k in s.get("keys", [])}
        for _, f in self.frames():
            if f.get("key") in where:
                f["shard"] = where[f["key"]]
            else:
                f.pop("shard", None)

    # -- counts and saving -----------------------------------------------------------------------
    def recount(self) -> dict:
        done, failed = self.done_scenes(), self.failed_scenes()
        splits: dict[str, dict] = {}
        classes = {c: {"objects": 0, "frames": 0, "pixels": 0} for c in CLASSES[1:]}
        n_frames = 0
        for s in done:
            sp = splits.setdefault(s["split"], {"scenes": 0, "frames": 0})
            sp["scenes"] += 1
            for c, n in s.get("objects", {}).items():
                if c in classes:
                    classes[c]["objects"] += int(n)
            for f in s.get("frames", []):
                if f.get("status", "done") != "done":
                    continue
                sp["frames"] += 1
                n_frames += 1
                for c, n in f.get("class_pixels", {}).items():
                    if c in classes:
                        classes[c]["pixels"] += int(n)
                        classes[c]["frames"] += int(n > 0)
        counts = {
            "scenes": {"done": len(done), "failed": len(failed)},
            "frames": n_frames,
            "splits": dict(sorted(splits.items())),
            "classes": classes,
        }
        self.data["counts"] = counts
        return counts

    def to_json(self) -> dict:
        self.recount()
        return {**self.data, "scenes": [self.scenes[i] for i in sorted(self.scenes)]}

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=1, sort_keys=True) + "\n"

    def save(self, root) -> Path:
        """Write ``{root}/manifest.json`` atomically (temp + fsync + rename)."""
        path = Path(root) / MANIFEST
        try:
            atomic_write_text(path, self.dumps())
        except OSError as e:
            raise ManifestError(
                f"cannot write {path}: {e.strerror or e}; the previous manifest is unchanged"
            ) from None
        return path


def load(root) -> Manifest | None:
    """The manifest of a dataset root, or None when there is none."""
    path = Path(root) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise ManifestError(
            f"{path}: not valid JSON ({str(e)[:200]}); delete it to rebuild from the frames"
        ) from None
    except OSError as e:
        raise ManifestUnreadable(
            f"{path}: cannot be read ({e.strerror or e}); fix its permissions"
        ) from None
    if not isinstance(data, dict):
        raise ManifestError(f"{path}: not a JSON object; delete it to rebuild from the frames")
    if data.get("format") != FORMAT:
        raise ManifestError(f"{path}: format {data.get('format')!r} is not {FORMAT!r}")
    return Manifest(data)


def check_compatible(m: Manifest, config: dict, config_hash: str, path) -> None:
    """Refuse to resume into a dataset made with other frame-affecting options."""
    if m.data.get("config_hash") == config_hash:
        return
    old = m.data.get("config", {})
    diff = [
        f"{k}: {old.get(k)!r} -> {config.get(k)!r}"
        for k in sorted(set(old) | set(config))
        if old.get(k) != config.get(k)
    ]
    raise ManifestError(
        f"{Path(path) / MANIFEST} was written with other frame-affecting options "
        f"(config hash {m.data.get('config_hash')} vs {config_hash}; "
        f"{'; '.join(diff) or 'same fields, other camera file'}); "
        "re-run with the original options to resume, or choose another --out"
    )


def class_pixels(cls_map) -> dict[str, int]:
    """(H, W) uint8 class codes -> pixel count per class name."""
    n = np.bincount(np.asarray(cls_map).ravel(), minlength=4)
    return {c: int(n[i]) for i, c in enumerate(CLASSES)}


def objects_per_class(objects: dict) -> dict[str, int]:
    """meta ``objects`` map -> number of instances per class."""
    out = dict.fromkeys(OBJECT_CLASSES, 0)
    for o in objects.values():
        out[o["cls"]] = out.get(o["cls"], 0) + 1
    return out


def frame_files(root, prefix) -> dict[str, str]:
    """relative path -> sha256 of a folder-layout frame's files (temp files excluded)."""
    root, prefix = Path(root), Path(prefix)
    return {
        p.relative_to(root).as_posix(): sha256_file(p)
        for p in sorted(prefix.parent.glob(f"{prefix.name}_*"))
        if ".tmp" not in p.name and p.is_file()
    }


def frame_record(root, prefix, meta: dict, cls_map=None) -> dict:
    """The manifest record of one written folder-layout frame. ``cls_map`` (H, W) uint8 class
    codes if at hand; otherwise read from the mask files."""
    if cls_map is None:
        frame, _ = read_frame(prefix, keys=("instance",))
        cls_map = frame.get("cls")
    rec = {
        "view": int(meta["view"]),
        "seed": meta.get("seed"),
        "status": "done",
        "key": sample_key(meta["scene_id"], meta["view"]),
        "files": frame_files(root, prefix),
    }
    if cls_map is not None:
        rec["class_pixels"] = class_pixels(cls_map)
    return rec


def from_folder(folder_root) -> Manifest:
    """A manifest rebuilt from a folder layout's ``*_meta.json`` files (for ``pack`` of folders
    that were not rendered by ``hiss-gen render``, or whose manifest was lost)."""
    root = Path(folder_root)
    scenes: dict[tuple, dict] = {}
    config = config_hash = None
    seed = None
    for prefix in find_frames(root):
        meta = json.loads((prefix.parent / f"{prefix.name}_meta.json").read_text())
        config_hash = config_hash or meta.get("config_hash")
        idx = meta.get("scene_index")
        key = (idx if idx is not None else 1 << 62, meta["scene_id"])
        rec = scenes.setdefault(
            key,
            {
                "index": idx,
                "scene_id": meta["scene_id"],
                "recipe": meta.get("recipe"),
                "seed": meta.get("scene_seed"),
                "split": meta["split"],
                "status": "done",
                "attempts": 1,
                "error": None,
                "objects": objects_per_class(meta.get("objects", {})),
                "frames": [],
            },
        )
        rec["frames"].append(frame_record(root, prefix, meta))
    m = Manifest.new(
        config=config or {}, config_hash=config_hash or "", base_seed=seed, layout="hiss"
    )
    next_free = 1 + max((r["index"] for r in scenes.values() if r["index"] is not None), default=-1)
    for key in sorted(scenes, key=lambda k: (k[0], k[1])):
        rec = scenes[key]
        if rec["index"] is None:  # frames without a scene index (other writers): number them after
            rec["index"], next_free = next_free, next_free + 1
        rec["frames"].sort(key=lambda f: f["view"])
        m.set_scene(rec)
    return m
