"""Depth metrics: their names and labels, and one implementation of them, float64 numpy on the CPU.

The formulas follow monodepth2's ``compute_errors`` (Godard et al., ICCV 2019), with ``log10`` and ``si_log``
added. Per pixel, with d = ln pred − ln gt: abs_rel = mean |pred − gt| / gt; sq_rel = mean (pred − gt)² / gt;
rmse = sqrt(mean (pred − gt)²); rmse_log = sqrt(mean d²); log10 = mean |log10 pred − log10 gt|;
si_log = mean d² − (mean d)² (the paper's scale-invariant log MSE, no square root);
delta_k = fraction with max(pred / gt, gt / pred) < 1.25^k. The depth-boundary errors ``dbe_acc`` and ``dbe_comp``
are :mod:`fcndepth.eval.boundaries`'.

Every metric follows from per-image sums (:func:`error_sums`, :func:`boundary_error_sums`), so averaging per
image and pooling over the pixels of a set use the same numbers. Which pixels count, the resize, median scaling
and the clamp are the protocol's (:mod:`fcndepth.eval.protocol`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import torch

from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, ShapeError
from fcndepth.eval.boundaries import (
    MIN_VALID,
    THETA_PX,
    EdgeMap,
    boundary_errors,
    boundary_sums,
    check_boundary_options,
)
from fcndepth.eval.protocol import (
    CountedPixels,
    check_depth_range,
    counted_pixels,
    crop_box,
    float64_values,
    ground_truth_edges,
    sample_bilinear,
)

# The pixel metrics follow from per-image sums, the depth-boundary errors from edge maps (NaN on sparse ground
# truth). METRIC_NAMES, the one list every table and records file uses, appends the latter, so the columns
# that existed keep their places.
PIXEL_METRIC_NAMES = ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "si_log", "delta1", "delta2", "delta3")
BOUNDARY_METRIC_NAMES = ("dbe_acc", "dbe_comp")
METRIC_NAMES = PIXEL_METRIC_NAMES + BOUNDARY_METRIC_NAMES
HIGHER_IS_BETTER = {name: name.startswith("delta") for name in METRIC_NAMES}
METRIC_LABELS = {
    "abs_rel": "Abs. relative difference",
    "sq_rel": "Squared relative difference",
    "rmse": "RMSE (linear, m)",
    "rmse_log": "RMSE (log)",
    "log10": "Mean |log10| error",
    "si_log": "Scale-invariant log error",
    "delta1": "δ < 1.25",
    "delta2": "δ < 1.25²",
    "delta3": "δ < 1.25³",
    "dbe_acc": "Depth boundary error, accuracy (px)",
    "dbe_comp": "Depth boundary error, completeness (px)",
}
# Per-image sums from which every pixel metric follows, both per image and pooled.
SUM_KEYS = ("n", "abs_rel", "sq_rel", "sq_err", "sq_log", "abs_log10", "log_diff", "delta1", "delta2", "delta3")


def metric_label(name: str, direction: bool = True) -> str:
    """Return the paper-style row label of a metric, e.g. ``"δ < 1.25 (higher is better)"``.

    Raises:
        ConfigError: on an unknown metric name.
    """
    if name not in METRIC_LABELS:
        raise ConfigError(f"metric: unknown name {name!r}; known: {', '.join(METRIC_NAMES)}")
    if not direction:
        return METRIC_LABELS[name]
    return f"{METRIC_LABELS[name]} ({'higher' if HIGHER_IS_BETTER[name] else 'lower'} is better)"


def metric_rows(results: Mapping[str, Mapping[str, float]], names: Sequence[str] = METRIC_NAMES) -> list[dict]:
    """Return table rows laid out like the paper's: one row per metric, one column per model.

    Args:
        results: model (column) name -> that model's ``compute()`` dict.
        names: the metrics to list, in order.

    Returns:
        Dicts ``{"metric": label, <model>: value, ...}`` for :mod:`fcndepth.eval.tables`.
    """
    return [{"metric": metric_label(n), **{model: r.get(n) for model, r in results.items()}} for n in names]


def error_sums(
    pred: torch.Tensor,
    gt: torch.Tensor | None,
    valid: torch.Tensor | None,
    min_depth_m: float = 1e-3,
    max_depth_m: float = 80.0,
    crop: str = "none",
    median_scaling: bool = False,
    counted: CountedPixels | None = None,
) -> dict[str, torch.Tensor]:
    """Return per-image float64 sums (keys ``SUM_KEYS``) and ``scale`` (B,), the median ratio or 1.

    Only the counted pixels are computed, on the CPU in float64 numpy (per-call costs of a few microseconds,
    where small torch ops pay a thread wake-up each); a prediction of another size is interpolated at those
    pixels alone (the values a full bilinear resize would give there).

    Args:
        pred: (B, 1, h, w) predicted depth in metres; resized bilinearly to gt's H×W where it differs.
        gt: (B, 1, H, W) ground-truth depth in metres (may be None when ``counted`` is given).
        valid: (B, 1, H, W) bool, True where gt is measured (may be None when ``counted`` is given).
        min_depth_m: gt must exceed this; predictions are clamped up to it.
        max_depth_m: gt must be below this; predictions are clamped down to it.
        crop: ``none``, ``garg``, ``eigen`` or ``bottom_half``.
        median_scaling: scale each image's prediction by median(gt) / median(pred) over counted pixels.
        counted: the batch's :func:`~fcndepth.eval.protocol.counted_pixels` under the same protocol, to reuse
            (sweeps).

    Returns:
        float64 (B,) CPU tensors.

    Raises:
        ShapeError: on mismatched shapes, a non-bool ``valid``, non-finite predictions, or ``counted`` for
            another batch size or protocol.
        ConfigError: on an unknown crop or an empty depth range.
    """
    lo, hi = check_depth_range(min_depth_m, max_depth_m)
    if counted is None:
        counted = counted_pixels(gt, valid, lo, hi, crop)
    elif counted.protocol != (lo, hi, str(crop)):
        raise ShapeError(f"metrics counted: gathered under {counted.protocol}, asked for {(lo, hi, crop)}")
    b, height, width = counted.shape
    check_shape(pred, [b, 1, "h", "w"], "metrics pred")
    values = float64_values(pred)
    if not np.isfinite(values).all():
        raise ShapeError("metrics pred: predictions contain NaN or infinity")
    if values.shape[-2:] != (height, width):
        p = sample_bilinear(values, (height, width), counted.image, counted.y, counted.x)
    else:
        p = values.reshape(-1)[counted.index]
    totals = np.zeros((b, len(SUM_KEYS) - 1))
    scales = np.ones(b)
    start = 0
    # Image by image: each image's counted pixels are one contiguous segment.
    for i, n in enumerate(counted.counts):
        if not n:
            continue
        seg = slice(start, start + n)
        start += n
        p_i, g_i = p[seg], counted.gt[seg]
        if median_scaling:
            scales[i] = np.median(g_i) / np.median(p_i)  # numpy's median, as monodepth2
            p_i = p_i * scales[i]
        p_i = np.clip(p_i, lo, hi)
        err = p_i - g_i
        sq = err * err
        d = np.log(p_i) - counted.log_gt[seg]
        ratio = np.maximum(p_i / g_i, g_i / p_i)
        totals[i] = (
            (np.abs(err) / g_i).sum(),
            (sq / g_i).sum(),
            sq.sum(),
            (d * d).sum(),
            # log10 p - log10 g = d / ln 10 (equal to float rounding, one log fewer per pixel)
            np.abs(d).sum() / math.log(10.0),
            d.sum(),
            np.count_nonzero(ratio < 1.25),
            np.count_nonzero(ratio < 1.25**2),
            np.count_nonzero(ratio < 1.25**3),
        )
    sums = {"n": torch.tensor(counted.counts, dtype=torch.float64)}
    sums.update({k: torch.from_numpy(totals[:, j]) for j, k in enumerate(SUM_KEYS[1:])})
    sums["scale"] = torch.from_numpy(scales)
    return sums


def metrics_from_sums(sums: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Return every metric of ``PIXEL_METRIC_NAMES`` from sums (any shape; NaN where ``n`` is 0)."""
    n = sums["n"]
    nan = torch.full_like(n, float("nan"))
    n_safe = torch.where(n > 0, n, torch.ones_like(n))

    def mean(key: str) -> torch.Tensor:
        return torch.where(n > 0, sums[key] / n_safe, nan)

    mean_d = mean("log_diff")
    out = {
        "abs_rel": mean("abs_rel"),
        "sq_rel": mean("sq_rel"),
        "rmse": mean("sq_err").sqrt(),
        "rmse_log": mean("sq_log").sqrt(),
        "log10": mean("abs_log10"),
        "si_log": mean("sq_log") - mean_d * mean_d,
    }
    out.update({f"delta{k}": mean(f"delta{k}") for k in (1, 2, 3)})
    return out


def boundary_error_sums(
    pred: torch.Tensor,
    counted: CountedPixels,
    scale: torch.Tensor,
    edge_maps: Sequence[EdgeMap | None],
    theta_px: float = THETA_PX,
) -> np.ndarray:
    """Return the per-image boundary chamfer sums, float64 (B, 4) (:func:`fcndepth.eval.boundaries.boundary_sums`).

    Args:
        pred: (B, 1, h, w) predicted depth in metres, finite (:func:`error_sums` checks it first); resized
            bilinearly to the ground truth's H×W (inside the crop, as step 1 of the protocol), times ``scale``,
            clamped.
        counted: the batch's :func:`~fcndepth.eval.protocol.counted_pixels` (its shape and protocol).
        scale: (B,) the median-scaling ratios of :func:`error_sums` (ones without median scaling).
        edge_maps: :func:`~fcndepth.eval.protocol.ground_truth_edges` of the batch under the same protocol.
        theta_px: the truncation θ.
    """
    lo, hi, crop = counted.protocol
    b, height, width = counted.shape
    r0, r1, c0, c1 = crop_box(height, width, crop)
    values = float64_values(pred)
    same_size = values.shape[-2:] == (height, width)
    if not same_size:
        y, x = (g.reshape(-1) for g in np.mgrid[r0:r1, c0:c1])
    sums = np.zeros((b, 4))
    for i, gt_edges in enumerate(edge_maps):
        if gt_edges is None or not gt_edges.edges.any():
            continue  # sparse or edgeless ground truth: no Canny on the prediction
        if same_size:
            p = values[i, 0, r0:r1, c0:c1]
        else:
            p = sample_bilinear(values[i:i + 1], (height, width), np.zeros_like(y), y, x).reshape(r1 - r0, c1 - c0)
        sums[i] = boundary_sums(p * float(scale[i]), gt_edges, lo, hi, theta_px)
    return sums


def depth_metrics(
    pred: torch.Tensor,
    gt: torch.Tensor,
    valid: torch.Tensor,
    min_depth_m: float = 1e-3,
    max_depth_m: float = 80.0,
    crop: str = "none",
    median_scaling: bool = False,
    boundary_theta_px: float = THETA_PX,
    boundary_min_valid: float = MIN_VALID,
) -> dict[str, torch.Tensor]:
    """Return per-image metrics: ``METRIC_NAMES``, ``n_pixels``, ``scale``, ``n_edge_px``, each float64 (B,).

    Arguments as :func:`error_sums` and :class:`~fcndepth.eval.protocol.Protocol`. Images without a counted
    pixel get NaN pixel metrics and ``n_pixels`` 0; images with sparse or edgeless ground truth NaN boundary
    errors and ``n_edge_px`` (ground-truth edge pixels) 0.
    """
    theta, share = check_boundary_options(boundary_theta_px, boundary_min_valid)
    counted = counted_pixels(gt, valid, min_depth_m, max_depth_m, crop)
    sums = error_sums(pred, gt, valid, min_depth_m, max_depth_m, crop, median_scaling, counted=counted)
    edges = ground_truth_edges(gt, valid, counted.protocol[0], counted.protocol[1], crop, share)
    dbe = boundary_error_sums(pred, counted, sums["scale"], edges, theta)
    acc, comp = boundary_errors(dbe, theta)
    return {**metrics_from_sums(sums), "dbe_acc": torch.from_numpy(acc), "dbe_comp": torch.from_numpy(comp),
            "n_pixels": sums["n"], "scale": sums["scale"], "n_edge_px": torch.from_numpy(dbe[:, 3].copy())}
