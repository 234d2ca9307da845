"""Dataset subcommands: ``validate``, ``info``, ``pack`` (registered by :mod:`hiss_gen.cli.main`),
and the run options of ``render`` (``--layout``, ``--workers``, ``--executor``, ...)."""

from __future__ import annotations

from dataclasses import dataclass

import json
import sys
from pathlib import Path

from hiss_gen.options import add_options, bounded
from hiss_gen.errors import ConfigError, HissError
from hiss_gen.io import check_out_file, check_outputs_apart, output_folder, silence_stdout
from hiss_gen.io import parse_size as io_parse_size
from hiss_gen.dataset import manifest as mf
from hiss_gen.dataset.reader import find_frames
from hiss_gen.dataset.report import print_summary, write_report
from hiss_gen.dataset.shards import folder_samples, pack
from hiss_gen.dataset.validate import ValidateOptions, validate
from hiss_gen.format.shards import iter_shard, list_shards
from hiss_gen.run.dataset_run import RunLock


def parse_size(text: str) -> int:
    """:func:`hiss_gen.io.parse_size` with a ConfigError (exit 2) for a bad size."""
    try:
        return io_parse_size(text)
    except ValueError as e:
        raise ConfigError(str(e)) from None


# -- validate ---------------------------------------------------------------------------------
def _cmd_validate(args) -> int:
    # --workers and --thumbnails: their ValidateOptions bounds, checked at the flags
    if args.report:
        check_out_file(args.report, "--report")  # before the (long) validation, not after it
        check_outputs_apart([("--report", args.report)], [("DIR", args.dir)])
    opts = ValidateOptions(
        workers=args.workers,
        photometric=args.photometric,
        thumbnails=args.thumbnails,
        photometric_background=args.photometric_background,
        strict=args.strict,
    )
    res = validate(args.dir, opts, progress=not args.json and sys.stderr.isatty())
    if args.report:
        write_report(res, args.report)
    code = 0 if res.ok else 1
    try:
        if args.json:
            print(json.dumps(res.to_json(), indent=1, default=str))
        else:
            from rich.console import Console

            class _Console(Console):
                def on_broken_pipe(self) -> None:  # rich would exit 1; the verdict decides here
                    self.quiet = True
                    raise BrokenPipeError

            print_summary(res, console=_Console())
            if args.report:
                print(f"report: {args.report}")
        sys.stdout.flush()
    except BrokenPipeError:  # `validate DIR | head -1`: the exit code is still the verdict
        silence_stdout()
    return code


# -- info -------------------------------------------------------------------------------------
def _du(path: Path) -> tuple[int, int]:
    n = size = 0
    for p in path.rglob("*"):
        if p.is_file():
            n += 1
            size += p.stat().st_size
    return n, size


def _human(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return str(n)


def dataset_info(root) -> dict:
    """What a dataset holds: config, counts, camera, sizes (from the manifest, else a scan)."""

    root = Path(root)
    if not root.is_dir():
        raise HissError(f"{root}: not a folder")
    m = mf.load(root)
    info: dict = {"root": str(root)}
    shards = list_shards(root / "shards")
    frames = [
        p
        for p in find_frames(root)
        if not any(part.startswith(".") for part in p.relative_to(root).parts)
    ]
    if m is not None:
        info.update(
            layout=m.data.get("layout"),
            hiss_gen_version=m.data.get("hiss_gen_version"),
            config=m.data.get("config"),
            config_hash=m.data.get("config_hash"),
            base_seed=m.data.get("base_seed"),
            counts=m.recount(),
            failed=[
                {"index": s["index"], "seed": s["seed"], "error": s.get("error")}
                for s in m.failed_scenes()
            ],
        )
    else:
        splits: dict = {}
        for p in frames:
            sp = p.relative_to(root).parts[0]
            splits.setdefault(sp, {"scenes": set(), "frames": 0})
            splits[sp]["frames"] += 1
            splits[sp]["scenes"].add(p.relative_to(root).parts[1])
        info.update(
            layout=("both" if frames and shards else "shards" if shards else "hiss"),
            config=None,
            counts={
                "frames": len(frames),
                "splits": {
                    k: {"scenes": len(v["scenes"]), "frames": v["frames"]}
                    for k, v in sorted(splits.items())
                },
            },
        )
    meta = None
    if frames:
        meta = json.loads((frames[0].parent / f"{frames[0].name}_meta.json").read_text())
    elif shards:
        for _, members in iter_shard(shards[0]):
            meta = json.loads(members["meta.json"])
            break
    if meta:
        info["camera"] = meta.get("camera")
        info["renderer"] = meta.get("renderer")
    sizes = {}
    for split_dir in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        n, size = _du(split_dir)
        sizes[split_dir.name] = {"files": n, "bytes": size}
    info["sizes"] = sizes
    info["shards"] = {"count": len(shards), "bytes": sum(p.stat().st_size for p in shards)}
    return info


def _cmd_info(args) -> int:
    info = dataset_info(args.dir)
    if args.json:
        print(json.dumps(info, indent=1, default=str))
        return 0
    print(
        f"{info['root']}: layout {info.get('layout')}"
        + (f", hiss-gen {info['hiss_gen_version']}" if info.get("hiss_gen_version") else "")
    )
    c = info.get("counts", {})
    if "scenes" in c:
        print(
            f"  scenes: {c['scenes']['done']} done, {c['scenes']['failed']} failed; frames: {c['frames']}"
        )
    else:
        print(f"  frames: {c.get('frames')} (no manifest.json)")
    for sp, v in c.get("splits", {}).items():
        print(f"  split {sp:8s} {v['scenes']:6d} scenes {v['frames']:8d} frames")
    for cl, v in c.get("classes", {}).items():
        print(
            f"  class {cl}: {v['objects']} objects, in {v['frames']} frames, {v['pixels']} pixels"
        )
    if info.get("config"):
        print("  config: " + ", ".join(f"{k}={v}" for k, v in info["config"].items()))
        print(f"  config hash {info.get('config_hash')}, base seed {info.get('base_seed')}")
    cam = info.get("camera")
    if cam:
        print(
            f"  camera {cam.get('name')}: {cam.get('width')}x{cam.get('height')} fx={cam.get('fx'):.3f} "
            f"fy={cam.get('fy'):.3f} cx={cam.get('cx'):.3f} cy={cam.get('cy'):.3f} baseline={cam.get('baseline')} m "
            f"depth {cam.get('min_depth')}-{cam.get('max_depth')} m"
        )
    if info.get("renderer"):
        r = info["renderer"]
        print(
            f"  renderer {r.get('name')} {r.get('version')} ({r.get('variant')}), spp rgb "
            f"{r.get('spp_rgb')} ir {r.get('spp_ir')}"
            f"{' (' + r['ir_sampler'] + ')' if r.get('ir_sampler') else ''}, "
            f"colour denoise {r.get('denoise', 'none')}"
        )
    for name, v in info["sizes"].items():
        print(f"  {name + '/':10s} {v['files']:8d} files {_human(v['bytes']):>12s}")
    if info["shards"]["count"]:
        print(f"  shards: {info['shards']['count']} files, {_human(info['shards']['bytes'])}")
    for f in info.get("failed", [])[:10]:
        print(f"  failed scene {f['index']} (seed {f['seed']}): {f['error']}")
    return 0


# -- pack -------------------------------------------------------------------------------------
def integrity_errors(root: Path, workers: int | None = None) -> dict | None:
    """What ``hiss-gen validate`` fails ``root`` on (checksums against the manifest, every file
    decodes, every check of a frame), as the record ``pack --force`` keeps in the manifest
    (``{"errors": N, "kinds": {kind: n}, "first": "kind in where: message"}``); None when clean."""
    res = validate(root, ValidateOptions(workers=workers, thumbnails=0))
    errors = res.errors
    if not errors:
        return None
    kinds: dict[str, int] = {}
    for p in errors:
        kinds[p.kind] = kinds.get(p.kind, 0) + 1
    first = errors[0]
    return {
        "errors": len(errors),
        "kinds": dict(sorted(kinds.items())),
        "first": f"{first.kind} in {first.where}: {first.message}"[:500],
    }


def check_integrity(root: Path, workers: int | None = None) -> None:
    """Refuse (HissError) a dataset ``hiss-gen validate`` fails. Used by ``pack`` before it
    writes anything."""
    bad = integrity_errors(root, workers)
    if bad:
        raise HissError(
            f"{root}: fails validation ({bad['errors']} errors: "
            + ", ".join(f"{k} {n}" for k, n in bad["kinds"].items())
            + f"; first: {bad['first']}); nothing packed. "
            f"See `hiss-gen validate {root}`, or pack it anyway with --force (recorded in the manifest)"
        )


def _pack_target(root: Path, out: Path) -> Path:
    """The dataset ``pack`` writes as its own: ``root``, or ``out`` where ``out`` holds an earlier
    shards-only pack of the same frames (a re-pack). Any other dataset at ``out`` is refused by
    :func:`check_outputs_apart`."""
    if out.resolve() == root.resolve():
        return root
    try:
        theirs = mf.load(out)
    except mf.ManifestError:
        return root
    if theirs is None or theirs.data.get("layout") != "shards":
        return root
    ours = mf.load(root) or mf.from_folder(root)
    keys = lambda m: sorted(f.get("key", "") for _, f in m.frames())  # noqa: E731
    return out if keys(theirs) == keys(ours) else root


def _cmd_pack(args) -> int:

    root = Path(args.dir)
    if not root.is_dir():
        raise HissError(f"{root}: not a folder")
    try:
        max_bytes = parse_size(args.max_size)
    except ConfigError as e:
        raise ConfigError(f"--max-size: {e}") from None
    if not 1 << 20 <= max_bytes <= 1 << 40:  # below a frame's size every shard holds one sample
        raise ConfigError(f"--max-size must be 1M-1T, e.g. 500M or 1G, got {args.max_size!r}")
    mf.load(root)  # a broken manifest.json is refused before anything is written

    if not folder_samples(root):
        raise HissError(f"{root}: no frames found (no *_meta.json under it)")
    out = Path(args.out) if args.out else root
    check_outputs_apart(
        [("--out", out)],
        [("DIR", root)],
        own_dataset=_pack_target(root, out),
        inside_ok=("DIR",) if out.resolve() == root.resolve() else (),
    )
    if args.force:  # what it forces past goes into the manifest, and validate reports it
        forced = integrity_errors(root)
        earlier = mf.load(root).data.get("forced") if (root / mf.MANIFEST).is_file() else None
        if forced and set(forced["kinds"]) == {"forced"} and earlier:
            forced = earlier  # a re-pack of a forced pack: keep what the first one forced past
        if forced:
            print(
                f"hiss-gen pack: --force: packing past {forced['errors']} validation errors "
                f"(first: {forced['first']}); recorded in the manifest",
                file=sys.stderr,
            )
    else:
        check_integrity(root)
        forced = None
    with output_folder(out), RunLock(out):
        infos = pack(root, out, max_samples=args.max_samples, max_bytes=max_bytes, forced=forced)
    n = sum(i.samples for i in infos)
    print(
        f"{n} samples -> {len(infos)} shards in {out / 'shards'} "
        f"({', '.join(sorted({i.split for i in infos}))}); listed in {out / 'manifest.json'}"
    )
    return 0


@dataclass
class InfoOptions:
    """The ``hiss-gen info`` options (the dataset root is the positional)."""

    json: bool = False
    """Print the dataset's summary as JSON (for machines)."""


@dataclass
class PackOptions:
    """The ``hiss-gen pack`` options (the dataset root is the positional)."""

    out: str | None = None
    """Where shards/ and manifest.json go (default: DIR)."""
    max_samples: int = bounded(1000, ge=1, le=10_000_000)
    """Samples per shard."""
    max_size: str = "1G"
    """Bytes per shard, e.g. 500M (1M-1T)."""
    force: bool = False
    """Pack even when `hiss-gen validate` fails (checksums, decoding, frame checks); the manifest
    records what was forced past."""


def register(sub) -> None:
    """Add ``validate``, ``info`` and ``pack`` to the ``hiss-gen`` subparsers."""
    s = sub.add_parser(
        "validate", help="check a dataset (folders and/or shards); exit 0 only when clean"
    )
    s.add_argument("dir", help="dataset root (holding manifest.json, split folders and/or shards/)")
    s.add_argument("--report", default=None, help="also write a self-contained HTML report here")
    s.add_argument("--json", action="store_true", help="print the result as JSON (for machines)")
    # help, defaults and bounds from ValidateOptions (its field docstrings)
    add_options(
        s,
        ValidateOptions,
        ("workers", "thumbnails", "photometric", "strict", "photometric_background"),
    )
    s.set_defaults(func=_cmd_validate)

    s = sub.add_parser("info", help="print what a dataset holds (config, counts, camera, sizes)")
    s.add_argument("dir", help="dataset root")
    add_options(s, InfoOptions)
    s.set_defaults(func=_cmd_info)

    s = sub.add_parser("pack", help="turn a folder layout into WebDataset shards")
    s.add_argument("dir", help="dataset root with the folder layout")
    add_options(s, PackOptions)
    s.set_defaults(func=_cmd_pack)
