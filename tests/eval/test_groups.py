"""Per-group means of per-image records (car and drone sequences)."""

from __future__ import annotations

import math

import pytest

from fcndepth.eval.groups import group_means


def test_means_by_group_hand_computed():
    recs = [{"name": "car/1", "n_pixels": 10, "delta1": 0.5, "rmse": 2.0},
            {"name": "drone/1", "n_pixels": 10, "delta1": 0.1, "rmse": 9.0},
            {"name": "car/2", "n_pixels": 10, "delta1": 0.9, "rmse": math.nan},
            {"name": "car/3", "n_pixels": 0, "delta1": 0.0, "rmse": 100.0},
            {"name": "other", "n_pixels": 10, "delta1": 1.0, "rmse": 1.0}]
    out = group_means(recs, lambda n: n.split("/")[0] if "/" in n else None, ["delta1", "rmse"])
    assert list(out) == ["car", "drone"]
    assert out["car"]["delta1"] == pytest.approx(0.7)
    assert out["car"]["rmse"] == pytest.approx(2.0)  # the NaN image is left out of that metric only
    assert out["drone"] == {"delta1": pytest.approx(0.1), "rmse": pytest.approx(9.0)}


def test_all_nan_metric_is_nan():
    out = group_means([{"name": "a", "n_pixels": 1, "x": math.nan}], lambda n: n, ["x"])
    assert math.isnan(out["a"]["x"])
