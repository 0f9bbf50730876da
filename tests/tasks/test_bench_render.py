"""``task=bench_render``: the renderer's table on a tiny size."""

from __future__ import annotations

import pytest

from fcndepth.tasks import run_task


@pytest.mark.slow
class TestBenchRender:
    def test_prints_table(self, compose_cfg, capsys):
        cfg = compose_cfg(["task=bench_render", "task.sizes=[[32,96]]", "task.frames=2", "task.warmup=0",
                           "task.workers=1"])
        result = run_task(cfg)
        row = result["rows"][0]
        assert row["objects_200m"] >= 200 and row["fps"] > 0 and row["objects_tested"] > 0
        assert "| 32 | 96 |" in capsys.readouterr().out
