"""``task=bench_flow`` end to end on tiny inputs, from its real yaml file."""

from __future__ import annotations

import csv

import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.tasks import bench_flow
from tests.conftest import shared_path
from tests.tasks.helpers import task_cfg


class TestBenchFlow:
    def test_table(self, tmp_path, capsys):
        cfg = task_cfg("bench_flow", tmp_path, backends=["dis", "dis@num_threads=2", "zero"], sizes=[[32, 64]],
                       warmup=1, repeats=3, torch_threads=1)
        threads = torch.get_num_threads()
        result = bench_flow.run(cfg)
        assert torch.get_num_threads() == threads, "the run must restore PyTorch's thread count"
        assert [r["flow"] for r in result["rows"]] == ["dis", "dis@num_threads=2", "zero"]
        for row in result["rows"]:
            assert row["n_timed"] == 3 and 0 < row["ms_min"] <= row["ms_median"]
            assert 0 <= row["cpu_ms_median"] < float("inf")
            assert (row["height"], row["width"]) == (32, 64)
        assert result["rows"][0]["epe_px"] < 0.5 * result["rows"][2]["epe_px"]  # DIS finds the motion
        out = capsys.readouterr().out
        assert "| dis@num_threads=2 | 32 | 64 |" in out
        with open(tmp_path / "run" / "bench_flow.csv") as fh:
            assert len(list(csv.DictReader(fh))) == 3

    def test_middlebury_frames(self, tmp_path):
        shared_path("middlebury_flow", "RubberWhale.flo")
        cfg = task_cfg("bench_flow", tmp_path, backends=["dis_medium"], sizes=[[64, 96]], frames="middlebury",
                       warmup=0, repeats=1)
        row = bench_flow.run(cfg)["rows"][0]
        assert row["epe_px"] < 0.5

    def test_bad_entries(self, tmp_path):
        with pytest.raises(ConfigError, match="dis has no setting 'threads'"):
            bench_flow.run(task_cfg("bench_flow", tmp_path, backends=["dis@threads=2"]))
        with pytest.raises(ConfigError, match="malformed override"):
            bench_flow.run(task_cfg("bench_flow", tmp_path, backends=["dis@num_threads"]))
        with pytest.raises(ConfigError, match=r"task.sizes: expected \[height, width\]"):
            bench_flow.run(task_cfg("bench_flow", tmp_path, backends=["zero"], sizes=[[8]]))
        with pytest.raises(ConfigError, match="task.torch_threads: expected an integer >= 1"):
            bench_flow.run(task_cfg("bench_flow", tmp_path, backends=["zero"], torch_threads=0))
        with pytest.raises(ConfigError, match="task.frames: expected synthetic or middlebury"):
            bench_flow.run(task_cfg("bench_flow", tmp_path, backends=["zero"], sizes=[[32, 32]], frames="kitti"))
