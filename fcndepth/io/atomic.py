"""Atomic, durable file writes: write a temporary file in the same folder, fsync it, rename it over the target.

The order is what makes a power loss leave the old file or the new one, never an empty one: the data is
flushed to the disk (``fsync`` of the file) before the rename makes the new name point at it, and the folder
is flushed after the rename so that the new name itself survives.
"""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from fcndepth.errors import DataError

# The errors a full disk or an exhausted quota gives (Windows has no EDQUOT).
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)})
# What a file system that cannot sync a folder (some network and FUSE mounts) answers to fsync on one.
_NO_FOLDER_SYNC_ERRNOS = frozenset({errno.EINVAL, errno.ENOTSUP, getattr(errno, "EOPNOTSUPP", errno.ENOTSUP)})


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_file(path: str | os.PathLike) -> None:
    """Flush the data of the closed file ``path`` to the disk (``os.fsync``)."""
    # Read-write, not read-only: Windows refuses to fsync a descriptor opened for reading.
    fd = os.open(path, os.O_RDWR)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_folder(folder: str | os.PathLike) -> None:
    """Flush the entries of ``folder`` (a rename or a new file in it) to the disk, where the OS allows it.

    POSIX systems fsync a folder opened read-only; Windows cannot open one (its renames are journaled by NTFS),
    and a file system that cannot sync folders is left to its own guarantees.
    """
    if not hasattr(os, "O_DIRECTORY"):
        return
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in _NO_FOLDER_SYNC_ERRNOS:
            raise
    finally:
        os.close(fd)


def _disk_full_errno(exc: BaseException | None) -> int | None:
    """Return the disk-full errno of ``exc`` or of an error it was raised from or while handling, else None."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if getattr(exc, "errno", None) in DISK_FULL_ERRNOS:
            return exc.errno
        exc = exc.__cause__ or exc.__context__
    return None


def write_failure_reason(exc: BaseException, folder: str | os.PathLike) -> str:
    """Return why writing into ``folder`` failed, in words: a full disk or quota by name, else the error itself.

    A full disk reaches the writer as ``OSError(ENOSPC)`` (``EDQUOT`` over a quota). torch, writing to a Python
    file, reports it as ``RuntimeError: ... unexpected pos N vs M`` raised while handling that ``OSError``; writing
    to a path it opens itself it keeps no errno, so for such a ``RuntimeError`` the free space of ``folder`` is
    given (call this while the failed file still holds its space).
    """
    code = _disk_full_errno(exc)
    if code is not None:
        return f"no space left on the device holding {folder} ({errno.errorcode[code]}: {os.strerror(code)})"
    if isinstance(exc, RuntimeError):
        try:
            free = f"{shutil.disk_usage(folder).free:,} bytes free in {folder}"
        except OSError:
            free = f"the free space of {folder} is unknown"
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return f"the writer failed ({first_line}), as torch does when the disk is full; {free}"
    return str(exc)


@contextmanager
def atomic_path(path: str | os.PathLike, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``, on error delete it.

    The temporary name keeps the target's suffix so that writers choosing a format by extension
    (Pillow, OpenCV, numpy) still do the right thing. The body must close the file it writes.

    Args:
        path: the target file.
        durable: fsync the written file before the rename and the folder after it, so that a power loss
            leaves the old file or the new one (False: atomic against crashes of this process only, for bulk
            files that something else verifies, at about 1-2 ms less per file here).

    Raises:
        DataError: if the target folder cannot be created or written.
        OSError: from the body's writes, the fsyncs or the rename (the target is then left as it was, unless
            only the folder's fsync after the rename failed).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    except OSError as exc:
        raise DataError(f"cannot write into folder {path.parent}: {exc}") from exc
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600 files; give the result the permissions a plain open() would have.
        os.chmod(tmp_path, 0o666 & ~_umask())
        if durable:
            fsync_file(tmp_path)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    if durable:
        fsync_folder(path.parent)


@contextmanager
def file_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive POSIX lock on the file ``path`` (created, with its folder, if missing) for the body.

    Serialises jobs that would otherwise write the same files at once (two renders of one dataset, two
    trainings of one cached model, two aggregations of one multirun). Where ``fcntl`` is missing (Windows)
    the body runs unlocked.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:
        yield
        return
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably (:func:`atomic_path`).

    Raises:
        DataError: naming ``path`` (and a full disk as such) if it cannot be written; ``path`` is left as it was.
    """
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
    except OSError as exc:
        raise DataError(f"cannot write {path}: {write_failure_reason(exc, path.parent)}") from exc


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically and durably (:func:`write_bytes_atomic`)."""
    write_bytes_atomic(path, text.encode("utf-8"))


def json_ready(obj: Any) -> Any:
    """Return ``obj`` with every non-finite float (NaN, ±inf) as None and numpy scalars and arrays as plain values.

    JSON has no NaN: Python writes a bare ``NaN`` that strict parsers (``jq``, JavaScript, most other languages)
    refuse. A metric that has no value (an alarm precision without alarms, a boundary error without edges) is
    written as ``null``; readers take ``null`` as missing.
    """
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if hasattr(obj, "tolist") and type(obj).__module__ == "numpy":  # numpy scalars and arrays
        return json_ready(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented, key-sorted, strict JSON to ``path`` atomically and durably.

    Non-finite floats become ``null`` (:func:`json_ready`), so every file parses with a strict JSON parser; the
    write itself is :func:`write_bytes_atomic`'s.
    """
    text = json.dumps(json_ready(obj), indent=2, sort_keys=True, default=str, allow_nan=False)
    write_text_atomic(path, text + "\n")


def read_json(path: str | os.PathLike) -> Any:
    """Return the parsed JSON in ``path``.

    Raises:
        DataError: naming the file if it is missing or not valid JSON.
    """
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise DataError(f"missing file {path}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"corrupt JSON in {path}: {exc}") from exc
