"""``task=bench_render``: frames per second of the virtual-city renderer at each size, as a table.

A frame is timed from its pose to its finished ground truth: ray casting, textures, shading with
shadows, effects, and the flow (with its occlusion mask) to the previous frame; optionally also the
writing of its files. The scene is the default city seen from a car (or drone) sequence; the table
reports how many objects lie within 200 m of the camera and how many the frame actually tested.
Wall-clock timings depend on the load of the machine: rerun on a quiet one before quoting them;
``cpu_ms_frame`` (process CPU time) is less sensitive to other processes and, with one thread, estimates
the quiet-machine time.
"""

from __future__ import annotations

import logging
import multiprocessing
import statistics
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from fcndepth.errors import ConfigError
from fcndepth.eval.tables import to_markdown, write_tables
from fcndepth.speed.threads import torch_threads
from fcndepth.tasks import output_dir
from fcndepth.virtual_city.config import GeneratorConfig
from fcndepth.virtual_city.raycast import screen_rects
from fcndepth.virtual_city.sequence import make_renderer, plan_sequence, render_frames
from fcndepth.virtual_city.writer import write_frame

log = logging.getLogger(__name__)

COLUMNS = ("height", "width", "workers", "objects_200m", "objects_tested", "ms_frame", "fps", "cpu_ms_frame",
           "ms_write", "fps_with_write", "setup_s")


def bench_size(height: int, width: int, frames: int, warmup: int, seed: int, drone: bool, write: bool) -> dict:
    """Return one table row: timings of ``frames`` frames at ``height`` × ``width``."""
    cfg = GeneratorConfig(height=height, width=width, sequences={"bench": 1}, frames_per_sequence=frames + warmup,
                          seed=seed, drone_fraction=1.0 if drone else 0.0)
    t0 = time.perf_counter()
    plan = plan_sequence(cfg, "bench", 0)
    make_renderer(cfg, plan)  # the shadow map, built once per sequence
    setup_s = time.perf_counter() - t0
    prims = plan.world.prims
    poses = plan.poses()
    near = [int(((prims.center - torch.as_tensor(p[:3, 3], dtype=torch.float32)).norm(dim=1) < 200).sum())
            for p in poses]
    K = torch.as_tensor(plan.K, dtype=torch.float32)
    tested = [len(screen_rects(prims, K, torch.as_tensor(np.linalg.inv(p), dtype=torch.float32), height, width,
                               cfg.render_distance_m)[0]) for p in poses]
    times, cpu_times, write_times = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        it = render_frames(cfg, plan)
        for i in range(plan.num_frames):
            t0, c0 = time.perf_counter(), time.process_time()
            frame = next(it)
            t1, c1 = time.perf_counter(), time.process_time()
            if write:
                write_frame(Path(tmp), i, frame, cfg.max_depth_m)
            t2 = time.perf_counter()
            if i > warmup:  # frame 0 has no flow to compute; warm-up frames fill caches
                times.append(t1 - t0)
                cpu_times.append(c1 - c0)
                write_times.append(t2 - t1)
    ms = 1000 * statistics.median(times)
    ms_write = 1000 * statistics.median(write_times) if write else float("nan")
    return {
        "height": height, "width": width, "objects_200m": int(np.mean(near)), "objects_tested": int(np.mean(tested)),
        "ms_frame": ms, "fps": 1000 / ms, "cpu_ms_frame": 1000 * statistics.median(cpu_times), "ms_write": ms_write,
        "fps_with_write": 1000 / (ms + ms_write) if write else float("nan"), "setup_s": setup_s,
    }


_BARRIER = None


def _init_worker(barrier) -> None:
    global _BARRIER
    _BARRIER = barrier


def _worker_frames(height: int, width: int, frames: int, warmup: int, seed: int, drone: bool) -> tuple[float, float]:
    """Render ``warmup`` then ``frames`` frames of sequence ``seed`` in one thread; return (start, end) times."""
    with torch_threads(1):
        cfg = GeneratorConfig(height=height, width=width, sequences={"bench": 1},
                              frames_per_sequence=frames + warmup, seed=seed, drone_fraction=1.0 if drone else 0.0)
        it = render_frames(cfg, plan_sequence(cfg, "bench", 0))
        for _ in range(warmup + 1):
            next(it)
        _BARRIER.wait()
        start = time.time()
        for _ in range(frames):
            next(it)
        return start, time.time()


def bench_workers(height: int, width: int, frames: int, warmup: int, seed: int, drone: bool, workers: int) -> dict:
    """Return a table row: frames per second of ``workers`` single-threaded processes rendering together."""
    ctx = multiprocessing.get_context("spawn")
    barrier = ctx.Barrier(workers)
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(barrier,)) as pool:
        spans = list(pool.map(_worker_frames, *zip(*[(height, width, frames, warmup, seed + k, drone)
                                                     for k in range(workers)])))
    wall = max(e for _, e in spans) - min(s for s, _ in spans)
    fps = workers * frames / wall
    return {"height": height, "width": width, "workers": workers, "ms_frame": 1000 / fps, "fps": fps}


def run(cfg: DictConfig) -> dict[str, Any]:
    """Time the renderer at every ``task.sizes`` entry; print and write the table; return its rows."""
    t = cfg.task
    if t.camera not in ("car", "drone"):
        raise ConfigError(f"task.camera: expected car or drone, got {t.camera!r}")
    if int(t.frames) < 1 or int(t.warmup) < 0:
        raise ConfigError(f"task.frames >= 1 and task.warmup >= 0 expected, got {t.frames} and {t.warmup}")
    threads = int(t.threads) if t.threads is not None else torch.get_num_threads()
    rows = []
    with torch_threads(threads):
        for size in t.sizes:
            h, w = (int(v) for v in size)
            log.info("timing %d x %d", h, w)
            rows.append({"workers": 1, **bench_size(h, w, int(t.frames), int(t.warmup), int(t.seed),
                                                    t.camera == "drone", t.write)})
            if int(t.workers) > 1:
                rows.append(bench_workers(h, w, int(t.frames), int(t.warmup), int(t.seed), t.camera == "drone",
                                          int(t.workers)))
    caption = (f"Virtual-city renderer, {t.camera} camera, median of {t.frames} frames after {t.warmup} warm-up, "
               f"{threads} torch thread(s) (workers > 1: that many single-threaded processes together, as "
               "task=prepare renders), ground truth (depth, range, class, flow + validity) and effects included; "
               "cpu_ms_frame: process CPU time per frame (all threads; robust to other load); "
               "ms_write: PNG encoding of the frame's files; setup_s: city, trajectory and shadow map once per "
               "sequence.")
    print(to_markdown(rows, COLUMNS, caption, digits=1))
    write_tables(output_dir(cfg) / "bench_render", rows, COLUMNS, caption, digits=1)
    return {"rows": rows}
