"""The depth evaluation protocol: its settings, the crops, the resize, and the ground truth a batch counts.

The protocol follows monodepth2's ``evaluate_depth.py`` (Godard et al., ICCV 2019):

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
5. The metrics of :mod:`fcndepth.eval.formulas` are computed over the counted pixels.
6. ``per_image`` averaging (the default, monodepth2's) computes every metric per image and averages over
   images with at least one counted pixel; ``pooled`` computes them once over all counted pixels of the set.
7. The depth-boundary errors ``dbe_acc`` and ``dbe_comp`` (iBims-1, px, :mod:`fcndepth.eval.boundaries`) are
   computed per image inside the crop at the ground-truth resolution, from the prediction after steps 1, 3
   and 4 (resized, median-scaled, clamped), where the ground truth is dense (valid share of the crop ≥
   ``boundary_min_valid``) and has an edge; elsewhere they are NaN and left out of the mean, whose image
   count is ``n_boundary_images``. ``pooled`` pools their edge pixels over the images.

Everything is computed in float64. Steps 1-4 and 6 run in :mod:`fcndepth.eval.formulas` and
:mod:`fcndepth.eval.metrics`; this module holds the settings (:class:`Protocol`) and what depends on the ground
truth alone, gathered once per batch (:func:`counted_pixels`, :func:`ground_truth_edges`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, ShapeError
from fcndepth.eval.boundaries import MIN_VALID, THETA_PX, EdgeMap, check_boundary_options, edge_map


@dataclass(frozen=True)
class Crop:
    """An evaluation crop: rows ``int(top·H):int(bottom·H)``, columns ``int(left·W):int(right·W)`` (step 2).

    Attributes:
        top, bottom, left, right: fractions of the ground-truth height (rows) and width (columns).
        label: its name in a table caption.
    """

    top: float
    bottom: float
    left: float
    right: float
    label: str

    def box(self, height: int, width: int) -> tuple[int, int, int, int]:
        """Return the rows ``[r0, r1)`` and columns ``[c0, c1)`` of the crop on an H×W ground truth."""
        return int(self.top * height), int(self.bottom * height), int(self.left * width), int(self.right * width)


CROPS = {
    "none": Crop(0.0, 1.0, 0.0, 1.0, "no crop"),
    "garg": Crop(0.40810811, 0.99189189, 0.03594771, 0.96405229, "Garg crop"),
    "eigen": Crop(0.3324324, 0.91351351, 0.0359477, 0.96405229, "Eigen crop"),
    # int(0.5·H) is H // 2 for every height: rows H // 2:H.
    "bottom_half": Crop(0.5, 1.0, 0.0, 1.0, "bottom half"),
}
AVERAGING = ("per_image", "pooled")


def check_depth_range(min_depth_m: float, max_depth_m: float) -> tuple[float, float]:
    """Return ``(min_depth_m, max_depth_m)`` as floats.

    Raises:
        ConfigError: unless 0 < min_depth_m < max_depth_m.
    """
    lo, hi = float(min_depth_m), float(max_depth_m)
    if not 0.0 < lo < hi:
        raise ConfigError(f"metrics: need 0 < min_depth_m < max_depth_m, got {lo} and {hi}")
    return lo, hi


@dataclass(frozen=True)
class Protocol:
    """The options that change the numbers (the ``conf/metrics/`` yaml's arguments), checked and coerced.

    Attributes:
        min_depth_m: ground truth must exceed this; predictions are clamped up to it.
        max_depth_m: ground truth must be below this; predictions are clamped down to it.
        crop: a name of :data:`CROPS`: ``none``, ``garg``, ``eigen`` or ``bottom_half``.
        median_scaling: rescale each prediction by median(gt) / median(pred) (for scale-ambiguous models).
        averaging: ``per_image`` (mean of per-image metrics, monodepth2) or ``pooled`` (over all pixels).
        boundary_theta_px: the truncation θ of the depth-boundary errors (iBims-1: 10 px).
        boundary_min_valid: the valid share of the crop from which the ground truth is dense enough for the
            depth-boundary errors (KITTI LiDAR, about 4 %, is not: NaN there).

    Raises:
        ConfigError: on an unknown crop or averaging, an empty depth range, θ ≤ 0 or a share outside (0, 1].
    """

    min_depth_m: float = 1e-3
    max_depth_m: float = 80.0
    crop: str = "none"
    median_scaling: bool = False
    averaging: str = "per_image"
    boundary_theta_px: float = THETA_PX
    boundary_min_valid: float = MIN_VALID

    def __post_init__(self) -> None:
        lo, hi = check_depth_range(self.min_depth_m, self.max_depth_m)
        theta, share = check_boundary_options(self.boundary_theta_px, self.boundary_min_valid)
        if self.crop not in CROPS:
            raise ConfigError(f"metrics.crop: unknown {self.crop!r}; known: {', '.join(CROPS)}")
        if self.averaging not in AVERAGING:
            raise ConfigError(f"metrics.averaging: unknown {self.averaging!r}; known: {', '.join(AVERAGING)}")
        coerced = {"min_depth_m": lo, "max_depth_m": hi, "crop": str(self.crop),
                   "median_scaling": bool(self.median_scaling), "averaging": str(self.averaging),
                   "boundary_theta_px": theta, "boundary_min_valid": share}
        for key, value in coerced.items():
            object.__setattr__(self, key, value)

    @property
    def counting(self) -> tuple[float, float, str]:
        """Return ``(min_depth_m, max_depth_m, crop)``, which decide the counted pixels (``CountedPixels.protocol``)."""
        return self.min_depth_m, self.max_depth_m, self.crop

    def to_dict(self) -> dict[str, Any]:
        """Return the settings and the fixed choices of the protocol (echoed in every table caption)."""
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
            f"depth {self.min_depth_m:g}-{self.max_depth_m:g} m, {CROPS[self.crop].label}, "
            f"{'median scaling' if self.median_scaling else 'no median scaling'}, "
            f"{'mean over images' if self.averaging == 'per_image' else 'pooled over pixels'}, "
            # ASCII: the caption also goes into LaTeX tables.
            f"boundary errors theta {self.boundary_theta_px:g} px where >= {self.boundary_min_valid:.0%} valid"
        )


def crop_box(height: int, width: int, crop: str) -> tuple[int, int, int, int]:
    """Return the rows ``[r0, r1)`` and columns ``[c0, c1)`` of an evaluation crop (module docstring).

    Raises:
        ConfigError: on an unknown crop name.
    """
    if crop not in CROPS:
        raise ConfigError(f"metrics crop: unknown {crop!r}; known: {', '.join(CROPS)}")
    return CROPS[crop].box(height, width)


def crop_mask(height: int, width: int, crop: str, device: torch.device | None = None) -> torch.Tensor:
    """Return the (H, W) bool mask of an evaluation crop (see the module docstring for the fractions).

    Raises:
        ConfigError: on an unknown crop name.
    """
    r0, r1, c0, c1 = crop_box(height, width, crop)
    mask = torch.zeros(height, width, dtype=torch.bool, device=device)
    mask[r0:r1, c0:c1] = True
    return mask


def float64_values(x: torch.Tensor) -> np.ndarray:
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
        protocol: ``(min_depth_m, max_depth_m, crop)`` it was counted under (:attr:`Protocol.counting`).
        index: (N,) flat indices into the (B, 1, H, W) ground truth, image by image.
        image, y, x: (N,) their image, row and column.
        counts: pixels counted per image (B ints); each image's pixels are one contiguous segment.
        gt: (N,) float64 depth; log_gt: its natural log.
        edge_maps: the ground truth's boundary :class:`~fcndepth.eval.boundaries.EdgeMap` per image inside the
            crop (None where sparse), extracted under ``edge_min_valid``; None when not extracted
            (:meth:`~fcndepth.eval.metrics.DepthEvaluator.count` extracts them).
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


def _check_ground_truth(gt: torch.Tensor, valid: torch.Tensor) -> None:
    check_shape(gt, ["B", 1, "H", "W"], "metrics gt")
    check_shape(valid, list(gt.shape), "metrics valid")
    if valid.dtype != torch.bool:
        raise ShapeError(f"metrics valid: expected a bool mask, got dtype {valid.dtype}")


def counted_pixels(
    gt: torch.Tensor, valid: torch.Tensor, min_depth_m: float = 1e-3, max_depth_m: float = 80.0, crop: str = "none"
) -> CountedPixels:
    """Return the pixels counted in ``gt`` (step 2 of the protocol): valid, ``min < gt < max``, inside the crop.

    Raises:
        ShapeError: on mismatched shapes or a non-bool ``valid``.
        ConfigError: on an unknown crop or an empty depth range.
    """
    lo, hi = check_depth_range(min_depth_m, max_depth_m)
    _check_ground_truth(gt, valid)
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


def ground_truth_edges(gt: torch.Tensor, valid: torch.Tensor, min_depth_m: float, max_depth_m: float, crop: str,
                       min_valid: float = MIN_VALID) -> tuple[EdgeMap | None, ...]:
    """Return the ground truth's boundary edge map per image, inside the crop (None where it is sparse).

    Raises:
        ShapeError: on mismatched shapes or a non-bool ``valid``.
        ConfigError: on an unknown crop.
    """
    _check_ground_truth(gt, valid)
    r0, r1, c0, c1 = crop_box(gt.shape[-2], gt.shape[-1], crop)
    depth = float64_values(gt[:, 0, r0:r1, c0:c1])
    mask = valid[:, 0, r0:r1, c0:c1].cpu().numpy()
    return tuple(edge_map(d, m, min_depth_m, max_depth_m, min_valid) for d, m in zip(depth, mask))
