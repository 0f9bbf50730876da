"""Robustness figures as PNG: metric curves against a corruption parameter, corruption × severity heatmaps,
and grouped bars that compare model variants.

Every figure states its protocol in a caption printed under the axes. Figures are drawn on a bare
``matplotlib.figure.Figure`` (the Agg canvas, no pyplot state), so plotting works without a display and from
several threads or processes, and each PNG is written atomically.
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import ScalarFormatter

from fcndepth.errors import DataError
from fcndepth.io.atomic import atomic_path

#: Axis labels with units and the direction of "better" for each metric name of ``fcndepth.eval.formulas``.
METRIC_LABELS = {
    "abs_rel": "AbsRel (mean |d − d*| / d*, lower is better)",
    "sq_rel": "SqRel (m, lower is better)",
    "rmse": "RMSE (m, lower is better)",
    "rmse_log": "log RMSE (RMSE of ln d, lower is better)",
    "log10": "log10 error (mean |log10 d − log10 d*|, lower is better)",
    "si_log": "si_log (scale-invariant log MSE, lower is better)",
    "delta1": "δ < 1.25 (fraction of pixels, higher is better)",
    "delta2": "δ < 1.25² (fraction of pixels, higher is better)",
    "delta3": "δ < 1.25³ (fraction of pixels, higher is better)",
    "dee": "DEE = (AbsRel − δ1 + 1)/2 (lower is better)",
    "ce": "CE = DEE / DEE of the baseline (lower is better)",
    "rr": "RR = (1 − DEE) / (1 − DEE clean) (higher is better)",
}
METRIC_TITLES = {"abs_rel": "AbsRel", "sq_rel": "SqRel", "rmse": "RMSE", "rmse_log": "log RMSE", "log10": "log10",
                 "si_log": "si_log", "delta1": "δ < 1.25", "delta2": "δ < 1.25²", "delta3": "δ < 1.25³",
                 "dee": "DEE", "ce": "CE", "rr": "RR"}
#: Colours that stay distinct in greyscale print and for the common colour-vision deficiencies (Okabe-Ito).
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")

Point = tuple[float, Mapping[str, float]]


def metric_label(name: str) -> str:
    """Return the axis label of metric ``name`` (with its unit and direction), or the name itself."""
    return METRIC_LABELS.get(name, name)


def _caption(fig: Figure, caption: str, width_in: float) -> float:
    """Print ``caption`` under the axes; return the fraction of the figure height it needs."""
    if not caption:
        return 0.02
    lines = textwrap.wrap(caption, width=max(40, int(width_in * 15)))
    fig.text(0.01, 0.01, "\n".join(lines), ha="left", va="bottom", fontsize=8, color="#333333")
    # 8 pt text at matplotlib's 1.2 line spacing is about 0.14 in per line.
    return min(0.45, 0.02 + 0.14 * len(lines) / fig.get_figheight())


def _save(fig: Figure, path: str | os.PathLike) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise DataError(f"figures are PNG files; got {path}")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    return path


def _finite(values: Sequence[float]) -> list[float]:
    return [float(v) if v is not None and math.isfinite(float(v)) else float("nan") for v in values]


def _near(value: float, curve_values: Sequence[float]) -> bool:
    """Return True when ``value`` lies close enough to the curves to share their axis without flattening them."""
    if not curve_values:
        return True
    lo, hi = min(curve_values), max(curve_values)
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi), 1e-9))
    return lo - 2.0 * span <= value <= hi + 2.0 * span


def plot_metric_curves(
    path: str | os.PathLike,
    series: Mapping[str, Sequence[Point]],
    x_label: str,
    metrics: Sequence[str] = ("delta1", "rmse", "rmse_log", "si_log"),
    references: Mapping[str, Mapping[str, float]] | None = None,
    title: str = "",
    caption: str = "",
) -> Path:
    """Return the path of a PNG with one panel per metric, each a curve per series against a parameter.

    Args:
        path: the ``.png`` to write.
        series: label (a model or variant) -> points ``(x, {metric: value})``, e.g. blur radius -> metrics.
        x_label: the x axis label with its unit, e.g. ``"Gaussian blur radius (px)"``.
        metrics: the metric names to plot, one panel each.
        references: label -> metrics of reference models, drawn as dashed horizontal lines (a value far from
            the curves is written in the panel instead, so that it does not flatten them).
        title: the figure title.
        caption: the protocol, printed under the panels.

    Raises:
        DataError: if there is no series, a series has no points, or ``path`` is not a PNG.
    """
    if not series or any(len(points) == 0 for points in series.values()):
        counts = {k: len(v) for k, v in series.items()}
        raise DataError(f"plot_metric_curves: every series needs points, got {counts}")
    references = references or {}
    ncols = 2 if len(metrics) > 1 else 1
    nrows = math.ceil(len(metrics) / ncols)
    width = 5.2 * ncols + 0.6
    fig = Figure(figsize=(width, 3.6 * nrows + 1.6))
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, metric in zip(axes, metrics):
        curve_values: list[float] = []
        for i, (label, points) in enumerate(series.items()):
            pts = sorted(points, key=lambda p: p[0])
            xs = [float(p[0]) for p in pts]
            ys = _finite([p[1].get(metric, float("nan")) for p in pts])
            curve_values += [y for y in ys if math.isfinite(y)]
            ax.plot(xs, ys, marker=MARKERS[i % len(MARKERS)], color=PALETTE[i % len(PALETTE)], lw=1.8, ms=5,
                    label=label)
        off_scale = []
        for j, (label, ref) in enumerate(references.items()):
            value = ref.get(metric)
            if value is None or not math.isfinite(float(value)):
                continue
            colour = PALETTE[(len(series) + j) % len(PALETTE)]
            if _near(float(value), curve_values):
                ax.axhline(float(value), ls="--", lw=1.2, color=colour, label=f"{label} (reference)")
            else:  # a far reference line would flatten the curves that the figure is about: name it instead
                off_scale.append(f"{label} (reference): {float(value):.3g}, off scale")
                ax.plot([], [], ls="--", lw=1.2, color=colour, label=f"{label} (reference)")
        if off_scale:
            ax.margins(y=0.18)  # room for the note above the curves
            ax.text(0.02, 0.97, "\n".join(off_scale), transform=ax.transAxes, ha="left", va="top", fontsize=7,
                    color="#555555")
        ax.set_title(METRIC_TITLES.get(metric, metric), fontsize=11)
        ax.set_xlabel(x_label)
        ax.set_ylabel(metric_label(metric), fontsize=8)
        ax.grid(True, alpha=0.3)
    for ax in axes[len(metrics):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=min(4, len(labels)), fontsize=9, frameon=False,
               bbox_to_anchor=(0.5, 0.965))
    if title:
        fig.suptitle(title, fontsize=12, y=0.995)
    bottom = _caption(fig, caption, width)
    fig.subplots_adjust(left=0.09, right=0.98, top=0.86 if nrows > 1 else 0.78, bottom=bottom + 0.08,
                        hspace=0.45, wspace=0.28)
    return _save(fig, path)


def plot_heatmap(
    path: str | os.PathLike,
    values: np.ndarray | Sequence[Sequence[float]],
    row_labels: Sequence[str],
    col_labels: Sequence[str],
    value_label: str,
    higher_is_better: bool = False,
    title: str = "",
    caption: str = "",
    x_label: str = "severity",
) -> Path:
    """Return the path of a PNG heatmap (rows e.g. corruptions, columns e.g. severities), each cell annotated.

    Missing cells (NaN) stay blank. Good cells are light, bad ones dark, whichever way the metric points.

    Raises:
        DataError: if the value grid does not match the labels, or ``path`` is not a PNG.
    """
    grid = np.asarray(values, dtype=np.float64)
    if grid.ndim != 2 or grid.shape != (len(row_labels), len(col_labels)):
        raise DataError(f"plot_heatmap: values of shape {grid.shape} do not match "
                        f"{len(row_labels)} row and {len(col_labels)} column labels")
    width = max(5.5, 1.0 * len(col_labels) + 3.5)
    fig = Figure(figsize=(width, 0.42 * len(row_labels) + 2.8))
    ax = fig.subplots()
    cmap = "viridis" if higher_is_better else "viridis_r"
    finite = grid[np.isfinite(grid)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmax - vmin < 1e-3:  # a flat grid: keep the colour scale readable instead of magnifying rounding noise
        vmin, vmax = vmin - 0.005, vmax + 0.005
    image = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, aspect="auto", vmin=vmin, vmax=vmax)
    for r in range(grid.shape[0]):
        for c in range(grid.shape[1]):
            if math.isfinite(grid[r, c]):
                red, green, blue, _ = image.cmap(image.norm(grid[r, c]))
                dark_cell = 0.299 * red + 0.587 * green + 0.114 * blue < 0.5  # perceived luminance of the cell
                ax.text(c, r, f"{grid[r, c]:.3f}", ha="center", va="center", fontsize=8,
                        color="white" if dark_cell else "black")
    ax.set_xticks(range(len(col_labels)), [str(c) for c in col_labels])
    ax.set_yticks(range(len(row_labels)), [str(r) for r in row_labels])
    ax.set_xlabel(x_label)
    colorbar = fig.colorbar(image, ax=ax, fraction=0.05, pad=0.02, format=ScalarFormatter(useOffset=False))
    colorbar.set_label(metric_label(value_label), fontsize=8)
    if title:
        ax.set_title(title, fontsize=11)
    bottom = _caption(fig, caption, width)
    fig.subplots_adjust(left=0.25, right=0.9, top=0.9, bottom=bottom + 0.1)
    return _save(fig, path)


def plot_grouped_bars(
    path: str | os.PathLike,
    groups: Sequence[str],
    series: Mapping[str, Sequence[float]],
    value_label: str,
    title: str = "",
    caption: str = "",
    references: Mapping[str, float] | None = None,
) -> Path:
    """Return the path of a PNG bar chart: one group of bars per condition, one bar per series (variant).

    Args:
        path: the ``.png`` to write.
        groups: the condition labels along x (e.g. ``clean``, ``paper_blur3``).
        series: label -> one value per group (NaN for a missing one).
        value_label: the metric name (its axis label comes from :data:`METRIC_LABELS`).
        title: the figure title.
        caption: the protocol, printed under the axes.
        references: label -> value of reference models, drawn as dashed horizontal lines.

    Raises:
        DataError: if a series has another length than ``groups``, or ``path`` is not a PNG.
    """
    bad = {k: len(v) for k, v in series.items() if len(v) != len(groups)}
    if not series or bad:
        raise DataError(f"plot_grouped_bars: each series needs {len(groups)} values, got {bad or 'no series'}")
    width = max(6.5, 0.35 * len(groups) * len(series) + 2.5)
    fig = Figure(figsize=(width, 4.8))
    ax = fig.subplots()
    step = 0.8 / len(series)
    x = np.arange(len(groups))
    for i, (label, values) in enumerate(series.items()):
        ys = _finite(values)
        bars = ax.bar(x - 0.4 + step * (i + 0.5), ys, width=step * 0.95, color=PALETTE[i % len(PALETTE)], label=label)
        ax.bar_label(bars, labels=[f"{v:.3f}" if math.isfinite(v) else "" for v in ys], fontsize=7,
                     rotation=0 if len(groups) * len(series) <= 12 else 90, padding=2)
    for j, (label, value) in enumerate((references or {}).items()):
        if value is not None and math.isfinite(float(value)):
            ax.axhline(float(value), ls="--", lw=1.2, color=PALETTE[(len(series) + j) % len(PALETTE)],
                       label=f"{label} (reference, clean)")
    ax.set_xticks(x, list(groups), rotation=30 if len(groups) > 4 else 0, ha="right" if len(groups) > 4 else "center")
    ax.set_ylabel(metric_label(value_label), fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    ax.margins(y=0.15)
    n_entries = len(series) + len(references or {})
    ax.legend(fontsize=8, frameon=False, ncol=min(3, n_entries), loc="lower center", bbox_to_anchor=(0.5, 1.0))
    if title:
        fig.suptitle(title, fontsize=11, y=0.98)
    bottom = _caption(fig, caption, width)
    top = 0.86 - 0.045 * ((n_entries - 1) // 3)
    fig.subplots_adjust(left=0.1, right=0.98, top=top, bottom=bottom + (0.25 if len(groups) > 4 else 0.12))
    return _save(fig, path)
