"""The image codecs under d3roma's names: a thin view of :mod:`hiss_gen.format.codecs`, the one
EXR / PNG / PFM codec of both halves (decoders take a path or a shard member's bytes; writers
are atomic).

d3roma's conventions on top of it: ``read_exr`` returns one ``(H, W) float32`` map (the channel
the official D3RoMa loader reads, also from R,G,B files), and d3roma's PNGs use OpenCV's default
compression level (``level=None``).
"""

from __future__ import annotations

from functools import partial

from hiss_gen.format import codecs as _c

read_exr_channels = _c.decode_exr_channels
read_exr = _c.decode_exr_single
read_exr_rgb = _c.decode_exr_rgb
encode_exr = _c.encode_exr
write_exr = _c.write_exr
read_png = _c.decode_png
read_grey = _c.decode_grey
encode_png = partial(_c.encode_png, level=None)
write_png = partial(_c.write_png, level=None)
read_pfm = _c.decode_pfm
encode_pfm = _c.encode_pfm
write_pfm = _c.write_pfm
