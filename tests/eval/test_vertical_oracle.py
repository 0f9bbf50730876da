"""``eval.vertical_oracle``: a LiDAR ground mask and the vertical world rebuild a hand-made street exactly."""

from __future__ import annotations

import numpy as np
import pytest

from eval.vertical_oracle import frame_metrics, lidar_ground_mask, score_frames, vertical_world_depth
from fcndepth.errors import ShapeError

H, W = 40, 60
K = np.array([[50.0, 0.0, 29.5], [0.0, 50.0, 12.0], [0.0, 0.0, 1.0]])
CAM_H = 1.65


def street() -> tuple[np.ndarray, np.ndarray]:
    """A flat road 1.65 m below the camera with a wall standing on it at 6 m over columns 20-29; (depth, is_ground)."""
    rows = np.arange(H, dtype=np.float64)[:, None].repeat(W, 1)
    with np.errstate(divide="ignore"):
        road = np.where(rows > K[1, 2], CAM_H * K[1, 1] / (rows - K[1, 2]), np.inf)
    depth = road.copy()
    wall = np.zeros((H, W), bool)
    wall[:, 20:30] = road[:, 20:30] >= 6.0  # the wall hides the road beyond 6 m, and stands to the top row
    depth[wall] = 6.0
    ground = np.isfinite(depth) & ~wall
    return np.where(np.isfinite(depth), depth, 0.0), ground


def test_a_dense_scan_gives_the_true_mask_and_the_true_depth():
    depth, ground = street()
    valid = depth > 0
    # Every pixel's height above the road, by hand: 1.65 m minus the point's downward coordinate.
    height = CAM_H - depth * (np.arange(H)[:, None] - K[1, 2]) / K[1, 1]
    assert np.array_equal(lidar_ground_mask(depth, valid, K, CAM_H, 0.3)[valid], (height < 0.3)[valid])
    # The wall's lowest row stands 0.05 m above the road: below 0.02 m only the road is ground.
    mask = lidar_ground_mask(depth, valid, K, CAM_H, 0.02)
    assert np.array_equal(mask[valid], ground[valid])
    pred = vertical_world_depth(mask, K, CAM_H, far_m=80.0)
    # The wall's pixels take the road of the first ground row below them, row 26: 1.65 * 50 / (26 - 12), not
    # quite the 6 m of the wall (the image's rows are the resolution); the road pixels are the road.
    np.testing.assert_allclose(pred[:26, 20:30], CAM_H * 50 / 14, rtol=1e-6)
    near = valid & ground & (depth < 80.0)  # the road beyond 80 m is capped there
    np.testing.assert_allclose(pred[near], depth[near], rtol=1e-5)
    assert pred[39, 5] == pytest.approx(CAM_H * 50 / 27, rel=1e-6)
    m = frame_metrics(pred, depth, valid, crop="none")
    assert m["delta1"] == 1.0 and m["abs_rel"] < 0.02
    # The wall meets the road at v = 12 + 82.5 / 6 = 25.75; at the top edge of row 26 (v = 25.5) it reads 6.11 m.
    edge = vertical_world_depth(mask, K, CAM_H, far_m=80.0, contact="edge")
    np.testing.assert_allclose(edge[:26, 20:30], CAM_H * 50 / 13.5, rtol=1e-6)
    np.testing.assert_allclose(edge[near], depth[near], rtol=1e-5)
    with pytest.raises(ValueError, match="contact.*'top'"):
        vertical_world_depth(mask, K, CAM_H, contact="top")


def test_a_sparse_scan_labels_the_gaps_from_the_nearest_point_and_leaves_the_rows_above_it():
    depth, _ = street()
    valid = (depth > 0) & (np.arange(H)[:, None] % 3 == 0) & (np.arange(H)[:, None] >= 15)
    mask = lidar_ground_mask(depth, valid, K, CAM_H, 0.3)
    assert not mask[:15].any()
    # Wall rows 21 and below stand less than 0.3 m above the road from row 24 (6 m x 12 / 50 = 1.44 m down); rows
    # 22 and 23 take the nearer of the scan rows 21 and 24.
    assert mask[16:, :15].all() and not mask[15:23, 22:28].any() and mask[23:, 22:28].all()


def test_the_height_threshold():
    # A point 0.25 m above the road on row 20: y_down = z (20 - 12) / 50 = 1.4 m at z = 8.75 m.
    depth = np.zeros((H, W))
    valid = np.zeros((H, W), bool)
    depth[20, 10], valid[20, 10] = 8.75, True
    assert lidar_ground_mask(depth, valid, K, CAM_H, 0.3)[20, 10]
    assert not lidar_ground_mask(depth, valid, K, CAM_H, 0.2)[20, 10]


def test_score_frames_puts_the_oracle_above_the_flat_road_on_the_street():
    depth, _ = street()
    result = score_frames([(depth, depth > 0, K)], thresholds=(0.3,), camera_height_m=CAM_H)
    assert result["vertical world, LiDAR ground < 0.3 m"]["delta1"] == pytest.approx(1.0)
    assert result["flat road"]["delta1"] < 0.95


def test_bad_input_names_the_shapes():
    with pytest.raises(ShapeError, match="lidar_ground_mask"):
        lidar_ground_mask(np.zeros((4, 5)), np.zeros((4, 6), bool), K)
    with pytest.raises(ShapeError, match="no valid pixel"):
        lidar_ground_mask(np.zeros((4, 5)), np.zeros((4, 5), bool), K)


def test_virtual_city_oracle_knows_the_tilt_only_with_the_pose():
    import torch

    from eval.vertical_oracle import score_virtual_city
    from fcndepth.virtual_city import classes as C

    b = 0.04  # the camera looks down by atan(0.04): the road comes nearer than the level road's
    rows = np.arange(H, dtype=np.float64)[:, None].repeat(W, 1)
    ray = ((rows - K[1, 2]) / K[1, 1] + b) / np.sqrt(1 + b * b)  # float64, by hand: n . ray for n = (0, 1, b)
    with np.errstate(divide="ignore"):
        road = np.where(ray > 0, CAM_H / ray, np.inf)
    wall = np.zeros((H, W), bool)
    wall[:, 20:30] = road[:, 20:30] >= 6.0
    depth = np.where(wall, 6.0, road)
    classes = np.where(wall, C.BUILDING, np.where(np.isfinite(road), C.ROAD, C.SKY))
    item = {"depth": torch.from_numpy(np.where(np.isfinite(depth), depth, 200.0))[None].float(),
            "valid": torch.from_numpy(np.isfinite(depth) & (depth < 200.0))[None],
            "K": torch.from_numpy(K).float(), "road_tilt": torch.tensor([0.0, b]),
            "class_id": torch.from_numpy(classes)[None].long()}
    result = score_virtual_city([item], camera_height_m=CAM_H)
    tilted = result["vertical world, rendered mask, road tilted by the true pose"]
    level = result["vertical world, rendered mask, level road"]
    assert tilted["delta1"] == pytest.approx(1.0) and tilted["abs_rel"] < 0.03
    assert level["delta1"] < 0.9 and level["abs_rel"] > 3 * tilted["abs_rel"]
    assert result["road tilted by the true pose"]["delta1"] > result["level road"]["delta1"]


def test_fit_road_tilt_recovers_a_tilted_plane_from_scattered_points():
    from eval.vertical_oracle import fit_road_tilt

    a, b = 0.02, -0.015
    k = np.array([[300.0, 0.0, 200.0], [0.0, 300.0, 60.0], [0.0, 0.0, 1.0]])
    h, w = 120, 400
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    ray = (a * (u - k[0, 2]) / k[0, 0] + (v - k[1, 2]) / k[1, 1] + b) / np.sqrt(1 + a * a + b * b)
    with np.errstate(divide="ignore"):
        depth = np.where(ray > 0, CAM_H / ray, 0.0)  # camera z where each pixel's ray meets the plane
    rng = np.random.default_rng(0)
    valid = (depth > 0) & (rng.random((h, w)) < 0.3)
    # A tenth of the points pulled 10 % nearer along their rays (about 0.17 m above the road): refitted away.
    clutter = valid & (rng.random((h, w)) < 0.1)
    noisy = np.where(clutter, depth * 0.9, depth)
    got = fit_road_tilt(noisy, valid, k, CAM_H)
    assert got == pytest.approx((a, b), abs=2e-3)
    with pytest.raises(ShapeError, match="road points"):
        fit_road_tilt(depth, np.zeros((h, w), bool), k, CAM_H)
