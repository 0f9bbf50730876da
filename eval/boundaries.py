"""Depth-boundary errors (DBE) of iBims-1 (Koch et al., ECCV-W 2018), in float64 numpy on the CPU.

Definition, per image, on the evaluated region (the crop) at the ground-truth resolution:

1. **Depth map for edges**: the ground truth clamped to ``[min_depth_m, max_depth_m]``, with every pixel
   that is not ``valid`` (sky, unmeasured) set to ``max_depth_m``; the prediction clamped to the same range.
   Sky is the farthest thing in a frame, and a prediction clamped to the range puts it there too, so the
   fill makes no edge inside the sky and keeps the skyline, a true depth boundary, in both maps; masking
   edges next to invalid pixels would instead drop every skyline. Whatever an invalid pixel stores (0,
   NaN, the cap) gives the same edges.
2. **Edges**: ``skimage.feature.canny`` (σ = √2 px, hysteresis thresholds 0.15 / 0.3, the iBims-1 settings)
   on the min-max normalised *log* depth, ``(ln d − min ln d) / (max ln d − min ln d)``, the same for both
   maps (a flat map has no edges). iBims-1 normalises linear depth, which suits rooms of 1-10 m; our
   frames span 1-200 m, where linear depth / max turns a car at 5 m before a wall at 20 m into a 0.07
   step, under the thresholds, while the road's linear depth (∝ 1 / rows below the horizon) gives the
   strongest gradients at the horizon. Log depth makes an edge's strength its depth *ratio*, the same
   near and far, as in the log-RMSE loss. Both normalisations ignore a global scale of the prediction.
3. **Distances**: ``scipy.ndimage.distance_transform_edt``, the exact Euclidean distance in pixels to the
   nearest edge pixel of the other map.
4. **Truncated chamfer distances**, θ = 10 px (the paper's truncation):
   ``dbe_acc`` = mean distance from each predicted edge pixel to the nearest ground-truth edge pixel, over
   the predicted edge pixels nearer than θ (strictly; the others are ignored); θ if there is none.
   ``dbe_comp`` = mean over ground-truth edge pixels of min(distance to the nearest predicted edge, θ); θ
   when the prediction has no edge. (The released iBims-1 code's later version divides the symmetric sum
   of both truncated directions by both edge counts; we keep the paper's one-directional completeness.)
5. **When defined**: only where the ground truth is dense (valid share of the region ≥ ``min_valid``,
   0.5; KITTI LiDAR is about 4 %) with its invalid pixels in solid regions (sky), not scattered between valid
   ones: at least ``INTERIOR_SHARE`` (0.9) of the valid pixels have their four neighbours valid. LiDAR
   resized to a small network resolution can cover half the image yet leaves a hole beside most points,
   and filling those holes would draw edges everywhere. Otherwise both are NaN.

Per-image sums ``(acc_sum, acc_n, comp_sum, comp_n)`` keep pooling over images exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.ndimage import distance_transform_edt
from skimage.feature import canny

from fcndepth.errors import ConfigError, ShapeError

THETA_PX = 10.0
MIN_VALID = 0.5
CANNY_SIGMA_PX = math.sqrt(2.0)
CANNY_THRESHOLDS = (0.15, 0.3)


# Share of valid pixels with four valid neighbours from which the invalid ones count as solid regions (sky).
INTERIOR_SHARE = 0.9


def check_boundary_options(theta_px: float, min_valid: float) -> tuple[float, float]:
    """Return ``(theta_px, min_valid)`` as floats.

    Raises:
        ConfigError: unless θ > 0 is finite and 0 < ``min_valid`` ≤ 1.
    """
    theta, share = float(theta_px), float(min_valid)
    if not (math.isfinite(theta) and theta > 0.0):
        raise ConfigError(f"boundaries: theta_px must be a positive number of pixels, got {theta_px}")
    if not 0.0 < share <= 1.0:
        raise ConfigError(f"boundaries: min_valid must be a share in (0, 1], got {min_valid}")
    return theta, share


def depth_edges(depth: np.ndarray) -> np.ndarray:
    """Return the (H, W) bool Canny edges of a depth map, on its min-max normalised log depth.

    Args:
        depth: (H, W) positive, finite depth (already clamped and filled, see the module docstring).

    Raises:
        ShapeError: for another rank, or a non-positive or non-finite value.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ShapeError(f"boundaries depth: expected an (H, W) map, got shape {depth.shape}")
    if not (np.isfinite(depth).all() and (depth > 0).all()):
        raise ShapeError("boundaries depth: expected positive, finite depth (fill invalid pixels first)")
    log = np.log(depth)
    lo, hi = float(log.min()), float(log.max())
    if not hi - lo > 1e-12:
        return np.zeros(depth.shape, dtype=bool)
    low, high = CANNY_THRESHOLDS
    return canny((log - lo) / (hi - lo), sigma=CANNY_SIGMA_PX, low_threshold=low, high_threshold=high)


def edge_distance(edges: np.ndarray) -> np.ndarray:
    """Return every pixel's Euclidean distance in px (float64) to the nearest edge pixel; +inf without edges."""
    edges = np.asarray(edges, dtype=bool)
    if not edges.any():
        return np.full(edges.shape, np.inf)
    return distance_transform_edt(~edges)


@dataclass(frozen=True)
class EdgeMap:
    """The edges of one ground-truth map and every pixel's distance to the nearest of them (computed once).

    Attributes:
        edges: (H, W) bool.
        distance_px: (H, W) float64, :func:`edge_distance` of ``edges``.
    """

    edges: np.ndarray
    distance_px: np.ndarray


def edge_map(gt: np.ndarray, valid: np.ndarray, min_depth_m: float, max_depth_m: float,
             min_valid: float = MIN_VALID) -> EdgeMap | None:
    """Return the ground truth's :class:`EdgeMap`, or None where it is sparse (valid share < ``min_valid``).

    Args:
        gt: (H, W) depth in metres; values where ``valid`` is False are ignored.
        valid: (H, W) bool.
        min_depth_m, max_depth_m: the clamp range; invalid pixels become ``max_depth_m``.
        min_valid: the valid share (of finite, valid pixels) below which the ground truth counts as sparse.

    Raises:
        ShapeError: for mismatched shapes or a non-bool ``valid``.
    """
    gt, valid = np.asarray(gt, dtype=np.float64), np.asarray(valid)
    if gt.ndim != 2 or valid.shape != gt.shape or valid.dtype != bool:
        raise ShapeError(f"boundaries: expected (H, W) depth and bool valid, got {gt.shape} and "
                         f"{valid.shape} {valid.dtype}")
    measured = valid & np.isfinite(gt)
    if not gt.size or measured.mean() < min_valid:
        return None
    interior = ndimage.binary_erosion(measured, structure=ndimage.generate_binary_structure(2, 1),
                                      border_value=1)
    if interior.sum() < INTERIOR_SHARE * measured.sum():
        return None
    filled = np.where(measured, np.clip(gt, min_depth_m, max_depth_m), max_depth_m)
    edges = depth_edges(filled)
    return EdgeMap(edges, edge_distance(edges))


def chamfer_sums(pred_edges: np.ndarray, gt_edges: np.ndarray, theta_px: float = THETA_PX,
                 gt_distance: np.ndarray | None = None) -> np.ndarray:
    """Return the truncated chamfer sums ``(acc_sum, acc_n, comp_sum, comp_n)`` (float64 (4,)) of two edge maps.

    ``acc``: distances from predicted edge pixels to the nearest ground-truth edge, over those < θ;
    ``comp``: min(distance from ground-truth edge pixels to the nearest predicted edge, θ), over all of them.

    Args:
        pred_edges, gt_edges: (H, W) bool.
        theta_px: the truncation θ.
        gt_distance: :func:`edge_distance` of ``gt_edges``, if already computed.

    Raises:
        ShapeError: for maps of different shapes.
    """
    pred_edges, gt_edges = np.asarray(pred_edges, dtype=bool), np.asarray(gt_edges, dtype=bool)
    if pred_edges.shape != gt_edges.shape or pred_edges.ndim != 2:
        raise ShapeError(f"boundaries: expected two (H, W) edge maps, got {pred_edges.shape} and {gt_edges.shape}")
    d_gt = edge_distance(gt_edges) if gt_distance is None else gt_distance
    near = d_gt[pred_edges]
    near = near[near < theta_px]
    n_gt = int(np.count_nonzero(gt_edges))
    comp = np.minimum(edge_distance(pred_edges)[gt_edges], theta_px).sum() if n_gt else 0.0
    return np.array([near.sum(), near.size, comp, n_gt], dtype=np.float64)


def boundary_sums(pred: np.ndarray, gt: EdgeMap | None, min_depth_m: float, max_depth_m: float,
                  theta_px: float = THETA_PX) -> np.ndarray:
    """Return the chamfer sums of a prediction against a ground-truth :class:`EdgeMap` (zeros for None).

    Args:
        pred: (H, W) predicted depth in metres at the ground truth's resolution (clamped here).
        gt: :func:`edge_map` of the ground truth; None (sparse) or edgeless gives zeros, so no Canny runs.
        min_depth_m, max_depth_m: the clamp range.
        theta_px: the truncation θ.
    """
    if gt is None or not gt.edges.any():
        return np.zeros(4)
    edges = depth_edges(np.clip(np.asarray(pred, dtype=np.float64), min_depth_m, max_depth_m))
    return chamfer_sums(edges, gt.edges, theta_px, gt.distance_px)


def boundary_errors(sums: np.ndarray, theta_px: float = THETA_PX) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(dbe_acc, dbe_comp)`` in px from sums of shape (..., 4); NaN where ``comp_n`` is 0.

    Summing the sums of several images first gives the pooled errors.
    """
    sums = np.asarray(sums, dtype=np.float64)
    acc_sum, acc_n, comp_sum, comp_n = np.moveaxis(sums, -1, 0)
    defined = comp_n > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        acc = np.where(defined, np.where(acc_n > 0, acc_sum / acc_n, theta_px), np.nan)
        comp = np.where(defined, comp_sum / comp_n, np.nan)
    return acc, comp


def depth_boundary_errors(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray, min_depth_m: float = 1e-3,
                          max_depth_m: float = 80.0, theta_px: float = THETA_PX,
                          min_valid: float = MIN_VALID) -> tuple[float, float]:
    """Return ``(dbe_acc, dbe_comp)`` in px of one image (module docstring); NaN for sparse or edgeless gt.

    Example:
        >>> gt = np.full((32, 64), 20.0)
        >>> gt[:, :20] = 5.0
        >>> depth_boundary_errors(gt, gt, np.ones(gt.shape, bool))
        (0.0, 0.0)
    """
    theta_px, min_valid = check_boundary_options(theta_px, min_valid)
    pred = np.asarray(pred, dtype=np.float64)
    if pred.shape != np.shape(gt):
        raise ShapeError(f"boundaries pred: expected the ground truth's shape {np.shape(gt)}, got {pred.shape}")
    acc, comp = boundary_errors(boundary_sums(pred, edge_map(gt, valid, min_depth_m, max_depth_m, min_valid),
                                              min_depth_m, max_depth_m, theta_px), theta_px)
    return float(acc), float(comp)
