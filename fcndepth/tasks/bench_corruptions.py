"""``task=bench_corruptions``: images/s of every corruption and severity against a per-image CPU reference.

Both sides corrupt the same frames in the same run: ours as one call of the pair corruption on ``batch_size``
images (``batch_size / 2`` pairs) on ``cfg.device``, the reference one uint8 image at a time with Pillow, numpy,
OpenCV or scikit-image (``fcndepth.speed.references``); a function corruption whose yaml names no reference is
timed alone, its row saying "no reference". Timings are the best and the median of ``repeats`` calls after a
warm-up; on a shared machine they are noisy, and the best is the more reproducible.
"""

from __future__ import annotations

import logging
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig
from PIL import Image
from tqdm import tqdm

from fcndepth.augment.registry import build_corruption, corruption_spec, known_corruptions, severity_params
from fcndepth.augment.weather import plasma_field
from fcndepth.device import resolve_device
from fcndepth.errors import ConfigError, DataError
from fcndepth.eval.tables import to_markdown, write_tables
from fcndepth.speed.references import has_reference, reference_for
from fcndepth.tasks import output_dir

log = logging.getLogger(__name__)

def load_frame(path: str | None, height: int, width: int, folder: str | None = None) -> tuple[np.ndarray, str]:
    """Return an (H, W, 3) uint8 frame resized to ``height`` x ``width`` and a description of its source.

    ``path`` names the frame; without it the first PNG of ``folder`` (KITTI frames) is used where there is one,
    else scikit-image's astronaut.
    """
    if path is not None:
        if not Path(path).is_file():
            raise DataError(f"task.image: no such file {path}")
        img, source = Image.open(path).convert("RGB"), str(path)
    else:
        kitti = sorted(Path(folder).glob("*.png")) if folder is not None and Path(folder).is_dir() else []
        if kitti:
            # Prefer a frame already at the requested size (KITTI has 375 x 1242 frames).
            sized = [p for p in kitti if Image.open(p).size == (width, height)]
            chosen = (sized or kitti)[0]
            img, source = Image.open(chosen).convert("RGB"), f"KITTI {chosen.name}"
        else:
            from skimage import data

            img, source = Image.fromarray(data.astronaut()), "scikit-image astronaut"
    if img.size != (width, height):
        img = img.resize((width, height), Image.BICUBIC)
        source += f" resized to {height}x{width}"
    return np.ascontiguousarray(np.asarray(img)), source


def _time_interleaved(fns: list[Callable[[], Any]], repeats: int, syncs: list[Callable[[], None]]
                      ) -> list[tuple[float, float]]:
    """Return (best, median) seconds of each of ``fns``, timed in turn within each repetition (after a warm-up).

    Alternating the calls (ours, reference, ours, reference, ...) exposes both to the same machine state: on
    a shared 2-core machine the speed of both drifts by up to 2x over a minute, which skews a ratio of two
    timings taken one after the other.
    """
    for fn, sync in zip(fns, syncs):
        fn()
        sync()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for fn, sync, out in zip(fns, syncs, times):
            start = time.perf_counter()
            fn()
            sync()
            out.append(time.perf_counter() - start)
    return [(min(ts), statistics.median(ts)) for ts in times]


def _cases(t: DictConfig) -> list[tuple[str, int | None]]:
    names = list(t.corruptions) if t.corruptions is not None else None
    known = known_corruptions()
    if names is None:
        levelled = [n for n in known if corruption_spec(n).get("severities") is not None]
        names = levelled + ([n for n in known if n not in levelled] if t.include_presets else [])
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigError(f"task.corruptions: unknown {unknown}; known: {', '.join(known)}")
    cases: list[tuple[str, int | None]] = []
    for n in names:
        if corruption_spec(n).get("severities") is None:
            cases.append((n, None))
        else:
            cases += [(n, int(s)) for s in t.severities]
    return cases


def run(cfg: DictConfig) -> dict[str, Any]:
    """Time every (corruption, severity); print the table and write it into the run folder."""
    t = cfg.task
    if t.threads is not None:
        torch.set_num_threads(int(t.threads))
    device = resolve_device(cfg.device)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    h, w, n = int(t.height), int(t.width), int(t.batch_size)
    if n < 2 or n % 2:
        raise ConfigError(f"task.batch_size: expected an even number >= 2 (pairs), got {n}")
    frame, source = load_frame(t.image, h, w, t.image_folder)
    frames = [np.roll(frame, 7 * i, axis=1) for i in range(n)]
    batch = torch.from_numpy(np.stack(frames)).permute(0, 3, 1, 2).to(device=device, dtype=torch.float32) / 255
    depth = torch.linspace(80.0, 3.0, h, device=device)[:, None].expand(n // 2, 1, h, w).contiguous()
    field = plasma_field(1, h, w, 0.5, batch, torch.Generator(device=device).manual_seed(0))[0, 0].cpu().numpy()
    depth_np = depth[0, 0].cpu().numpy()
    rows = []
    for name, severity in tqdm(_cases(t), desc="bench_corruptions", unit="case"):
        c = build_corruption(name, severity) if severity is not None else build_corruption(name)
        gen = torch.Generator(device=device).manual_seed(int(t.seed))
        half = n // 2

        def ours(c=c, gen=gen, half=half) -> Any:
            return c(batch[:half], batch[half:], depth=depth, generator=gen)

        fns, syncs = [ours], [sync]
        with_reference = bool(t.reference) and has_reference(c)  # a function corruption may name none
        if with_reference:
            ref_name, ref = reference_for(c, depth_np, field, int(t.seed))
            fns.append(lambda ref=ref: [ref(f) for f in frames])
            syncs.append(lambda: None)
        timings = _time_interleaved(fns, int(t.repeats), syncs)
        best, median = timings[0]
        params = severity_params(name, severity) if severity is not None else {
            k: v for k, v in corruption_spec(name).items() if not k.startswith("_")}
        row: dict[str, Any] = {
            "corruption": name, "severity": severity if severity is not None else "preset",
            "params": ", ".join(f"{k}={v}" for k, v in params.items()),
            "ours_ms": 1000 * best, "ours_median_ms": 1000 * median, "ours_images_per_s": n / best,
        }
        if with_reference:
            ref_best, ref_median = timings[1]
            row.update({"reference": ref_name, "reference_ms": 1000 * ref_best,
                        "reference_median_ms": 1000 * ref_median, "reference_images_per_s": n / ref_best,
                        "speedup": ref_best / best})
        elif t.reference:
            row.update({"reference": "no reference", "reference_ms": None, "reference_median_ms": None,
                        "reference_images_per_s": None, "speedup": None})
        rows.append(row)
    caption = (
        f"Corruption speed at {h}x{w}, {n} images per call ({n // 2} pairs) on {device} "
        f"({torch.get_num_threads()} torch threads) vs a per-image CPU reference on the same frames ({source}); "
        f"best and median of {t.repeats} calls after a warm-up, ours and the reference alternating; "
        "speedup = reference best / ours best. "
        "Noisy where the machine is shared."
    )
    out = output_dir(cfg)
    paths = write_tables(out / "bench_corruptions", rows, caption=caption, formats=("md", "csv", "json"), digits=1)
    table = to_markdown(rows, caption=caption, digits=1)
    print(table)
    log.info("wrote %s", ", ".join(str(p) for p in paths.values()))
    slower = [f"{r['corruption']}@{r['severity']}" for r in rows if (r.get("speedup") or 1.0) < 1.0]
    return {"rows": len(rows), "slower_than_reference": slower, "table": str(paths["md"])}
