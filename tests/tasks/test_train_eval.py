"""``task=train_eval``, the main job: through the real CLI (``python -m fcndepth``) on the tiny virtual city (the
fixture ``tiny_data_dir`` of tests/tasks/conftest.py), and a baseline fitted instead of trained."""

from __future__ import annotations

import csv
import json
import math

import pytest
import torch
from PIL import Image

from fcndepth.checkpoint import load_model
from fcndepth.eval.formulas import METRIC_NAMES
from tests.training_helpers import run_cli

TINY = ["data=virtual_city_tiny", "model=fcn_flow_small", "trainer=tiny", "trainer.epochs=1", "trainer.progress=false",
        "task.progress=false", "task.num_examples=2", "device=cpu"]


@pytest.mark.slow
def test_main_job_writes_every_output_and_evaluate_reproduces_it(tmp_path, tiny_data_dir):
    run = tmp_path / "run"
    run_cli([*TINY, f"hydra.run.dir={run}"], tmp_path, tiny_data_dir)
    for name in ("metrics.json", "records.csv", "report.md", "results.md", "results.tex", "history.json",
                 "train.json", "checkpoints/last.pt", "checkpoints/best.pt", ".hydra/config.yaml"):
        assert (run / name).is_file(), name
    for png in ("figures/qualitative.png", "figures/training_curves.png"):
        with Image.open(run / png) as im:
            assert im.format == "PNG" and im.width > 200 and im.height > 100

    metrics = json.loads((run / "metrics.json").read_text())
    columns = ["fcn_flow_small", "median_depth", "ground_plane", "street_canyon"]
    assert metrics["columns"] == columns and sorted(metrics["metrics"]) == sorted(columns)
    for col in columns:
        assert all(math.isfinite(metrics["metrics"][col][m]) for m in METRIC_NAMES)
    assert metrics["protocol"]["crop"] == "none" and metrics["split"] == "test"

    rows = list(csv.DictReader((run / "records.csv").open()))
    n_test = metrics["facts"]["n_images"]
    assert [r["model"] for r in rows] == [c for c in columns for _ in range(n_test)]
    per_image = sum(float(r["delta1"]) for r in rows if r["model"] == "fcn_flow_small") / n_test
    assert per_image == pytest.approx(metrics["metrics"]["fcn_flow_small"]["delta1"], rel=1e-9)

    report = (run / "report.md").read_text()
    assert "| δ < 1.25 (higher is better) |" in report and "(lower is better)" in report
    assert "median_depth" in report and "ground_plane" in report and "figures/qualitative.png" in report
    assert "protocol: depth 0.001-200 m, no crop" in report

    model, meta = load_model(run / "checkpoints" / "best.pt", "cpu")
    assert meta["model_name"] == "fcn_flow_small" and meta["height"] == 64 and meta["width"] == 192
    # Hydra's runtime choices, recorded by the entry point (the CLI ran it).
    assert meta["choices"]["model"] == "fcn_flow_small" and meta["choices"]["task"] == "train_eval"
    assert meta["flow"]["_target_"] == "fcndepth.flow.dis.DISFlow"
    assert meta["single_frames"] is True  # the default (and tiny) trainer shows 30 % of pairs without motion
    assert isinstance(model, torch.nn.Module)

    # task=evaluate on the same checkpoint gives the same numbers.
    again = tmp_path / "again"
    run_cli([*TINY, "task=evaluate", f"ckpt={run / 'checkpoints' / 'best.pt'}", f"hydra.run.dir={again}"], tmp_path,
         tiny_data_dir)
    second = json.loads((again / "metrics.json").read_text())
    for col in columns:
        assert second["metrics"][col] == pytest.approx(metrics["metrics"][col], rel=1e-6), col


@pytest.mark.slow
def test_a_baseline_is_fitted_not_trained_and_evaluates_like_a_model(compose_cfg, tiny_data_dir):
    from fcndepth.tasks import train_eval

    cfg = compose_cfg(["data=virtual_city_tiny", "model=median_depth", "task.progress=false", "device=cpu",
                       f"paths.data_dir={tiny_data_dir}"])
    result = train_eval.run(cfg)
    assert result["training"]["steps"] == 0
    model, meta = load_model(result["checkpoint"], "cpu")
    assert meta["model_name"] == "median_depth" and model.fitted
    # Its own column and the two road references; no second median_depth column.
    assert result["columns"] == ["median_depth", "ground_plane", "street_canyon"]
    assert math.isfinite(result["metrics"]["median_depth"]["delta1"])
