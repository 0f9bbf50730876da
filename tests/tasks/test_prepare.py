"""``task=prepare``: the KITTI ground truth exported from a KITTI raw tree (the export itself:
tests/data/test_prepare.py; the virtual city's: tests/virtual_city/test_integrity.py)."""

from __future__ import annotations

from hydra.utils import instantiate

from fcndepth.tasks.prepare import run as run_prepare
from tests.data.kitti_tree import make_kitti_raw_tree


def test_prepare_task_on_tree(compose_cfg, tmp_path):
    root, split = make_kitti_raw_tree(tmp_path)
    cfg = compose_cfg(
        [
            "task=prepare",
            "data=kitti_eigen",
            f"data.root={root}",
            f"data.split_files.test={split}",
            "data.gt=lidar",
            "data.export_gt=[lidar]",
        ]
    )
    result = run_prepare(cfg)
    assert result["data_dir"] == str(tmp_path / "data" / "kitti_gt")
    src = instantiate(cfg.data)
    assert len(src.dataset("test")) == 3 and (tmp_path / "data" / "kitti_gt" / "export.json").is_file()
