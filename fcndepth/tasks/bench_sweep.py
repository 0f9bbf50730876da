"""``task=bench_sweep``: the sweep's throughput against the KITTI-C workflow, same frames and model, one run.

Throughput is frames × conditions evaluated per second, flow and model included, clean condition included.

- **sweep** (this toolkit): :func:`fcndepth.eval.sweep.run_sweep` — each batch loaded once, every condition
  applied on the device, flow recomputed from the corrupted frames, predict, metrics.
- **KITTI-C workflow** (how KITTI-C / RoboDepth are made and used): first write every corrupted frame to PNG
  with a per-image numpy / Pillow loop (the clean frames are read once and kept in memory, which favours this
  side), then evaluate each corruption's folder with the standard evaluation loop (the PNGs read back,
  ground truth from the dataset, the same flow backend, model and metrics); the clean condition is evaluated
  straight from the dataset.

Only corruptions with a per-image reference implementation here can be timed: Gaussian blur (Pillow's
``GaussianBlur``, the convention ours follows), the paper's darkening, gamma and contrast (numpy). The table
also gives each side's δ1 per condition, which should agree closely (8-bit PNG quantisation and the two blur
implementations differ slightly).
"""

from __future__ import annotations

import logging
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig
from PIL import Image
from torch.utils.data import Dataset, Subset

from fcndepth.errors import ConfigError
from fcndepth.eval.sweep import Condition, SweepOutcome, SweptModel, parse_conditions, run_sweep
from fcndepth.eval.tables import to_markdown, write_tables
from fcndepth.eval_setup import EvalContext
from fcndepth.io.png import read_rgb
from fcndepth.speed.references import PerImage
from fcndepth.tasks import output_dir
from fcndepth.tasks.sweep import swept_context, swept_model

log = logging.getLogger(__name__)


def reference_op(condition: Condition) -> PerImage:
    """Return the per-image numpy / Pillow version of a condition's corruption: uint8 (H, W, 3) -> uint8.

    Raises:
        ConfigError: for a corruption without a per-image reference here.
    """
    from fcndepth.augment.registry import build_corruption
    from fcndepth.speed.references import frame_only, reference_for

    c = build_corruption(condition.corruption, severity=condition.severity, **dict(condition.params))
    if not frame_only(c):
        raise ConfigError(f"bench_sweep: no per-image reference for {condition.label!r} ({type(c).__name__}); use "
                          "Gaussian blur, darkening, gamma or contrast conditions, or a function corruption "
                          "(PairFunction) whose yaml names a reference")
    return reference_for(c)[1]


def _to_uint8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)


def _uint8(image: torch.Tensor) -> np.ndarray:
    return _to_uint8(image.permute(1, 2, 0).numpy().astype(np.float64))


class CorruptedFolder(Dataset):
    """A corruption's folder of PNG frames (``<index>_t.png``, ``<index>_prev.png``) with the dataset's ground truth.

    ``base`` should yield the ground truth without the frames (``LoadOnly``), as a KITTI-C evaluation reads the
    corrupted PNGs and the labels, not the clean frames.
    """

    def __init__(self, base: Dataset, folder: Path) -> None:
        self.base, self.folder = base, folder

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, i: int) -> dict[str, Any]:
        item = dict(self.base[i])
        for key, suffix in (("image_t", "t"), ("image_prev", "prev")):
            item[key] = torch.from_numpy(read_rgb(self.folder / f"{i:06d}_{suffix}.png")).permute(2, 0, 1)
        return item


def kittic_workflow(dataset: Dataset, conditions: list[Condition], workdir: Path, evaluate: Callable[[Dataset], Any],
                    ground_truth: Dataset | None = None) -> dict[str, Any]:
    """Return the timings and metrics of the KITTI-C workflow: write corrupted PNGs, then evaluate each folder.

    ``ground_truth`` yields the items without their frames for the corrupted folders (default: ``dataset``).
    """
    ops = {c.label: reference_op(c) for c in conditions if c.corruption is not None}
    gt = dataset if ground_truth is None else ground_truth
    clean = []
    for i in range(len(dataset)):
        item = dataset[i]
        clean.append((f"{i:06d}", _uint8(item["image_t"]), _uint8(item["image_prev"])))
    tic = time.perf_counter()
    for label, op in ops.items():
        folder = workdir / label.replace(" ", "_").replace("=", "")
        folder.mkdir(parents=True)
        for name, image_t, image_prev in clean:
            Image.fromarray(op(image_t)).save(folder / f"{name}_t.png")
            Image.fromarray(op(image_prev)).save(folder / f"{name}_prev.png")
    write_s = time.perf_counter() - tic
    tic = time.perf_counter()
    metrics = {}
    for c in conditions:
        ds = dataset if c.corruption is None else CorruptedFolder(gt, workdir / c.label.replace(" ", "_")
                                                                  .replace("=", ""))
        metrics[c.label] = evaluate(ds)
    eval_s = time.perf_counter() - tic
    return {"write_seconds": write_s, "eval_seconds": eval_s, "metrics": metrics}


def run(cfg: DictConfig) -> dict[str, Any]:
    """Time both workflows on ``task.max_frames`` frames × ``task.corruptions``; print and write the table.

    Raises:
        ConfigError: for a corruption without a per-image reference, or the sweep task's errors.
    """
    repeats, conditions = _check_options(cfg)
    ctx = swept_context(cfg)
    swept = swept_model(cfg, ctx)
    n, n_cond = len(ctx.dataset), len(conditions)
    print(f"bench_sweep: {swept.name} ({ctx.ckpt}), {n} frames × {n_cond} conditions, flow {ctx.flow_backend}, "
          f"{ctx.precision} on {ctx.device}, {torch.get_num_threads()} torch threads")
    outcome, sweep_s, kittic = _time_workflows(cfg, ctx, swept, conditions, repeats)
    rows, agreement, caption = _tables(cfg, ctx, swept, conditions, repeats, outcome, sweep_s, kittic)
    out = output_dir(cfg)
    write_tables(out / "bench_sweep", rows, caption=caption)
    write_tables(out / "bench_sweep_agreement", agreement, caption="δ1 / AbsRel of both workflows. " + caption)
    print(to_markdown(rows, caption=caption))
    print(to_markdown(agreement))
    speedup = rows[0]["speedup"]
    print(f"sweep speed-up over the KITTI-C workflow: {speedup:.1f}x")
    return {"objective": speedup, "rows": rows, "agreement": agreement}


def _tables(cfg: DictConfig, ctx: EvalContext, swept: SweptModel, conditions: list[Condition], repeats: int,
            outcome: SweepOutcome, sweep_s: float,
            kittic: dict[str, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]], str]:
    """Return ``(the timing rows, the per-condition agreement rows, their caption)``."""
    t = cfg.task
    n, n_cond = len(ctx.dataset), len(conditions)
    kittic_s = kittic["write_seconds"] + kittic["eval_seconds"]
    evaluations = n * n_cond
    rows = [
        {"workflow": "sweep (batch loaded once, corruption on device)", "frames": n, "conditions": n_cond,
         "corrupt_write_s": None, "evaluate_s": sweep_s, "total_s": sweep_s,
         "frame_conditions_per_s": evaluations / sweep_s, "speedup": kittic_s / sweep_s},
        {"workflow": "KITTI-C (per-image Pillow/numpy to PNG, evaluate each folder)", "frames": n,
         "conditions": n_cond, "corrupt_write_s": kittic["write_seconds"], "evaluate_s": kittic["eval_seconds"],
         "total_s": kittic_s, "frame_conditions_per_s": evaluations / kittic_s, "speedup": 1.0},
    ]
    agreement = []
    for c in conditions:
        ours = outcome.evaluators[(swept.name, c.label)].compute()
        theirs = kittic["metrics"][c.label]
        agreement.append({"condition": c.label, "delta1_sweep": ours["delta1"], "delta1_kittic": theirs["delta1"],
                          "abs_rel_sweep": ours["abs_rel"], "abs_rel_kittic": theirs["abs_rel"]})
    caption = (f"{swept.name} on {ctx.source.describe()}, split {t.split!r}, {n} frames × {n_cond} conditions (clean "
               f"included), batch {t.batch_size}, flow {ctx.flow_backend} recomputed from the corrupted frames, "
               f"{ctx.precision} on {ctx.device}, {torch.get_num_threads()} torch threads; fastest of {repeats} runs "
               "of each, the workflows alternating. Timings exclude model loading and data preparation.")
    return rows, agreement, caption


def _check_options(cfg: DictConfig) -> tuple[int, list[Condition]]:
    """Return ``(task.repeats, the conditions)`` after checking that every corruption has a per-image reference."""
    t = cfg.task
    repeats = int(t.get("repeats", 1))
    if repeats < 1:
        raise ConfigError(f"task.repeats: expected an integer >= 1, got {t.repeats}")
    conditions, _ = parse_conditions(t.corruptions)
    for c in conditions:
        if c.corruption is not None:
            reference_op(c)
    return repeats, conditions


def _time_workflows(cfg: DictConfig, ctx: EvalContext, swept: SweptModel, conditions: list[Condition],
                    repeats: int) -> tuple[SweepOutcome, float, dict[str, Any]]:
    """Return ``(the last sweep's outcome, the fastest sweep's seconds, the fastest KITTI-C run)``."""
    from fcndepth.evaluation import evaluate_model, make_loader

    t = cfg.task
    batch_size = int(t.batch_size)
    # Both workflows read only what an evaluation needs: the sweep and the clean folder the frames (and the exact
    # flow for flow=gt), the corrupted folders the ground truth beside their own PNGs.
    ground_truth = ctx.items(ctx.fields - {"frames"})
    dataset = ctx.items()
    loader = make_loader(dataset, batch_size, 0)

    def sweep(loader: Any) -> SweepOutcome:
        return run_sweep([swept], conditions, loader, lambda: instantiate(cfg.metrics), ctx.flow_backend, ctx.device,
                         int(cfg.seed), ctx.precision, progress=False)

    if t.get("warmup", True):
        # One untimed batch through every condition: first calls (oneDNN kernels, cached filter matrices,
        # allocator pools) then cost neither workflow, which share the model, flow backend and corruptions.
        sweep(make_loader(Subset(dataset, range(min(batch_size, len(dataset)))), batch_size, 0))

    def evaluate(ds: Dataset) -> dict[str, float]:
        return evaluate_model(swept.model, make_loader(ds, batch_size, 0), instantiate(cfg.metrics),
                              ctx.flow_backend, swept.flow_norm, ctx.device, ctx.precision, progress=False)

    # The workflows alternate (sweep, KITTI-C, sweep, ...) and each reports its fastest run: on a shared machine
    # the speed drifts over a minute, which would skew the ratio of two timings taken one after the other.
    sweep_runs, kittic_runs = [], []
    for _ in range(repeats):
        outcome = sweep(loader)
        sweep_runs.append(outcome.seconds)
        with tempfile.TemporaryDirectory(prefix="kittic_", dir=output_dir(cfg)) as tmp:
            kittic_runs.append(kittic_workflow(dataset, conditions, Path(tmp), evaluate, ground_truth))
    kittic = min(kittic_runs, key=lambda k: k["write_seconds"] + k["eval_seconds"])
    return outcome, min(sweep_runs), kittic
