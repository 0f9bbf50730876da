"""Atomic writes are durable: the file is fsync'ed before the rename, its folder after; failures keep the old file."""

from __future__ import annotations

import errno
import json
import os
import stat

import numpy as np
import pytest

from fcndepth.checkpoint import load_checkpoint, save_checkpoint
from fcndepth.errors import DataError
from fcndepth.io.atomic import atomic_path, write_json_atomic
from fcndepth.io.png import write_depth_png
from tests.training_helpers import SMALL_MODEL, meta, small_model

POSIX_FOLDERS = pytest.mark.skipif(not hasattr(os, "O_DIRECTORY"), reason="folders cannot be fsync'ed here")


def _write_json(path):
    write_json_atomic(path, {"complete": True, "frames": 3})


def _write_checkpoint(path):
    save_checkpoint(path, {"model": small_model(0).state_dict(), "model_config": dict(SMALL_MODEL), "meta": meta()})


def _write_png(path):
    write_depth_png(path, np.full((4, 6), 2.0), np.ones((4, 6), bool))


# A dataset marker or a result (JSON), a checkpoint, a frame written through atomic_path by another module.
WRITERS = {"marker_or_result.json": _write_json, "last.pt": _write_checkpoint, "depth.png": _write_png}


@pytest.fixture
def recorded(monkeypatch):
    """Record, in order, each fsync (inode, whether a folder, size) and each rename the writers make."""
    events: list[tuple] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        st = os.fstat(fd)
        events.append(("fsync", st.st_ino, stat.S_ISDIR(st.st_mode), st.st_size))
        real_fsync(fd)

    def replace(src, dst):
        events.append(("replace", os.path.basename(src), os.path.basename(dst)))
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    return events


@POSIX_FOLDERS
@pytest.mark.parametrize("name", sorted(WRITERS))
def test_the_whole_file_is_fsynced_before_the_rename_and_the_folder_after(tmp_path, recorded, name):
    target = tmp_path / name
    WRITERS[name](target)
    final = target.stat()
    assert [e[0] for e in recorded] == ["fsync", "replace", "fsync"], recorded
    (_, file_ino, file_is_dir, size), (_, tmp_name, dst_name), (_, dir_ino, dir_is_dir, _) = recorded
    # The fsync'ed file is the one the rename put in place (same inode), already at its full size.
    assert (file_ino, file_is_dir, size) == (final.st_ino, False, final.st_size)
    assert tmp_name.startswith(f".{target.stem}.") and dst_name == name
    assert (dir_ino, dir_is_dir) == (tmp_path.stat().st_ino, True)


def test_durable_false_renames_without_fsync(tmp_path, recorded):
    with atomic_path(tmp_path / "frame.bin", durable=False) as tmp:
        tmp.write_bytes(b"frame")
    assert [e[0] for e in recorded] == ["replace"]
    assert (tmp_path / "frame.bin").read_bytes() == b"frame"


def test_a_full_disk_at_fsync_keeps_the_old_file(tmp_path, monkeypatch):
    # File systems with delayed allocation (ext4, XFS, NFS) may report the lack of space only at fsync.
    target = tmp_path / "complete.json"
    write_json_atomic(target, {"frames": 1})
    before = target.read_bytes()

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(DataError, match=rf"cannot write {target}: no space left on the device holding {tmp_path} "
                                         r"\(ENOSPC: No space left on device\)"):
        write_json_atomic(target, {"frames": 2})
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["complete.json"]


@POSIX_FOLDERS
@pytest.mark.parametrize("code", [errno.EINVAL, errno.ENOTSUP])
def test_a_file_system_that_cannot_sync_folders_still_writes(tmp_path, monkeypatch, code):
    real_fsync = os.fsync

    def no_folder_sync(fd):
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(code, os.strerror(code))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", no_folder_sync)
    write_json_atomic(tmp_path / "r.json", {"a": 1})
    assert json.loads((tmp_path / "r.json").read_text()) == {"a": 1}


@POSIX_FOLDERS
def test_another_folder_fsync_error_is_raised(tmp_path, monkeypatch):
    real_fsync = os.fsync

    def failing_folder(fd):
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", failing_folder)
    with pytest.raises(DataError, match=rf"cannot write {tmp_path / 'r.json'}: \[Errno {errno.EIO}\]"):
        write_json_atomic(tmp_path / "r.json", {"a": 1})


def test_a_checkpoint_is_complete_when_fsynced(tmp_path, monkeypatch):
    # Read the temporary file back at the moment of its fsync: it must already load as the whole checkpoint.
    real_fsync, seen = os.fsync, []

    def fsync(fd):
        if not stat.S_ISDIR(os.fstat(fd).st_mode):
            tmp = next(p for p in tmp_path.iterdir() if p.name.startswith(".last."))
            seen.append(load_checkpoint(tmp)["meta"]["model_name"])
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    _write_checkpoint(tmp_path / "last.pt")
    assert seen == ["small"]


def test_json_is_strict_with_missing_values_as_null(tmp_path):
    import json

    import numpy as np

    from fcndepth.io.atomic import read_json, write_json_atomic

    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    obj = {"nan": float("nan"), "inf": float("-inf"), "f32": np.float32("nan"), "i64": np.int64(7),
           "kept": 0.1 + 0.2, "nested": [{"a": (1.5, float("inf"))}], "array": np.array([1.0, np.nan])}
    path = tmp_path / "m.json"
    write_json_atomic(path, obj)
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text, parse_constant=refuse)  # what jq or JavaScript accept
    assert back == {"nan": None, "inf": None, "f32": None, "i64": 7, "kept": 0.1 + 0.2,
                    "nested": [{"a": [1.5, None]}], "array": [1.0, None]}
    assert read_json(path) == back
