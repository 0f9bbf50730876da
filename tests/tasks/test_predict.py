"""``task=predict`` (fcndepth/tasks/predict.py, fcndepth/depth_outputs.py) and a virtual-city model evaluated on KITTI.

The end-to-end tests train a real tiny checkpoint with the train task (``data=virtual_city_tiny``,
``model=fcn_flow_small``, five epochs: enough for depth that varies across and between frames) through the
composed config, then predict on a folder of PNG frames and check the written files against the model run
directly, or evaluate it on a KITTI raw layout tree.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from matplotlib import colormaps
from matplotlib.colors import LogNorm
from omegaconf import OmegaConf

from fcndepth.checkpoint import load_model
from fcndepth.data.folder import default_intrinsics
from fcndepth.depth_outputs import colorize_depth, colour_bar, contact_sheet, depth_norm
from fcndepth.errors import CheckpointError, ConfigError, DataError, ShapeError
from fcndepth.eval.formulas import BOUNDARY_METRIC_NAMES, PIXEL_METRIC_NAMES
from fcndepth.eval.obstacles import ObstacleRegion
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.inference import predict_depth
from fcndepth.io.png import read_depth_png, read_rgb, write_rgb
from fcndepth.predict_outputs import frame_stem
from fcndepth.tasks import evaluate, predict, train
from tests.data.kitti_tree import make_kitti_raw_tree
from tests.predict_helpers import folder_cfg, random_frames, small_checkpoint

TINY_TRAIN = ["task=train", "data=virtual_city_tiny", "model=fcn_flow_small", "trainer=tiny", "trainer.epochs=5",
              "trainer.progress=false", "device=cpu"]


def train_tiny(compose_cfg, tmp_path: Path) -> Path:
    """Return the best checkpoint of a five-epoch fcn_flow_small run on the tiny virtual city (about 15-20 s)."""
    cfg = compose_cfg([*TINY_TRAIN, f"paths.output_dir={tmp_path / 'train'}"])
    summary = train.run(cfg)
    return Path(summary["checkpoint"])


def _hand_intrinsics(f: float, cy: float, cx: float) -> np.ndarray:
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def _road(h: int, w: int, K: np.ndarray, camera_height_m: float, far_m: float = 200.0) -> np.ndarray:
    """Camera-z depth of a flat road camera_height_m below a level camera (far_m at and above the horizon)."""
    v = np.arange(h, dtype=np.float64)[:, None] - K[1, 2]
    depth = np.where(v > 0, K[1, 1] * camera_height_m / np.maximum(v, 1e-9), far_m)
    return np.broadcast_to(np.minimum(depth, far_m), (h, w)).copy()


class TestObstacleRegion:
    def test_a_flat_road_is_no_obstacle(self):
        K = _hand_intrinsics(100.0, 31.5, 47.5)
        road = _road(64, 96, K, 1.65)
        region = ObstacleRegion()
        distance, n = region.nearest_m(road, K)
        assert math.isnan(distance) and n == 0
        # Without the distance limit, the road's capped 200 m near the horizon rises above the road plane.
        assert ObstacleRegion(max_distance_m=None).nearest_m(road, K)[0] == pytest.approx(200.0)
        # Without the road test, the nearest window pixel is the bottom row's road: f·h / (v − c_y).
        plain = ObstacleRegion(min_height_m=None, percentile=0.0)
        assert plain.nearest_m(road, K)[0] == pytest.approx(100.0 * 1.65 / (63 - 31.5))

    def test_a_wall_ahead_is_found_at_its_distance(self):
        K = _hand_intrinsics(100.0, 31.5, 47.5)
        depth = _road(64, 96, K, 1.65)
        depth[:50, 40:56] = 12.0  # a 16 px wide wall standing on the road 12 m ahead (its foot at row 45)
        distance, n = ObstacleRegion().nearest_m(depth, K)
        # Window rows 32..63, cols 32..63 (round(0.333 * 96) = 32); the wall covers rows 32..49 of columns 40..55,
        # and its points at rows v rise 1.65 − (v − 31.5)·12/100 m above the road: > 0.3 m for v < 42.75.
        assert distance == pytest.approx(12.0)
        assert n == 16 * len([v for v in range(32, 50) if 1.65 - (v - 31.5) * 12.0 / 100.0 > 0.3])

    def test_percentile_ignores_a_stray_near_pixel(self):
        K = _hand_intrinsics(100.0, 31.5, 47.5)
        depth = np.full((64, 96), 8.0)
        depth[40, 48] = 0.5
        assert ObstacleRegion(min_height_m=None, percentile=5.0).nearest_m(depth, K)[0] == pytest.approx(8.0)
        assert ObstacleRegion(min_height_m=None, percentile=0.0).nearest_m(depth, K)[0] == pytest.approx(0.5)

    def test_too_few_pixels_is_no_obstacle(self):
        depth = np.full((16, 16), 5.0)
        distance, n = ObstacleRegion(min_height_m=None, min_pixels=1000).nearest_m(depth, None)
        assert math.isnan(distance) and n == 8 * 6

    @pytest.mark.parametrize(
        ("kwargs", "match"),
        [({"rows": (0.8, 0.2)}, "task.obstacle.rows"), ({"cols": (0.0,)}, "task.obstacle.cols"),
         ({"camera_height_m": 0.0}, "camera_height_m"), ({"max_distance_m": -1.0}, "max_distance_m"),
         ({"percentile": 101}, "percentile"),
         ({"min_pixels": 0}, "min_pixels")],
    )
    def test_bad_settings(self, kwargs, match):
        with pytest.raises(ConfigError, match=match):
            ObstacleRegion(**kwargs)

    def test_road_test_needs_intrinsics(self):
        with pytest.raises(ShapeError, match="needs intrinsics K of shape"):
            ObstacleRegion().mask(np.ones((8, 8)), None)


class TestDepthPictures:
    def test_colours_equal_matplotlib_on_a_log_scale(self):
        depth = np.array([[0.5, 1.0, 8.0], [80.0, 300.0, 20.0]])
        got = colorize_depth(depth, depth_norm(1.0, 80.0), "magma_r")
        ref = colormaps["magma_r"](LogNorm(vmin=1.0, vmax=80.0)(np.clip(depth, 1.0, 80.0)))[..., :3]
        np.testing.assert_array_equal(got, np.rint(ref * 255).astype(np.uint8))
        # near = warm: the nearest depth is brighter and redder than the farthest.
        assert got[0, 1].astype(int).sum() > got[1, 0].astype(int).sum() and got[0, 1, 0] > got[0, 1, 2]

    def test_bad_input(self):
        with pytest.raises(ConfigError, match="no colormap 'nope'"):
            colorize_depth(np.ones((2, 2)), depth_norm(1.0, 80.0), "nope")
        with pytest.raises(ShapeError, match=r"expected an \(H, W\) depth map"):
            colorize_depth(np.ones((1, 2, 2)), depth_norm(1.0, 80.0))
        with pytest.raises(ConfigError, match="expected 0 < min < max"):
            depth_norm(5.0, 1.0)
        with pytest.raises(ConfigError, match="colour_scale"):
            depth_norm(1.0, 5.0, "cubic")

    def test_contact_sheet_layout(self):
        rgb = np.zeros((10, 20, 3), np.uint8)
        legend = colour_bar(44, depth_norm(1.0, 80.0), "magma_r")
        sheet = contact_sheet([(rgb, rgb + 255, "a"), (rgb, rgb, "b")], legend)
        assert sheet.shape == (2 * (12 + 10 + 4) + 28, 44, 3)
        # Row 1: label strip of 12 px, then the RGB (black) | 4 px gap (white) | depth picture (white here).
        assert (sheet[12:22, :20] == 0).all() and (sheet[12:22, 24:] == 255).all()
        with pytest.raises(ShapeError, match="no frames"):
            contact_sheet([])
        # A third picture (the ground mask) goes right of the depth, after another gap.
        three = contact_sheet([(rgb, rgb, rgb + 200, "a")])
        assert three.shape == (12 + 10 + 4, 68, 3)
        assert (three[12:22, 48:] == 200).all() and (three[12:22, 44:48] == 255).all()
        assert (three[12:22, :44] != 200).all()
        with pytest.raises(ShapeError, match="every frame needs 3 pictures"):
            contact_sheet([(rgb, rgb, rgb, "a"), (rgb, rgb, "b")])


class TestTaskHelpers:
    @pytest.mark.parametrize(
        ("name", "stem"),
        [("frame_0001.png", "frame_0001"), ("test/0000/000003", "test_0000_000003"), ("a b.JPG", "a_b"),
         ("2011_09_26_drive_0002_sync_0000000069_l", "2011_09_26_drive_0002_sync_0000000069_l")],
    )
    def test_frame_stem(self, name, stem):
        assert frame_stem(name) == stem

    def test_flow_from(self):
        cfg = OmegaConf.create({"flow": {"_target_": "cfg.Flow"}})
        meta = {"flow": {"_target_": "ckpt.Flow", "preset": "medium"}}
        assert predict.flow_config(cfg, meta, "auto", ["data=folder"])[0]._target_ == "ckpt.Flow"
        assert predict.flow_config(cfg, meta, "auto", ["flow=tvl1"]) == (cfg.flow, "config")
        assert predict.flow_config(cfg, meta, "auto", ["flow.preset=fast"])[1] == "config"
        assert predict.flow_config(cfg, meta, "config", [])[1] == "config"
        assert predict.flow_config(cfg, meta, "checkpoint", ["flow=tvl1"])[0].preset == "medium"
        with pytest.raises(ConfigError, match="task.flow_from"):
            predict.flow_config(cfg, meta, "mine", [])

    def test_resolve_split(self):
        from fcndepth.eval_setup import resolve_split

        class Source:
            def __init__(self, splits):
                self.splits = splits

            def describe(self):
                return "src"

        assert resolve_split(Source(("test",)), None) == "test"
        assert resolve_split(Source(("train", "val", "test")), None) == "test"
        assert resolve_split(Source(("only",)), None) == "only"
        assert resolve_split(Source(("train", "val")), "val") == "val"
        with pytest.raises(ConfigError, match="no 'test'; choose one"):
            resolve_split(Source(("train", "val")), None)
        with pytest.raises(ConfigError, match="has no split 'x'"):
            resolve_split(Source(("test",)), "x")

    def test_resized_items_are_block_means_with_scaled_intrinsics(self):
        g = torch.Generator().manual_seed(0)
        image = torch.rand(3, 32, 64, generator=g)
        K = torch.tensor([[40.0, 0.0, 31.5], [0.0, 40.0, 15.5], [0.0, 0.0, 1.0]])
        items = [{"image_t": image, "image_prev": image.flip(-1), "K": K, "has_prev": torch.tensor(True),
                  "name": "a", "depth": torch.ones(1, 32, 64)}]
        data, hw = predict.fit_resolution(items, (32, 64), (16, 32), "checkpoint", Path("c.pt"))
        item = data[0]
        assert hw == (16, 32) and "depth" not in item
        blocks = image.numpy().reshape(3, 16, 2, 32, 2).mean(axis=(2, 4))
        np.testing.assert_allclose(item["image_t"].numpy(), blocks, atol=1e-6)
        np.testing.assert_allclose(item["image_prev"].numpy(), blocks[..., ::-1], atol=1e-6)
        # Halving with the pixel-centre convention: f / 2, c' = (c + 0.5) / 2 − 0.5.
        np.testing.assert_allclose(item["K"].numpy(), [[20.0, 0.0, 15.5], [0.0, 20.0, 7.5], [0.0, 0.0, 1.0]])

    def test_resolution_modes(self):
        assert predict.fit_resolution([1], (32, 64), (16, 32), "data", Path("c.pt")) == ([1], (32, 64))
        with pytest.raises(ShapeError, match="trained at 16x32 but the data comes at 32x64"):
            predict.fit_resolution([1], (32, 64), (16, 32), "error", Path("c.pt"))
        with pytest.raises(ConfigError, match="task.resolution"):
            predict.fit_resolution([1], (32, 64), (16, 32), "stretch", Path("c.pt"))

    def test_missing_checkpoint_is_a_config_error(self, compose_cfg, tmp_path):
        cfg = compose_cfg(["task=predict", "data=folder", f"data.root={tmp_path}"])
        with pytest.raises(ConfigError, match="task=predict needs a checkpoint"):
            predict.run(cfg)


def _write_frames(compose_cfg, folder: Path, n: int = 3) -> list[Path]:
    """Write the first ``n`` frames of one virtual-city test sequence as frame_1, frame_2, frame_10 ... PNGs."""
    source = instantiate(compose_cfg(["data=virtual_city_tiny"]).data)
    dataset = source.dataset("test")
    numbers = [1, 2, 10, 11][:n]
    paths = []
    for i, number in enumerate(numbers):
        path = folder / f"frame_{number}.png"
        write_rgb(path, dataset[i]["image_t"].permute(1, 2, 0).numpy())
        paths.append(path)
    return paths


def _reference_depths(ckpt: Path, frames: list[Path]) -> list[np.ndarray]:
    """The checkpoint's own predictions on the frames, run directly (flow from the checkpoint's backend)."""
    model, meta = load_model(ckpt, "cpu")
    flow = instantiate(OmegaConf.create(meta["flow"]))
    norm = FlowNormalization.from_dict(meta["flow_input"])
    images = [torch.from_numpy(read_rgb(p)).permute(2, 0, 1)[None] for p in frames]
    out = []
    for i, image in enumerate(images):
        prev = images[i - 1] if i > 0 else image
        K = torch.from_numpy(default_intrinsics(*image.shape[-2:]).astype(np.float32))[None]
        out.append(predict_depth(model, image, prev, flow, norm, batch={"K": K})[0, 0].numpy())
    return out


@pytest.mark.slow
def test_predict_on_a_folder_round_trips_the_models_depth(compose_cfg, tmp_path):
    ckpt = train_tiny(compose_cfg, tmp_path)
    folder = tmp_path / "frames"
    frames = _write_frames(compose_cfg, folder)
    common = ["task=predict", "data=folder", f"data.root={folder}", f"ckpt={ckpt}", "device=cpu",
              "task.precision=fp32", "task.progress=false"]
    out = tmp_path / "predict"
    result = predict.run(compose_cfg([*common, "data.height=64", "data.width=192", f"paths.output_dir={out}"]))

    refs = _reference_depths(ckpt, frames)
    rows = list(csv.DictReader((out / "predictions.csv").open()))
    assert [r["name"] for r in rows] == ["frame_1.png", "frame_2.png", "frame_10.png"]  # natural order
    assert [r["has_prev"] for r in rows] == ["False", "True", "True"]
    for row, frame, ref in zip(rows, frames, refs, strict=True):
        depth, valid = read_depth_png(out / row["depth_png"])
        assert row["depth_png"] == f"depth/{frame.stem}.png" and depth.shape == (64, 192) and valid.all()
        assert np.abs(depth - ref).max() <= 1 / 256
        assert float(row["median_depth_m"]) == pytest.approx(float(np.median(ref)), rel=1e-5)
        assert float(row["min_depth_m"]) == pytest.approx(float(ref.min()), rel=1e-5)
        assert float(row["max_depth_m"]) == pytest.approx(float(ref.max()), rel=1e-5)
        # The colour picture: magma_r on a log scale 1..80 m (the folder source's max_depth_m), near = warm.
        colour = np.rint(read_rgb(out / row["color_png"]) * 255).astype(int)
        expected = colormaps["magma_r"](LogNorm(1.0, 80.0)(np.clip(ref, 1.0, 80.0)))[..., :3] * 255
        # The colormap is a 256-entry table: a depth on an entry's edge may land on the next one (a few levels).
        assert np.abs(colour - expected).max() <= 4.0 and np.abs(colour - expected).mean() <= 1.0
    summary = json.loads((out / "predict.json").read_text())
    assert summary["n_frames"] == 3 and summary["predicted_at"] == [64, 192]
    assert "from the checkpoint" in summary["flow"]
    assert result["rows"][0]["name"] == "frame_1.png"
    preview = read_rgb(out / "preview.png")
    assert preview.shape[1] == 2 * 192 + 4 and preview.shape[0] > 3 * 64

    # The folder's default 128x416 differs from the checkpoint's 64x192: resized by default, an error on request.
    with pytest.raises(ShapeError, match="trained at 64x192 but the data comes at 128x416"):
        predict.run(compose_cfg([*common, "task.resolution=error", f"paths.output_dir={tmp_path / 'err'}"]))
    resized = tmp_path / "resized"
    result = predict.run(compose_cfg([*common, "task.max_frames=2", "task.preview_frames=0",
                                      f"paths.output_dir={resized}"]))
    assert result["predicted_at"] == [64, 192] and result["data_resolution"] == [128, 416] and result["n_frames"] == 2
    assert read_depth_png(resized / "depth" / "frame_2.png")[0].shape == (64, 192)
    assert not (resized / "preview.png").exists()


@pytest.mark.slow
def test_evaluate_a_virtual_city_model_on_a_kitti_layout_tree(compose_cfg, tmp_path):
    root, split = make_kitti_raw_tree(tmp_path)
    ckpt = train_tiny(compose_cfg, tmp_path)
    out = tmp_path / "evaluate"
    cfg = compose_cfg(["task=evaluate", "data=kitti_eigen", f"data.root={root}", f"data.split_files.test={split}",
                       "data.gt=lidar", "data.export_gt=[lidar]", "metrics=kitti_garg", f"ckpt={ckpt}", "device=cpu",
                       "task.progress=false", "task.num_examples=2", "task.precision=fp32",
                       f"paths.output_dir={out}"])
    evaluate.run(cfg)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["facts"]["n_images"] == 3 and metrics["split"] == "test"
    assert metrics["protocol"]["crop"] == "garg" and metrics["protocol"]["max_depth_m"] == 80.0
    # median_depth needs a training split, which kitti_eigen has not: the model and the two geometric
    # references (conf/task/evaluate.yaml) remain.
    assert metrics["columns"] == ["fcn_flow_small", "ground_plane", "street_canyon"]
    for column in metrics["columns"]:
        assert all(math.isfinite(metrics["metrics"][column][m]) for m in PIXEL_METRIC_NAMES)
        # Depth-boundary errors need dense ground truth: on LiDAR they are undefined.
        assert all(metrics["metrics"][column][m] is None for m in BOUNDARY_METRIC_NAMES)  # JSON null
    report = (out / "report.md").read_text()
    assert "depth 0.001-80 m" in report and "Garg" in report and "sparse LiDAR (camera_z)" in report
    records = [r for r in csv.DictReader((out / "records.csv").open()) if r["split"] == "test"]  # not the real rows
    assert {r["name"] for r in records} == {"2011_09_26_drive_0001_sync_0000000001_l",
                                            "2011_09_26_drive_0001_sync_0000000000_l",
                                            "2011_09_28_drive_0001_sync_0000000005_l"}


class TestBadInput:
    """Fast checks of the task's errors with a small untrained checkpoint (tests/predict_helpers.py)."""

    def test_checkpoint_trained_with_gt_flow_on_a_folder(self, compose_cfg, tmp_path):
        ckpt = small_checkpoint(tmp_path, {"_target_": "fcndepth.flow.gt.GroundTruthFlow"})
        folder = random_frames(tmp_path, 2)
        with pytest.raises(ConfigError, match=r"flow=gt needs a dataset with ground-truth flow.*pass flow=dis"):
            predict.run(folder_cfg(compose_cfg, ckpt, folder))
        # flow from the config instead: runs, and the output is the model's resolution.
        result = predict.run(folder_cfg(compose_cfg, ckpt, folder, "task.flow_from=config", "flow=zero"))
        assert result["n_frames"] == 2 and "from the config" in result["flow"]
        assert read_depth_png(tmp_path / "run" / "depth" / "1.png")[0].shape == (32, 64)

    def test_a_single_frame_cannot_feed_a_flow_model(self, compose_cfg, tmp_path):
        ckpt = small_checkpoint(tmp_path, {"_target_": "fcndepth.flow.zero.ZeroFlow"})
        folder = random_frames(tmp_path, 1)
        with pytest.raises(DataError, match="has no previous frames"):
            predict.run(folder_cfg(compose_cfg, ckpt, folder))

    def test_a_flow_model_trained_on_motionless_pairs_takes_single_frames(self, compose_cfg, tmp_path):
        ckpt = small_checkpoint(tmp_path, {"_target_": "fcndepth.flow.zero.ZeroFlow"}, single_frames=True)
        folder = random_frames(tmp_path, 1)
        result = predict.run(folder_cfg(compose_cfg, ckpt, folder))
        assert result["n_frames"] == 1
        summary = json.loads((tmp_path / "run" / "predict.json").read_text())
        assert summary["frames_without_prev"] == ["0.png"]

    @pytest.mark.parametrize("target", ["numpy.savetxt", "torch.load", "builtins.exec", "os.system",
                                        "subprocess.Popen", "shutil.copyfile"])
    def test_a_foreign_flow_target_is_refused_before_it_runs(self, compose_cfg, tmp_path, target):
        from tests.test_checkpoint import crafted_configs

        flow, marker = crafted_configs(tmp_path)[target]
        ckpt = small_checkpoint(tmp_path, flow)
        folder = random_frames(tmp_path, 2)
        with pytest.raises(CheckpointError, match=rf"small.pt: cannot build its flow backend: _target_ '{target}' "
                                                  "is not one of the project's flow classes"):
            predict.run(folder_cfg(compose_cfg, ckpt, folder))
        assert not marker.exists() and not (tmp_path / "run" / "predictions.csv").exists()

    def test_a_nested_flow_target_is_refused(self, compose_cfg, tmp_path):
        marker = tmp_path / "pwned"
        evil = {"_target_": "numpy.savetxt", "fname": str(marker), "X": [1.0]}
        ckpt = small_checkpoint(tmp_path, {"_target_": "fcndepth.flow.dis.DISFlow", "preset": "ultrafast",
                                           "num_threads": [evil]})
        with pytest.raises(CheckpointError, match="small.pt: .*argument 'num_threads' of fcndepth.flow.dis.DISFlow "
                                                  "holds a nested _target_"):
            predict.run(folder_cfg(compose_cfg, ckpt, random_frames(tmp_path, 2)))
        assert not marker.exists()

    def test_corrupt_checkpoint(self, compose_cfg, tmp_path):
        bad = tmp_path / "bad.pt"
        bad.write_bytes(b"not a checkpoint")
        with pytest.raises(CheckpointError, match="bad.pt"):
            predict.run(folder_cfg(compose_cfg, bad, random_frames(tmp_path, 2)))

    def test_bad_options(self, compose_cfg, tmp_path):
        ckpt = small_checkpoint(tmp_path, {"_target_": "fcndepth.flow.zero.ZeroFlow"})
        folder = random_frames(tmp_path, 2)
        with pytest.raises(ConfigError, match="task.max_frames"):
            predict.run(folder_cfg(compose_cfg, ckpt, folder, "task.max_frames=0"))
        with pytest.raises(ConfigError, match="task.obstacle.rows"):
            predict.run(folder_cfg(compose_cfg, ckpt, folder, "task.obstacle.rows=[0.9,0.1]"))
        with pytest.raises(ConfigError, match="no colormap 'rainbowish'"):
            predict.run(folder_cfg(compose_cfg, ckpt, folder, "task.colormap=rainbowish"))
        assert not (tmp_path / "run" / "predictions.csv").exists()
