"""Runs side by side: rows read back from hand-written run folders, the table, the figure."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from PIL import Image

from fcndepth.errors import ConfigError, DataError
from fcndepth.eval.run_comparison import run_row
from fcndepth.tasks import compare_runs


def fake_run(folder: Path, delta1: float, real: float | None, steps: int, seconds: float, seqs: int) -> Path:
    (folder / ".hydra").mkdir(parents=True)
    (folder / ".hydra" / "config.yaml").write_text(
        f"data:\n  sequences: {{train: {seqs}}}\n  frames_per_sequence: 20\ntrainer:\n  batch_size: 8\n")
    metrics = {"model": "net", "metrics": {"net": {"delta1": delta1}},
               "by_kind": {"net (car)": {"delta1": delta1 + 0.1}, "net (drone)": {"delta1": 0.05}}}
    if real is not None:
        metrics["real"] = {"metrics": {"net": {"delta1": real, "abs_rel": 0.3, "si_log": 0.1},
                                       "ground_plane": {"delta1": 0.596}}}
    (folder / "metrics.json").write_text(json.dumps(metrics))
    (folder / "train.json").write_text(json.dumps({"steps": steps, "seconds": seconds}))
    return folder


def test_row_hand_checked(tmp_path):
    row = run_row(fake_run(tmp_path / "a", 0.4, 0.55, steps=250, seconds=600.0, seqs=50))
    assert row["run"] == "a" and row["train_frames"] == 1000 and row["images_seen"] == 2000
    assert row["train_minutes"] == pytest.approx(10.0) and row["car_delta1"] == pytest.approx(0.5)
    assert row["real_delta1"] == 0.55 and row["real_ground_plane_delta1"] == 0.596


def test_run_without_real_frames_has_nan(tmp_path):
    row = run_row(fake_run(tmp_path / "b", 0.4, None, steps=10, seconds=60.0, seqs=5))
    assert math.isnan(row["real_delta1"]) and math.isnan(row["real_ground_plane_delta1"])


def test_not_a_run_folder(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(DataError, match="metrics.json"):
        run_row(tmp_path / "x")


def test_task_writes_table_and_figure(compose_cfg, tmp_path):
    a = fake_run(tmp_path / "a", 0.4, 0.55, steps=250, seconds=600.0, seqs=50)
    b = fake_run(tmp_path / "b", 0.5, 0.62, steps=1000, seconds=2400.0, seqs=225)
    out = tmp_path / "out"
    result = compare_runs.run(compose_cfg(["task=compare_runs", f"runs=[{a},{b}]", "labels=[small,big]",
                                           f"paths.output_dir={out}"]))
    assert [r["run"] for r in result["rows"]] == ["small", "big"]
    assert "| big | net | 4500 | 8000 |" in (out / "compare_runs.md").read_text()
    with Image.open(out / "compare_runs.png") as im:
        assert im.format == "PNG" and im.width > 500


def test_task_needs_runs_and_matching_labels(compose_cfg, tmp_path):
    with pytest.raises(ConfigError, match="needs run folders"):
        compare_runs.run(compose_cfg(["task=compare_runs"]))
    a = fake_run(tmp_path / "a", 0.4, 0.55, steps=250, seconds=600.0, seqs=50)
    with pytest.raises(ConfigError, match="expected 1 names"):
        compare_runs.run(compose_cfg(["task=compare_runs", f"runs=[{a}]", "labels=[x,y]"]))
