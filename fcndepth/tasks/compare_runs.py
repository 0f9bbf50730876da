"""``task=compare_runs 'runs=[DIR,...]'``: training runs side by side, a table and a figure (eval/run_comparison.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

from fcndepth.errors import ConfigError, DataError
from fcndepth.eval.run_comparison import COLUMNS, LATENCY_COLUMNS, comparison_figure, latency_figure, run_row
from fcndepth.eval.tables import to_csv, to_markdown
from fcndepth.io.atomic import write_text_atomic
from fcndepth.tasks import output_dir


def run(cfg: DictConfig) -> dict[str, Any]:
    """Write ``compare_runs.{md,csv,png}`` for the folders ``cfg.runs``; return the rows and the files.

    Raises:
        ConfigError: without run folders, or with a ``labels`` list of another length.
        DataError: for a folder that is not a run folder.
    """
    runs = [Path(str(p)) for p in (cfg.get("runs") or [])]
    if not runs:
        raise ConfigError("task=compare_runs needs run folders: python -m fcndepth task=compare_runs 'runs=[A,B]'")
    labels = list(cfg.get("labels") or [None] * len(runs))
    if len(labels) != len(runs):
        raise ConfigError(f"labels: expected {len(runs)} names (one per run), got {len(labels)}")
    rows = [run_row(folder, None if label is None else str(label)) for folder, label in zip(runs, labels, strict=True)]
    latency = cfg.task.get("latency") or {}
    columns = list(COLUMNS)
    caption = ("Table: runs side by side (their own metrics.json). car_delta1: the synthetic test split's car "
               "sequences; real_*: the real-frame table (KITTI protocol); images_seen = steps x batch size.")
    files: dict[str, str] = {}
    out = output_dir(cfg)
    if latency.get("enabled"):
        machine = _time_runs(rows, runs, latency)
        columns += list(LATENCY_COLUMNS)
        caption += (f" latency_ms: each run's checkpoints/best.pt, batch 1, the network alone, median of "
                    f"{int(latency.runs)} calls, fastest of {list(latency.backends)}; {machine}.")
        files["latency_figure"] = str(latency_figure(rows, out / "latency_accuracy.png", machine))
    write_text_atomic(out / "compare_runs.md", to_markdown(rows, columns, caption))
    write_text_atomic(out / "compare_runs.csv", to_csv(rows, columns))
    figure = comparison_figure(rows, out / "compare_runs.png")
    print(to_markdown(rows, columns, caption))
    return {"rows": rows, "files": {"table": str(out / "compare_runs.md"), "figure": str(figure), **files}}


def _time_runs(rows: list[dict[str, Any]], runs: list[Path], latency: DictConfig) -> str:
    """Add each run's batch-1 latency to its row (``LATENCY_COLUMNS``); return the machine's description.

    Raises:
        DataError: for a run folder without ``checkpoints/best.pt``.
    """
    from fcndepth.checkpoint import load_model
    from fcndepth.speed.bench import best_latency
    from fcndepth.speed.report import machine_info
    from fcndepth.speed.threads import torch_threads

    threads = int(latency.threads)
    with torch_threads(threads):
        for row, folder in zip(rows, runs, strict=True):
            ckpt = folder / "checkpoints" / "best.pt"
            if not ckpt.is_file():
                raise DataError(f"{folder}: no checkpoints/best.pt to time (task.latency.enabled=true)")
            model, meta = load_model(ckpt, "cpu")
            height, width = int(meta["height"]), int(meta["width"])
            timed = best_latency(model, height, width, list(latency.backends), int(latency.runs),
                                 int(latency.warmup), threads)
            row.update(resolution=f"{height}×{width}", latency_ms=timed["latency_ms"], fps=timed["fps"],
                       latency_backend=timed["backend"])
    info = machine_info(threads)
    return (f"{info['cpu']}, {threads} threads, torch {torch.__version__}, "
            f"1-min load average {info['load_avg_1min_start']:.1f} after the timing")
