"""The shared thread pool for per-image and per-plane CPU work, and a scoped PyTorch thread count.

Libraries that release the GIL (OpenCV, libjpeg, numpy's large loops) run image by image or plane by plane in
one pool of Python threads (:func:`thread_map`), sized by PyTorch's intra-op thread count, so that one limit
(``torch.set_num_threads``, or :func:`torch_threads` around a run) bounds both.
"""

from __future__ import annotations

import contextlib
import functools
import threading
from collections.abc import Callable, Iterator
from typing import Any

import torch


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

    Args:
        fn: the work for item ``i``; it must only touch what belongs to item ``i``.
        count: the number of items.
        workers: the pool's size (default: ``torch.get_num_threads()``), at most ``count``.

    Raises:
        Exception: whatever the first failing call (in item order) raised.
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
