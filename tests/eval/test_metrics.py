"""The depth evaluator against a float64 numpy / OpenCV reference of monodepth2's evaluate_depth.py, every option."""

from __future__ import annotations

import itertools
import json
import math

import cv2
import numpy as np
import pytest
import torch
from hydra.utils import instantiate

from fcndepth.errors import ConfigError, DataError, ShapeError
from fcndepth.eval.formulas import METRIC_NAMES, PIXEL_METRIC_NAMES
from fcndepth.eval.metrics import DepthEvaluator
from fcndepth.eval.protocol import Protocol
from fcndepth.options import load, options
from tests.eval.metrics_cases import as_torch, random_case

# The fractions as evaluate_depth.py writes them (garg) and as the Eigen-crop evaluations write them.
REF_CROPS = {
    "garg": [0.40810811, 0.99189189, 0.03594771, 0.96405229],
    "eigen": [0.3324324, 0.91351351, 0.0359477, 0.96405229],
}


def ref_errors(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """monodepth2's compute_errors, plus log10 and the paper's si_log."""
    thresh = np.maximum(gt / pred, pred / gt)
    d = np.log(pred) - np.log(gt)
    return {
        "abs_rel": np.mean(np.abs(gt - pred) / gt),
        "sq_rel": np.mean(((gt - pred) ** 2) / gt),
        "rmse": np.sqrt(np.mean((gt - pred) ** 2)),
        "rmse_log": np.sqrt(np.mean((np.log(gt) - np.log(pred)) ** 2)),
        "log10": np.mean(np.abs(np.log10(gt) - np.log10(pred))),
        "si_log": np.mean(d**2) - np.mean(d) ** 2,
        "delta1": np.mean(thresh < 1.25),
        "delta2": np.mean(thresh < 1.25**2),
        "delta3": np.mean(thresh < 1.25**3),
    }


def ref_evaluate(preds, gts, valids, min_depth, max_depth, crop, median_scaling, averaging):
    """Return (metrics, per-image list, ratios) the way evaluate_depth.py's loop computes them."""
    per_image, ratios, pooled_p, pooled_g = [], [], [], []
    for pred, gt, valid in zip(preds, gts, valids):
        gt_height, gt_width = gt.shape
        if pred.shape != gt.shape:
            pred = cv2.resize(pred, (gt_width, gt_height), interpolation=cv2.INTER_LINEAR)
        mask = np.logical_and(valid, np.logical_and(gt > min_depth, gt < max_depth))
        if crop in REF_CROPS:
            a, b, c, d = REF_CROPS[crop]
            box = np.array([a * gt_height, b * gt_height, c * gt_width, d * gt_width]).astype(np.int32)
            crop_m = np.zeros(mask.shape)
            crop_m[box[0] : box[1], box[2] : box[3]] = 1
            mask = np.logical_and(mask, crop_m)
        elif crop == "bottom_half":
            mask[: gt_height // 2] = False
        p, g = pred[mask].copy(), gt[mask]
        if median_scaling:
            ratio = np.median(g) / np.median(p)
            ratios.append(ratio)
            p *= ratio
        p[p < min_depth] = min_depth
        p[p > max_depth] = max_depth
        per_image.append(ref_errors(g, p))
        pooled_p.append(p)
        pooled_g.append(g)
    if averaging == "per_image":
        out = {k: np.mean([e[k] for e in per_image]) for k in PIXEL_METRIC_NAMES}
    else:
        out = ref_errors(np.concatenate(pooled_g), np.concatenate(pooled_p))
    return out, per_image, ratios


OPTIONS = list(itertools.product(["none", "garg", "eigen", "bottom_half"], [False, True], ["per_image", "pooled"],
                                 [None, (12, 20)]))


class TestAgainstReference:
    @pytest.mark.parametrize(("crop", "median_scaling", "averaging", "pred_hw"), OPTIONS)
    def test_random(self, crop, median_scaling, averaging, pred_hw) -> None:
        pred, gt, valid = random_case(OPTIONS.index((crop, median_scaling, averaging, pred_hw)), pred_hw=pred_hw)
        # The reference sees the float32 values the torch side sees.
        tp, tg, tv = as_torch(pred, gt, valid)
        expected, per_image, ratios = ref_evaluate(tp[:, 0].double().numpy(), tg[:, 0].double().numpy(),
                                                   valid, 1e-3, 80.0, crop, median_scaling, averaging)
        ev = DepthEvaluator(1e-3, 80.0, crop, median_scaling, averaging)
        ev.update(tp[:2], tg[:2], tv[:2], ["a", "b"])
        ev.update(tp[2:], tg[2:], tv[2:], ["c"])
        got = ev.compute()
        assert list(got) == list(METRIC_NAMES)
        for k in PIXEL_METRIC_NAMES:
            assert got[k] == pytest.approx(expected[k], rel=1e-9, abs=1e-12), k
        for rec, ref in zip(ev.records, per_image):
            for k in PIXEL_METRIC_NAMES:
                assert rec[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12), (rec["name"], k)
        if median_scaling:
            assert [r["scale"] for r in ev.records] == pytest.approx(ratios, rel=1e-12)
        assert [r["name"] for r in ev.records] == ["a", "b", "c"]

    @pytest.mark.parametrize("max_depth", [40.0, 200.0])
    def test_depth_caps(self, max_depth: float) -> None:
        pred, gt, valid = random_case(99)
        gt[0, :3] = max_depth  # exactly at the cap: excluded (strict)
        tp, tg, tv = as_torch(pred, gt, valid)
        expected, _, _ = ref_evaluate(tp[:, 0].double().numpy(), tg[:, 0].double().numpy(), valid, 0.7, max_depth,
                                      "none", False, "per_image")
        got = DepthEvaluator(0.7, max_depth).update(tp, tg, tv)
        assert all(r["n_pixels"] > 0 for r in got)
        ev = DepthEvaluator(0.7, max_depth)
        ev.update(tp, tg, tv)
        for k in PIXEL_METRIC_NAMES:
            assert ev.compute()[k] == pytest.approx(expected[k], rel=1e-9)


class TestHandMade:
    def test_pooled_differs_from_per_image(self) -> None:
        # Image 0: one pixel, abs_rel 1. Image 1: three exact pixels. Per image (1 + 0) / 2; pooled 1 / 4.
        gt = torch.ones(2, 1, 1, 3)
        pred = torch.ones(2, 1, 1, 3)
        pred[0, 0, 0, 0] = 2.0
        valid = torch.ones_like(gt, dtype=torch.bool)
        valid[0, 0, 0, 1:] = False
        for averaging, expected in (("per_image", 0.5), ("pooled", 0.25)):
            ev = DepthEvaluator(averaging=averaging)
            ev.update(pred, gt, valid)
            assert ev.compute()["abs_rel"] == pytest.approx(expected)

    def test_empty_image_is_recorded_and_skipped(self) -> None:
        gt = torch.full((2, 1, 2, 2), 10.0)
        valid = torch.ones_like(gt, dtype=torch.bool)
        valid[1] = False
        ev = DepthEvaluator()
        ev.update(gt * 2, gt, valid, ["full", "empty"])
        assert ev.records[1]["n_pixels"] == 0 and math.isnan(ev.records[1]["abs_rel"])
        assert ev.compute()["abs_rel"] == pytest.approx(1.0) and ev.n_images == 1 and ev.n_pixels == 4

    def test_reset(self) -> None:
        gt = torch.full((1, 1, 2, 2), 10.0)
        ev = DepthEvaluator()
        ev.update(gt * 2, gt, gt > 0)
        ev.reset()
        ev.update(gt, gt, gt > 0)
        assert ev.compute()["abs_rel"] == 0.0 and len(ev.records) == 1


class TestApi:
    def test_protocol_and_caption(self) -> None:
        ev = DepthEvaluator(1e-3, 80.0, "garg", True, "pooled")
        p = ev.protocol()
        assert (p["min_depth_m"], p["max_depth_m"], p["crop"], p["median_scaling"], p["averaging"]) == (
            1e-3, 80.0, "garg", True, "pooled")
        assert (p["boundary_theta_px"], p["boundary_min_valid"]) == (10.0, 0.5)
        assert ev.settings == Protocol(1e-3, 80.0, "garg", True, "pooled") and p == ev.settings.to_dict()
        s = ev.settings
        assert (s.min_depth_m, s.max_depth_m, s.crop, s.median_scaling, s.averaging, s.boundary_theta_px,
                s.boundary_min_valid) == (1e-3, 80.0, "garg", True, "pooled", 10.0, 0.5)
        assert ev.describe() == ("depth 0.001-80 m, Garg crop, median scaling, pooled over pixels, "
                                 "boundary errors theta 10 px where >= 50% valid")

    def test_errors(self) -> None:
        gt = torch.full((2, 1, 4, 4), 10.0)
        valid = torch.ones_like(gt, dtype=torch.bool)
        ev = DepthEvaluator()
        with pytest.raises(ShapeError, match="expected 2 names"):
            ev.update(gt, gt, valid, ["a"])
        with pytest.raises(ShapeError, match="NaN or infinity"):
            ev.update(gt * float("nan"), gt, valid)
        with pytest.raises(ShapeError, match="bool mask"):
            ev.update(gt, gt, valid.float())
        with pytest.raises(ShapeError, match=r"metrics pred: expected shape \(2, 1, h, w\)"):
            ev.update(gt[:1], gt, valid)
        with pytest.raises(DataError, match="no ground-truth pixel counted"):
            ev.compute()
        with pytest.raises(ConfigError, match="metrics.crop: unknown 'kb'"):
            DepthEvaluator(crop="kb")
        with pytest.raises(ConfigError, match="metrics.averaging"):
            DepthEvaluator(averaging="median")


METRICS_YAMLS = options("metrics")


@pytest.mark.parametrize("name", METRICS_YAMLS)
def test_yaml_instantiates(name: str) -> None:
    ev = instantiate(load("metrics", name))
    assert isinstance(ev, DepthEvaluator)
    gt = torch.full((1, 1, 32, 32), 10.0)
    ev.update(gt, gt, gt > 0, ["x"])
    assert ev.compute()["delta1"] == 1.0


def test_presets() -> None:
    def protocol(name: str) -> dict:
        return instantiate(load("metrics", name)).protocol()

    assert protocol("default")["crop"] == "none" and protocol("default")["averaging"] == "per_image"
    assert (protocol("kitti_garg")["crop"], protocol("kitti_garg")["max_depth_m"]) == ("garg", 80.0)
    assert protocol("kitti_eigen_crop")["crop"] == "eigen" and protocol("median_scaled")["median_scaling"] is True
    near, far = protocol("paper_bottom_half_40m"), protocol("paper_bottom_half_200m")
    assert (near["max_depth_m"], far["max_depth_m"]) == (40, 200)


@pytest.mark.parametrize("name", METRICS_YAMLS)
def test_composes_in_the_real_config(name: str, compose_cfg) -> None:
    ev = instantiate(compose_cfg([f"metrics={name}"]).metrics)
    assert ev.protocol() == instantiate(load("metrics", name)).protocol()


@pytest.mark.parametrize(("crop", "median_scaling", "pred_hw"), [("none", False, None), ("garg", True, (12, 20)),
                                                                 ("bottom_half", False, (12, 20))])
def test_shared_counted_pixels_equal_a_plain_update(crop, median_scaling, pred_hw) -> None:
    pred, gt, valid = random_case(11, pred_hw=pred_hw)
    tp, tg, tv = as_torch(pred, gt, valid)
    plain = DepthEvaluator(1e-3, 80.0, crop, median_scaling)
    shared = DepthEvaluator(1e-3, 80.0, crop, median_scaling)
    counted = shared.count(tg, tv)
    assert counted.protocol == shared.settings.counting  # the key a sweep shares it under
    for scale in (1.0, 1.3):  # two "conditions" of one batch
        plain.update(tp * scale, tg, tv)
        shared.update(tp * scale, tg, tv, counted=counted)
    # JSON text compares NaN (undefined boundary errors on this scattered mask) equal to NaN.
    assert json.dumps(shared.records) == json.dumps(plain.records)
    other = DepthEvaluator(1e-3, 40.0, crop, median_scaling)
    with pytest.raises(ShapeError, match="metrics counted"):
        other.update(tp, tg, tv, counted=counted)
    with pytest.raises(ShapeError, match="metrics counted"):
        shared.update(tp[:2], tg[:2], tv[:2], counted=counted)
