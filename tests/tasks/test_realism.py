"""``task=realism``: the shared KITTI frames against a one-sequence virtual city, as a table; data of another kind."""

from __future__ import annotations

import json

import pytest

from fcndepth.errors import ConfigError
from fcndepth.tasks import run_task
from fcndepth.virtual_city.realism import depth_bin_names
from tests.conftest import shared_path

CITY = ["data=virtual_city_tiny", "data.sequences.train=1", "~data.sequences.val", "~data.sequences.test",
        "data.frames_per_sequence=3", "data.height=32", "data.width=96", "data.drone_fraction=0.0",
        "task.split=train", "task.max_frames=2"]


def test_kitti_against_the_city_as_a_table(compose_cfg, tmp_path, capsys):
    kitti = shared_path("kitti_object")
    cfg = compose_cfg(["task=realism", *CITY, f"task.kitti_dir={kitti}"])
    rows = {r["statistic"]: r for r in run_task(cfg)["rows"]}
    assert rows["frames"]["KITTI"] == len(list((kitti / "image_2").glob("*.png")))
    assert rows["frames"]["virtual_city"] == 2 and rows["frames"]["difference"] is None
    for name in ("horizon_row", "sky", "mean_r", *depth_bin_names()):
        assert rows[name]["difference"] == pytest.approx(rows[name]["virtual_city"] - rows[name]["KITTI"])
    assert sum(rows[k]["virtual_city"] for k in depth_bin_names()) == pytest.approx(1.0)
    written = json.loads((tmp_path / "run" / "realism.json").read_text())
    assert [r["statistic"] for r in written["rows"]] == list(rows)
    assert "| horizon_row |" in capsys.readouterr().out


def test_data_other_than_the_virtual_city_is_refused(compose_cfg, tmp_path):
    with pytest.raises(ConfigError, match="task=realism compares a virtual-city set"):
        run_task(compose_cfg(["task=realism", "data=folder", f"data.root={tmp_path}"]))
