"""The real-frame table: scored on the shared KITTI sample, its flat-road row against independent numpy code."""

from __future__ import annotations

import math

import numpy as np
import pytest
from omegaconf import open_dict

from fcndepth.flow.normalize import FlowNormalization
from fcndepth.models.baselines import GroundPlane
from fcndepth.tasks.real_frames import evaluate_real_frames
from tests.conftest import shared_path
from tests.data.test_kitti_object import FRAMES, _calib_rows, _reference

GARG = (0.40810811, 0.99189189, 0.03594771, 0.96405229)


def numpy_flat_road_delta1() -> float:
    """δ<1.25 of a flat road 1.65 m below a level camera, at full resolution, Garg crop, 1e-3..80 m, per image."""
    scores = []
    for frame in FRAMES:
        from PIL import Image

        with Image.open(shared_path("kitti_object", "image_2", f"{frame}.png")) as im:
            w, h = im.size
        gt, _, _ = _reference(frame, h, w)
        P2 = _calib_rows(shared_path("kitti_object", "calib", f"{frame}.txt"))["P2"].reshape(3, 4)
        dv = np.arange(h, dtype=np.float64)[:, None] - P2[1, 2]
        pred = np.where(dv > 0, P2[1, 1] * 1.65 / np.maximum(dv, 1e-9), 80.0).repeat(w, 1)
        pred = np.clip(pred, 1e-3, 80.0)
        crop = np.zeros((h, w), bool)
        crop[int(GARG[0] * h):int(GARG[1] * h), int(GARG[2] * w):int(GARG[3] * w)] = True
        m = crop & (gt > 1e-3) & (gt < 80)
        ratio = np.maximum(gt[m] / pred[m], pred[m] / gt[m])
        scores.append(np.mean(ratio < 1.25))
    return float(np.mean(scores))


@pytest.fixture
def real_cfg(compose_cfg):
    root = shared_path("kitti_object")
    cfg = compose_cfg(["real=kitti_object"])
    with open_dict(cfg):
        cfg.real.data.root = str(root)
    return cfg


def test_no_real_frames_configured(compose_cfg, tmp_path):
    cfg = compose_cfg(["~real"])  # the CLI form: python -m fcndepth "~real"
    assert evaluate_real_frames(cfg, GroundPlane(), {}, None, "cpu", "fp32", tmp_path) is None


def test_missing_folder_is_skipped_when_asked(compose_cfg, tmp_path, capsys):
    cfg = compose_cfg(["real=kitti_object", f"real.data.root={tmp_path / 'absent'}", "real.skip_missing=true"])
    assert evaluate_real_frames(cfg, GroundPlane(), {}, None, "cpu", "fp32", tmp_path) is None
    assert "real frames: none at" in capsys.readouterr().out


def test_missing_folder_is_an_error_when_required(compose_cfg, tmp_path):
    from fcndepth.errors import DataError

    cfg = compose_cfg(["real=kitti_object", f"real.data.root={tmp_path / 'absent'}", "real.skip_missing=false"])
    with pytest.raises(DataError, match="absent"):
        evaluate_real_frames(cfg, GroundPlane(), {}, None, "cpu", "fp32", tmp_path)


def test_flat_road_row_agrees_with_numpy(real_cfg, tmp_path):
    with open_dict(real_cfg):
        real_cfg.real.references = ["ground_plane"]  # the default list also holds street_canyon
    meta = {"model_name": "flat", "flow_input": FlowNormalization().to_dict(), "min_depth_m": 0.001}
    model = GroundPlane(max_depth_m=80.0).eval()
    out = evaluate_real_frames(real_cfg, model, meta, None, "cpu", "fp32", tmp_path, progress=False)
    assert list(out.results) == ["flat", "ground_plane"]
    assert out.facts["n_images"] == len(FRAMES) and "Garg crop" in out.caption
    # The project predicts at 128x416 and resizes back bilinearly; the numpy road is drawn at full resolution.
    assert out.results["ground_plane"]["delta1"] == pytest.approx(numpy_flat_road_delta1(), abs=0.01)
    assert {r["split"] for r in out.records} == {"real"} and len(out.records) == 2 * len(FRAMES)
    assert out.figure is not None and out.figure.is_file()


def test_frames_of_different_sizes_are_scored_one_at_a_time(real_cfg, tmp_path):
    # The shared frames are 1224x370 and 1242x375, whose full-resolution truth cannot be stacked: a batch size
    # above 1 must give the same table as frame by frame instead of failing in collate.
    with open_dict(real_cfg):
        real_cfg.real.references = []
    meta = {"model_name": "flat", "flow_input": FlowNormalization().to_dict(), "min_depth_m": 0.001}
    scores = {}
    for batch in (1, 4):
        with open_dict(real_cfg):
            real_cfg.real.batch_size = batch
        out = evaluate_real_frames(real_cfg, GroundPlane(max_depth_m=80.0).eval(), meta, None, "cpu", "fp32",
                                   tmp_path / str(batch), progress=False)
        scores[batch] = out.results["flat"]
    assert scores[4] == pytest.approx(scores[1], nan_ok=True)
    assert scores[4]["delta1"] == pytest.approx(numpy_flat_road_delta1(), abs=0.01)


def test_obstacles_of_the_flat_road_agree_with_numpy(real_cfg, tmp_path):
    from tests.test_obstacle_truth import reference

    with open_dict(real_cfg):
        real_cfg.real.references = ["ground_plane"]
    meta = {"model_name": "flat", "flow_input": FlowNormalization().to_dict(), "min_depth_m": 0.001}
    out = evaluate_real_frames(real_cfg, GroundPlane(max_depth_m=80.0).eval(), meta, None, "cpu", "fp32", tmp_path,
                               progress=False)
    assert list(out.obstacles.evaluators) == ["flat", "ground_plane"]
    # The road at full resolution, read at each object's LiDAR pixels (the project predicts at 128x416).
    errors = []
    for frame in FRAMES:
        objects, depth, P2 = reference(frame, shared_path("kitti_object"))
        dv = np.arange(depth.shape[0], dtype=np.float64)[:, None] - P2[1, 2]
        road = np.minimum(np.where(dv > 0, P2[1, 1] * 1.65 / np.maximum(dv, 1e-9), 80.0), 80.0)
        road = road.repeat(depth.shape[1], 1)
        errors += [abs(np.median(road[v, u]) - d) / d for _, _, d, _, _, (v, u) in objects]
    summary = out.obstacles.summaries()["flat"]
    assert summary["object_n"] == len(errors) == 15
    assert summary["object_mean_rel_err"] == pytest.approx(np.mean(errors), abs=0.02)
    # A flat road has no obstacle nearer than its far cap: no alarm is ever raised.
    assert summary["alarm_recall_10m"] == 0.0 and math.isnan(summary["alarm_precision_10m"])
    assert out.obstacles.summaries()["ground_plane"]["object_n"] == 15
