"""The calibration report: one self-contained HTML file (inline PNGs, no plotting library).

Sections: the statistics table (real, start rig, fitted), real and simulated IR crops side by
side, histograms of dot area, contrast and spacing (real vs fitted), and hole maps (the
sensor's holes, the start matcher's and the fitted matcher's, on the first capture).
"""

from __future__ import annotations

import base64
import html

import numpy as np

from hiss_gen.format.codecs import encode_png
from hiss_gen.io import atomic_write_text
from hiss_gen.sensor.ir_stats import STAT_KEYS, STAT_LABELS, dot_stats, pool
from hiss_gen.sensor.stereo import raw_disparity


def _b64(img: np.ndarray) -> str:
    return base64.b64encode(encode_png(img)).decode("ascii")


def _img(img: np.ndarray, alt: str, width: int | None = None) -> str:
    w = f" width='{width}'" if width else ""
    return f"<img alt='{html.escape(alt)}'{w} src='data:image/png;base64,{_b64(img)}'>"


def crop_pair(real: np.ndarray, sim: np.ndarray, size: int = 96, zoom: int = 3) -> np.ndarray:
    """(size*zoom, 2*size*zoom + 4) uint8: centre crops of a real and a simulated IR image side by
    side, enlarged with nearest-neighbour so single dots show."""
    import cv2

    def c(a):
        h, w = a.shape
        y, x = max(0, h // 2 - size // 2), max(0, w // 2 - size // 2)
        t = a[y : y + size, x : x + size]
        return cv2.resize(
            t, (t.shape[1] * zoom, t.shape[0] * zoom), interpolation=cv2.INTER_NEAREST
        )

    a, b = c(real), c(sim)
    h = min(a.shape[0], b.shape[0])
    return np.hstack([a[:h], np.full((h, 4), 255, np.uint8), b[:h]])


def histogram(real, sim, bins, label: str, w: int = 300, h: int = 120) -> np.ndarray:
    """(h, w, 3) uint8 bar chart of two normalised histograms: real (grey) and simulated (blue)."""
    img = np.full((h, w, 3), 255, np.uint8)
    hr, _ = np.histogram(np.asarray(real, float), bins=bins)
    hs, _ = np.histogram(np.asarray(sim, float), bins=bins)
    hr = hr / max(hr.sum(), 1)
    hs = hs / max(hs.sum(), 1)
    top = max(hr.max(initial=0), hs.max(initial=0), 1e-9)
    bw = w / len(hr)
    for i, (a, b) in enumerate(zip(hr, hs)):
        x0 = int(i * bw)
        x1 = max(x0 + 1, int((i + 1) * bw) - 1)
        xm = (x0 + x1) // 2
        img[h - int(a / top * (h - 14)) :, x0:xm] = (150, 150, 150)
        img[h - int(b / top * (h - 14)) :, xm:x1] = (200, 110, 40)
    import cv2

    cv2.putText(img, label, (4, 11), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def hole_map(sensor: np.ndarray, ours: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: white both valid, black both holes, red hole only in ours, blue hole
    only in the sensor's depth."""
    s, o = np.asarray(sensor) > 0, np.asarray(ours) > 0
    img = np.zeros((*s.shape, 3), np.uint8)
    img[s & o] = 255
    img[s & ~o] = (220, 40, 40)
    img[~s & o] = (40, 80, 220)
    return img


def figure(cal, captures, n: int = 2) -> np.ndarray:
    """(H, W, 3) uint8 summary picture: for up to ``n`` captures, the real | simulated crop pair
    and the fitted matcher's hole map (the README's picture)."""
    import cv2

    rows = []
    for c, v in list(zip(captures, cal.verify_images))[:n]:
        pair = cv2.cvtColor(crop_pair(c.ir_l, v), cv2.COLOR_GRAY2RGB)
        holes = hole_map(c.disparity, raw_disparity(c.ir_l, c.ir_r, cal.rig))
        holes = cv2.resize(
            holes,
            (int(holes.shape[1] * pair.shape[0] / holes.shape[0]), pair.shape[0]),
            interpolation=cv2.INTER_NEAREST,
        )
        rows.append(np.hstack([pair, np.full((pair.shape[0], 6, 3), 255, np.uint8), holes]))
    w = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 6), (0, w - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    return np.vstack(rows)


def write_report(path, cal, captures, rig_path: str = "") -> None:
    """Write the HTML report of calibration ``cal`` (:class:`hiss_gen.calib.calibrate.Calibration`)
    of ``captures``. Atomic."""

    s = cal.summary()
    real, before, after = s["ir"]["real"], s["ir"]["before"], s["ir"]["verify"]
    rows = []
    for k in STAT_KEYS:

        def cell(v, ref=real[k]):
            if v is None or not np.isfinite(v):
                return "<td>-</td>"
            mark = ""
            if ref:
                ok = abs(v / ref - 1) <= 0.2
                mark = f" <span style='color:{'green' if ok else 'crimson'}'>{'within 20%' if ok else 'off'}</span>"
            return f"<td>{v:.2f}{mark}</td>"

        rows.append(
            f"<tr><th>{html.escape(STAT_LABELS[k])}</th><td>{real[k]:.2f}</td>{cell(before[k])}{cell(after[k])}</tr>"
        )
    m = s["matcher"]

    def mrow(n, d):
        return (
            f"<tr><th>{n}</th><td>{d['agree_1px']:.3f}</td><td>{d['hole_iou']:.3f}</td>"  # noqa: E731
            f"<td>{d['valid_ours']:.3f}</td><td>{d['valid_sensor']:.3f}</td></tr>"
        )

    crops = "".join(
        f"<figure>{_img(crop_pair(c.ir_l, v), 'real | simulated')}<figcaption>"
        f"{html.escape(c.name)}: real (left) | fitted simulation (right)</figcaption></figure>"
        for c, v in zip(captures, cal.verify_images)
    )
    vpool = pool(dot_stats(v) for v in cal.verify_images)
    hists = "".join(
        _img(histogram(getattr(cal.real, a), getattr(vpool, a), bins, lab), lab)
        for a, bins, lab in (
            ("areas", np.arange(0.5, 20.5, 1.0), "dot area (px): real grey, sim blue"),
            ("contrasts", np.linspace(1.0, 5.0, 33), "dot contrast: real grey, sim blue"),
            (
                "spacings",
                np.linspace(1.0, 10.0, 37),
                "nearest-dot spacing (px): real grey, sim blue",
            ),
        )
    )
    c0 = captures[0]
    holes = (
        _img(
            hole_map(
                c0.disparity,
                raw_disparity(
                    c0.ir_l, c0.ir_r, cal.rig.model_copy(update={"matcher": cal.start_rig.matcher})
                ),
            ),
            "start matcher",
        )
        + " "
        + _img(hole_map(c0.disparity, raw_disparity(c0.ir_l, c0.ir_r, cal.rig)), "fitted matcher")
    )
    page = f"""<!doctype html><html><head><meta charset='utf-8'><title>hiss-gen calibrate</title>
<style>body{{font-family:sans-serif;margin:1.5em}} table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}} th{{text-align:left}}
figure{{display:inline-block;margin:4px}} img{{image-rendering:pixelated}}</style></head><body>
<h1>Sensor calibration: {html.escape(cal.rig.name)}</h1>
<p>{len(captures)} capture(s) at {c0.ir_l.shape[1]}x{c0.ir_l.shape[0]}, start rig
<b>{html.escape(cal.start_rig.name)}</b>, {s["seconds"]} s. Rig file: <code>{html.escape(rig_path)}</code>.</p>
<h2>IR statistics</h2><table><tr><th>figure</th><th>real</th><th>start rig</th><th>fitted</th></tr>
{"".join(rows)}</table>
<p>Measured as SENSORS.md describes (central 60 %, sigma-4 background, top-hat threshold
max(3, 1 std), 1-60 px components). Simulated figures: renders of each capture's own geometry.</p>
<h2>Real and simulated IR (centre crops, 3x)</h2>{crops}
<h2>Histograms</h2>{hists}
<h2>Matcher</h2><table><tr><th></th><th>agree within 1 px</th><th>hole IoU</th><th>valid (ours)</th>
<th>valid (sensor)</th></tr>{mrow("plain OpenCV SGBM", m["plain_sgbm"])}{mrow("start rig", m["before"])}
{mrow("fitted", m["after"])}</table>
<p>Right of the sensor's own left band ({m["sensor_left_band_px"]} px). Fitted settings:
<code>{html.escape(str(cal.rig.matcher.model_dump(exclude_defaults=True)))}</code></p>
<h2>Hole maps ({html.escape(c0.name)})</h2><p>white: both valid, black: both holes, red: hole only in
ours, blue: hole only in the sensor's depth. Start matcher, then fitted.</p>{holes}
</body></html>
"""
    atomic_write_text(path, page)
