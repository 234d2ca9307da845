"""Fixtures of the d3roma evaluation / inference tests."""

import pytest


def rs_enumerate_text(sections, baseline=0.0547804273664951):
    """Text in the exact layout `rs-enumerate-devices -c` prints (tabs and all)."""
    out = [
        "Device info: ",
        "    Name                          : \tIntel RealSense D415",
        "",
        "Intrinsic Parameters:",
        "",
    ]
    for stream, (w, h), (ppx, ppy, fx, fy) in sections:
        out += [
            f' Intrinsic of "{stream}" / {w}x{h} / {{Y8}}',
            f"  Width:      \t{w}",
            f"  Height:     \t{h}",
            f"  PPX:        \t{ppx}",
            f"  PPY:        \t{ppy}",
            f"  Fx:         \t{fx}",
            f"  Fy:         \t{fy}",
            "  Distortion: \tBrown Conrady",
            "  Coeffs:     \t0  \t0  \t0  \t0  \t0  ",
            "  FOV (deg):  \t71.61 x 44.17",
            "",
        ]
    out += [
        "",
        "Extrinsic Parameters:",
        'Extrinsic from "Infrared 1"\t  To\t  "Infrared 1" :',
        " Rotation Matrix:",
        "   1             0             0",
        "   0             1             0",
        "   0             0             1",
        "",
        " Translation Vector: 0  0  0  ",
        "",
        'Extrinsic from "Infrared 1"\t  To\t  "Infrared 2" :',
        " Rotation Matrix:",
        "   1             0             0",
        "   0             1             0",
        "   0             0             1",
        "",
        f" Translation Vector: {-baseline}  0  0  ",
        "",
    ]
    return "\n".join(out)


@pytest.fixture
def rs_text():
    """Builder of `rs-enumerate-devices -c` text: rs_text([(stream, (w, h), (ppx, ppy, fx, fy))], baseline)."""
    return rs_enumerate_text
