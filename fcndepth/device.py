"""Device and precision choice: CUDA where present, bf16 autocast where the CPU has AMX / AVX-512 bf16."""

from __future__ import annotations

import contextlib
import functools
import threading
from collections.abc import Callable, Iterator
from typing import Any

import torch

from fcndepth.errors import ConfigError


def resolve_device(name: str = "auto") -> torch.device:
    """Return the torch device for a config value: ``auto`` (CUDA if available, else CPU), ``cpu``, ``cuda[:N]``."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError as exc:
        raise ConfigError(f"device: unknown device {name!r}; use auto, cpu or cuda[:N]") from exc
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device: {name!r} requested but CUDA is not available on this machine")
    return dev


def cpu_has_fast_bf16() -> bool:
    """Return True when oneDNN reports native bf16 support on this CPU (AVX-512 bf16 or AMX)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def bf16_available(device: torch.device) -> bool:
    """Return True when bf16 autocast is fast on ``device`` (a CUDA GPU with bf16, or a CPU with AMX/AVX-512 bf16)."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    return device.type == "cpu" and cpu_has_fast_bf16()


def choose_precision(requested: str, device: torch.device) -> str:
    """Return ``"bf16"`` or ``"fp32"`` for a config value ``auto`` / ``bf16`` / ``fp32``.

    ``auto`` picks bf16 where :func:`bf16_available`; an explicit ``bf16`` on a device without it raises.
    """
    if requested not in ("auto", "bf16", "fp32"):
        raise ConfigError(f"precision: expected auto, bf16 or fp32, got {requested!r}")
    if requested == "auto":
        return "bf16" if bf16_available(device) else "fp32"
    if requested == "bf16" and not bf16_available(device):
        raise ConfigError(f"precision: bf16 requested but {device} has no fast bf16 support; use fp32 or auto")
    return requested


@contextlib.contextmanager
def autocast(device: torch.device, precision: str) -> Iterator[None]:
    """Context manager running the body under bf16 autocast when ``precision == "bf16"``, else plainly."""
    if precision == "bf16":
        with torch.autocast(device_type=device.type, dtype=torch.bfloat16):
            yield
    else:
        yield


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the body with ``n`` torch intra-op threads (``None``: leave as is), restoring the count after.

    Small tensors (one frame) gain little from a second thread, and two OpenMP threads spin-waiting on a
    busy 2-core machine can be far slower than one; callers choose, and nothing leaks to later work.
    """
    before = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)


# glibc's mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_HEAP_TRIM_BYTES = 1 << 30
_malloc_tuned = False


def keep_freed_memory() -> bool:
    """Make glibc's malloc serve large CPU tensors from its heap and keep freed pages for reuse; return success.

    By default glibc gives every allocation above its mmap threshold (at most 32 MiB) fresh pages from the
    kernel and returns them on free, so each large temporary tensor pays a page fault per 4 KiB on first
    touch: on the 2-core reference machine a fresh 45 MB tensor (8 frames at 375×1242) costs 32 ms of CPU
    time to clone against 7 ms once its pages are reused. This sets ``M_MMAP_MAX = 0`` (no mmap chunks) and
    ``M_TRIM_THRESHOLD = 1 GiB`` (freed memory stays in the process), the tuning PyTorch's CPU performance
    guides reach with jemalloc or tcmalloc. The process keeps its peak memory until it exits. Returns False
    (and changes nothing) where the C library is not glibc. Idempotent.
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


_pools: dict[int, Any] = {}
_in_pool = threading.local()


def _pool_call(fn: Callable[[int], None], i: int) -> None:
    _in_pool.active = True
    try:
        fn(i)
    finally:
        _in_pool.active = False


def thread_map(fn: Callable[[int], None], count: int, workers: int | None = None) -> None:
    """Call ``fn(i)`` for ``i`` in ``range(count)`` on a shared pool of ``workers`` threads; re-raise any error.

    For per-image or per-plane work in libraries that release the GIL (OpenCV, libjpeg, numpy's large loops).
    ``workers`` defaults to PyTorch's intra-op thread count, so a limit set with ``torch.set_num_threads``
    (or :func:`torch_threads`) also bounds these threads; with one worker, or one item, the calls run inline.
    So do calls made from inside an item on a pool (an op that threads its images calling one that threads its
    chunks): waiting there on the same pool could deadlock it.
    """
    n = max(1, min(int(workers if workers is not None else torch.get_num_threads()), count))
    if n == 1 or getattr(_in_pool, "active", False):
        for i in range(count):
            fn(i)
        return
    if n not in _pools:
        from concurrent.futures import ThreadPoolExecutor

        _pools[n] = ThreadPoolExecutor(max_workers=n, thread_name_prefix=f"fcndepth-{n}")
    for _ in _pools[n].map(functools.partial(_pool_call, fn), range(count)):
        pass
