"""dpcn.atomic: a failed write leaves the previous file whole, and no temporary file."""

from __future__ import annotations

import pytest

from dpcn.atomic import atomic_open, check_writable, write_text


def test_failed_write_keeps_the_old_file(tmp_path):
    p = tmp_path / "r.json"
    write_text(p, "old\n")
    with pytest.raises(OSError, match="disk full"):
        with atomic_open(p) as f:
            f.write("new, half written")
            raise OSError(28, "disk full")
    assert p.read_text() == "old\n"
    assert [q.name for q in tmp_path.iterdir()] == ["r.json"]
    write_text(p, "new\n")
    assert p.read_text() == "new\n"


def test_checkpoint_save_is_atomic(tmp_path, monkeypatch):
    import torch

    from dpcn.nets import checkpoint

    p = tmp_path / "ckpt_1.pt"
    checkpoint.save({"a": 1}, p)

    def broken(obj, fh):
        fh.write(b"PK\x03\x04 truncated")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", broken)
    with pytest.raises(OSError):
        checkpoint.save({"a": 2}, p)
    monkeypatch.undo()
    assert torch.load(p, weights_only=True) == {"a": 1}


def test_a_folder_that_cannot_hold_the_file_names_the_file_not_its_temporary(tmp_path):
    # As a read-only folder does (this test may run as root, who writes those): the
    # temporary file cannot be made, and the error names the file asked for.
    parent = tmp_path / "a-file"
    parent.write_text("")
    with pytest.raises(OSError) as e:
        write_text(parent / "w.safetensors", "x")
    assert e.value.filename == str(parent / "w.safetensors")
    assert "cannot write here" in str(e.value) and ".tmp" not in str(e.value)


def test_check_writable(tmp_path):
    with pytest.raises(IsADirectoryError):
        check_writable(tmp_path)
    check_writable(tmp_path / "new" / "x.json")  # makes the parent
    assert (tmp_path / "new").is_dir()
