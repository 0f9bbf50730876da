"""Runs side by side: rows read back from hand-written run folders (the task's table and figure:
tests/tasks/test_compare_runs.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from fcndepth.errors import DataError
from fcndepth.eval.run_comparison import run_row


def fake_run(folder: Path, delta1: float, real: float | None, steps: int, seconds: float, seqs: int,
             drones: float = 0.3) -> Path:
    (folder / ".hydra").mkdir(parents=True)
    (folder / ".hydra" / "config.yaml").write_text(
        f"data:\n  sequences: {{train: {seqs}}}\n  frames_per_sequence: 20\n  drone_fraction: {drones}\n"
        "trainer:\n  batch_size: 8\n")
    metrics = {"model": "net", "metrics": {"net": {"delta1": delta1}}}
    if drones:
        metrics["by_kind"] = {"net (car)": {"delta1": delta1 + 0.1}, "net (drone)": {"delta1": 0.05}}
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


def test_car_only_set_is_its_own_car_split(tmp_path):
    # No drone flights: the report has no by-kind table, and the whole split is the car split.
    row = run_row(fake_run(tmp_path / "c", 0.42, 0.6, steps=250, seconds=600.0, seqs=50, drones=0))
    assert row["car_delta1"] == 0.42 == row["synthetic_delta1"]


def test_run_without_real_frames_has_nan(tmp_path):
    row = run_row(fake_run(tmp_path / "b", 0.4, None, steps=10, seconds=60.0, seqs=5))
    assert math.isnan(row["real_delta1"]) and math.isnan(row["real_ground_plane_delta1"])


def test_not_a_run_folder(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(DataError, match="metrics.json"):
        run_row(tmp_path / "x")
