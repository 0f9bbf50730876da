"""fcndepth.speed.threads: the shared thread pool runs every item, re-raises, never deadlocks when nested, and
follows PyTorch's thread count (torch_threads)."""

from __future__ import annotations

import threading

import pytest
import torch

from fcndepth.speed.threads import thread_map, torch_threads


def test_thread_map_runs_every_item_and_reraises() -> None:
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


def test_torch_threads_restores_the_count() -> None:
    before = torch.get_num_threads()
    with pytest.raises(RuntimeError, match="inside"), torch_threads(2):
        assert torch.get_num_threads() == 2
        raise RuntimeError("inside")
    assert torch.get_num_threads() == before
    with torch_threads(None):
        assert torch.get_num_threads() == before
