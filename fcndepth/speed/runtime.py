"""Process-wide runtime settings, applied once by the entry point from the ``runtime`` config node.

Nothing below the entry point (``python -m fcndepth``) changes process-wide state: library code called from a
notebook or a test runs with the C library's and torch's defaults unless the caller applies these itself.

- ``runtime.malloc_keep_freed`` (:func:`keep_freed_memory`): glibc serves large CPU tensors from its heap and
  keeps freed pages for reuse. Measured figures: ``docs/performance.md``.
"""

from __future__ import annotations

import logging
from typing import Any

log = logging.getLogger(__name__)

# glibc's mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_HEAP_TRIM_BYTES = 1 << 30
_malloc_tuned = False


def keep_freed_memory() -> bool:
    """Make glibc's malloc serve large CPU tensors from its heap and keep freed pages for reuse; return success.

    By default glibc gives every allocation above its mmap threshold (at most 32 MiB) fresh pages from the
    kernel and returns them on free, so each large temporary tensor pays a page fault per 4 KiB on first touch.
    This sets ``M_MMAP_MAX = 0`` (no mmap chunks) and ``M_TRIM_THRESHOLD = 1 GiB`` (freed memory stays in the
    process), the tuning PyTorch's CPU performance guides reach with jemalloc or tcmalloc. The process keeps its
    peak memory until it exits. Returns False (and changes nothing) where the C library is not glibc. Idempotent.
    """
    global _malloc_tuned
    if _malloc_tuned:
        return True
    import ctypes
    import ctypes.util
    import platform

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        ok = bool(libc.mallopt(_M_MMAP_MAX, 0)) and bool(libc.mallopt(_M_TRIM_THRESHOLD, _HEAP_TRIM_BYTES))
    except (OSError, AttributeError):
        return False
    _malloc_tuned = ok
    return ok


def apply_runtime(settings: Any) -> dict[str, bool]:
    """Apply the ``runtime`` config node (a mapping, or None for none); return what was switched on.

    Args:
        settings: ``cfg.runtime``: ``malloc_keep_freed`` (bool).
    """
    applied = {"malloc_keep_freed": False}
    if settings is not None and bool(settings.get("malloc_keep_freed", False)):
        applied["malloc_keep_freed"] = keep_freed_memory()
        if not applied["malloc_keep_freed"]:
            log.info("runtime.malloc_keep_freed: not glibc; the C library's allocator settings are left as they are")
    return applied
