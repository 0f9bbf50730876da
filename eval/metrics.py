"""The depth evaluator: accumulates the metrics of :mod:`fcndepth.eval.formulas` over a test set, one record per image.

The protocol (depth range, crop, resize, median scaling, averaging, boundary errors) is
:mod:`fcndepth.eval.protocol`'s; ``conf/metrics/*.yaml`` build a :class:`DepthEvaluator` with its settings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from fcndepth.errors import DataError, ShapeError
from fcndepth.eval.boundaries import MIN_VALID, THETA_PX, boundary_errors
from fcndepth.eval.formulas import (
    BOUNDARY_METRIC_NAMES,
    METRIC_NAMES,
    PIXEL_METRIC_NAMES,
    SUM_KEYS,
    boundary_error_sums,
    error_sums,
    metrics_from_sums,
)
from fcndepth.eval.protocol import CountedPixels, Protocol, counted_pixels, ground_truth_edges


class DepthEvaluator:
    """Accumulate depth metrics over a test set under one protocol; keep one record per image.

    Args:
        min_depth_m, max_depth_m, crop, median_scaling, averaging, boundary_theta_px, boundary_min_valid: the
            protocol's settings (:class:`~fcndepth.eval.protocol.Protocol` says what each does).

    Attributes:
        settings: the checked settings, a :class:`~fcndepth.eval.protocol.Protocol`.
        records: one dict per image seen (:meth:`update`).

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
        self.settings = Protocol(min_depth_m, max_depth_m, crop, median_scaling, averaging, boundary_theta_px,
                                 boundary_min_valid)
        self.reset()

    def reset(self) -> None:
        """Forget every image seen so far."""
        self.records: list[dict[str, Any]] = []
        self._sums: list[dict[str, torch.Tensor]] = []
        self._edge_sums: list[np.ndarray] = []

    def count(self, gt: torch.Tensor, valid: torch.Tensor) -> CountedPixels:
        """Return the batch's counted ground-truth pixels and edge maps under this protocol (for :meth:`update`).

        Evaluators with the same ``settings.counting`` (depth range and crop) can share one (a sweep gathers each
        batch once).
        """
        s = self.settings
        counted = counted_pixels(gt, valid, s.min_depth_m, s.max_depth_m, s.crop)
        edges = ground_truth_edges(gt, valid, s.min_depth_m, s.max_depth_m, s.crop, s.boundary_min_valid)
        return replace(counted, edge_maps=edges, edge_min_valid=s.boundary_min_valid)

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
        s = self.settings
        sums = error_sums(pred, gt, valid, s.min_depth_m, s.max_depth_m, s.crop, s.median_scaling, counted=counted)
        edges = counted.edge_maps
        if edges is None or counted.edge_min_valid != s.boundary_min_valid:
            edges = ground_truth_edges(gt, valid, s.min_depth_m, s.max_depth_m, s.crop, s.boundary_min_valid)
        edge_sums = boundary_error_sums(pred, counted, sums["scale"], edges, s.boundary_theta_px)
        per_image = {k: v.tolist() for k, v in metrics_from_sums(sums).items()}
        per_image["dbe_acc"], per_image["dbe_comp"] = (v.tolist() for v in
                                                       boundary_errors(edge_sums, s.boundary_theta_px))
        counts, scales = sums["n"].tolist(), sums["scale"].tolist()
        kept = torch.stack([sums[k] for k in SUM_KEYS], 1).cpu()
        new = []
        for i, name in enumerate(names):
            rec: dict[str, Any] = {"name": str(name), "n_pixels": int(counts[i]), "scale": float(scales[i]),
                                   "n_edge_px": int(edge_sums[i, 3])}
            rec.update({k: float(per_image[k][i]) for k in METRIC_NAMES})
            new.append(rec)
            self._sums.append({k: kept[i, j] for j, k in enumerate(SUM_KEYS)})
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
        if self.settings.averaging == "per_image":
            out = {k: sum(r[k] for r in self.records if r["n_pixels"] > 0) / self.n_images
                   for k in PIXEL_METRIC_NAMES}
            n_edges = self.n_boundary_images
            out.update({k: sum(r[k] for r in self.records if r["n_edge_px"] > 0) / n_edges if n_edges else math.nan
                        for k in BOUNDARY_METRIC_NAMES})
        else:
            total = {k: torch.stack([s[k] for s in self._sums]).sum() for k in SUM_KEYS}
            out = {k: float(v) for k, v in metrics_from_sums(total).items()}
            acc, comp = boundary_errors(np.sum(self._edge_sums, axis=0), self.settings.boundary_theta_px)
            out.update(dbe_acc=float(acc), dbe_comp=float(comp))
        return {k: out[k] for k in METRIC_NAMES}

    def protocol(self) -> dict[str, Any]:
        """Return the options that change the numbers (echoed in every table caption): ``settings.to_dict()``."""
        return self.settings.to_dict()

    def describe(self) -> str:
        """Return the protocol as one caption line, e.g. ``depth 0.001-80 m, Garg crop, ...``."""
        return self.settings.describe()
