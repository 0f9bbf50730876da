"""fcndepth.speed.runtime: large tensors come from glibc's heap once tuned; the entry point applies ``runtime``."""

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
    from fcndepth.speed.runtime import keep_freed_memory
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
def test_apply_runtime_follows_the_setting(setting, compose_cfg, monkeypatch) -> None:
    import fcndepth.speed.runtime as runtime

    calls = []
    monkeypatch.setattr(runtime, "keep_freed_memory", lambda: calls.append(1) or True)
    cfg = compose_cfg([f"runtime.malloc_keep_freed={str(setting).lower()}"])
    assert runtime.apply_runtime(cfg.runtime) == {"malloc_keep_freed": setting}
    assert calls == ([1] if setting else [])
    assert runtime.apply_runtime(None) == {"malloc_keep_freed": False} and len(calls) == int(setting)


def test_the_entry_point_applies_runtime_and_records_choices(tmp_path) -> None:
    # A fresh interpreter: the allocator setting is process-wide. task=aggregate over an empty folder is the
    # cheapest task; the probe reads the allocator flag and the choices the entry point recorded.
    script = (
        "import sys, fcndepth.__main__ as m, fcndepth.speed.runtime as r, fcndepth.tasks as t\n"
        "seen = {}\n"
        "def fake(cfg):\n"
        "    seen.update(tuned=r._malloc_tuned, model=cfg.choices.model, task=cfg.choices.task)\n"
        "    return {}\n"
        "m.run_task = fake\n"
        "sys.argv = ['fcndepth', 'model=fcn_image', 'task=aggregate', f'hydra.run.dir={sys.argv[1]}']\n"
        "m.main()\n"
        "print(seen)\n"
    )
    out = subprocess.run([sys.executable, "-c", script, str(tmp_path / "run")], capture_output=True, text=True,
                         check=True)
    assert f"'tuned': {GLIBC}, 'model': 'fcn_image', 'task': 'aggregate'" in out.stdout
