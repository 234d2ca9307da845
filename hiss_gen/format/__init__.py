"""The frame format both halves read and write through: :mod:`.schema` (keys, dtypes, units,
file and member names, class codes), :mod:`.codecs` (EXR, PNG, PFM from memory), :mod:`.meta`
(the per-frame ``meta.json``: camera, rig poses, objects) and :mod:`.shards` (WebDataset tar
shards: write, iterate with hashing, decode).

It imports only :mod:`hiss_gen.errors`, :mod:`hiss_gen.io` and (for the rig type of ``meta``)
:mod:`hiss_gen.spec`, so every stage above ``spec`` and ``d3roma`` can use it without the
generator's heavy stages.
"""
