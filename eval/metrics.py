"""Depth metrics (one implementation, float64 numpy on the CPU) and the evaluator that accumulates them over a test set.

The formulas and the protocol follow monodepth2's ``evaluate_depth.py`` (Godard et al., ICCV 2019), with
``log10`` and ``si_log`` added:

1. If the prediction's H×W differs from the ground truth's, it is resized to the ground-truth size with
   bilinear interpolation (half-pixel centres, ``align_corners=False``, as OpenCV's ``INTER_LINEAR``).
   monodepth2 resizes the predicted disparity before inverting it; we resize depth, the quantity our
   models output.
2. A pixel counts when ``valid`` is True and ``min_depth_m < gt < max_depth_m`` (strict), inside the crop.
   Crops are fractions of the ground-truth size, rows ``int(a·H):int(b·H)``, columns ``int(c·W):int(d·W)``:
   ``garg`` (Garg et al. ECCV 2016) a, b, c, d = 0.40810811, 0.99189189, 0.03594771, 0.96405229;
   ``eigen`` (Eigen et al. NIPS 2014) 0.3324324, 0.91351351, 0.0359477, 0.96405229; ``bottom_half`` rows
   ``H // 2:H`` (the road region the paper evaluates); ``none`` every pixel.
3. With median scaling the counted predictions are multiplied by median(gt) / median(pred) per image
   (numpy's median: the mean of the two middle values for an even count); the ratio is kept per image.
4. Predictions are clamped to ``[min_depth_m, max_depth_m]``.
5. Per pixel, with d = ln pred − ln gt: abs_rel = mean |pred − gt| / gt; sq_rel = mean (pred − gt)² / gt;
   rmse = sqrt(mean (pred − gt)²); rmse_log = sqrt(mean d²); log10 = mean |log10 pred − log10 gt|;
   si_log = mean d² − (mean d)² (the paper's scale-invariant log MSE, no square root);
   delta_k = fraction with max(pred / gt, gt / pred) < 1.25^k.
6. ``per_image`` averaging (the default, monodepth2's) computes every metric per image and averages over
   images with at least one counted pixel; ``pooled`` computes them once over all counted pixels of the set.
7. The depth-boundary errors ``dbe_acc`` and ``dbe_comp`` (iBims-1, px, :mod:`fcndepth.eval.boundaries`) are
   computed per image inside the crop at the ground-truth resolution, from the prediction after steps 1, 3
   and 4 (resized, median-scaled, clamped), where the ground truth is dense (valid share of the crop ≥
   ``boundary_min_valid``) and has an edge; elsewhere they are NaN and left out of the mean, whose image
   count is ``n_boundary_images``. ``pooled`` pools their edge pixels over the images.

Everything is computed in float64.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch

from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, DataError, ShapeError
from fcndepth.eval.boundaries import (
    MIN_VALID,
    THETA_PX,
    EdgeMap,
    boundary_errors,
    boundary_sums,
    check_boundary_options,
    edge_map,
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
CROPS = {
    "none": None,
    "garg": (0.40810811, 0.99189189, 0.03594771, 0.96405229),
    "eigen": (0.3324324, 0.91351351, 0.0359477, 0.96405229),
    "bottom_half": "bottom_half",
}
CROP_LABELS = {"none": "no crop", "garg": "Garg crop", "eigen": "Eigen crop", "bottom_half": "bottom half"}
AVERAGING = ("per_image", "pooled")
# Per-image sums from which every metric follows, both per image and pooled.
_SUM_KEYS = ("n", "abs_rel", "sq_rel", "sq_err", "sq_log", "abs_log10", "log_diff", "delta1", "delta2", "delta3")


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


def crop_box(height: int, width: int, crop: str) -> tuple[int, int, int, int]:
    """Return the rows ``[r0, r1)`` and columns ``[c0, c1)`` of an evaluation crop (module docstring).

    Raises:
        ConfigError: on an unknown crop name.
    """
    if crop not in CROPS:
        raise ConfigError(f"metrics crop: unknown {crop!r}; known: {', '.join(CROPS)}")
    spec = CROPS[crop]
    if spec is None:
        return 0, height, 0, width
    if spec == "bottom_half":
        return height // 2, height, 0, width
    a, b, c, d = spec
    return int(a * height), int(b * height), int(c * width), int(d * width)


def crop_mask(height: int, width: int, crop: str, device: torch.device | None = None) -> torch.Tensor:
    """Return the (H, W) bool mask of an evaluation crop (see the module docstring for the fractions).

    Raises:
        ConfigError: on an unknown crop name.
    """
    r0, r1, c0, c1 = crop_box(height, width, crop)
    mask = torch.zeros(height, width, dtype=torch.bool, device=device)
    mask[r0:r1, c0:c1] = True
    return mask


def _check_range(min_depth_m: float, max_depth_m: float) -> tuple[float, float]:
    lo, hi = float(min_depth_m), float(max_depth_m)
    if not 0.0 < lo < hi:
        raise ConfigError(f"metrics: need 0 < min_depth_m < max_depth_m, got {lo} and {hi}")
    return lo, hi


def _float64(x: torch.Tensor) -> np.ndarray:
    """Return a tensor's values as a float64 numpy array (a bf16 tensor via float32, exactly)."""
    x = x.detach().cpu()
    # numpy's cast, not torch's .double(): on a busy machine torch's threaded cast of a frame costs milliseconds.
    return (x if x.dtype in (torch.float32, torch.float64) else x.float()).numpy().astype(np.float64)


def _bilinear_axis(n_in: int, n_out: int, index: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the two source indices and the weight of the second along one axis of a bilinear resize.

    The rule of ``F.interpolate(mode="bilinear", align_corners=False)`` (half-pixel centres, OpenCV's
    ``INTER_LINEAR``): output ``i`` reads source ``max(0, (i + 0.5) * n_in / n_out - 0.5)``.
    """
    src = np.maximum((index + 0.5) * (n_in / n_out) - 0.5, 0.0)
    lo = np.minimum(np.floor(src).astype(np.int64), n_in - 1)
    hi = np.minimum(lo + 1, n_in - 1)
    return lo, hi, src - lo


def sample_bilinear(pred: np.ndarray, size: tuple[int, int], b: np.ndarray, y: np.ndarray, x: np.ndarray
                    ) -> np.ndarray:
    """Return ``F.interpolate(pred, size, mode="bilinear", align_corners=False)[b, 0, y, x]`` without resizing.

    Only the counted pixels are interpolated (a KITTI frame counts a few percent of its pixels), in float64.

    Args:
        pred: (B, 1, h, w) float64 predictions.
        size: the (H, W) of the resize.
        b, y, x: (N,) integer indices of the output pixels to compute.
    """
    h, w = pred.shape[-2:]
    y0, y1, wy = _bilinear_axis(h, size[0], y)
    x0, x1, wx = _bilinear_axis(w, size[1], x)
    flat = pred.reshape(-1)
    base = b * (h * w)
    top = flat[base + y0 * w + x0] * (1 - wx) + flat[base + y0 * w + x1] * wx
    bottom = flat[base + y1 * w + x0] * (1 - wx) + flat[base + y1 * w + x1] * wx
    return top * (1 - wy) + bottom * wy


@dataclass(frozen=True)
class CountedPixels:
    """The ground-truth pixels a batch counts under one protocol, gathered once (:func:`counted_pixels`).

    A sweep evaluates the same frames under many conditions: their ground truth is gathered (and its logs
    taken) once per batch and reused for every condition's predictions.

    Attributes:
        shape: the ground truth's (B, H, W).
        protocol: ``(min_depth_m, max_depth_m, crop)`` it was counted under.
        index: (N,) flat indices into the (B, 1, H, W) ground truth, image by image.
        image, y, x: (N,) their image, row and column.
        counts: pixels counted per image (B ints); each image's pixels are one contiguous segment.
        gt: (N,) float64 depth; log_gt: its natural log.
        edge_maps: the ground truth's boundary :class:`~fcndepth.eval.boundaries.EdgeMap` per image inside the
            crop (None where sparse), extracted under ``edge_min_valid``; None when not extracted
            (:meth:`DepthEvaluator.count` extracts them).
    """

    shape: tuple[int, int, int]
    protocol: tuple[float, float, str]
    index: np.ndarray
    image: np.ndarray
    y: np.ndarray
    x: np.ndarray
    counts: list[int]
    gt: np.ndarray
    log_gt: np.ndarray
    edge_maps: tuple[EdgeMap | None, ...] | None = None
    edge_min_valid: float = math.nan


def counted_pixels(
    gt: torch.Tensor, valid: torch.Tensor, min_depth_m: float = 1e-3, max_depth_m: float = 80.0, crop: str = "none"
) -> CountedPixels:
    """Return the pixels counted in ``gt`` (step 2 of the protocol): valid, ``min < gt < max``, inside the crop.

    Raises:
        ShapeError: on mismatched shapes or a non-bool ``valid``.
        ConfigError: on an unknown crop or an empty depth range.
    """
    lo, hi = _check_range(min_depth_m, max_depth_m)
    check_shape(gt, ["B", 1, "H", "W"], "metrics gt")
    check_shape(valid, list(gt.shape), "metrics valid")
    if valid.dtype != torch.bool:
        raise ShapeError(f"metrics valid: expected a bool mask, got dtype {valid.dtype}")
    b, height, width = gt.shape[0], gt.shape[-2], gt.shape[-1]
    depth = gt.detach()[:, 0].cpu().numpy()
    # Gather the measured pixels first (a few percent of a KITTI frame), then test the depth range and the crop
    # on them alone; nonzero keeps row-major order, so each image's pixels are one contiguous segment.
    image, y, x = np.nonzero(valid[:, 0].cpu().numpy())
    g = depth[image, y, x]
    keep = np.isfinite(g) & (g > lo) & (g < hi)
    r0, r1, c0, c1 = crop_box(height, width, crop)
    if (r0, r1, c0, c1) != (0, height, 0, width):
        keep &= (y >= r0) & (y < r1) & (x >= c0) & (x < c1)
    image, y, x = image[keep], y[keep], x[keep]
    g = g[keep].astype(np.float64)
    counts = np.bincount(image, minlength=b).tolist()
    return CountedPixels((b, height, width), (lo, hi, str(crop)), (image * height + y) * width + x, image, y, x,
                         counts, g, np.log(g))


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
    """Return per-image float64 sums (keys ``_SUM_KEYS``) and ``scale`` (B,), the median ratio or 1.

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
        counted: the batch's :func:`counted_pixels` under the same protocol, to reuse (sweeps).

    Returns:
        float64 (B,) CPU tensors.

    Raises:
        ShapeError: on mismatched shapes, a non-bool ``valid``, non-finite predictions, or ``counted`` for
            another batch size or protocol.
        ConfigError: on an unknown crop or an empty depth range.
    """
    lo, hi = _check_range(min_depth_m, max_depth_m)
    if counted is None:
        counted = counted_pixels(gt, valid, lo, hi, crop)
    elif counted.protocol != (lo, hi, str(crop)):
        raise ShapeError(f"metrics counted: gathered under {counted.protocol}, asked for {(lo, hi, crop)}")
    b, height, width = counted.shape
    check_shape(pred, [b, 1, "h", "w"], "metrics pred")
    values = _float64(pred)
    if not np.isfinite(values).all():
        raise ShapeError("metrics pred: predictions contain NaN or infinity")
    if values.shape[-2:] != (height, width):
        p = sample_bilinear(values, (height, width), counted.image, counted.y, counted.x)
    else:
        p = values.reshape(-1)[counted.index]
    totals = np.zeros((b, len(_SUM_KEYS) - 1))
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
    sums.update({k: torch.from_numpy(totals[:, j]) for j, k in enumerate(_SUM_KEYS[1:])})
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


def ground_truth_edges(gt: torch.Tensor, valid: torch.Tensor, min_depth_m: float, max_depth_m: float, crop: str,
                       min_valid: float = MIN_VALID) -> tuple[EdgeMap | None, ...]:
    """Return the ground truth's boundary edge map per image, inside the crop (None where it is sparse).

    Raises:
        ShapeError: on mismatched shapes or a non-bool ``valid``.
        ConfigError: on an unknown crop.
    """
    check_shape(gt, ["B", 1, "H", "W"], "metrics gt")
    check_shape(valid, list(gt.shape), "metrics valid")
    if valid.dtype != torch.bool:
        raise ShapeError(f"metrics valid: expected a bool mask, got dtype {valid.dtype}")
    r0, r1, c0, c1 = crop_box(gt.shape[-2], gt.shape[-1], crop)
    depth = _float64(gt[:, 0, r0:r1, c0:c1])
    mask = valid[:, 0, r0:r1, c0:c1].cpu().numpy()
    return tuple(edge_map(d, m, min_depth_m, max_depth_m, min_valid) for d, m in zip(depth, mask))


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
            bilinearly to the ground truth's H×W (inside the crop, as step 1), times ``scale``, clamped.
        counted: the batch's :func:`counted_pixels` (its shape and protocol).
        scale: (B,) the median-scaling ratios of :func:`error_sums` (ones without median scaling).
        edge_maps: :func:`ground_truth_edges` of the batch under the same protocol.
        theta_px: the truncation θ.
    """
    lo, hi, crop = counted.protocol
    b, height, width = counted.shape
    r0, r1, c0, c1 = crop_box(height, width, crop)
    values = _float64(pred)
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

    Arguments as :func:`error_sums` and :class:`DepthEvaluator`. Images without a counted pixel get NaN pixel
    metrics and ``n_pixels`` 0; images with sparse or edgeless ground truth NaN boundary errors and
    ``n_edge_px`` (ground-truth edge pixels) 0.
    """
    theta, share = check_boundary_options(boundary_theta_px, boundary_min_valid)
    counted = counted_pixels(gt, valid, min_depth_m, max_depth_m, crop)
    sums = error_sums(pred, gt, valid, min_depth_m, max_depth_m, crop, median_scaling, counted=counted)
    edges = ground_truth_edges(gt, valid, counted.protocol[0], counted.protocol[1], crop, share)
    dbe = boundary_error_sums(pred, counted, sums["scale"], edges, theta)
    acc, comp = boundary_errors(dbe, theta)
    return {**metrics_from_sums(sums), "dbe_acc": torch.from_numpy(acc), "dbe_comp": torch.from_numpy(comp),
            "n_pixels": sums["n"], "scale": sums["scale"], "n_edge_px": torch.from_numpy(dbe[:, 3].copy())}


class DepthEvaluator:
    """Accumulate depth metrics over a test set under one protocol; keep one record per image.

    Args:
        min_depth_m: ground truth must exceed this; predictions are clamped up to it.
        max_depth_m: ground truth must be below this; predictions are clamped down to it.
        crop: ``none``, ``garg``, ``eigen`` or ``bottom_half``.
        median_scaling: rescale each prediction by median(gt) / median(pred) (for scale-ambiguous models).
        averaging: ``per_image`` (mean of per-image metrics, monodepth2) or ``pooled`` (over all pixels).
        boundary_theta_px: the truncation θ of the depth-boundary errors (iBims-1: 10 px).
        boundary_min_valid: the valid share of the crop from which the ground truth is dense enough for the
            depth-boundary errors (KITTI LiDAR, about 4 %, is not: NaN there).

    Raises:
        ConfigError: on an unknown crop or averaging, an empty depth range, θ ≤ 0 or a share outside (0, 1].

    Example:
        >>> ev = DepthEvaluator(max_depth_m=80.0)
        >>> gt = torch.full((1, 1, 4, 4), 10.0)
        >>> records = ev.update(gt * 1.1, gt, gt > 0, ["a"])
        >>> round(ev.compute()["abs_rel"], 6)
        0.1
    """

    def __init__(
        self,
        min_depth_m: float = 1e-3,
        max_depth_m: float = 80.0,
        crop: str = "none",
        median_scaling: bool = False,
        averaging: str = "per_image",
        boundary_theta_px: float = THETA_PX,
        boundary_min_valid: float = MIN_VALID,
    ) -> None:
        self.min_depth_m, self.max_depth_m = _check_range(min_depth_m, max_depth_m)
        self.boundary_theta_px, self.boundary_min_valid = check_boundary_options(boundary_theta_px,
                                                                                 boundary_min_valid)
        if crop not in CROPS:
            raise ConfigError(f"metrics.crop: unknown {crop!r}; known: {', '.join(CROPS)}")
        if averaging not in AVERAGING:
            raise ConfigError(f"metrics.averaging: unknown {averaging!r}; known: {', '.join(AVERAGING)}")
        self.crop = str(crop)
        self.median_scaling = bool(median_scaling)
        self.averaging = str(averaging)
        self.reset()

    def reset(self) -> None:
        """Forget every image seen so far."""
        self.records: list[dict[str, Any]] = []
        self._sums: list[dict[str, torch.Tensor]] = []
        self._edge_sums: list[np.ndarray] = []

    def count(self, gt: torch.Tensor, valid: torch.Tensor) -> CountedPixels:
        """Return the batch's counted ground-truth pixels and edge maps under this protocol (for :meth:`update`).

        Evaluators with the same depth range and crop can share one (a sweep gathers each batch once).
        """
        counted = counted_pixels(gt, valid, self.min_depth_m, self.max_depth_m, self.crop)
        edges = ground_truth_edges(gt, valid, self.min_depth_m, self.max_depth_m, self.crop, self.boundary_min_valid)
        return replace(counted, edge_maps=edges, edge_min_valid=self.boundary_min_valid)

    def update(
        self,
        pred: torch.Tensor,
        gt: torch.Tensor,
        valid: torch.Tensor,
        names: Sequence[str] | None = None,
        counted: CountedPixels | None = None,
    ) -> list[dict[str, Any]]:
        """Add a batch; return its per-image records (also appended to ``records``).

        A record holds ``name``, ``n_pixels``, ``scale``, ``n_edge_px`` (ground-truth edge pixels; 0 where the
        boundary errors are NaN) and every metric of ``METRIC_NAMES``.

        Args:
            pred: (B, 1, h, w) predicted depth in metres (resized to gt's size where it differs).
            gt: (B, 1, H, W) ground-truth depth in metres.
            valid: (B, 1, H, W) bool.
            names: one frame name per image; ``None`` numbers them in arrival order.
            counted: ``count(gt, valid)`` of this batch, when several predictions of it are evaluated.

        Raises:
            ShapeError: on mismatched shapes, a names list of another length, non-finite predictions, or a
                ``counted`` of another batch size or protocol.
        """
        b = gt.shape[0] if isinstance(gt, torch.Tensor) and gt.dim() else 0
        if names is None:
            names = [f"{len(self.records) + i:06d}" for i in range(b)]
        names = list(names)
        if len(names) != b:
            raise ShapeError(f"metrics names: expected {b} names for the batch, got {len(names)}")
        if counted is not None and counted.shape != (b, *gt.shape[-2:]):
            raise ShapeError(f"metrics counted: gathered for a batch of shape {counted.shape}, got gt "
                             f"{tuple(gt.shape)}")
        if counted is None:
            counted = self.count(gt, valid)
        sums = error_sums(pred, gt, valid, self.min_depth_m, self.max_depth_m, self.crop, self.median_scaling,
                          counted=counted)
        edges = counted.edge_maps
        if edges is None or counted.edge_min_valid != self.boundary_min_valid:
            edges = ground_truth_edges(gt, valid, self.min_depth_m, self.max_depth_m, self.crop,
                                       self.boundary_min_valid)
        edge_sums = boundary_error_sums(pred, counted, sums["scale"], edges, self.boundary_theta_px)
        per_image = {k: v.tolist() for k, v in metrics_from_sums(sums).items()}
        per_image["dbe_acc"], per_image["dbe_comp"] = (v.tolist() for v in
                                                       boundary_errors(edge_sums, self.boundary_theta_px))
        counts, scales = sums["n"].tolist(), sums["scale"].tolist()
        kept = torch.stack([sums[k] for k in _SUM_KEYS], 1).cpu()
        new = []
        for i, name in enumerate(names):
            rec: dict[str, Any] = {"name": str(name), "n_pixels": int(counts[i]), "scale": float(scales[i]),
                                   "n_edge_px": int(edge_sums[i, 3])}
            rec.update({k: float(per_image[k][i]) for k in METRIC_NAMES})
            new.append(rec)
            self._sums.append({k: kept[i, j] for j, k in enumerate(_SUM_KEYS)})
            self._edge_sums.append(edge_sums[i])
        self.records.extend(new)
        return new

    @property
    def n_images(self) -> int:
        """Return the number of images with at least one counted pixel."""
        return sum(1 for r in self.records if r["n_pixels"] > 0)

    @property
    def n_pixels(self) -> int:
        """Return the number of counted pixels over every image."""
        return sum(r["n_pixels"] for r in self.records)

    @property
    def n_boundary_images(self) -> int:
        """Return the number of images whose depth-boundary errors count (dense ground truth with an edge)."""
        return sum(1 for r in self.records if r["n_edge_px"] > 0)

    def compute(self) -> dict[str, float]:
        """Return each metric of ``METRIC_NAMES`` over every image seen, averaged as configured.

        The pixel metrics average over the ``n_images`` images with a counted pixel, the boundary errors over
        the ``n_boundary_images`` images where they are defined (NaN if there is none, e.g. on KITTI LiDAR).

        Raises:
            DataError: if no image had a counted pixel (the message gives the protocol).
        """
        if self.n_images == 0:
            raise DataError(
                f"metrics: no ground-truth pixel counted in {len(self.records)} images under {self.describe()}"
            )
        if self.averaging == "per_image":
            out = {k: sum(r[k] for r in self.records if r["n_pixels"] > 0) / self.n_images
                   for k in PIXEL_METRIC_NAMES}
            n_edges = self.n_boundary_images
            out.update({k: sum(r[k] for r in self.records if r["n_edge_px"] > 0) / n_edges if n_edges else math.nan
                        for k in BOUNDARY_METRIC_NAMES})
        else:
            total = {k: torch.stack([s[k] for s in self._sums]).sum() for k in _SUM_KEYS}
            out = {k: float(v) for k, v in metrics_from_sums(total).items()}
            acc, comp = boundary_errors(np.sum(self._edge_sums, axis=0), self.boundary_theta_px)
            out.update(dbe_acc=float(acc), dbe_comp=float(comp))
        return {k: out[k] for k in METRIC_NAMES}

    def protocol(self) -> dict[str, Any]:
        """Return the options that change the numbers (echoed in every table caption)."""
        return {
            "min_depth_m": self.min_depth_m,
            "max_depth_m": self.max_depth_m,
            "crop": self.crop,
            "median_scaling": self.median_scaling,
            "averaging": self.averaging,
            "resize": "bilinear prediction -> ground-truth size",
            "boundary_theta_px": self.boundary_theta_px,
            "boundary_min_valid": self.boundary_min_valid,
            "boundary_edges": "Canny sigma sqrt(2) px, thresholds 0.15/0.3, on min-max normalised log depth",
        }

    def describe(self) -> str:
        """Return the protocol as one caption line, e.g. ``depth 0.001-80 m, Garg crop, ...``."""
        return (
            f"depth {self.min_depth_m:g}-{self.max_depth_m:g} m, {CROP_LABELS[self.crop]}, "
            f"{'median scaling' if self.median_scaling else 'no median scaling'}, "
            f"{'mean over images' if self.averaging == 'per_image' else 'pooled over pixels'}, "
            # ASCII: the caption also goes into LaTeX tables.
            f"boundary errors theta {self.boundary_theta_px:g} px where >= {self.boundary_min_valid:.0%} valid"
        )
