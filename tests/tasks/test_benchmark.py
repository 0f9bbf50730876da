"""``task=benchmark`` end to end on a tiny case: it runs, writes its files, and its numbers agree."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
from omegaconf import DictConfig

from fcndepth.errors import ConfigError


def _tiny(compose_cfg: Callable[..., DictConfig], *extra: str) -> DictConfig:
    return compose_cfg([
        "task=benchmark", "task.variants=[fcn_flow_small]", "task.resolutions=[[32,64]]",
        "task.backends=[eager_fp32,bf16_channels_last,onnxruntime_fp32,torchscript_frozen]",
        "task.runs=3", "task.warmup=1", "task.threads=1", "task.peaks.size=128", "task.peaks.repeats=2",
        "task.pipeline.steps=3", "task.pipeline.warmup=1", *extra,
    ])


@pytest.mark.slow
def test_benchmark_runs_and_is_consistent(compose_cfg: Callable[..., DictConfig]) -> None:
    from fcndepth.tasks.benchmark import run

    cfg = _tiny(compose_cfg)
    result = run(cfg)
    out = Path(cfg.paths.output_dir)
    for name in ("benchmark.md", "benchmark.csv", "benchmark.json", "benchmark.png", "pipeline.csv", "report.md"):
        assert (out / name).is_file(), name
    assert (out / "benchmark.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(out / "benchmark.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    expected = ["eager_fp32", "bf16_channels_last", "onnxruntime_fp32", "torchscript_frozen"]
    assert [r["backend"] for r in rows] == expected
    peaks = result["peaks"]
    for row in rows:
        if row["status"] != "ok":
            assert row["status"].startswith("skipped: ") and row["latency_ms"] == ""
            continue
        latency, fps, gflop = float(row["latency_ms"]), float(row["fps"]), float(row["GFLOP"])
        assert fps * latency == pytest.approx(1000.0, rel=1e-9)
        assert float(row["GFLOP_per_s"]) == pytest.approx(gflop / (latency / 1000.0), rel=1e-9)
        assert float(row["pct_fp32_peak"]) == pytest.approx(100 * float(row["GFLOP_per_s"]) / peaks["fp32"])
        assert row["delta1"] == "no checkpoint"
        tol = 1e-4 if row["precision"] == "fp32" else 2e-2
        assert float(row["drift_max_rel"]) < tol
    assert rows[0]["drift_max_rel"] in ("0.0", "0")
    # FLOPs of fcn_flow_small at 32×64, hand-computed from conf/model/fcn_flow_small.yaml's layer list
    # (widths 16-32-64-64-128, decoder 64-32; encoder strides 2,2,2,1,2; transposed convs k4 s2, k4 s2, k8 s4):
    macs = (16 * 32 * 16 * 5 * 9 + 8 * 16 * 32 * 16 * 9 + 4 * 8 * 64 * 32 * 9 + 4 * 8 * 64 * 64 * 9
            + 2 * 4 * 128 * 64 * 9 + 2 * 4 * 128 * 64 * 16 + 4 * 8 * 64 * 32 * 16 + 8 * 16 * 32 * 1 * 64)
    assert float(rows[0]["GFLOP"]) == pytest.approx(2 * macs / 1e9, rel=1e-12)
    pipe = json.loads((out / "pipeline.json").read_text())["rows"]
    assert len(pipe) == 1 and pipe[0]["Hz"] * pipe[0]["total_ms"] == pytest.approx(1000.0)
    assert pipe[0]["backend"] in [r["backend"] for r in rows if r["status"] == "ok"]


def test_unknown_backend_and_variant(compose_cfg: Callable[..., DictConfig]) -> None:
    from fcndepth.tasks.benchmark import run

    with pytest.raises(ConfigError, match="unknown \\['tensorrt'\\]"):
        run(_tiny(compose_cfg, "task.backends=[eager_fp32,tensorrt]"))
    with pytest.raises(ConfigError, match="unknown model 'resnet'"):
        run(_tiny(compose_cfg, "task.variants=[resnet]"))


def test_baselines_left_out(compose_cfg: Callable[..., DictConfig]) -> None:
    from fcndepth.tasks.benchmark import _variants

    notes: list[str] = []
    variants = _variants(_tiny(compose_cfg, "task.variants=[fcn_flow_small,median_depth]"), notes)
    assert [v.name for v in variants] == ["fcn_flow_small"]
    assert any("median_depth" in n for n in notes)


@pytest.mark.slow
def test_benchmark_with_checkpoint_reports_delta(compose_cfg: Callable[..., DictConfig], tmp_path: Path) -> None:
    from fcndepth.tasks.benchmark import run
    from tests.tasks.test_export import META, _checkpoint

    # A checkpoint at the tiny virtual city's resolution (64×192): δ<1.25 per backend on its test split.
    ckpt = _checkpoint(tmp_path / "ckpt.pt")
    state = torch.load(ckpt, weights_only=True)
    state["meta"] = {**META, "height": 64, "width": 192, "model_name": "tiny_skip"}
    torch.save(state, ckpt)
    cfg = _tiny(compose_cfg, "data=virtual_city_tiny", f"ckpt={ckpt}", "task.variants=[fcn_flow_small]",
                "task.resolutions=[[64,192]]", "task.backends=[eager_fp32,bf16_channels_last]",
                "task.pipeline.enabled=false", "task.accuracy.max_images=2")
    rows = run(cfg)["rows"]
    by_variant = {(r["variant"], r["backend"]): r for r in rows}
    assert by_variant[("fcn_flow_small", "eager_fp32")]["delta1"] == "no checkpoint"
    eager = by_variant[("tiny_skip", "eager_fp32")]
    assert 0.0 <= eager["delta1"] <= 1.0 and eager["delta1_change"] == 0.0
    assert eager["weights"].startswith("checkpoint")
    bf16 = by_variant[("tiny_skip", "bf16_channels_last")]
    if bf16["status"] == "ok":
        assert bf16["delta1_change"] == pytest.approx(bf16["delta1"] - eager["delta1"])
