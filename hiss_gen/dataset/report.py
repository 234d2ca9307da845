"""Validation output: the summary table (rich), and a self-contained HTML report (inline SVG
charts, inline base64 PNG contact sheet; no external files, no plotting library)."""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

import numpy as np

from hiss_gen.dataset.contact import SHEET_COLUMNS
from hiss_gen.dataset.validate.kinds import KINDS
from hiss_gen.format.codecs import encode_png
from hiss_gen.format.schema import OBJECT_CLASSES
from hiss_gen.io import atomic_write_text


def _png_b64(img: np.ndarray) -> str:
    return base64.b64encode(encode_png(img)).decode("ascii")


# -- SVG charts -------------------------------------------------------------------------------
def svg_bars(
    labels: list[str],
    values: list[float],
    *,
    width: int = 560,
    height: int = 180,
    fmt: str = "{:.3g}",
    color: str = "#4477aa",
    label_every: int = 1,
) -> str:
    """A bar chart as an inline SVG string (values >= 0; None drawn as empty)."""
    n = max(1, len(values))
    vals = [
        0.0 if v is None or (isinstance(v, float) and math.isnan(v)) else float(v) for v in values
    ]
    vmax = max(vals + [1e-12])
    pad_l, pad_b, pad_t = 8, 34, 14
    bw = (width - 2 * pad_l) / n
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'font-family="sans-serif" font-size="10">'
    ]
    for i, (lab, v) in enumerate(zip(labels, vals)):
        bh = (height - pad_b - pad_t) * v / vmax
        x = pad_l + i * bw
        y = height - pad_b - bh
        parts.append(
            f'<rect x="{x:.1f}" y="{y:.1f}" width="{max(bw - 1, 0.5):.1f}" height="{bh:.1f}" '
            f'fill="{color}"><title>{html.escape(str(lab))}: {fmt.format(v)}</title></rect>'
        )
        if n <= 12:
            parts.append(
                f'<text x="{x + bw / 2:.1f}" y="{y - 2:.1f}" text-anchor="middle">{fmt.format(v)}</text>'
            )
        if i % label_every == 0:
            parts.append(
                f'<text x="{x + bw / 2:.1f}" y="{height - pad_b + 12}" text-anchor="middle">'
                f"{html.escape(str(lab))}</text>"
            )
    parts.append("</svg>")
    return "".join(parts)


# -- tables -----------------------------------------------------------------------------------
def summary_rows(result) -> dict[str, list[tuple]]:
    st = result.stats
    rows = {
        "splits": [(k, v["scenes"], v["frames"]) for k, v in st.get("splits", {}).items()],
        "classes": [],
        "problems": [],
    }
    for c in OBJECT_CLASSES:
        cl = st.get("classes", {}).get(c, {})
        rows["classes"].append(
            (
                c,
                cl.get("objects", 0),
                cl.get("frames", 0),
                st.get("class_pixel_frac", {}).get(c, 0.0),
                st.get("raw_hole_rate", {}).get(c),
                (st.get("raw", {}).get(c) or {}).get("epe_px"),
                st.get("raw_failure_rate", {}).get(c),
            )
        )

    for kind, n in result.by_kind().items():
        first = next(p for p in result.problems if p.kind == kind)
        rows["problems"].append(
            (kind, first.severity, n, KINDS.get(kind, ""), f"{first.where}: {first.message}")
        )
    return rows


def _f(v, fmt="{:.3f}") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def print_summary(result, console=None, max_problems: int = 50) -> None:
    """The summary table: frames, per-split and per-class counts, problems by kind, then the
    first ``max_problems`` problems, each naming its file."""
    from rich.console import Console
    from rich.table import Table

    con = console or Console()
    rows = summary_rows(result)
    t = Table(
        title=f"{result.root}: {result.frames} frames ({', '.join(result.layouts) or 'nothing found'})"
    )
    t.add_column("split")
    t.add_column("scenes", justify="right")
    t.add_column("frames", justify="right")
    for r in rows["splits"]:
        t.add_row(r[0], str(r[1]), str(r[2]))
    con.print(t)
    t = Table(title="material classes")
    for c in (
        "class",
        "objects",
        "frames with",
        "pixel frac",
        "raw hole rate",
        "raw fail rate",
        "raw EPE px",
    ):
        t.add_column(c, justify="right")
    for r in rows["classes"]:
        t.add_row(r[0], str(r[1]), str(r[2]), _f(r[3]), _f(r[4]), _f(r[6]), _f(r[5], "{:.2f}"))
    con.print(t)
    con.print(
        "raw fail rate: hole or depth > 2% off the GT, right of the matcher's left band "
        "(the hole_rate check); raw hole rate: holes alone, whole width",
        highlight=False,
    )
    if rows["problems"]:
        t = Table(title="problems by kind")
        for c in ("kind", "severity", "count", "meaning", "first"):
            t.add_column(c)
        for r in rows["problems"]:
            t.add_row(r[0], r[1], str(r[2]), r[3], r[4][:120])
        con.print(t)
        for p in result.problems[:max_problems]:
            con.print(
                f"  [{'red' if p.severity == 'error' else 'yellow'}]{p.kind}[/] {p.where}: {p.message}",
                highlight=False,
                markup=True,
            )
        if len(result.problems) > max_problems:
            con.print(f"  ... and {len(result.problems) - max_problems} more (use --json for all)")
    n_err = len(result.errors)
    notes = "".join(
        f"; {p.message.split(';')[0]}"
        for p in result.problems
        if p.kind in ("incomplete", "no_manifest")
    )
    con.print(
        f"[bold {'green' if result.ok else 'red'}]{'OK' if result.ok else 'FAILED'}[/]: "
        f"{n_err} errors, {len(result.problems) - n_err} warnings{notes}",
        highlight=False,
    )


# -- HTML -------------------------------------------------------------------------------------
def _table(head: list[str], rows: list[tuple]) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in head)
    b = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table><tr>{h}</tr>{b}</table>"


def render_html(result) -> str:
    """The report as one self-contained HTML string."""
    st = result.stats
    rows = summary_rows(result)
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>hiss-gen validate</title><style>",
        "body{font-family:sans-serif;margin:24px;max-width:1100px}table{border-collapse:collapse;margin:8px 0}"
        "td,th{border:1px solid #ccc;padding:3px 8px;font-size:13px;text-align:right}th{background:#eee}"
        "td:first-child{text-align:left}.ok{color:#070}.bad{color:#b00}h2{margin-top:28px}"
        ".grid{display:flex;flex-wrap:wrap;gap:20px}img{image-rendering:pixelated}",
        "</style></head><body>",
        f"<h1>Dataset report: {html.escape(result.root)}</h1>",
        f"<p class='{'ok' if result.ok else 'bad'}'><b>{'OK' if result.ok else 'FAILED'}</b>: "
        f"{result.frames} frames, layouts {', '.join(result.layouts) or '-'}, {len(result.errors)} errors, "
        f"{len(result.problems) - len(result.errors)} warnings</p>",
        "<h2>Splits</h2>",
        _table(["split", "scenes", "frames"], rows["splits"]),
        "<h2>Material classes</h2>",
        _table(
            [
                "class",
                "objects",
                "frames with",
                "pixel fraction",
                "raw-depth hole rate",
                "raw-depth failure rate (hole or > 2% off, right of the left band)",
                "raw EPE (px)",
            ],
            [
                (r[0], r[1], r[2], _f(r[3]), _f(r[4]), _f(r[6]), _f(r[5], "{:.2f}"))
                for r in rows["classes"]
            ],
        ),
    ]
    raw = st.get("raw", {})
    if raw:
        parts.append(
            _table(
                ["pixel group", "GT pixels", "raw valid fraction", "EPE (px)", "> 1 px"],
                [
                    (
                        k,
                        v.get("pixels"),
                        _f(v.get("valid_frac")),
                        _f(v.get("epe_px"), "{:.2f}"),
                        _f(v.get("bad1_frac")),
                    )
                    for k, v in raw.items()
                ],
            )
        )
    parts.append("<h2>Statistics</h2><div class='grid'>")
    dh = st.get("depth_hist", {})
    if dh:
        edges, counts = dh["edges_m"], dh["counts"]
        tot = max(1, sum(counts))
        labels = [f"{edges[i]:.1f}" for i in range(len(counts))]
        parts.append(
            "<div><h3>GT depth histogram (m, fraction of valid pixels)</h3>"
            + svg_bars(labels, [c / tot for c in counts], label_every=5)
            + "</div>"
        )
        parts.append(
            f"<p>fraction of valid GT depth outside the camera range: "
            f"{_f(st.get('depth_outside_camera_range_frac'))}</p>"
        )
    cpf = st.get("class_pixel_frac", {})
    if cpf:
        parts.append(
            "<div><h3>Material-class pixel fractions</h3>"
            + svg_bars(list(cpf), list(cpf.values()), width=320, color="#aa7744")
            + "</div>"
        )
    hr = st.get("raw_hole_rate", {})
    if hr:
        parts.append(
            "<div><h3>Raw-depth hole rate per class</h3>"
            + svg_bars(list(hr), list(hr.values()), width=320, color="#aa3377")
            + "</div>"
        )
    fr = st.get("raw_failure_rate", {})
    if fr:
        parts.append(
            "<div><h3>Raw-depth failure rate per class (hole or &gt; 2% off)</h3>"
            + svg_bars(list(fr), list(fr.values()), width=320, color="#cc6677")
            + "</div>"
        )
    if raw:
        parts.append(
            "<div><h3>Raw disparity EPE per class (px)</h3>"
            + svg_bars(
                list(raw), [v.get("epe_px") for v in raw.values()], width=420, color="#228833"
            )
            + "</div>"
        )
    rec = st.get("recipes", {})
    if rec:
        parts.append(
            "<div><h3>Images per recipe</h3>"
            + svg_bars(
                list(rec),
                list(rec.values()),
                width=max(320, 60 * len(rec)),
                fmt="{:.0f}",
                color="#66ccee",
            )
            + "</div>"
        )
    parts.append("</div>")
    cams = st.get("cameras", [])
    if cams:
        parts.append("<h2>Cameras</h2>")
        keys = [k for k in cams[0] if k != "frames"] + ["frames"]
        parts.append(_table(keys, [tuple(c.get(k) for k in keys) for c in cams]))
    pm, pn = st.get("photometric_mad", {}), st.get("photometric_ncc", {})
    if pn.get("skipped"):
        parts.append(
            f"<p>Photometric check skipped on {pn['skipped']} frames (fewer than 64 diffuse pixels "
            f"with a disparity of 3 px or more)</p>"
        )
    if pm.get("frames"):
        parts.append(
            f"<p>Photometric check over {pm['frames']} frames: correlation of left IR and warped right "
            f"IR median {_f(pn.get('median'))}, lowest {_f(pn.get('min'))}; median |IR_l - warped IR_r| "
            f"median {_f(pm['median'], '{:.2f}')}, worst {_f(pm['max'], '{:.2f}')} grey levels</p>"
        )
    if result.thumbnails:
        parts.append("<h2>Contact sheet</h2><p>" + " | ".join(SHEET_COLUMNS) + "</p>")
        for where, img in result.thumbnails:
            parts.append(
                f"<div><small>{html.escape(where)}</small><br>"
                f"<img alt='{html.escape(where)}' src='data:image/png;base64,{_png_b64(img)}'></div>"
            )
    parts.append("<h2>Problems</h2>")
    if rows["problems"]:
        parts.append(_table(["kind", "severity", "count", "meaning", "first"], rows["problems"]))
        parts.append(
            _table(
                ["kind", "where", "message"],
                [(p.kind, p.where, p.message) for p in result.problems[:2000]],
            )
        )
    else:
        parts.append("<p class='ok'>none</p>")
    parts.append("</body></html>\n")
    return "".join(parts)


def write_report(result, path) -> Path:
    atomic_write_text(path, render_html(result))
    return Path(path)
