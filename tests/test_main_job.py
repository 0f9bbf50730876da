"""The main job through the real CLI (``python -m fcndepth``) on the tiny virtual city, and task=evaluate errors."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from PIL import Image

from fcndepth.checkpoint import load_model
from fcndepth.errors import CheckpointError, ConfigError
from fcndepth.eval.metrics import METRIC_NAMES
from fcndepth.tasks import evaluate
from tests.training_helpers import cli_env, render_tiny_data, run_cli

TINY = ["data=virtual_city_tiny", "model=fcn_flow_small", "trainer=tiny", "trainer.epochs=1", "trainer.progress=false",
        "task.progress=false", "task.num_examples=2", "device=cpu"]


@pytest.fixture(scope="module")
def tiny_data_dir(tmp_path_factory) -> Path:
    """The tiny virtual city, rendered once for this module's CLI runs."""
    return render_tiny_data(tmp_path_factory)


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


class TestEvaluateErrors:
    def test_needs_a_checkpoint(self, compose_cfg):
        with pytest.raises(ConfigError, match="task=evaluate needs a checkpoint"):
            evaluate.run(compose_cfg(["task=evaluate"]))

    def test_missing_checkpoint(self, compose_cfg, tmp_path):
        with pytest.raises(CheckpointError, match="checkpoint not found: .*nothing.pt"):
            evaluate.run(compose_cfg(["task=evaluate", f"ckpt={tmp_path / 'nothing.pt'}"]))

    def test_corrupt_checkpoint(self, compose_cfg, tmp_path):
        bad = tmp_path / "bad.pt"
        bad.write_bytes(b"\x00" * 100)
        with pytest.raises(CheckpointError, match="corrupt or unreadable checkpoint .*bad.pt"):
            evaluate.run(compose_cfg(["task=evaluate", f"ckpt={bad}"]))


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


@pytest.mark.slow
def test_ctrl_c_saves_and_resume_auto_finishes_the_run(tmp_path, tiny_data_dir):
    import signal
    import time

    run = tmp_path / "run"
    args = ["task=train", "data=virtual_city_tiny", "model=fcn_flow_small", "trainer=tiny", "trainer.epochs=200",
            "trainer.progress=false", "device=cpu", f"hydra.run.dir={run}"]
    # A shell starts background jobs with SIGINT ignored, and a child inherits that (Python then installs no
    # KeyboardInterrupt handler): restore the default so the test also runs under `cmd &` or nohup.
    proc = subprocess.Popen([sys.executable, "-m", "fcndepth", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=cli_env(tmp_path, tiny_data_dir), cwd=tmp_path,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 180
    while not (run / "history.json").is_file():  # the first epoch is done
        assert proc.poll() is None and time.monotonic() < deadline, "training did not start"
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode != 0, out[-3000:]
    assert "interrupted: saved" in out and "trainer.resume=" in out, out[-2000:]
    saved = load_checkpoint_meta(run / "checkpoints" / "last.pt")
    assert 1 <= saved["epoch"] < 200

    # Continue in the same folder, asking for one epoch more than were done: it finishes from the checkpoint.
    more = saved["epoch"] + 1
    out = run_cli([*args[:4], f"trainer.epochs={more}", *args[5:], "trainer.resume=auto"], tmp_path, tiny_data_dir)
    assert f"resumed from {run / 'checkpoints' / 'last.pt'}: epoch {saved['epoch']}" in out.stdout
    final = load_checkpoint_meta(run / "checkpoints" / "last.pt")
    assert final["epoch"] == more and final["step"] > saved["step"]


def load_checkpoint_meta(path: Path) -> dict:
    from fcndepth.checkpoint import load_checkpoint

    state = load_checkpoint(path)
    return {"epoch": state["epoch"], "step": state["step"]}
