"""KITTI's ``prepare()`` (ground-truth export) and the KITTI data yamls composed through Hydra (the task on a KITTI
tree: tests/tasks/test_prepare.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hydra.utils import instantiate
from PIL import Image

from fcndepth.data.kitti_layout import exported_path
from fcndepth.data.kitti_raw import KittiRawSource
from fcndepth.data.splits import load_split
from fcndepth.io.atomic import read_json
from fcndepth.io.kitti_text import read_kitti_calib, write_kitti_calib
from fcndepth.io.png import read_depth_png
from tests.conftest import shared_path
from tests.data.kitti_tree import make_kitti_raw_tree
from tests.data.reference import project_reference

KITTI_YAMLS = ("kitti_eigen", "kitti_eigen_benchmark", "kitti_zhou")


@pytest.fixture
def tree(tmp_path):
    return make_kitti_raw_tree(tmp_path)


class TestExport:
    def test_lidar_export_pngs_archive_and_resume(self, tree, tmp_path):
        root, split = tree
        src = KittiRawSource(str(root), {"test": str(split)}, cache_dir=str(tmp_path / "gt"), export_gt=["lidar"])
        cache = src.prepare()
        entries, _ = load_split(str(split))
        pngs = [exported_path(cache, e, src.tag("lidar")) for e in entries]
        assert all(p.is_file() for p in pngs)
        assert "velodyne_camera_z" in str(pngs[0]) and pngs[0].name == "0000000001.png"
        ref = project_reference(
            shared_path("kitti_object", "velodyne", "000002.bin"),
            shared_path("kitti_object", "calib", "000002.txt"),
            375,
            1242,
        )
        depth, valid = read_depth_png(pngs[0])
        np.testing.assert_array_equal(valid, ref > 0)
        assert np.abs(depth[valid] - ref[valid]).max() <= 0.5 / 256 + 1e-6
        with np.load(cache / "gt_depths" / f"test_{src.tag('lidar')}.npz") as npz:
            assert list(npz["names"]) == [e.name for e in entries]
            np.testing.assert_array_equal(npz["depth_0000"], depth)
            assert npz["depth_0002"].shape == (370, 1224)
        summary = read_json(cache / "export.json")
        assert summary["frames"] == {"test": 3}
        with Image.open(cache / "preview.png") as preview:
            assert preview.size[0] > 300
        # Resumable: a second run rewrites nothing; a deleted PNG is exported again.
        stamps = [p.stat().st_mtime_ns for p in pngs]
        pngs[1].unlink()
        src.prepare()
        assert pngs[1].is_file() and [p.stat().st_mtime_ns for p in (pngs[0], pngs[2])] == [stamps[0], stamps[2]]
        # Items read the exported PNGs (quantised to 1/256 m).
        item = src.dataset("test")[0]
        np.testing.assert_array_equal(item["depth_full"][0, :375, :1242].numpy(), depth)

    def test_partial_download_lists_exactly_the_missing_files(self, tree, tmp_path):
        root, split = tree
        gone = [
            root / "2011_09_28/2011_09_28_drive_0001_sync/velodyne_points/data/0000000005.bin",
            root / "2011_09_26/2011_09_26_drive_0001_sync/image_02/data/0000000000.png",
        ]
        for p in gone:
            p.unlink()
        src = KittiRawSource(str(root), {"test": str(split)}, cache_dir=str(tmp_path / "gt"), export_gt=["lidar"])
        with pytest.raises(ValueError, match=r"2 expected files missing \(2 frames(.|\n)*missing_files\.txt"):
            src.prepare()
        lines = (tmp_path / "gt" / "missing_files.txt").read_text().splitlines()
        assert sorted(line.split("  ")[0] for line in lines[1:]) == sorted(str(p) for p in gone)
        # Nothing exported, nothing half-written.
        assert sorted(p.name for p in (tmp_path / "gt").rglob("*")) == ["missing_files.txt"]

    def test_skip_missing_exports_the_complete_frames(self, tree, tmp_path):
        root, split = tree
        gone = root / "2011_09_28/2011_09_28_drive_0001_sync/velodyne_points/data/0000000005.bin"
        gone.unlink()
        src = KittiRawSource(
            str(root), {"test": str(split)}, cache_dir=str(tmp_path / "gt"), export_gt=["lidar"], skip_missing=True
        )
        cache = src.prepare()
        assert str(gone) in (cache / "missing_files.txt").read_text()
        assert read_json(cache / "export.json")["frames"] == {"test": 2}
        ds = src.dataset("test")
        assert [ds[i]["name"] for i in range(len(ds))] == [
            "2011_09_26_drive_0001_sync_0000000001_l",
            "2011_09_26_drive_0001_sync_0000000000_l",
        ]

    def test_size_mismatch_during_export_names_the_file(self, tree, tmp_path):
        root, split = tree
        calib_path = root / "2011_09_28" / "calib_cam_to_cam.txt"
        calib = read_kitti_calib(calib_path)
        calib["S_rect_02"] = np.array([1226.0, 370.0])
        write_kitti_calib(calib_path, calib)
        src = KittiRawSource(str(root), {"test": str(split)}, cache_dir=str(tmp_path / "gt"), export_gt=["lidar"])
        with pytest.raises(ValueError, match=r"0000000005\.png: image is 1224x370, but S_rect_02 .* says 1226x370"):
            src.prepare()
        written = sorted(p.name for p in (tmp_path / "gt").rglob("*") if p.is_file())
        # Frames before the bad one are complete PNGs; no temporary file, no archive.
        assert written == ["0000000000.png", "0000000001.png"]

    @pytest.mark.slow
    def test_dense_export(self, tree, tmp_path):
        root, split = tree
        # Two frames keep it short; two workers exercise the parallel export.
        split.write_text("".join(split.read_text().splitlines(keepends=True)[1:]))
        src = KittiRawSource(str(root), {"test": str(split)}, gt="dense", cache_dir=str(tmp_path / "gt"), workers=2)
        cache = src.prepare()
        entries, _ = load_split(str(split))
        dense, dvalid = read_depth_png(exported_path(cache, entries[1], src.tag("dense")))
        sparse, svalid = read_depth_png(exported_path(cache, entries[1], src.tag("lidar")))
        rows, cols = np.nonzero(svalid)
        box = np.zeros_like(svalid)
        box[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1] = True
        np.testing.assert_array_equal(dvalid, box)
        rel = np.abs(dense[svalid] - sparse[svalid]) / sparse[svalid]
        assert np.median(rel) < 0.01
        summary = read_json(cache / "export.json")
        assert summary["dense_fill_s_per_frame"] > 0 and summary["dense_fill_frames_timed"] == 2
        item = src.dataset("test")[1]
        np.testing.assert_array_equal(item["valid_full"][0, :370, :1224].numpy(), dvalid)
        # A repeated prepare fills nothing and keeps the measured timing.
        src.prepare()
        assert read_json(cache / "export.json")["dense_fill_s_per_frame"] == summary["dense_fill_s_per_frame"]


class TestYamls:
    @pytest.mark.parametrize("name", KITTI_YAMLS)
    def test_compose_without_root(self, compose_cfg, name):
        cfg = compose_cfg([f"data={name}"])
        src = instantiate(cfg.data)
        assert src.height % 16 == 0 and src.width % 16 == 0 and src.max_depth_m == 80.0
        assert "test" in src.splits and name in src.describe()
        for split in src.splits:
            assert len(src.entries(split)[0]) in (697, 652, 39810, 4424)


@pytest.mark.slow
def test_bench_fill_prints_a_table(capsys):
    from fcndepth.data.bench_fill import main

    rows = main(["--kitti-object", str(shared_path("kitti_object")), "--frames", "1", "--alpha", "hard"])
    out = capsys.readouterr().out
    assert "| frame | size | solved region |" in out and "mean of 1" in out
    assert rows[0]["size"] == "370x1224" and rows[0]["lidar_median_rel"] < 1e-6 and rows[0]["total_s"] > 0
