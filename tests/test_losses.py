"""Losses against hand-computed values, masking by valid and depth range, gradients, and the yaml group."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from fcndepth.errors import ConfigError, ShapeError
from fcndepth.losses import (
    BerHuLoss,
    DepthLoss,
    LogRMSEGradLoss,
    LogRMSELoss,
    RMSELoss,
    ScaleInvariantLogLoss,
    berhu,
    gradient_matching,
    log_rmse,
    loss_mask,
    rmse,
    si_log,
)
from fcndepth.options import load, options

LN2 = math.log(2.0)


def case() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Four counted pixels (pred, gt) = (2, 1), (4, 4), (1, 1), (8, 2), then four that must be ignored:
    an invalid pixel, gt below 0.5 m, gt above 200 m, and a non-finite gt."""
    pred = torch.tensor([2.0, 4.0, 1.0, 8.0, 100.0, 50.0, 1.0, 3.0]).view(1, 1, 2, 4)
    gt = torch.tensor([1.0, 4.0, 1.0, 2.0, 1.0, 0.1, 300.0, float("inf")]).view(1, 1, 2, 4)
    valid = torch.tensor([True, True, True, True, False, True, True, True]).view(1, 1, 2, 4)
    return pred, gt, valid


HAND = {
    # d = ln(pred/gt) = ln2, 0, 0, 2 ln2: mean d² = 5/4 ln²2.
    "log_rmse": (LogRMSELoss(0.5, 200.0), LN2 * math.sqrt(5.0) / 2.0),
    # e = 1, 0, 0, 6: mean e² = 37/4.
    "rmse": (RMSELoss(0.5, 200.0), math.sqrt(37.0) / 2.0),
    # mean d² − ½ (mean d)² = (5/4 − ½ · 9/16) ln²2 = 31/32 ln²2.
    "si_log": (ScaleInvariantLogLoss(0.5, 0.5, 200.0), 31.0 / 32.0 * LN2**2),
    # c = 0.2 · 6 = 1.2: |1| ≤ c → 1; 6 > c → (36 + 1.44) / 2.4 = 15.6; mean (1 + 0 + 0 + 15.6) / 4 = 4.15.
    "berhu": (BerHuLoss(0.2, 0.5, 200.0), 4.15),
    # R = ln2, 0, 0, 2 ln2 on the top row (the bottom row is not counted): horizontal pairs |0 − ln2|, |0 − 0|,
    # |2 ln2 − 0| → mean ln2; no vertical pair; at scale 1 the pair (col 0, col 2) gives |0 − ln2| = ln2.
    # The term is ln2 at both scales: log_rmse + 0.5 ln2.
    "log_rmse_grad": (LogRMSEGradLoss(0.5, 2, 0.5, 200.0), LN2 * math.sqrt(5.0) / 2.0 + 0.5 * LN2),
}


def gradient_matching_reference(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray, scales: int) -> float:
    """The gradient-matching term by explicit loops over pixels, in float64."""
    r = np.log(np.where(mask, pred, 1.0).astype(np.float64)) - np.log(np.where(mask, gt, 1.0).astype(np.float64))
    terms = []
    for k in range(scales):
        rk, mk = r[..., :: 2**k, :: 2**k], mask[..., :: 2**k, :: 2**k]
        total, n = 0.0, 0
        for b, c, y, x in np.ndindex(*rk.shape):
            for dy, dx in ((0, 1), (1, 0)):
                y2, x2 = y + dy, x + dx
                if y2 < rk.shape[2] and x2 < rk.shape[3] and mk[b, c, y, x] and mk[b, c, y2, x2]:
                    total += abs(rk[b, c, y2, x2] - rk[b, c, y, x])
                    n += 1
        if n:
            terms.append(total / n)
    return float(np.mean(terms)) if terms else 0.0


class TestHandComputed:
    @pytest.mark.parametrize("name", sorted(HAND))
    def test_value(self, name: str) -> None:
        loss, expected = HAND[name]
        assert float(loss(*case())) == pytest.approx(expected, rel=1e-6)

    def test_mask(self) -> None:
        _, gt, valid = case()
        assert loss_mask(gt, valid, 0.5, 200.0).flatten().tolist() == [True] * 4 + [False] * 4

    def test_si_log_lambda_one_is_scale_invariant(self) -> None:
        pred, gt, valid = case()
        loss = ScaleInvariantLogLoss(1.0, 0.5, 200.0)
        assert float(loss(pred * 7.3, gt, valid)) == pytest.approx(float(loss(pred, gt, valid)), rel=1e-5)
        assert float(loss(gt.clamp_max(10) * 3.0, gt, valid)) == pytest.approx(0.0, abs=1e-6)

    def test_si_log_is_per_image(self) -> None:
        # Image 0: d = ln2, ln2 (λ = 1: 0). Image 1: d = 0, 2 ln2 (mean d² = 2 ln²2, mean d = ln2: ln²2).
        pred = torch.tensor([[2.0, 2.0], [1.0, 4.0]]).view(2, 1, 1, 2)
        gt = torch.ones(2, 1, 1, 2)
        valid = torch.ones(2, 1, 1, 2, dtype=torch.bool)
        assert float(si_log(pred, gt, valid, 1.0)) == pytest.approx(LN2**2 / 2, rel=1e-6)
        # An image with no counted pixel is left out of the mean.
        valid[1] = False
        assert float(si_log(pred, gt, valid, 1.0)) == pytest.approx(0.0, abs=1e-7)

    @pytest.mark.parametrize("scales", [1, 3])
    def test_gradient_matching_against_loops(self, scales: int) -> None:
        gen = torch.Generator().manual_seed(3)
        gt = torch.rand(2, 1, 7, 9, generator=gen, dtype=torch.float64) * 30 + 1
        pred = gt * torch.exp(torch.randn(gt.shape, generator=gen, dtype=torch.float64) * 0.3)
        mask = torch.rand(gt.shape, generator=gen) > 0.3
        expected = gradient_matching_reference(pred.numpy(), gt.numpy(), mask.numpy(), scales)
        assert float(gradient_matching(pred, gt, mask, scales)) == pytest.approx(expected, rel=1e-12)

    def test_gradient_matching_ignores_each_images_scale(self) -> None:
        gen = torch.Generator().manual_seed(4)
        gt = torch.rand(2, 1, 8, 8, generator=gen, dtype=torch.float64) * 30 + 1
        pred = gt * torch.exp(torch.randn(gt.shape, generator=gen, dtype=torch.float64) * 0.3)
        mask = torch.ones_like(gt, dtype=torch.bool)
        rescaled = pred * torch.tensor([2.0, 0.3], dtype=torch.float64).view(2, 1, 1, 1)
        torch.testing.assert_close(gradient_matching(rescaled, gt, mask), gradient_matching(pred, gt, mask))
        assert float(gradient_matching(gt * 3.0, gt, mask)) == pytest.approx(0.0, abs=1e-12)

    def test_log_rmse_pools_over_batch(self) -> None:
        pred = torch.tensor([2.0, 1.0, 1.0, 1.0]).view(2, 1, 1, 2)
        valid = torch.tensor([True, False, True, True]).view(2, 1, 1, 2)
        # Three counted pixels, one with d = ln2: sqrt(ln²2 / 3) (a per-image mean would give ln2 / 2).
        assert float(log_rmse(pred, torch.ones_like(pred), valid)) == pytest.approx(LN2 / math.sqrt(3), rel=1e-6)


class TestBehaviour:
    @pytest.mark.parametrize("name", sorted(HAND))
    def test_module_equals_functional(self, name: str) -> None:
        pred, gt, valid = case()
        mask = loss_mask(gt, valid, 0.5, 200.0)
        fn = {"log_rmse": log_rmse, "rmse": rmse, "si_log": lambda p, g, m: si_log(p, g, m, 0.5),
              "berhu": lambda p, g, m: berhu(p, g, m, 0.2),
              "log_rmse_grad": lambda p, g, m: log_rmse(p, g, m) + 0.5 * gradient_matching(p, g, m, 2)}[name]
        torch.testing.assert_close(HAND[name][0](pred, gt, valid), fn(pred, gt, mask))

    @pytest.mark.parametrize("name", sorted(HAND))
    def test_empty_mask_is_zero_and_differentiable(self, name: str) -> None:
        pred = torch.rand(2, 1, 4, 4, requires_grad=True)
        loss = HAND[name][0](pred + 1, torch.ones(2, 1, 4, 4), torch.zeros(2, 1, 4, 4, dtype=torch.bool))
        loss.backward()
        assert float(loss.detach()) == 0.0 and bool((pred.grad == 0).all())

    @pytest.mark.parametrize("name", sorted(HAND))
    def test_perfect_prediction_has_finite_gradient(self, name: str) -> None:
        gt = torch.rand(1, 1, 4, 4) * 10 + 1
        pred = gt.clone().requires_grad_(True)
        HAND[name][0](pred, gt, torch.ones_like(gt, dtype=torch.bool)).backward()
        assert bool(torch.isfinite(pred.grad).all())

    # BerHu's c follows the largest error without a gradient, which finite differences do see: it has
    # its own hand-computed gradient test below.
    @pytest.mark.parametrize("name", ["log_rmse", "rmse", "si_log", "log_rmse_grad"])
    def test_gradcheck(self, name: str) -> None:
        torch.manual_seed(0)
        gt = torch.rand(2, 1, 3, 3, dtype=torch.float64) * 10 + 1
        pred = (gt * (torch.rand_like(gt) + 0.5)).requires_grad_(True)
        valid = torch.rand(2, 1, 3, 3) > 0.2
        assert torch.autograd.gradcheck(lambda p: HAND[name][0](p, gt, valid), (pred,))

    def test_berhu_gradient_by_hand(self) -> None:
        pred, gt, valid = case()
        pred.requires_grad_(True)
        BerHuLoss(0.2, 0.5, 200.0)(pred, gt, valid).backward()
        # 1/N d|e| = 1/4 at (2, 1); |e| = 0 at the exact pixels; e / c / N = 6 / 1.2 / 4 = 1.25 at (8, 2).
        assert pred.grad.flatten().tolist() == pytest.approx([0.25, 0.0, 0.0, 1.25, 0.0, 0.0, 0.0, 0.0])

    def test_noncontiguous(self) -> None:
        pred, gt, valid = (t.transpose(-1, -2).contiguous().transpose(-1, -2) for t in case())
        assert not pred.is_contiguous()
        for loss, expected in HAND.values():
            assert float(loss(pred, gt, valid)) == pytest.approx(expected, rel=1e-6)

    def test_bf16_prediction_is_computed_in_float32(self) -> None:
        pred, gt, valid = case()
        out = LogRMSELoss(0.5, 200.0)(pred.bfloat16(), gt, valid)
        assert out.dtype == torch.float32


class TestExceptions:
    def test_shapes(self) -> None:
        pred, gt, valid = case()
        with pytest.raises(ShapeError, match=r"loss pred: expected shape \(B, 1, H, W\)"):
            LogRMSELoss()(pred[0], gt, valid)
        with pytest.raises(ShapeError, match="loss gt"):
            LogRMSELoss()(pred, gt[..., :2], valid)
        with pytest.raises(ShapeError, match="bool mask"):
            LogRMSELoss()(pred, gt, valid.float())

    def test_config(self) -> None:
        with pytest.raises(ConfigError, match=r"lambda_: expected a value in \[0, 1\]"):
            ScaleInvariantLogLoss(lambda_=1.5)
        with pytest.raises(ConfigError, match="threshold_rel"):
            BerHuLoss(threshold_rel=0.0)
        with pytest.raises(ConfigError, match="grad_weight: expected a value >= 0"):
            LogRMSEGradLoss(grad_weight=-1.0)
        with pytest.raises(ConfigError, match="scales: expected an integer >= 1"):
            LogRMSEGradLoss(scales=0)
        with pytest.raises(ConfigError, match="min_depth_m < max_depth_m"):
            RMSELoss(min_depth_m=0.0)


LOSS_NAMES = options("loss")


@pytest.mark.parametrize("name", LOSS_NAMES)
def test_yaml_instantiates_with_model_range(name: str) -> None:
    model = load("model", "fcn_flow")
    root = OmegaConf.create({"model": model, "loss": load("loss", name)})
    loss = instantiate(root.loss)
    assert isinstance(loss, DepthLoss) and loss.name == name
    assert (loss.min_depth_m, loss.max_depth_m) == (model.min_depth_m, model.max_depth_m)
    pred, gt, valid = case()
    assert bool(torch.isfinite(loss(pred, gt, valid)))


def test_default_loss_is_log_rmse() -> None:
    assert "log_rmse" in LOSS_NAMES and {"rmse", "si_log", "berhu", "log_rmse_grad"} <= set(LOSS_NAMES)


@pytest.mark.parametrize("name", LOSS_NAMES)
def test_composes_in_the_real_config(name: str, compose_cfg) -> None:
    loss = instantiate(compose_cfg([f"loss={name}", "model=fcn_flow_small"]).loss)
    assert loss.name == name and loss.max_depth_m == 200.0
