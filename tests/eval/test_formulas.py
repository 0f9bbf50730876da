"""Metric names, labels and formulas (fcndepth.eval.formulas) on hand-made cases."""

from __future__ import annotations

import math

import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.eval.formulas import (
    BOUNDARY_METRIC_NAMES,
    HIGHER_IS_BETTER,
    METRIC_NAMES,
    PIXEL_METRIC_NAMES,
    depth_metrics,
    metric_label,
    metric_rows,
)
from tests.eval.metrics_cases import as_torch, random_case


class TestHandMade:
    def test_constant_ratio(self) -> None:
        gt = torch.full((1, 1, 4, 5), 10.0)
        valid = torch.ones_like(gt, dtype=torch.bool)
        m = {k: float(v) for k, v in depth_metrics(gt * 1.25, gt, valid).items()}
        assert m["abs_rel"] == pytest.approx(0.25)
        assert m["sq_rel"] == pytest.approx(2.5**2 / 10)
        assert m["rmse"] == pytest.approx(2.5)
        assert m["rmse_log"] == pytest.approx(math.log(1.25))
        assert m["log10"] == pytest.approx(math.log10(1.25))
        assert m["si_log"] == pytest.approx(0.0, abs=1e-15)
        # max(pred/gt, gt/pred) = 1.25 exactly is not < 1.25.
        assert (m["delta1"], m["delta2"], m["delta3"]) == (0.0, 1.0, 1.0)
        assert m["n_pixels"] == 20 and m["scale"] == 1.0

    def test_median_scaling_removes_a_global_scale(self) -> None:
        gt = torch.tensor([2.0, 5.0, 9.0, 30.0]).view(1, 1, 2, 2)
        m = depth_metrics(gt * 3.0, gt, torch.ones_like(gt, dtype=torch.bool), median_scaling=True)
        assert float(m["scale"]) == pytest.approx(1 / 3)
        assert float(m["abs_rel"]) == pytest.approx(0.0, abs=1e-12) and float(m["delta1"]) == 1.0

    def test_si_log_by_hand(self) -> None:
        # d = ln2, 0: mean d² − (mean d)² = ln²2 / 2 − ln²2 / 4 = ln²2 / 4.
        gt = torch.ones(1, 1, 1, 2)
        m = depth_metrics(torch.tensor([2.0, 1.0]).view(1, 1, 1, 2), gt, gt > 0)
        assert float(m["si_log"]) == pytest.approx(math.log(2) ** 2 / 4)

    def test_noncontiguous_and_low_precision_input(self) -> None:
        pred, gt, valid = as_torch(*random_case(5))
        ref = depth_metrics(pred, gt, valid, crop="garg")
        flipped = [t.transpose(-1, -2).contiguous().transpose(-1, -2) for t in (pred, gt, valid)]
        assert not flipped[0].is_contiguous()
        for k, v in depth_metrics(*flipped, crop="garg").items():
            torch.testing.assert_close(v, ref[k], equal_nan=True)
        # A bf16 prediction (autocast output) is evaluated as the float64 of its bf16 values.
        low = depth_metrics(pred.bfloat16(), gt, valid)
        torch.testing.assert_close(low["rmse"], depth_metrics(pred.bfloat16().float(), gt, valid)["rmse"])


class TestNames:
    def test_names_and_directions(self) -> None:
        assert METRIC_NAMES == ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "si_log",
                                "delta1", "delta2", "delta3", "dbe_acc", "dbe_comp")
        assert METRIC_NAMES == PIXEL_METRIC_NAMES + BOUNDARY_METRIC_NAMES
        assert [k for k in METRIC_NAMES if HIGHER_IS_BETTER[k]] == ["delta1", "delta2", "delta3"]
        assert metric_label("delta1") == "δ < 1.25 (higher is better)"
        assert metric_label("rmse").endswith("(lower is better)")
        assert metric_label("dbe_acc") == "Depth boundary error, accuracy (px) (lower is better)"
        assert metric_label("dbe_comp").endswith("(lower is better)")
        assert [r["metric"] for r in metric_rows({"m": {}})] == [metric_label(n) for n in METRIC_NAMES]
        rows = metric_rows({"fcn_flow": {"rmse": 3.0}, "median_depth": {"rmse": 9.0}}, ["rmse"])
        assert rows == [{"metric": metric_label("rmse"), "fcn_flow": 3.0, "median_depth": 9.0}]

    def test_unknown_name(self) -> None:
        with pytest.raises(ConfigError, match="unknown name"):
            metric_label("accuracy")
