"""Report figures as PNG: the qualitative grid (RGB / prediction / ground truth / error) and training curves.

Like :mod:`fcndepth.eval.plots`, figures are drawn on a bare ``matplotlib.figure.Figure`` (Agg canvas, no
pyplot state) and written atomically.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch.nn.functional as F
from matplotlib import colormaps
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from fcndepth.errors import DataError
from fcndepth.io.atomic import atomic_path

INVALID_RGB = (0.55, 0.55, 0.55)
ERROR_CAP_REL = 0.5


def _save(fig: Figure, path: str | os.PathLike) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path


def _colour(values: np.ndarray, valid: np.ndarray, cmap: str, norm: Normalize) -> np.ndarray:
    rgb = colormaps[cmap](norm(np.clip(values, norm.vmin, norm.vmax)))[..., :3]
    rgb[~valid] = INVALID_RGB
    return rgb


def qualitative_grid(
    examples: Sequence[Mapping[str, Any]],
    path: str | os.PathLike,
    max_depth_m: float,
    min_depth_m: float = 1.0,
    title: str = "",
) -> Path:
    """Write a grid, one row per frame: RGB, predicted depth, ground truth, relative error; return the path.

    Depth is shown on one log colour scale (near = bright) for prediction and ground truth; the error is
    ``|pred − gt| / gt`` on valid pixels, capped at 0.5; invalid ground truth is grey. A prediction at
    another resolution than the ground truth is resized (bilinear) for display.

    Args:
        examples: dicts with ``name``, ``image`` (3, H, W), ``pred`` (h, w), ``depth`` (H, W), ``valid`` (H, W),
            as :class:`fcndepth.evaluation.ExampleCollector` keeps them.
        path: the PNG to write.
        max_depth_m: the far end of the depth colour scale.
        min_depth_m: the near end of the depth colour scale.
        title: a line above the grid.

    Raises:
        DataError: if ``examples`` is empty.
    """
    if not examples:
        raise DataError(f"qualitative grid {path}: no example frames to draw")
    rows = len(examples)
    h, w = examples[0]["depth"].shape[-2:]
    col_w = 3.2
    row_h = col_w * h / w + 0.35
    fig = Figure(figsize=(4 * col_w, rows * row_h + 0.8))
    norm = LogNorm(vmin=min_depth_m, vmax=max_depth_m)
    err_norm = Normalize(vmin=0.0, vmax=ERROR_CAP_REL)
    for r, ex in enumerate(examples):
        depth = ex["depth"].numpy()
        valid = ex["valid"].numpy().astype(bool) & (depth > 0)
        pred_t = ex["pred"]
        if tuple(pred_t.shape[-2:]) != tuple(depth.shape):
            pred_t = F.interpolate(pred_t[None, None], size=depth.shape, mode="bilinear", align_corners=False)[0, 0]
        pred = pred_t.numpy()
        rel_err = np.where(valid, np.abs(pred - depth) / np.maximum(depth, 1e-6), 0.0)
        image = ex["image"].permute(1, 2, 0).clamp(0, 1).numpy()
        if image.shape[:2] != depth.shape:
            image = F.interpolate(ex["image"][None], size=depth.shape, mode="bilinear",
                                  align_corners=False)[0].permute(1, 2, 0).clamp(0, 1).numpy()
        panels = [
            (image, f"{ex['name']}: RGB"),
            (_colour(pred, np.ones_like(valid), "magma_r", norm), "prediction"),
            (_colour(depth, valid, "magma_r", norm), "ground truth"),
            (_colour(rel_err, valid, "viridis", err_norm), f"|error| / gt (mean {rel_err[valid].mean():.3f})"
             if valid.any() else "|error| / gt"),
        ]
        for c, (img, label) in enumerate(panels):
            ax = fig.add_subplot(rows, 4, r * 4 + c + 1)
            ax.imshow(img, interpolation="nearest")
            ax.set_title(label, fontsize=8)
            ax.axis("off")
    caption = (f"depth colour: log scale {min_depth_m:g}-{max_depth_m:g} m (near = bright); "
               f"error capped at {ERROR_CAP_REL}; grey = no ground truth")
    fig.suptitle(f"{title}\n{caption}" if title else caption, fontsize=9)
    total_h = rows * row_h + 0.8
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=1 - 0.7 / total_h, wspace=0.03, hspace=0.3)
    return _save(fig, path)


def _smooth(values: Sequence[float], window: int) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if window <= 1 or len(v) < window:
        return v
    kernel = np.ones(window) / window
    head = np.array([v[: i + 1].mean() for i in range(window - 1)])
    return np.concatenate([head, np.convolve(v, kernel, mode="valid")])


def training_curves(history: Mapping[str, Sequence[Mapping[str, Any]]], path: str | os.PathLike,
                    title: str = "") -> Path:
    """Write the training curves: loss (per step and per epoch, validation), learning rate, validation metrics.

    Args:
        history: the trainer's history, ``{"steps": [{step, loss, lr}...], "epochs": [{epoch, step,
            train_loss, val_loss, val_delta1, val_abs_rel...}...]}``.
        path: the PNG to write.
        title: a line above the panels.

    Raises:
        DataError: if the history holds no step.
    """
    steps = list(history.get("steps", []))
    epochs = list(history.get("epochs", []))
    if not steps:
        raise DataError(f"training curves {path}: the history holds no training step")
    fig = Figure(figsize=(13, 3.6))
    ax_loss, ax_lr, ax_val = (fig.add_subplot(1, 3, i) for i in (1, 2, 3))
    x = [s["step"] for s in steps]
    # A loss with no value is null in history.json (fcndepth.io.atomic.json_ready): a gap in the curve.
    losses = [math.nan if s["loss"] is None else s["loss"] for s in steps]
    ax_loss.plot(x, losses, color="0.75", lw=0.8, label="train (step)")
    ax_loss.plot(x, _smooth(losses, max(1, len(losses) // 50)), color="C0", lw=1.2, label="train (smoothed)")
    if epochs:
        ax_loss.plot([e["step"] for e in epochs], [e["train_loss"] for e in epochs], "o-", color="C0", ms=3,
                     label="train (epoch mean)")
        val = [(e["step"], e["val_loss"]) for e in epochs if "val_loss" in e]
        if val:
            ax_loss.plot(*zip(*val), "s-", color="C3", ms=3, label="validation")
    ax_loss.set_xlabel("optimiser step")
    ax_loss.set_ylabel("loss (lower is better)")
    if min(losses) > 0 and max(losses) / min(losses) > 20:
        ax_loss.set_yscale("log")
    ax_loss.legend(fontsize=7)
    ax_loss.grid(alpha=0.3)
    ax_lr.plot(x, [s["lr"] for s in steps], color="C2")
    ax_lr.set_xlabel("optimiser step")
    ax_lr.set_ylabel("learning rate")
    ax_lr.set_yscale("log")
    ax_lr.grid(alpha=0.3)
    drawn = False
    for key, label, colour in (("val_delta1", "δ < 1.25 (higher is better)", "C1"),
                               ("val_abs_rel", "AbsRel (lower is better)", "C4")):
        pts = [(e["epoch"], e[key]) for e in epochs if e.get(key) is not None and not math.isnan(e[key])]
        if pts:
            ax_val.plot(*zip(*pts), "o-", color=colour, ms=3, label=label)
            drawn = True
    ax_val.set_xlabel("epoch")
    ax_val.set_ylabel("validation metric")
    if drawn:
        ax_val.legend(fontsize=7)
    else:
        ax_val.text(0.5, 0.5, "no validation metrics", ha="center", va="center", transform=ax_val.transAxes)
    ax_val.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)

