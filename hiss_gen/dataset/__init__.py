"""Dataset I/O: frame schema, image codecs, folder writer (layout ``hiss``)."""
