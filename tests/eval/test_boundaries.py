"""Depth-boundary errors (iBims-1) against hand-built depth maps and a brute-force chamfer distance."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError, ShapeError
from fcndepth.eval.boundaries import (
    THETA_PX,
    boundary_errors,
    chamfer_sums,
    depth_boundary_errors,
    depth_edges,
)
from fcndepth.eval.formulas import METRIC_NAMES, depth_metrics
from fcndepth.eval.metrics import DepthEvaluator

H, W, C = 32, 64, 20  # the wall covers columns < C


def step(column: int = C, near: float = 5.0, far: float = 20.0, mid: bool = False) -> np.ndarray:
    """A wall at ``near`` m over columns < ``column`` in front of ``far`` m; ``mid``: column ``column`` at the
    geometric mean, so that the log-depth step is centred on that column and its edge is that column alone."""
    depth = np.full((H, W), far)
    depth[:, :column] = near
    if mid:
        depth[:, column] = math.sqrt(near * far)
    return depth


def dense(shape: tuple[int, ...] = (H, W)) -> np.ndarray:
    return np.ones(shape, dtype=bool)


def brute_force(pred_edges: np.ndarray, gt_edges: np.ndarray, theta: float) -> np.ndarray:
    """(acc_sum, acc_n, comp_sum, comp_n) by looping over every pair of edge pixels."""
    pred_px, gt_px = np.argwhere(pred_edges), np.argwhere(gt_edges)

    def nearest(p, others):
        return min((math.hypot(p[0] - q[0], p[1] - q[1]) for q in others), default=math.inf)

    acc = [d for d in (nearest(p, gt_px) for p in pred_px) if d < theta]
    comp = [min(nearest(g, pred_px), theta) for g in gt_px]
    return np.array([sum(acc), len(acc), sum(comp), len(comp)])


class TestChamfer:
    @pytest.mark.parametrize(("seed", "theta"), list(itertools.product(range(6), [1.5, 2.5, THETA_PX])))
    def test_against_brute_force(self, seed: int, theta: float) -> None:
        rng = np.random.default_rng(seed)
        pred, gt = rng.random((2, 7, 9)) < rng.uniform(0.02, 0.3, size=(2, 1, 1))
        got = chamfer_sums(pred, gt, theta)
        assert got.dtype == np.float64
        np.testing.assert_allclose(got, brute_force(pred, gt, theta), rtol=1e-12, atol=1e-12)

    def test_truncation_by_hand(self) -> None:
        gt = np.zeros((12, 40), dtype=bool)
        gt[:, 5] = True
        pred = np.zeros_like(gt)
        pred[:, [7, 30]] = True
        # acc: column 30 is 25 px from the ground truth and ignored; comp: every gt pixel is 2 px from column 7.
        assert boundary_errors(chamfer_sums(pred, gt)) == (2.0, 2.0)
        pred[:, 7] = False
        pred[:, 15] = True  # exactly θ away: not nearer than θ, so ignored by acc; comp clips at θ
        assert boundary_errors(chamfer_sums(pred, gt)) == (THETA_PX, THETA_PX)

    def test_empty_maps(self) -> None:
        gt = np.zeros((5, 6), dtype=bool)
        gt[2, 3] = True
        assert chamfer_sums(np.zeros_like(gt), gt).tolist() == [0.0, 0.0, THETA_PX, 1.0]
        acc, comp = boundary_errors(chamfer_sums(gt, np.zeros_like(gt)))
        assert math.isnan(acc) and math.isnan(comp)
        with pytest.raises(ShapeError, match="two"):
            chamfer_sums(gt, gt[:4])


class TestEdges:
    def test_step_edge_columns(self) -> None:
        # Canny's gradient ties on the two columns beside a sharp step: both are edges, in every row but the
        # border ones; a step centred on one column gives that column alone.
        for column in (C, C + 3):
            cols = np.nonzero(depth_edges(step(column)))
            assert set(cols[1]) == {column - 1, column} and set(cols[0]) == set(range(1, H - 1))
            assert set(np.nonzero(depth_edges(step(column, mid=True)))[1]) == {column}

    def test_flat_and_scale_invariant(self) -> None:
        assert not depth_edges(np.full((H, W), 7.0)).any()
        np.testing.assert_array_equal(depth_edges(step(mid=True) * 3.7), depth_edges(step(mid=True)))

    def test_bad_input(self) -> None:
        with pytest.raises(ShapeError, match="positive, finite"):
            depth_edges(np.zeros((4, 4)))
        with pytest.raises(ShapeError, match=r"\(H, W\)"):
            depth_edges(np.ones((1, 4, 4)))


class TestBoundaryErrors:
    def test_perfect(self) -> None:
        for gt in (step(), step(mid=True)):
            assert depth_boundary_errors(gt, gt, dense()) == (0.0, 0.0)

    @pytest.mark.parametrize("shift", [3, -3])
    def test_shift_by_three(self, shift: int) -> None:
        # One edge column each, 3 px apart: every edge pixel is exactly 3 px from the other map's.
        gt, pred = step(mid=True), step(C + shift, mid=True)
        assert depth_boundary_errors(pred, gt, dense()) == (3.0, 3.0)
        # Sharp steps: edge columns {C-1, C} and {C+2, C+3} (test_step_edge_columns): distances 2 and 3.
        assert depth_boundary_errors(step(C + shift), step(), dense()) == (2.5, 2.5)

    def test_prediction_without_edges(self) -> None:
        assert depth_boundary_errors(np.full((H, W), 9.0), step(), dense()) == (THETA_PX, THETA_PX)
        assert depth_boundary_errors(np.full((H, W), 9.0), step(), dense(), theta_px=4.0) == (4.0, 4.0)

    def test_undefined_for_sparse_or_edgeless_ground_truth(self) -> None:
        lidar = np.random.default_rng(0).random((H, W)) < 0.04
        assert all(math.isnan(v) for v in depth_boundary_errors(step(), step(), lidar))
        assert all(math.isnan(v) for v in depth_boundary_errors(step(), np.full((H, W), 20.0), dense()))

    def test_undefined_where_the_holes_are_scattered(self) -> None:
        # LiDAR lines at a small network resolution: 2 rows of 3 valid, most valid pixels beside a hole.
        lines = np.zeros((H, W), bool)
        lines[np.arange(H) % 3 != 0] = True
        assert lines.mean() > 0.5
        assert all(math.isnan(v) for v in depth_boundary_errors(step(), step(), lines))
        sky = dense()
        sky[: H // 4] = False  # one solid invalid region: still defined
        assert all(math.isfinite(v) for v in depth_boundary_errors(step(), step(), sky))

    @pytest.mark.parametrize("stored", [0.0, float("nan"), 1e6, 80.0])
    def test_invalid_pixels_are_far(self, stored: float) -> None:
        # Sky over the top rows, stored as anything: it is max_depth_m (80 m) for the edges, whatever it holds.
        gt, valid = step(mid=True), dense()
        gt[:8], valid[:8] = stored, False
        sky = step(mid=True)
        sky[:8] = 80.0
        pred = step(C + 3, mid=True)
        pred[:8] = 500.0  # clamped to 80 m like the ground truth's sky
        assert depth_boundary_errors(pred, gt, valid) == depth_boundary_errors(pred, sky, dense())
        assert depth_boundary_errors(sky, gt, valid) == (0.0, 0.0)

    def test_options(self) -> None:
        with pytest.raises(ConfigError, match="theta_px"):
            depth_boundary_errors(step(), step(), dense(), theta_px=0.0)
        with pytest.raises(ConfigError, match="min_valid"):
            DepthEvaluator(boundary_min_valid=1.5)
        with pytest.raises(ShapeError, match="ground truth's shape"):
            depth_boundary_errors(step()[:4], step(), dense())


def as_batch(*maps: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.stack(maps)).float()[:, None]


class TestEvaluator:
    def test_records_and_mean_skip_sparse_images(self) -> None:
        gt = as_batch(step(mid=True), step(mid=True))
        valid = torch.ones_like(gt, dtype=torch.bool)
        valid[1, 0] = torch.from_numpy(np.random.default_rng(1).random((H, W)) < 0.04)
        ev = DepthEvaluator(max_depth_m=80.0)
        records = ev.update(as_batch(step(C + 3, mid=True), step(C + 3, mid=True)), gt, valid, ["dense", "lidar"])
        assert (records[0]["dbe_acc"], records[0]["dbe_comp"], records[0]["n_edge_px"]) == (3.0, 3.0, H - 2)
        assert math.isnan(records[1]["dbe_acc"]) and math.isnan(records[1]["dbe_comp"])
        assert records[1]["n_edge_px"] == 0 and records[1]["n_pixels"] > 0
        got = ev.compute()
        assert (got["dbe_acc"], got["dbe_comp"]) == (3.0, 3.0)
        assert ev.n_boundary_images == 1 and ev.n_images == 2
        assert math.isfinite(got["abs_rel"]) and list(got) == list(METRIC_NAMES)

    def test_all_sparse_gives_nan(self) -> None:
        gt = as_batch(step())
        valid = torch.from_numpy(np.random.default_rng(2).random((1, 1, H, W)) < 0.04)
        ev = DepthEvaluator()
        ev.update(gt, gt, valid)
        got = ev.compute()
        assert math.isnan(got["dbe_acc"]) and math.isnan(got["dbe_comp"]) and got["delta1"] == 1.0
        assert ev.n_boundary_images == 0

    def test_pooled_pools_edge_pixels(self) -> None:
        # Image 0: exact, 30 edge px at 0 px. Image 1: every edge pixel of both maps 3 px off. Pooled = per image
        # here (same edge counts), and the mean of the two: 1.5.
        gt = as_batch(step(mid=True), step(mid=True))
        pred = as_batch(step(mid=True), step(C - 3, mid=True))
        for averaging in ("per_image", "pooled"):
            ev = DepthEvaluator(max_depth_m=80.0, averaging=averaging)
            ev.update(pred, gt, gt > 0)
            assert (ev.compute()["dbe_acc"], ev.compute()["dbe_comp"]) == (1.5, 1.5), averaging

    def test_crop_and_resize(self) -> None:
        # A second wall in the top half that the prediction misses: it counts without a crop, not in bottom_half.
        gt = step(mid=True)
        gt[: H // 4, 40:] = 10.0
        gt, pred = as_batch(gt), as_batch(step(mid=True))
        none = DepthEvaluator(max_depth_m=80.0).update(pred, gt, gt > 0)[0]
        bottom = DepthEvaluator(max_depth_m=80.0, crop="bottom_half").update(pred, gt, gt > 0)[0]
        assert none["dbe_comp"] > 1.0 and (bottom["dbe_acc"], bottom["dbe_comp"]) == (0.0, 0.0)
        # A half-size prediction is evaluated as its bilinear resize to the ground truth's size.
        small = torch.rand(1, 1, H // 2, W // 2, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
        small = 5.0 + 20.0 * small
        full = torch.nn.functional.interpolate(small, size=(H, W), mode="bilinear", align_corners=False)
        a = DepthEvaluator(max_depth_m=80.0).update(small, gt, gt > 0)[0]
        b = DepthEvaluator(max_depth_m=80.0).update(full, gt, gt > 0)[0]
        assert (a["dbe_acc"], a["dbe_comp"]) == pytest.approx((b["dbe_acc"], b["dbe_comp"]), rel=1e-12)

    def test_median_scaling_and_global_scale(self) -> None:
        gt, pred = as_batch(step(mid=True)), as_batch(step(C + 3, mid=True))
        for scale, median_scaling in ((1.0, False), (4.0, False), (0.3, True)):
            rec = DepthEvaluator(max_depth_m=80.0, median_scaling=median_scaling).update(pred * scale, gt, gt > 0)[0]
            assert (rec["dbe_acc"], rec["dbe_comp"]) == (3.0, 3.0)

    def test_shared_count_and_functional(self) -> None:
        gt = as_batch(step(mid=True), step())
        pred = as_batch(step(C + 3, mid=True), np.full((H, W), 9.0))
        plain = DepthEvaluator(max_depth_m=80.0)
        shared = DepthEvaluator(max_depth_m=80.0)
        counted = shared.count(gt, gt > 0)
        assert counted.edge_maps is not None and len(counted.edge_maps) == 2
        for scale in (1.0, 1.3):
            plain.update(pred * scale, gt, gt > 0)
            shared.update(pred * scale, gt, gt > 0, counted=counted)
        assert shared.records == plain.records
        # An evaluator with another density threshold extracts its own edges rather than reuse these.
        strict = DepthEvaluator(max_depth_m=80.0, boundary_min_valid=1.0)
        assert strict.update(pred, gt, gt > 0, counted=counted) == plain.records[:2]
        m = depth_metrics(pred, gt, gt > 0, max_depth_m=80.0)
        assert m["dbe_acc"].tolist() == [3.0, THETA_PX] and m["dbe_comp"].tolist() == [3.0, THETA_PX]
        assert m["n_edge_px"].tolist() == [H - 2, 2 * (H - 2)]
