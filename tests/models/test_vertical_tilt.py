"""The tilted road of the vertical world (``model.vertical_tilt``): the plane, its gradient, the network's head."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.losses import LogRMSELoss
from fcndepth.models.camera import street_depth, tilted_road_depth
from fcndepth.models.fcn import MAX_TILT, DepthFCN
from fcndepth.models.vertical import TILT_SCALE, VerticalWorld, pop_tilt, road_tilt_from_pose, tilt_loss
from fcndepth.training.pairs import hflip_pairs
from fcndepth.training.settings import TrainerSettings
from fcndepth.training.trainer import Trainer
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city.source import VirtualCitySource
from fcndepth.virtual_city.trajectory import pose_from_angles
from tests.training_helpers import ZeroFlow, meta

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


class TestTiltTruth:
    @pytest.mark.parametrize(("yaw", "pitch", "roll"), [(0.3, -0.02, 0.0), (2.0, 0.01, 0.03), (-1.0, 0.04, -0.02)])
    def test_the_pose_tilt_gives_the_plane_the_pose_sees(self, yaw, pitch, roll):
        T = pose_from_angles(np.array([4.0, -2.0, 1.65]), yaw, pitch, roll)
        tilt = road_tilt_from_pose(torch.from_numpy(T))[None].float()
        # float64 reference in world coordinates: each pixel's ray through R meets z = 0 (camera z of the hit).
        k = K[0].double().numpy()
        u, v = np.meshgrid(np.arange(64, dtype=np.float64), np.arange(16, dtype=np.float64))
        rays = T[:3, :3] @ np.linalg.inv(k) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
        with np.errstate(divide="ignore"):
            ref = np.minimum(np.where(rays[2] < 0, -T[2, 3] / rays[2], np.inf), 80.0).reshape(16, 64)
        got = tilted_road_depth(K, tilt, 16, 64, 1.65, 80.0)[0, 0].double().numpy()
        assert np.allclose(got, ref, rtol=1e-4, atol=1e-3)
        if roll == 0.0:
            assert float(tilt[0, 1]) == pytest.approx(-np.tan(pitch), rel=1e-5)  # looking down: b > 0

    def test_a_mirrored_pair_keeps_its_road(self):
        batch = {"image_t": torch.zeros(1, 3, 16, 64), "K": K.clone(), "road_tilt": torch.tensor([[0.03, 0.02]])}
        flipped = hflip_pairs(batch, torch.ones(1, dtype=torch.bool))
        assert torch.allclose(flipped["road_tilt"], torch.tensor([[-0.03, 0.02]]))
        before = tilted_road_depth(batch["K"], batch["road_tilt"], 16, 64, 1.65, 80.0)
        after = tilted_road_depth(flipped["K"], flipped["road_tilt"], 16, 64, 1.65, 80.0)
        assert torch.allclose(after, before.flip(-1), rtol=1e-5)

    def test_rendered_road_lies_on_the_items_tilt(self, tmp_path):
        source = VirtualCitySource(root=str(tmp_path), height=64, width=192, sequences={"train": 1},
                                   frames_per_sequence=3, drone_fraction=0.0, shadow_texel_m=1.0)
        source.prepare()
        for item in source.dataset("train"):
            road = (item["class_id"][0] == C.ROAD) & item["valid"][0] & (item["depth"][0] < 40.0)
            assert road.sum() > 500
            gt = item["depth"][0][road]
            tilted = tilted_road_depth(item["K"][None], item["road_tilt"][None], 64, 192, 1.65, 1000.0)[0, 0][road]
            level = street_depth(item["K"][None], 1, 64, 192, 1.65, 1000.0, 0.0, torch.device("cpu"))[0, 0][road]
            err_tilted = float(((tilted - gt).abs() / gt).median())
            assert err_tilted < 0.02  # the car camera's height varies by about 1 %
            assert err_tilted < float(((level - gt).abs() / gt).median())


class TestTiltLoss:
    def test_huber_in_tilt_units_over_reachable_samples(self):
        tilt = torch.tensor([[0.005, 0.0], [0.0, 0.03], [0.0, 0.0]])
        target = torch.tensor([[0.0, 0.0], [0.0, 0.0], [0.5, 0.0]])  # the last one is a drone's: left out
        e = np.array([0.005, 0.0, 0.0, 0.03]) / TILT_SCALE  # 0.5 (quadratic) and 3 (linear) scale units
        huber = np.where(np.abs(e) <= 1, 0.5 * e**2, np.abs(e) - 0.5)
        assert float(tilt_loss(tilt, target, MAX_TILT)) == pytest.approx(huber.mean(), rel=1e-5)
        none = tilt_loss(tilt[2:].requires_grad_(), target[2:], MAX_TILT)
        assert float(none.detach()) == 0.0 and none.requires_grad

    def test_the_step_loss_adds_the_weighted_tilt_term(self, tmp_path):
        torch.manual_seed(0)
        model = DepthFCN(**{**SMALL, "inputs": "image+flow"}, vertical_tilt=True)
        with torch.no_grad():
            model.tilt.weight.normal_(std=0.5)  # a tilt that varies with the input
        trainer = Trainer(model=model, loss_fn=LogRMSELoss(0.5, 200.0),
                          settings=TrainerSettings(epochs=1, batch_size=2, optimizer="adam", lr=1e-3, precision="fp32",
                                                   progress=False, ground_weight=0.0, tilt_weight=3.0),
                          flow_backend=ZeroFlow(), flow_norm=FlowNormalization(), device=torch.device("cpu"),
                          out_dir=tmp_path, meta=meta(), model_config={}, seed=0)
        trainer.scheduler = torch.optim.lr_scheduler.LambdaLR(trainer.optimizer, lambda step: 1.0)
        g = torch.Generator().manual_seed(1)
        K32 = torch.tensor([[[40.0, 0.0, 31.5], [0.0, 40.0, 15.5], [0.0, 0.0, 1.0]]]).expand(2, 3, 3).clone()
        batch = {"image_t": torch.rand(2, 3, 32, 64, generator=g),
                 "depth": torch.rand(2, 1, 32, 64, generator=g) * 30 + 2,
                 "valid": torch.ones(2, 1, 32, 64, dtype=torch.bool), "K": K32,
                 "road_tilt": torch.tensor([[0.01, -0.02], [0.0, 0.015]])}
        batch["image_prev"] = batch["image_t"].clone()
        before = copy.deepcopy(trainer.model)
        got = trainer._train_step(batch)
        x = torch.cat([batch["image_t"], torch.zeros(2, 2, 32, 64)], dim=1)
        depth = before(x, batch["K"])
        tilt = pop_tilt(before).detach().double().numpy()
        e = (tilt - batch["road_tilt"].double().numpy()) / TILT_SCALE
        huber = np.where(np.abs(e) <= 1, 0.5 * e**2, np.abs(e) - 0.5).mean()
        assert abs(e).max() > 0.1  # the head's tilt is not the truth: the term is there to see
        expected = float(LogRMSELoss(0.5, 200.0)(depth, batch["depth"], batch["valid"])) + 3.0 * huber
        assert got == pytest.approx(expected, rel=1e-5)
        # Without the truth in the batch the tilt learns from the depth loss alone.
        del batch["road_tilt"]
        assert trainer._train_step(batch) > 0

    def test_a_bad_weight_names_the_option(self):
        with pytest.raises(ConfigError, match="trainer.tilt_weight"):
            TrainerSettings(tilt_weight=float("nan"))
