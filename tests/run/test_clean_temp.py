"""Resume clean-up: only the temp halves of atomic writes are removed."""

from hiss_gen.io import atomic_write_bytes
from hiss_gen.run.dataset_run import clean_temp


def test_clean_temp_removes_only_write_debris(tmp_path):
    import os
    import tempfile

    d = tmp_path / "train" / "scene"
    d.mkdir(parents=True)
    # debris as the writers name it: io.atomic_write_* and the shard writer (mkstemp names)
    for fd, _ in (
        tempfile.mkstemp(dir=d, prefix="0000_depth.tmp", suffix=".exr"),
        tempfile.mkstemp(dir=tmp_path, prefix="train-000000.tar.tmp"),
    ):
        os.close(fd)
    (tmp_path / "COMMIT.tmp").write_text("x")
    keep = [d / "notes.tmpfiles.csv", d / "0000_depth.exr", tmp_path / "manifest.json"]
    for p in keep:
        p.write_text("keep")
    atomic_write_bytes(d / "0000_ir_l.png", b"png")
    assert clean_temp(tmp_path) == 3
    assert all(p.is_file() for p in keep) and (d / "0000_ir_l.png").is_file()
