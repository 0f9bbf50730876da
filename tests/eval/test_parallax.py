"""``eval.parallax``: forward-motion parallax recovers a known scene's depth from its exact flow."""

from __future__ import annotations

import numpy as np
import pytest

from eval.parallax import MIN_RADIUS_PX, delta1, flat_road, parallax_depth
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


def test_flat_road_and_delta1_by_hand():
    road = flat_road(K, 48, 64)
    # Row 34 is 10 px below the principal point: 1.65 · 100 / 10 = 16.5 m; rows at and above it: 80 m.
    assert road[34, 0] == pytest.approx(16.5) and road[24, 5] == 80.0 and road[0, 0] == 80.0
    gt = np.array([[10.0, 10.0, 10.0, 10.0]])
    pred = np.array([[10.0, 12.4, 12.6, 7.0]])
    assert delta1(pred, gt, np.ones_like(gt, bool)) == pytest.approx(0.5)
