"""What ``task=predict`` shows (issue 14.3): views with sector bars, the labelled KITTI object view, the video.

A small untrained checkpoint keeps these fast. The video is read back with OpenCV and compared with the view
PNGs; the labelled view's numbers are recomputed here from the frame's LiDAR and labels with the obstacle
modules' functions, and the drawn boxes are found at the positions the pixel-centre rule gives.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from hydra.utils import instantiate

from fcndepth.data.folder import default_intrinsics
from fcndepth.data.object_lidar import read_frame_lidar
from fcndepth.eval.object_distance import estimate_distance_m, lidar_object_truths
from fcndepth.eval.obstacles import ObstacleSettings, above_ground_mask, sector_nearest_m, sector_view
from fcndepth.io.png import read_depth_png
from fcndepth.obstacle_view import PANEL_GAP_PX, level_colour
from fcndepth.tasks import predict
from fcndepth.video import read_video, video_info
from tests.conftest import shared_path
from tests.predict_helpers import ZERO_FLOW, folder_cfg, psnr, random_frames, read_view, small_checkpoint


class TestShown:
    """#14.3: sector bars, the labelled view and the video, with a small untrained checkpoint (fast)."""

    def test_views_video_and_sector_columns_on_a_folder(self, compose_cfg, tmp_path):
        ckpt = small_checkpoint(tmp_path, ZERO_FLOW)
        folder = random_frames(tmp_path, 4)
        out = tmp_path / "run"
        predict.run(folder_cfg(compose_cfg, ckpt, folder, "task.view_scale=2", "task.batch_size=3"))
        rows = list(csv.DictReader((out / "predictions.csv").open()))
        views = [read_view(out / r["view_png"]) for r in rows]
        assert [r["view_png"] for r in rows] == [f"view/{i}.png" for i in range(4)]
        assert video_info(out / "predict.mp4") == (4, *views[0].shape[:2])
        decoded, fps = read_video(out / "predict.mp4")
        assert fps == pytest.approx(10.0)  # a folder states no frame rate: the default
        for i, frame in enumerate(decoded):
            scores = [psnr(frame, v) for v in views]
            assert int(np.argmax(scores)) == i and scores[i] >= 24.0
        settings = ObstacleSettings()
        K = default_intrinsics(32, 64)
        for row in rows:
            depth, _ = read_depth_png(out / row["depth_png"])
            expected = sector_view(depth, settings, K=K).nearest_m
            got = np.array([float(row[f"sector_{k}_m"]) for k in range(8)])
            # The PNG holds depth to 1/256 m: a percentile of it moves by at most half of that.
            np.testing.assert_allclose(got, expected, atol=1 / 512 + 1e-9)
        summary = json.loads((out / "predict.json").read_text())
        assert summary["video"] == "predict.mp4" and summary["fps"] == 10.0 and summary["objects_csv"] is None

        other = tmp_path / "plain"
        predict.run(folder_cfg(compose_cfg, ckpt, folder, "task.views=false", "task.fps=25", "~obstacles",
                               f"paths.output_dir={other}"))
        assert not (other / "view").exists() and read_video(other / "predict.mp4")[1] == pytest.approx(25.0)
        header = (other / "predictions.csv").read_text().splitlines()[0]
        assert "sector_0_m" not in header and "view_png" not in header
        predict.run(folder_cfg(compose_cfg, ckpt, folder, "task.video=false", "task.overwrite=true",
                               f"paths.output_dir={other}"))
        assert not (other / "predict.mp4").exists() and (other / "view" / "3.png").is_file()

    def test_labelled_kitti_object_frames(self, compose_cfg, tmp_path):
        root = shared_path("kitti_object")
        ckpt = small_checkpoint(tmp_path, ZERO_FLOW, single_frames=True)
        out = tmp_path / "real"
        result = predict.run(compose_cfg(["task=predict", "data=kitti_object", f"data.root={root}", "data.height=32",
                                          "data.width=64", f"ckpt={ckpt}", "device=cpu", "task.progress=false",
                                          "task.view_scale=4", f"paths.output_dir={out}"]))
        assert result["n_frames"] == 8  # full-resolution ground truth of 1224x370 to 1242x375 no longer batched
        assert json.loads((out / "predict.json").read_text())["frames_without_prev"][0] == "000000"
        source = instantiate(compose_cfg(["data=kitti_object", f"data.root={root}"]).data)
        dataset = source.dataset("test")
        settings = ObstacleSettings()
        objects = list(csv.DictReader((out / "objects.csv").open()))
        rows = {r["name"]: r for r in csv.DictReader((out / "predictions.csv").open())}
        assert len(objects) >= 8 and {o["truth_source"] for o in objects} <= {"lidar", "box"}
        for i, stem in enumerate(dataset.stems):
            # The truth as the obstacles module computes it, from the frame's LiDAR and labels.
            lidar = read_frame_lidar(dataset, i)
            labels = dataset.labels(i)
            truths = [t for t in lidar_object_truths(labels, lidar.points_rect, lidar.u, lidar.v, lidar.z,
                                                     (lidar.height, lidar.width), settings.road_users,
                                                     settings.max_truncation, settings.max_occlusion,
                                                     settings.min_lidar_points, settings.box_core, lidar.z_offset_m)
                      if t.distance_m <= settings.max_distance_m]
            drawn = [o for o in objects if o["name"] == stem]
            assert [(o["kind"], int(o["label_index"]), o["truth_source"]) for o in drawn] == \
                [(t.kind, t.object_id, t.source) for t in truths]
            assert [float(o["true_distance_m"]) for o in drawn] == [t.distance_m for t in truths]
            depth, _ = read_depth_png(out / rows[stem]["depth_png"])
            for o, t in zip(drawn, truths, strict=True):
                estimate = estimate_distance_m(depth, t, (lidar.height, lidar.width), settings.max_distance_m)
                assert float(o["estimated_distance_m"]) == pytest.approx(estimate, abs=1 / 256)
            mask = above_ground_mask(lidar.depth_map(), lidar.K, settings, valid=lidar.depth_map() > 0)
            true_sectors = sector_nearest_m(lidar.depth_map(), mask, settings)[0]
            np.testing.assert_array_equal([float(rows[stem][f"lidar_sector_{k}_m"]) for k in range(8)], true_sectors)
            # The drawn box: its bottom edge, at the frame-to-panel scale, in its true distance's alarm colour.
            view = read_view(out / rows[stem]["view_png"])
            panel_top = _depth_panel_top(view, read_view(out / rows[stem]["color_png"]), 4)
            for t in truths:
                left, _, right, bottom = labels[t.object_id].bbox
                sx, sy = 64 * 4 / lidar.width, 32 * 4 / lidar.height
                y = panel_top + round((bottom + 0.5) * sy - 0.5)
                xs = slice(round((left + 0.5) * sx - 0.5) + 2, round((right + 0.5) * sx - 0.5) - 1)
                colour = np.asarray(level_colour(t.distance_m, settings.alarm_thresholds_m), np.uint8)
                near = view[max(0, y - 2) : y + 3, xs]
                assert (near == colour).all(axis=-1).any(), (stem, t.kind, t.object_id)


def _depth_panel_top(view: np.ndarray, colour: np.ndarray, scale: int) -> int:
    """Return the first row of a view where its depth panel (the colour depth enlarged by ``scale``) begins."""
    first = np.repeat(colour[0], scale, axis=0)
    x0 = colour.shape[1] * scale + PANEL_GAP_PX
    for y in range(view.shape[0]):
        row = view[y, x0 : x0 + first.shape[0]]
        if (row == first).all(axis=-1).mean() > 0.9:  # all but the white sector borders
            return y
    raise AssertionError("depth panel not found in the view")
