"""``eval.parallax``: forward-motion parallax recovers a known scene's depth from its exact flow."""

from __future__ import annotations

import numpy as np
import pytest

from eval.parallax import MIN_RADIUS_PX, delta1, parallax_depth
from fcndepth.errors import ShapeError

K = np.array([[100.0, 0.0, 32.0], [0.0, 100.0, 24.0], [0.0, 0.0, 1.0]])


def _scene_flow(depth: np.ndarray, forward: float) -> np.ndarray:
    """Return the backward flow of a camera moving ``forward`` m along z past points at ``depth`` (by projection)."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    x = (u - K[0, 2]) / K[0, 0] * depth
    y = (v - K[1, 2]) / K[1, 1] * depth
    z_prev = depth + forward  # the camera was `forward` m further back
    u_prev = K[0, 0] * x / z_prev + K[0, 2]
    v_prev = K[1, 1] * y / z_prev + K[1, 2]
    return np.stack([u_prev - u, v_prev - v])


def test_recovers_the_depth_of_a_known_scene():
    rng = np.random.default_rng(0)
    depth = rng.uniform(3.0, 30.0, (48, 64))
    est, usable = parallax_depth(_scene_flow(depth, 1.2), K, 1.2)
    assert usable.mean() > 0.5
    np.testing.assert_allclose(est[usable], depth[usable], rtol=1e-9)
    # Near the principal point there is no parallax to read.
    v, u = np.mgrid[0:48, 0:64]
    assert not usable[np.hypot(u - 32, v - 24) < MIN_RADIUS_PX].any()


def test_wrong_speed_scales_the_depth():
    depth = np.full((48, 64), 10.0)
    est, usable = parallax_depth(_scene_flow(depth, 1.0), K, 2.0)
    # Z = s (r / f_r - 1) is linear in s: twice the speed, twice the depth.
    np.testing.assert_allclose(est[usable], 20.0, rtol=1e-9)


def test_zero_flow_is_not_usable_and_bad_shapes_are_refused():
    est, usable = parallax_depth(np.zeros((2, 8, 8)), K, 1.0)
    assert not usable.any() and (est == 80.0).all()
    with pytest.raises(ShapeError, match="flow"):
        parallax_depth(np.zeros((3, 8, 8)), K, 1.0)
    with pytest.raises(ValueError, match="forward_m"):
        parallax_depth(np.zeros((2, 8, 8)), K, 0.0)


def test_delta1_by_hand():
    gt = np.array([[10.0, 10.0, 10.0, 10.0]])
    pred = np.array([[10.0, 12.4, 12.6, 7.0]])
    assert delta1(pred, gt, np.ones_like(gt, bool)) == pytest.approx(0.5)


def test_score_items_on_a_scene_of_road_and_wall():
    # Below row 34 the road 1.65 m under the camera (1.65 · 100 / (v − 24) m), above it a wall at 12 m: the flat
    # road gets the road rows right and the wall rows wrong; parallax from the exact flow gets every row right.
    import torch

    v = np.arange(48, dtype=np.float64)[:, None]
    depth = np.where(v > 34, 1.65 * 100.0 / np.maximum(v - 24.0, 1e-9), 12.0) * np.ones((1, 64))
    forward = 1.5
    T = np.eye(4)
    T[2, 3] = forward
    item = {"K": torch.tensor(K, dtype=torch.float32), "depth": torch.tensor(depth[None], dtype=torch.float32),
            "valid": torch.ones(1, 48, 64, dtype=torch.bool), "T_prev_from_t": torch.tensor(T, dtype=torch.float32),
            "flow_gt": torch.tensor(_scene_flow(depth, forward), dtype=torch.float32)}
    from eval.parallax import score_items

    result = score_items([item], {"exact": "gt"})
    road_rows = (v[:, 0] > 34).sum() / 48.0
    assert result["flat road"] == pytest.approx(road_rows, abs=1e-6)
    assert result["exact usable"] == pytest.approx(1.0)
    assert 0.5 < result["exact: share of pixels usable"] < 1.0
