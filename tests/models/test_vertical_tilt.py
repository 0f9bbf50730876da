"""The tilted road of the vertical world (``model.vertical_tilt``): the plane, its gradient, the network's head."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.models.camera import street_depth, tilted_road_depth
from fcndepth.models.fcn import MAX_TILT, DepthFCN
from fcndepth.models.vertical import VerticalWorld

K = torch.tensor([[[40.0, 0.0, 31.5], [0.0, 40.0, 7.5], [0.0, 0.0, 1.0]]])
SMALL = {"inputs": "image+flow", "widths": (8, 8, 16, 16, 32), "decoder_widths": (16, 8), "vertical_world": True}


def _rotated_camera_road(roll: float, pitch: float, h: int, w: int, height_m: float, far_m: float) -> np.ndarray:
    """float64 reference: the camera rolled by ``roll`` about its optical axis and pitched down by ``pitch``
    (radians) above the plane y_world = height_m (y down); each pixel's ray meets the plane in world coordinates."""
    k = K[0].double().numpy()
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    roll_z = np.array([[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]])
    pitch_x = np.array([[1.0, 0.0, 0.0], [0.0, cp, sp], [0.0, -sp, cp]])  # optical axis tilted towards +y (down)
    R = pitch_x @ roll_z  # camera -> world
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.linalg.inv(k) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    down = (R @ rays)[1]
    with np.errstate(divide="ignore"):
        t = np.where(down > 0, height_m / down, np.inf)  # camera z of the hit: rays have z = 1 in the camera
    return np.minimum(t, far_m).reshape(h, w), R


class TestTiltedRoad:
    def test_level_is_the_flat_road(self):
        level = tilted_road_depth(K, torch.zeros(1, 2), 16, 64, 1.65, 80.0)
        assert torch.equal(level, street_depth(K, 1, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu")))

    @pytest.mark.parametrize(("roll", "pitch"), [(0.0, 0.03), (0.04, 0.0), (-0.05, -0.02)])
    def test_matches_a_rotated_camera_in_float64(self, roll, pitch):
        ref, R = _rotated_camera_road(roll, pitch, 16, 64, 1.65, 80.0)
        n = R.T @ np.array([0.0, 1.0, 0.0])  # the world's down direction in camera coordinates
        tilt = torch.tensor([[n[0] / n[1], n[2] / n[1]]], dtype=torch.float32)
        got = tilted_road_depth(K, tilt, 16, 64, 1.65, 80.0)[0, 0].double().numpy()
        assert np.allclose(got, ref, rtol=1e-5, atol=1e-4)
        if pitch > 0:  # looking down: the road comes nearer, the horizon rises
            assert (got <= street_depth(K, 1, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu"))[0, 0].numpy() + 1e-4).all()

    def test_gradient_descent_recovers_a_tilt(self):
        """Through the vertical world with all pixels ground, the log-depth error's gradient leads to the tilt."""
        truth = torch.tensor([[0.03, -0.02]])
        target = torch.log(tilted_road_depth(K, truth, 16, 64, 1.65, 80.0))
        head = VerticalWorld(0.5, 200.0, 1.65, 80.0)
        tilt = torch.zeros(1, 2, requires_grad=True)
        opt = torch.optim.Adam([tilt], lr=3e-3)
        below = target < np.log(79.0)
        for _ in range(400):
            opt.zero_grad()
            loss = ((head.log_depth(torch.full((1, 1, 16, 64), 20.0), K, tilt) - target)[below] ** 2).mean()
            loss.backward()
            opt.step()
        assert torch.allclose(tilt.detach(), truth, atol=2e-3)


class TestTiltHead:
    def test_starts_level_and_equals_the_untilted_network(self):
        torch.manual_seed(0)
        tilted = DepthFCN(**SMALL, vertical_tilt=True)
        level = DepthFCN(**SMALL)
        level.load_state_dict({k: v for k, v in tilted.state_dict().items() if not k.startswith("tilt.")})
        assert {k for k in tilted.state_dict() if k.startswith("tilt.")} == {"tilt.weight", "tilt.bias"}
        assert not any(k.startswith("tilt.") for k in level.state_dict())
        x = torch.rand(2, 5, 32, 64)
        Ks = K.expand(2, 3, 3)
        assert torch.equal(tilted(x, Ks), level(x, Ks))

    def test_bounded_and_scriptable(self):
        torch.manual_seed(1)
        net = DepthFCN(**SMALL, vertical_tilt=True).eval()
        with torch.no_grad():
            net.tilt.bias.fill_(50.0)  # saturates: the road tilts by MAX_TILT on both components
        x = torch.rand(1, 5, 32, 64)
        K32 = torch.tensor([[[40.0, 0.0, 31.5], [0.0, 40.0, 15.5], [0.0, 0.0, 1.0]]])
        got = net(x, K32)
        assert torch.allclose(torch.jit.script(net)(x, K32), got)
        # All pixels ground: the depth is the road tilted by (MAX_TILT, MAX_TILT).
        with torch.no_grad():
            net.up3.weight.zero_()
            net.up3.bias.copy_(torch.tensor([0.0, 30.0]))
            road = tilted_road_depth(K32, torch.full((1, 2), MAX_TILT), 32, 64, 1.65, 80.0)
            assert torch.allclose(net(x, K32), road.clamp(0.5, 200.0), rtol=1e-4)

    def test_needs_the_vertical_world(self):
        with pytest.raises(ConfigError, match="vertical_tilt.*vertical_world"):
            DepthFCN(**{**SMALL, "vertical_world": False}, vertical_tilt=True)
