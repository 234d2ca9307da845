"""hiss-gen validate / info / pack on a synthetic dataset: exit codes, JSON, the HTML report."""

import json
import re

from hiss_gen.cli.main import main


def test_validate_clean_json_and_report(base_dataset, tmp_path, capsys):
    report = tmp_path / "report.html"
    assert (
        main(["validate", str(base_dataset), "--workers", "1", "--json", "--report", str(report)])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is True and out["frames"] == 12 and out["problems"] == []
    assert set(out["stats"]["splits"]) <= {"train", "val", "test"}
    html = report.read_text()
    # self-contained: inline charts and thumbnails, nothing fetched
    assert html.count("data:image/png;base64,") >= 8 and "<svg" in html
    assert not re.search(r"(src|href)=['\"]https?://", html)
    for title in (
        "GT depth histogram",
        "Material-class pixel fractions",
        "Raw-depth hole rate per class",
        "Raw-depth failure rate per class",
        "Raw disparity EPE per class",
        "Images per recipe",
        "Contact sheet",
    ):
        assert title in html


def test_validate_reports_problems_and_exits_1(dataset_copy, capsys):
    p = sorted(dataset_copy.rglob("*_ir_l.png"))[0]
    p.write_bytes(p.read_bytes()[:30])
    assert main(["validate", str(dataset_copy), "--workers", "1"]) == 1
    text = capsys.readouterr().out
    assert "decode" in text and p.name in text and "FAILED" in text


def test_info(base_dataset, capsys):
    assert main(["info", str(base_dataset)]) == 0
    text = capsys.readouterr().out
    assert "layout both" in text and "6 done, 0 failed" in text and "camera d415: 64x36" in text
    assert main(["info", str(base_dataset), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["counts"]["frames"] == 12 and info["shards"]["count"] >= 3


def test_pack_cli(base_dataset, tmp_path, capsys):
    out = tmp_path / "packed"
    assert (
        main(
            [
                "pack",
                str(base_dataset),
                "--out",
                str(out),
                "--max-samples",
                "5",
                "--max-size",
                "10M",
            ]
        )
        == 0
    )
    assert "12 samples" in capsys.readouterr().out
    m = json.loads((out / "manifest.json").read_text())
    assert sum(s["samples"] for s in m["shards"]) == 12
    assert main(["validate", str(out), "--workers", "1"]) == 0
    assert main(["pack", str(tmp_path / "nope")]) == 2
