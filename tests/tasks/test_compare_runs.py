"""``task=compare_runs``: the table and the figure of hand-written run folders, and the task's config errors."""

from __future__ import annotations

import pytest
from PIL import Image

from fcndepth.errors import ConfigError
from fcndepth.tasks import compare_runs
from tests.eval.test_run_comparison import fake_run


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


def _with_checkpoint(folder):
    from tests.predict_helpers import ZERO_FLOW, small_checkpoint

    (folder / "checkpoints").mkdir()
    small_checkpoint(folder / "checkpoints", ZERO_FLOW).rename(folder / "checkpoints" / "best.pt")
    return folder


def test_latency_table_and_figure(compose_cfg, tmp_path):
    a = _with_checkpoint(fake_run(tmp_path / "a", 0.4, 0.55, steps=250, seconds=600.0, seqs=50))
    b = _with_checkpoint(fake_run(tmp_path / "b", 0.5, 0.62, steps=1000, seconds=2400.0, seqs=225))
    out = tmp_path / "out"
    result = compare_runs.run(compose_cfg([
        "task=compare_runs", f"runs=[{a},{b}]", f"paths.output_dir={out}", "task.latency.enabled=true",
        "task.latency.runs=3", "task.latency.warmup=1", "task.latency.threads=1",
        "task.latency.backends=[eager_fp32,channels_last_fp32]"]))
    for row in result["rows"]:
        # The checkpoint's own resolution (tests/training_helpers.py: 32x64), and fps read off the median.
        assert row["resolution"] == "32×64" and row["latency_backend"] in ("eager_fp32", "channels_last_fp32")
        assert row["latency_ms"] > 0 and row["fps"] == pytest.approx(1000.0 / row["latency_ms"])
    table = (out / "compare_runs.md").read_text()
    assert "latency_ms" in table and "median of 3 calls" in table
    with Image.open(out / "latency_accuracy.png") as im:
        assert im.format == "PNG" and im.width > 500


def test_latency_needs_each_runs_checkpoint(compose_cfg, tmp_path):
    from fcndepth.errors import DataError

    a = fake_run(tmp_path / "a", 0.4, 0.55, steps=250, seconds=600.0, seqs=50)
    with pytest.raises(DataError, match="no checkpoints/best.pt"):
        compare_runs.run(compose_cfg(["task=compare_runs", f"runs=[{a}]", "task.latency.enabled=true",
                                      f"paths.output_dir={tmp_path / 'out'}"]))
    assert not (tmp_path / "out" / "compare_runs.md").exists()


def test_best_latency_picks_the_fastest_backend_and_names_the_skipped(monkeypatch):
    import time

    import torch

    from fcndepth.errors import ConfigError
    from fcndepth.speed import bench
    from fcndepth.speed.backends import Runner, Skipped

    def fake(name, model, example, threads):
        if name == "missing":
            return Skipped("not here")
        pause = {"slow": 0.02, "fast": 0.002}[name]
        return Runner(name, "fp32", lambda x: time.sleep(pause) or x, lambda x: x)

    monkeypatch.setattr(bench, "prepare_backend", fake)
    model = torch.nn.Conv2d(3, 1, 1)
    model.in_channels = 3
    timed = bench.best_latency(model, 16, 16, ["slow", "missing", "fast"], runs=3, warmup=0, threads=1)
    assert timed["backend"] == "fast" and 2.0 <= timed["latency_ms"] < 20.0
    assert timed["skipped"] == {"missing": "not here"}
    with pytest.raises(ConfigError, match="none of the backends"):
        bench.best_latency(model, 16, 16, ["missing"], runs=1, warmup=0, threads=1)
