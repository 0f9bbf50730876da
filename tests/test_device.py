"""fcndepth.device.keep_freed_memory: large tensors come from glibc's heap, not fresh mmap regions."""

from __future__ import annotations

import ctypes
import ctypes.util
import platform
import subprocess
import sys

import pytest

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

# Run in a fresh interpreter: the setting is process-wide and must not leak into the rest of the suite's
# measurements of the default allocator.
PROBE = """
import ctypes, ctypes.util, sys
import torch

class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                               "fsmblks", "uordblks", "fordblks", "keepcost")]

libc = ctypes.CDLL(ctypes.util.find_library("c"))
libc.mallinfo2.restype = MallInfo2
tune = sys.argv[1] == "1"
if tune:
    from fcndepth.device import keep_freed_memory
    assert keep_freed_memory() and keep_freed_memory()
x = torch.empty(64 << 20, dtype=torch.uint8)  # 64 MiB, above any mmap threshold
x.fill_(1)
print(libc.mallinfo2().hblkhd >= (64 << 20))
"""


def _mmapped(tune: bool) -> bool:
    out = subprocess.run([sys.executable, "-c", PROBE, "1" if tune else "0"], capture_output=True, text=True,
                         check=True)
    return out.stdout.strip() == "True"


@pytest.mark.skipif(not GLIBC, reason="keep_freed_memory tunes glibc's malloc; this C library is not glibc")
def test_large_tensors_come_from_the_heap_once_tuned() -> None:
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    if not hasattr(libc, "mallinfo2"):
        pytest.skip("glibc before 2.33 has no mallinfo2 to observe the allocator")
    assert _mmapped(tune=False), "by default glibc serves a 64 MiB block with mmap"
    assert not _mmapped(tune=True), "after keep_freed_memory the block must come from the heap"


@pytest.mark.parametrize("setting", [True, False])
def test_run_task_applies_the_setting(setting, compose_cfg, monkeypatch) -> None:
    import fcndepth.device as device
    import fcndepth.tasks.aggregate as aggregate
    from fcndepth.tasks import run_task

    calls = []
    monkeypatch.setattr(device, "keep_freed_memory", lambda: calls.append(1) or True)
    monkeypatch.setattr(aggregate, "run", lambda cfg: {"ran": True})
    cfg = compose_cfg(["task=aggregate", f"malloc_keep_freed={str(setting).lower()}"])
    assert run_task(cfg) == {"ran": True}
    assert calls == ([1] if setting else [])


def test_thread_map_runs_every_item_and_reraises() -> None:
    import threading

    import torch

    from fcndepth.device import thread_map, torch_threads

    seen = [0] * 50
    names = set()

    def work(i: int) -> None:
        seen[i] += i
        names.add(threading.current_thread().name)

    thread_map(work, 50, workers=3)
    assert seen == list(range(50))
    assert any(n.startswith("fcndepth-3") for n in names)
    names.clear()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
        thread_map(work, 5)  # one PyTorch thread: inline, in the caller's thread
    assert names == {threading.current_thread().name}

    def fail(i: int) -> None:
        if i == 7:
            raise ValueError("item 7")

    with pytest.raises(ValueError, match="item 7"):
        thread_map(fail, 20, workers=2)


def test_thread_map_inside_a_pool_item_runs_inline() -> None:
    import threading

    from fcndepth.device import thread_map

    inner: dict[int, set[str]] = {}

    def outer(i: int) -> None:
        names: set[str] = set()
        # Two workers each waiting on the same 2-thread pool would deadlock; nested calls run in the item's thread.
        thread_map(lambda j: names.add(threading.current_thread().name), 8, workers=2)
        inner[i] = names | {threading.current_thread().name}

    done = threading.Event()
    runner = threading.Thread(target=lambda: (thread_map(outer, 4, workers=2), done.set()), daemon=True)
    runner.start()
    assert done.wait(timeout=30), "nested thread_map deadlocked"
    assert sorted(inner) == [0, 1, 2, 3]
    assert all(len(names) == 1 and next(iter(names)).startswith("fcndepth-2") for names in inner.values())
