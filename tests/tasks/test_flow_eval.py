"""``task=flow_eval`` end to end on tiny inputs: Middlebury from the real yaml file, and the configured data (one
sequence of the tiny virtual city, the fixture ``city_cfg`` of tests/tasks/conftest.py)."""

from __future__ import annotations

import csv

import pytest

from fcndepth.errors import ConfigError
from fcndepth.io.atomic import read_json
from fcndepth.io.png import read_rgb
from fcndepth.tasks import flow_eval, run_task
from tests.conftest import shared_path
from tests.tasks.helpers import task_cfg


class TestFlowEval:
    @pytest.mark.slow
    def test_middlebury(self, tmp_path, capsys):
        shared_path("middlebury_flow", "RubberWhale.flo")
        cfg = task_cfg("flow_eval", tmp_path, backends=["dis_medium", "zero"], datasets=["middlebury"])
        rows = {r["flow"]: r for r in flow_eval.run(cfg)["rows"]}
        # Published RubberWhale numbers put good methods well under 0.3 px EPE; zero flow is the mean magnitude.
        assert rows["dis_medium"]["epe_px"] < 0.35
        assert rows["zero"]["epe_px"] == pytest.approx(1.26, abs=0.02)
        assert rows["dis_medium"]["photo_err"] < 0.5 * rows["dis_medium"]["photo_err_zero"]
        assert rows["zero"]["photo_err"] == pytest.approx(rows["zero"]["photo_err_zero"])
        run = tmp_path / "run"
        assert read_json(run / "flow_eval.json")["columns"][:4] == ["dataset", "flow", "epe_px", "fl_pct"]
        strip = read_rgb(run / "figures" / "flow_middlebury.png")
        assert strip.shape == (388, 584 * 4, 3)
        with open(run / "records.csv") as fh:
            assert [r["name"] for r in csv.DictReader(fh)] == ["RubberWhale", "RubberWhale"]
        assert "| middlebury | dis_medium |" in capsys.readouterr().out

    def test_errors(self, tmp_path):
        with pytest.raises(ConfigError, match=r"task.datasets: unknown \['kitti'\]"):
            flow_eval.run(task_cfg("flow_eval", tmp_path, datasets=["kitti"]))
        with pytest.raises(ValueError, match="missing .*nowhere/RubberWhale1.png"):
            flow_eval.run(task_cfg("flow_eval", tmp_path, datasets=["middlebury"], backends=["zero"],
                                   middlebury_dir=str(tmp_path / "nowhere")))


def test_spread_indices():
    assert flow_eval.spread_indices(10, 3) == [0, 4, 9]  # linspace 0, 4.5, 9; round half to even
    assert flow_eval.spread_indices(4, None) == [0, 1, 2, 3]
    assert flow_eval.spread_indices(2, 5) == [0, 1]


@pytest.mark.slow
def test_flow_eval_on_data(city_cfg):
    cfg = city_cfg(["task=flow_eval", "task.datasets=[data]", "task.backends=[dis_medium,zero,gt]"])
    rows = {r["flow"]: r for r in run_task(cfg)["rows"]}
    assert rows["gt"]["epe_px"] == 0.0 and rows["gt"]["fl_pct"] == 0.0
    assert rows["dis_medium"]["epe_px"] < 0.6 * rows["zero"]["epe_px"]
    assert rows["zero"]["n_pairs"] == 3
