"""``task=bench_flow``: milliseconds per frame pair of each flow backend at each size, on this CPU, as a table.

Frames are a textured image and its copy moved by a known small rotation and translation
(:mod:`fcndepth.flow.synthetic`), or Middlebury RubberWhale resized (``task.frames=middlebury``); the
end-point error against the known motion is printed too, as a sanity check that the timed work is real.
Each backend is called ``warmup`` times untimed, then up to ``repeats`` times (stopping early once
``max_seconds`` have been spent, so TV-L1 at KITTI size stays bounded); the table gives the median and
the minimum of the wall time, and the median CPU time of the process. Wall timings depend on the load of
the machine: rerun on a quiet one before quoting them; on a shared one the minimum and the CPU time are the
better guides.

``torch_threads`` sets PyTorch's intra-op threads for the run (the input checks and the grayscale
conversion are PyTorch ops). On a machine shared with other jobs, two threads can make a 1 ms call take a
scheduler slice (hundreds of ms) while one waits for the other to be scheduled; ``torch_threads=1``
avoids that there.

A backend entry may change constructor arguments: ``dis@num_threads=2`` is ``conf/flow/dis.yaml`` with
``num_threads: 2``.
"""

from __future__ import annotations

import logging
import os
import statistics
import time
from typing import Any

import cv2
import torch
import torch.nn.functional as F
import yaml
from hydra.utils import instantiate
from omegaconf import DictConfig
from tqdm import tqdm

from fcndepth.errors import ConfigError
from fcndepth.eval.tables import write_tables
from fcndepth.flow.middlebury import load_middlebury_pair
from fcndepth.flow.registry import backend_config
from fcndepth.flow.synthetic import rotation_flow, textured_image, translation_flow, warp_pair
from fcndepth.speed.threads import torch_threads
from fcndepth.tasks import output_dir

log = logging.getLogger(__name__)

COLUMNS = ("flow", "height", "width", "ms_median", "ms_min", "cpu_ms_median", "hz", "n_timed", "epe_px")


def parse_entry(entry: str, root: DictConfig) -> Any:
    """Return the backend an entry names: ``name`` or ``name@key=value,key=value`` (values parsed as YAML).

    Raises:
        ConfigError: for an unknown backend name or a malformed override.
    """
    name, _, overrides = str(entry).partition("@")
    node = backend_config(name, root)
    for item in filter(None, overrides.split(",")):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"task.backends: malformed override {item!r} in {entry!r}; expected key=value")
        if key not in node:
            raise ConfigError(f"task.backends: {name} has no setting {key!r}; it has {sorted(node)}")
        node[key] = yaml.safe_load(value)
    return instantiate(node)


def bench_pair(frames: str, height: int, width: int, root: DictConfig) -> tuple[torch.Tensor, ...]:
    """Return ``(image_t, image_prev, flow_gt)`` of one (1, 3, H, W) benchmark pair with known flow.

    Raises:
        ConfigError: for an unknown ``frames`` kind.
    """
    if frames == "synthetic":
        prev = textured_image(height, width, seed=int(root.get("seed", 0)))
        # A 2 degree roll plus a (3, -1) px shift: up to ~15 px of motion at KITTI size, like driving.
        flow = rotation_flow(height, width, 2.0) + translation_flow(height, width, 3.0, -1.0)
        image_t, prev = warp_pair(prev, flow)
        return image_t.contiguous(), prev.contiguous(), flow
    if frames == "middlebury":
        item = load_middlebury_pair(root.task.middlebury_dir)
        sy, sx = height / item["image_t"].shape[1], width / item["image_t"].shape[2]
        resize = lambda x: F.interpolate(x[None], size=(height, width), mode="bilinear", align_corners=False)  # noqa: E731
        flow = resize(item["flow_gt"]) * torch.tensor([sx, sy]).view(1, 2, 1, 1)
        return resize(item["image_t"]).clamp(0, 1), resize(item["image_prev"]).clamp(0, 1), flow
    raise ConfigError(f"task.frames: expected synthetic or middlebury, got {frames!r}")


def time_backend(backend: Any, image_t: torch.Tensor, image_prev: torch.Tensor, task: DictConfig) -> dict[str, Any]:
    """Return the median and minimum wall milliseconds per call, the median CPU milliseconds, the count, the flow.

    CPU time (``time.process_time``, summed over the process's threads) is what the call cost this process;
    on a loaded machine it stays close to the quiet-machine wall time of a one-thread backend while the
    wall time grows with the load.
    """
    batch = {"flow_gt": torch.zeros(1, 2, *image_t.shape[-2:])}
    for _ in range(int(task.warmup)):
        backend(image_t, image_prev, batch)
    times, cpu_times, spent, flow = [], [], 0.0, None
    while len(times) < int(task.repeats) and (not times or spent < float(task.max_seconds)):
        start, start_cpu = time.perf_counter(), time.process_time()
        flow = backend(image_t, image_prev, batch)
        times.append(1000.0 * (time.perf_counter() - start))
        cpu_times.append(1000.0 * (time.process_time() - start_cpu))
        spent += times[-1] / 1000.0
    ms = statistics.median(times)
    return {"ms_median": ms, "ms_min": min(times), "cpu_ms_median": statistics.median(cpu_times),
            "hz": 1000.0 / ms, "n_timed": len(times), "flow": flow}


def bench_one(name: str, backend: Any, pair: tuple[torch.Tensor, ...], task: DictConfig) -> dict[str, Any]:
    """Return one table row: timings of ``backend`` on ``pair`` and its EPE against the known flow."""
    image_t, image_prev, flow_gt = pair
    h, w = image_t.shape[-2:]
    res = time_backend(backend, image_t, image_prev, task)
    flow = res.pop("flow")
    margin = max(4, min(h, w) // 16)
    epe = (flow - flow_gt).norm(dim=1)[:, margin:-margin, margin:-margin].mean().item()
    log.info("%s at %dx%d: %.2f ms", name, h, w, res["ms_median"])
    return {"flow": name, "height": h, "width": w, **res, "epe_px": epe}


def run(cfg: DictConfig) -> dict[str, Any]:
    """Time every backend of ``cfg.task.backends`` at every size of ``cfg.task.sizes``; write and print the table.

    Writes ``bench_flow.{md,csv,tex,json}`` into the run's output folder.

    Returns:
        ``{"rows": [...], "tables": {format: path}}``.

    Raises:
        ConfigError: for an unknown backend, a malformed size, an unknown frames kind, or a bad thread count.
    """
    task = cfg.task
    sizes = []
    for size in task.sizes:
        if len(size) != 2 or min(int(s) for s in size) < 16:
            raise ConfigError(f"task.sizes: expected [height, width] pairs of at least 16 px, got {list(size)}")
        sizes.append((int(size[0]), int(size[1])))
    threads = task.torch_threads
    if threads is not None and int(threads) < 1:
        raise ConfigError(f"task.torch_threads: expected an integer >= 1 or null, got {threads}")
    backends = {str(entry): parse_entry(entry, cfg) for entry in task.backends}
    pairs = {size: bench_pair(task.frames, *size, cfg) for size in sizes}
    with torch_threads(threads):
        rows = [bench_one(name, backends[name], pairs[size], task)
                for name, size in tqdm([(n, s) for s in sizes for n in backends], desc="bench_flow", unit="run")]
        used_threads = torch.get_num_threads()
    caption = (
        f"Flow backends, ms per frame pair (batch 1; median and minimum of up to {task.repeats} calls after "
        f"{task.warmup} warm-up calls, at most {task.max_seconds} s each) on {os.cpu_count()} CPU cores "
        f"(torch threads {used_threads}; OpenCV threads as each backend sets them, last "
        f"{cv2.getNumThreads()}). Frames: {task.frames} (known motion; epe_px is the end-point error against "
        "it, inside a border). Includes input checks and the conversion to 8-bit/float grayscale. "
        "cpu_ms: process CPU time, all threads. Wall timings are noisy on a shared machine."
    )
    tables = write_tables(output_dir(cfg) / "bench_flow", rows, COLUMNS, caption, digits=3)
    print(tables["md"].read_text(encoding="utf-8"))
    return {"rows": rows, "tables": {k: str(v) for k, v in tables.items()}}
