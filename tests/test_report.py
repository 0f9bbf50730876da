"""report.md, the results table files and the report figures."""

from __future__ import annotations

import csv
import json

import pytest
import torch
from PIL import Image

from fcndepth.errors import DataError
from fcndepth.eval.figures import qualitative_grid, training_curves
from fcndepth.eval.formulas import METRIC_NAMES
from fcndepth.eval.report import write_report

RESULTS = {
    "fcn_flow": {m: 0.1 * (i + 1) for i, m in enumerate(METRIC_NAMES)},
    "median_depth": {m: 0.01 * (i + 1) for i, m in enumerate(METRIC_NAMES)},
}
FACTS = {"checkpoint": "/x/best.pt", "data": "virtual city abc", "split": "test", "n_images": 7, "flow": "dis(...)"}


def test_report_table_is_laid_out_like_the_paper(tmp_path):
    path = write_report(tmp_path, "fcn_flow on virtual city", RESULTS, "depth 0.001-200 m, no crop", FACTS,
                        references=["median_depth"], training={"epochs": 3, "history": "hidden"})
    text = path.read_text()
    assert text.startswith("# fcn_flow on virtual city\n")
    assert "| metric | fcn_flow | median_depth |" in text
    assert "| δ < 1.25 (higher is better) | 0.7000 | 0.0700 |" in text
    assert "| Mean \\|log10\\| error (lower is better) | 0.5000 | 0.0500 |" in text  # the pipe is escaped
    assert "virtual city abc, split test, 7 images. protocol: depth 0.001-200 m, no crop" in text
    assert "median_depth = the training set's median depth everywhere" in text
    assert "- **epochs**: 3" in text and "hidden" not in text
    rows = list(csv.DictReader((tmp_path / "results.csv").open()))
    assert [r["metric"].split(" (")[0] for r in rows][6:9] == ["δ < 1.25", "δ < 1.25²", "δ < 1.25³"]
    assert float(rows[0]["fcn_flow"]) == pytest.approx(0.1)
    table = json.loads((tmp_path / "results.json").read_text())
    assert table["columns"] == ["metric", "fcn_flow", "median_depth"] and "protocol" in table["caption"]


def test_report_links_figures_relative_to_the_run_folder(tmp_path):
    fig = tmp_path / "figures" / "a.png"
    path = write_report(tmp_path, "t", RESULTS, "p", FACTS, figures={"Qualitative": fig})
    assert "![Qualitative](figures/a.png)" in path.read_text()


def _example(name, h=32, w=64, pred_hw=None):
    depth = torch.linspace(2, 80, h * w).view(h, w)
    valid = torch.ones(h, w, dtype=torch.bool)
    valid[0] = False
    pred = torch.full(pred_hw or (h, w), 10.0)
    return {"name": name, "image": torch.rand(3, h, w), "pred": pred, "depth": depth, "valid": valid}


def test_qualitative_grid_png(tmp_path):
    path = qualitative_grid([_example("a"), _example("b", pred_hw=(16, 32))], tmp_path / "q.png", 200.0,
                            title="fcn")
    with Image.open(path) as im:
        assert im.format == "PNG" and im.height > 150 and im.width > 600


def test_qualitative_grid_needs_frames(tmp_path):
    with pytest.raises(DataError, match="no example frames"):
        qualitative_grid([], tmp_path / "q.png", 200.0)


def test_training_curves_png(tmp_path):
    history = {"steps": [{"step": i, "loss": 1.0 / i, "lr": 1e-3} for i in range(1, 11)],
               "epochs": [{"epoch": 1, "step": 5, "train_loss": 0.5, "val_loss": 0.6, "val_delta1": 0.3},
                          {"epoch": 2, "step": 10, "train_loss": 0.2, "val_loss": 0.4, "val_delta1": 0.5}]}
    with Image.open(training_curves(history, tmp_path / "c.png")) as im:
        assert im.format == "PNG" and im.width > 600
    with pytest.raises(DataError, match="holds no training step"):
        training_curves({"steps": []}, tmp_path / "d.png")
